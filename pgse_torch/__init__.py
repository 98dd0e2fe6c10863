"""pgse_torch: shape- and pose-invariant correspondences (Tsoli & Black 2011) in PyTorch."""

from .crosscheck import UnitsCheck, UnitsOpinion
from .errors import MeshError, PGSEError, ResourceError, SettingsError, ShapeError
from .hub import HubCheck, HubOpinion
from .lbp import max_product_lbp
from .markers import DataPrep
from .matcher import PGSEMatcher, match
from .mesh import Mesh, PreparedMesh, load_mesh, prepare_mesh, simplify_mesh
from .result import MatchResult
from .settings import FAST, MatcherSettings

__version__ = "0.1.0"

__all__ = [
    "FAST",
    "DataPrep",
    "HubCheck",
    "HubOpinion",
    "MatchResult",
    "MatcherSettings",
    "Mesh",
    "MeshError",
    "PGSEError",
    "PGSEMatcher",
    "PreparedMesh",
    "ResourceError",
    "SettingsError",
    "ShapeError",
    "UnitsCheck",
    "UnitsOpinion",
    "__version__",
    "load_mesh",
    "match",
    "max_product_lbp",
    "prepare_mesh",
    "simplify_mesh",
]
