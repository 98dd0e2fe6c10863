"""Triangle meshes: reading (:mod:`.io`), topology and areas (:mod:`.topology`), quadric
simplification (:mod:`.simplify`) and cleaning with maps back to the caller's vertex ids
(:mod:`.prepare`). Everything here works on numpy arrays."""

from .holes import boundary_loops, fill_holes
from .io import Mesh, as_mesh, load_mesh
from .prepare import PreparedMesh, prepare_mesh, simplify_prepared
from .simplify import simplify_mesh
from .topology import NEARLY_CLOSED, Topology, check_manifold, face_areas, mesh_topology, nearly_closed, orient_faces, unique_edges, vertex_areas

__all__ = [
    "Mesh", "PreparedMesh", "Topology", "NEARLY_CLOSED", "as_mesh", "boundary_loops", "check_manifold", "face_areas",
    "fill_holes", "load_mesh",
    "mesh_topology", "nearly_closed", "orient_faces", "prepare_mesh", "simplify_mesh", "simplify_prepared",
    "unique_edges", "vertex_areas",
]
