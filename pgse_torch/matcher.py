"""PGSE: the matcher module (Tsoli & Black 2011, section 2).

Glossary (the paper's names, used throughout the package):

* X: the model (template) mesh, ``N_X`` vertices after cleaning/simplification.
* Z: a data mesh, ``N_Z`` vertices; ``B`` data meshes in a batch.
* K: markers on each data mesh (geodesic farthest point samples, paper 75-100).
* L: model candidates per marker: the ``num_model_samples`` round-1 samples (paper 150),
  then in round 2 the model vertices near each marker's round-1 solution (padded).
* h: geodesic distance normalized by the mesh's maximum geodesic distance.
* g: geodesic signature, the mean of h from a vertex to all vertices.

Pipeline: clean and simplify (``mesh.py``), geodesics (``geodesics.py``),
farthest point sampling (``sampling.py``), potentials (``potentials.py``),
two rounds of LBP (``lbp.py``), results mapped back to the caller's original
vertex ids.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from .dense import dense_labels
from .descriptors import wave_kernel_signature
from .errors import MeshError, PGSEError, ResourceError
from .geodesics import BACKENDS, GeodesicSolver
from .lbp import max_product_lbp, parse_memory
from .mesh import Mesh, PreparedMesh, load_mesh, nearly_closed, prepare_mesh, vertex_areas
from .orientation import curvature_discrepancy, curvature_range, mean_curvature, orientation_score, vertex_normals
from .potentials import descriptor_log_potential, pairwise_coefficients, unary_log_potential
from .sampling import farthest_point_sampling
from .template_cache import CACHE_VERSION, template_path  # noqa: F401 (CACHE_VERSION re-exported)

# the turn search (PGSEMatcher._turn_search), set on the 25 benchmark pairs of the session-7
# study (session notes, in git history): the heat time of the signed mean curvature that judges front from back
# (unit-area units; 0.001 is a patch of radius about 0.03, a few working edges), and the annulus
# (inner, outer radius) the exclusion restart keeps each marker in around a mirrored solution
TURN_CURVATURE_TIME = 0.001
TURN_EXCLUSION = (0.05, 0.22)
# ... and (session 9) the tolerance of that judge: each data vertex is compared with the range of
# the model's curvature within this normalized geodesic radius of its image, which forgives the
# imprecision of LBP's candidates (a right answer's markers are 0.02-0.04 off on average; two
# nearby solutions of one basin differed by up to 20% untolerated) but not the front/back mirror,
# which lies 0.06-0.07 away (a body's thickness). Chosen on the same 22 saved pairs.
TURN_CURVATURE_TOLERANCE = 0.03

#: Raised whenever a change of the algorithm changes the labels of the same mesh with the same
#: settings; it is part of the labelling cache key (``labels.template_key``), so labels cached by
#: an older version are not reused. 2: session 9's turn judge (tolerant curvature, 5% rule);
#: 3: session 10's way out for a mirrored answer on a nearly closed mesh (:func:`_mirror_exit`).
ALGORITHM_VERSION = 3

logger = logging.getLogger(__name__)

__all__ = ["PGSEMatcher", "MatchResult", "DataPrep", "match", "as_mesh"]

#: exact all-pairs geodesics above this many template vertices are refused (N^2 float64)
MAX_TEMPLATE_VERTICES = 12000
#: exact single-source geodesics on a data mesh above this many vertices are refused
MAX_EXACT_DATA_VERTICES = 150000


def as_mesh(obj, name: str | None = None) -> Mesh:
    """Accept a :class:`Mesh`, a path, a trimesh object or a ``(vertices, faces)`` pair."""
    if isinstance(obj, Mesh):
        return obj
    if isinstance(obj, (str, os.PathLike)):
        return load_mesh(obj, name)
    if hasattr(obj, "vertices") and hasattr(obj, "faces"):
        return Mesh(np.asarray(obj.vertices), np.asarray(obj.faces), name or getattr(obj, "name", None) or "<mesh>")
    if isinstance(obj, (tuple, list)) and len(obj) == 2:
        v, f = obj
        if isinstance(v, torch.Tensor):
            v, f = v.detach().cpu().numpy(), f.detach().cpu().numpy()
        return Mesh(v, f, name or "<mesh>")
    raise TypeError(f"expected a Mesh, a path, a trimesh or (vertices, faces), got {type(obj).__name__}")


@dataclass
class DataPrep:
    """A data mesh ready for inference: cleaned, simplified, markers and their geodesics.

    Attributes:
        prepared: the working mesh and its maps to the original vertices.
        markers: ``(K,) int64`` working vertex ids of the markers.
        fields: ``(K, N_Z) float32`` normalized geodesics from each marker (working vertices).
        dz: ``(K, K) float64`` normalized geodesics between markers.
        gz: ``(K,) float64`` geodesic signatures of the markers.
        wz: ``(K, E) float32`` local shape descriptors (WKS) of the markers, or None
            (``descriptor="none"``).
        timings: seconds per stage.
    """

    prepared: PreparedMesh
    markers: np.ndarray
    fields: np.ndarray
    dz: np.ndarray
    gz: np.ndarray
    timings: dict = field(default_factory=dict)
    wz: np.ndarray | None = None

    @property
    def name(self) -> str:
        return self.prepared.name


@dataclass
class MatchResult:
    """Correspondences of one data mesh, on the caller's original vertex ids.

    Attributes:
        markers: ``(K,) int64`` data vertex of each marker.
        model_vertices: ``(K,) int64`` model vertex matched to each marker.
        confidence: ``(K,) float32`` in [0, 1]: the round-1 max-marginal probability of
            the chosen model sample (low where the solution is ambiguous).
        round1_model_vertices: ``(K,) int64`` the coarse (round-1) solution.
        info: iterations, convergence, sizes, repairs, memory.
        timings: seconds per stage.
        name: the data mesh's name.
        dense: ``(N_Z,) int64`` model vertex for every original data vertex (``dense=True``).
        dense_confidence: ``(N_Z,) float32`` in [0, 1] (see :mod:`pgse_torch.dense`).
        orientation: fraction of marker triples whose sense of rotation the map keeps
            (1: orientation-preserving, 0: mirrored, about 0.5: handedness uncertain).
    """

    markers: np.ndarray
    model_vertices: np.ndarray
    confidence: np.ndarray
    round1_model_vertices: np.ndarray
    info: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    name: str = "<mesh>"
    dense: np.ndarray | None = None
    dense_confidence: np.ndarray | None = None
    orientation: float = float("nan")

    def to_npz_dict(self) -> dict:
        out = {
            "markers": self.markers.astype(np.int64),
            "model_vertices": self.model_vertices.astype(np.int64),
            "confidence": self.confidence.astype(np.float32),
        }
        if self.dense is not None:
            out["dense"] = self.dense.astype(np.int64)
            out["dense_confidence"] = self.dense_confidence.astype(np.float32)
        return out


_SETTINGS = (
    "num_markers", "target_vertices", "sigma_ratio", "sigma_floor", "sigma_k", "damping", "tol", "max_iter", "patience",
    "max_memory", "kernel", "schedule", "geodesic_backend", "seed", "refine", "max_domain", "radius_factor", "dense", "dense_tau", "orientation",
    "orientation_margin", "orientation_min", "orientation_starts", "polish", "descriptor", "sigma_d",
    "descriptor_cap", "turn_search", "turn_margin",
)
DESCRIPTORS = ("wks", "none")


class PGSEMatcher(nn.Module):
    """Match data meshes to one template with PGSE.

    Build with :meth:`from_mesh` (computes the template's geodesics) or from the
    tensors of a previous build (``from_state_dict``, or the constructor).

    Buffers (the expensive state, saved in ``state_dict``):
        geodesics: ``(N_X, N_X)`` normalized all-pairs model geodesics.
        samples: ``(L,) int64`` round-1 model samples (working vertex ids).
        model_index: ``(N_X,) int64`` original model vertex id of each working vertex.
        model_vertices: ``(N_X, 3)`` working model vertex positions.
        model_faces: ``(F_X, 3) int64``.
        model_num_original: ``() int64`` vertex count of the template as given.
        symmetry: ``(N_X,) int64`` the template's left/right self-map (empty if it has none);
            computed by :meth:`find_symmetry` when not given.

    Settings (keyword arguments; saved as the module's extra state):
        num_markers: K markers on each data mesh (paper 75-100; default 100).
        target_vertices: simplify data meshes with more vertices to this count
            (paper 2,000-4,000; default 3000; None: never).
        sigma_ratio: sigma_kl = sigma_ratio * h(k, l; Z) (paper 0.1).
        sigma_floor: lower bound of sigma_kl (normalized units).
        sigma_k: the geodesic-signature term's sigma (default 0.05).
        descriptor: "wks" (default): the unary also compares a local intrinsic shape descriptor,
            the wave kernel signature (:mod:`pgse_torch.descriptors`), truncated at
            ``descriptor_cap``, which tells apart points the mean geodesic distance cannot (the
            chest and the back of a torso). "none": the paper's unary (eq. 2) only. Measured
            (BENCHMARKS.md): better within a subject (TOSCA, SCAPE) and, with the cap, across
            subjects (E4); without the cap it broke E4 (errors ~0.7).
        sigma_d: the descriptor term's sigma (RMS log-ratio units; default 0.05).
        descriptor_cap: the descriptor difference is truncated at this value (default 0.2; None:
            not truncated), so local shape the model lacks cannot outvote the geodesic terms
            (:func:`pgse_torch.potentials.descriptor_log_potential`).
        damping, tol, max_iter, schedule: LBP schedule (see :mod:`pgse_torch.lbp`;
            defaults: damping 0.5, tol 1e-3 log units, 100 sweeps, patience 5, sequential).
        max_memory: budget of an LBP step's working memory ("512MB").
        kernel: "auto" (the native sweep where it was built, else eager), "native", "compiled",
            "eager": the LBP kernels, all bit-identical (:mod:`pgse_torch.lbp`).
        geodesic_backend: "exact" (pygeodesic) or "dijkstra", for data meshes.
        seed: farthest-point start on data meshes.
        refine: run round 2 (paper: yes).
        radius_factor: round-2 radius as a fraction of the mean distance between
            neighbouring model samples (paper 1/2).
        max_domain: cap on the round-2 domain size (nearest vertices kept).
        dense: also label every data vertex (:mod:`pgse_torch.dense`).
        dense_tau: width of the dense labels' weight toward near markers.
        orientation: "search" (default): a solution whose orientation score is under
            ``orientation_min`` (mirrored, or half-mirrored) gets alternatives: a new LBP search
            without the first solution's round-1 samples, and ``orientation_starts`` restarts with
            one extremity marker held at each of its most likely distinct model samples; of the
            candidates whose CRF log-score is within ``orientation_margin`` (relative) of the
            first's, the most probable one scoring at least ``orientation_min`` wins (else one at
            least as probable as the first and better oriented; else the first).
            "symmetry": the first solution's mirror image through the template's own left/right
            symmetry (``symmetry`` buffer, :meth:`find_symmetry`), refined by round 2, is a
            candidate too (exact on symmetric shapes; see BENCHMARKS.md for the benchmark pairs).
            "report": only score it.
        orientation_min: the orientation score a solution needs to be taken as orientation-
            preserving (default 0.7; true solutions score 0.7-0.95 on the benchmark pairs).
        orientation_starts: anchored restarts in the orientation search (default 4; 0: none).
        polish: region counts of the large-neighbourhood search after LBP (default (2, 3):
            halves, then thirds, each re-solved given the rest; ``()``: off). See :meth:`_polish`.
        turn_search: also look for the 180-degree turn on every mesh (default True; about 2-3x
            the match time, so ``False`` is the fast mode, which leaves more mirrored labels on
            human shapes: BENCHMARKS.md). A human's front/back and left/right swap together is an
            orientation-preserving near-isometry that the CRF can prefer to the truth and the
            orientation score cannot see; this generates the other modes explicitly (anchored
            restarts, and for each mirrored solution a restart around its front/back flip) and
            judges the orientation-preserving ones by the signed mean curvature that the dense map
            carries over (:meth:`_turn_search`). ``info["turn_ratio"]``: the curvature discrepancy
            of the best orientation-preserving alternative in another basin over the answer's
            (above 1: the answer fits better; near 1: front/back uncertain; NaN: no alternative).
        turn_margin: a candidate replaces the answer only if its curvature discrepancy is lower
            by this fraction (default 0.05).
    """

    geodesics: torch.Tensor
    samples: torch.Tensor
    model_index: torch.Tensor
    model_vertices: torch.Tensor
    model_faces: torch.Tensor
    model_num_original: torch.Tensor
    signature: torch.Tensor
    sample_geodesics: torch.Tensor

    def __init__(
        self,
        geodesics: torch.Tensor,
        samples: torch.Tensor,
        model_index: torch.Tensor,
        model_vertices: torch.Tensor,
        model_faces: torch.Tensor,
        model_num_original: int | None = None,
        symmetry: torch.Tensor | None = None,
        *,
        num_markers: int = 100,
        target_vertices: int | None = 3000,
        sigma_ratio: float = 0.1,
        sigma_floor: float = 1e-3,
        sigma_k: float = 0.05,
        damping: float = 0.5,
        tol: float = 1e-3,
        max_iter: int = 100,
        patience: int = 5,
        max_memory="1GB",
        kernel: str = "auto",
        schedule: str = "sequential",
        geodesic_backend: str = "exact",
        seed: int = 0,
        refine: bool = True,
        max_domain: int = 32,
        radius_factor: float = 0.5,
        dense: bool = True,
        dense_tau: float = 0.15,
        orientation: str = "search",
        orientation_margin: float = 0.02,
        orientation_min: float = 0.7,
        orientation_starts: int = 4,
        polish: tuple = (2, 3),
        descriptor: str = "wks",
        sigma_d: float = 0.05,
        descriptor_cap: float | None = 0.2,
        turn_search: bool = True,
        turn_margin: float = 0.05,
    ):
        super().__init__()
        geodesics = torch.as_tensor(geodesics)
        n = geodesics.shape[0]
        if geodesics.dim() != 2 or geodesics.shape[1] != n:
            raise ValueError(f"geodesics must be (N_X, N_X), got {tuple(geodesics.shape)}")
        samples = torch.as_tensor(samples, dtype=torch.int64)
        if samples.dim() != 1 or len(samples) < 2 or samples.min() < 0 or samples.max() >= n:
            raise ValueError(f"samples must be (L,) int64 in [0, {n}) with L >= 2, got shape {tuple(samples.shape)}")
        if geodesic_backend not in BACKENDS:
            raise ValueError(f"geodesic_backend must be one of {BACKENDS}, got {geodesic_backend!r}")
        if num_markers < 2:
            raise ValueError(f"num_markers must be at least 2, got {num_markers}")
        parse_memory(max_memory)
        self.register_buffer("geodesics", geodesics)
        self.register_buffer("samples", samples)
        self.register_buffer("model_index", torch.as_tensor(model_index, dtype=torch.int64))
        self.register_buffer("model_vertices", torch.as_tensor(model_vertices))
        self.register_buffer("model_faces", torch.as_tensor(model_faces, dtype=torch.int64))
        if model_num_original is None:
            model_num_original = int(self.model_index.max()) + 1
        self.register_buffer("model_num_original", torch.tensor(int(model_num_original), dtype=torch.int64))
        self.num_markers = int(num_markers)
        self.target_vertices = target_vertices
        self.sigma_ratio = float(sigma_ratio)
        self.sigma_floor = float(sigma_floor)
        self.sigma_k = float(sigma_k)
        self.damping = float(damping)
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        self.patience = int(patience)
        self.max_memory = max_memory
        self.kernel = kernel
        self.schedule = schedule
        self.geodesic_backend = geodesic_backend
        self.seed = seed
        self.refine = bool(refine)
        self.max_domain = int(max_domain)
        self.radius_factor = float(radius_factor)
        self.dense = bool(dense)
        self.dense_tau = float(dense_tau)
        if orientation not in ("search", "symmetry", "report"):
            raise ValueError(f"orientation must be 'search', 'symmetry' or 'report', got {orientation!r}")
        self.orientation = orientation
        self.orientation_margin = float(orientation_margin)
        self.orientation_min = float(orientation_min)
        self.orientation_starts = int(orientation_starts)
        self.polish = tuple(int(n) for n in polish)
        if any(n < 2 for n in self.polish):
            raise ValueError(f"polish region counts must be at least 2, got {polish!r}")
        if descriptor not in DESCRIPTORS:
            raise ValueError(f"descriptor must be one of {DESCRIPTORS}, got {descriptor!r}")
        self.descriptor = descriptor
        self.sigma_d = float(sigma_d)
        self.descriptor_cap = None if descriptor_cap is None else float(descriptor_cap)
        if self.descriptor_cap is not None and not self.descriptor_cap > 0:
            raise ValueError(f"descriptor_cap must be positive or None, got {descriptor_cap!r}")
        self.turn_search = bool(turn_search)
        self.turn_margin = float(turn_margin)
        if not 0 <= self.turn_margin < 1:
            raise ValueError(f"turn_margin must be in [0, 1), got {turn_margin!r}")
        self._build_derived()
        if symmetry is None:
            symmetry = self.find_symmetry()
        symmetry = torch.as_tensor(symmetry, dtype=torch.int64)
        if symmetry.numel() not in (0, n) or symmetry.dim() != 1:
            raise ValueError(f"symmetry must be (N_X,) or empty, got shape {tuple(symmetry.shape)}")
        self.register_buffer("symmetry", symmetry)

    # ------------------------------------------------------------------ state

    def _build_derived(self):
        g = self.geodesics
        self.register_buffer("signature", g.mean(dim=1), persistent=False)
        self.register_buffer("sample_geodesics", g[self.samples][:, self.samples].contiguous(), persistent=False)
        self._descriptor_cache = None
        self._curvature_cache = None
        self._curvature_range_cache = None

    def _model_descriptor(self) -> torch.Tensor | None:
        """``(N_X, E)`` WKS of the model's working vertices (computed on first use; None without a descriptor)."""
        if self.descriptor == "none":
            return None
        if self._descriptor_cache is None:
            w = wave_kernel_signature(self.model_vertices.double().numpy(), self.model_faces.numpy(), name="template")
            self._descriptor_cache = torch.from_numpy(w).to(self.geodesics.dtype)
        return self._descriptor_cache

    def _unary(self, idx: torch.Tensor, gz: torch.Tensor, wz: torch.Tensor | None) -> torch.Tensor:
        """Log unary of model vertices ``idx (..., K, M)`` for markers with signatures ``gz (..., K)``
        and descriptors ``wz (..., K, E)``: eq. (2), plus the descriptor term."""
        un = unary_log_potential(self.signature[idx], gz, self.sigma_k)
        wx = self._model_descriptor()
        if wx is not None and wz is not None:
            un = un + descriptor_log_potential(wx[idx], wz, self.sigma_d, self.descriptor_cap)
        return un

    @property
    def num_model_samples(self) -> int:
        return int(self.samples.shape[0])

    @property
    def num_model_vertices(self) -> int:
        return int(self.geodesics.shape[0])

    def settings(self) -> dict:
        return {k: getattr(self, k) for k in _SETTINGS}

    def get_extra_state(self):
        return self.settings()

    def set_extra_state(self, state):
        for k, v in state.items():
            if k in _SETTINGS:
                setattr(self, k, v)

    def _load_from_state_dict(self, state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys, error_msgs):
        key = prefix + "symmetry"
        if key in state_dict and state_dict[key].shape != self.symmetry.shape:  # "none found" is empty
            self.symmetry = torch.empty_like(state_dict[key])
        super()._load_from_state_dict(state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys, error_msgs)
        self._build_derived()
        if key in missing_keys:  # a state dict from before the symmetry buffer: recompute it
            missing_keys.remove(key)
            self.symmetry = self.find_symmetry()

    @classmethod
    def from_state_dict(cls, state_dict: dict, **overrides) -> "PGSEMatcher":
        """Rebuild a matcher from ``state_dict()`` without recomputing anything."""
        settings = dict(state_dict.get("_extra_state", {}))
        settings.update(overrides)
        return cls(
            state_dict["geodesics"], state_dict["samples"], state_dict["model_index"], state_dict["model_vertices"],
            state_dict["model_faces"], int(state_dict["model_num_original"]), state_dict.get("symmetry"), **settings,
        )

    def save(self, path) -> None:
        """Write the state dict (tensors and settings) to ``path`` (atomically)."""
        tmp = f"{os.fspath(path)}.tmp{os.getpid()}"
        torch.save(self.state_dict(), tmp)
        os.replace(tmp, path)

    @classmethod
    def load(cls, path, **overrides) -> "PGSEMatcher":
        """Read a matcher written by :meth:`save` (``torch.load(weights_only=True)``)."""
        state = torch.load(os.fspath(path), map_location="cpu", weights_only=True)
        return cls.from_state_dict(state, **overrides)

    def __reduce__(self):  # cheap pickling into DataLoader workers: tensors + settings only
        return (_rebuild_matcher, (self.state_dict(),))

    def extra_repr(self) -> str:
        s = self.settings()
        return (f"N_X={self.num_model_vertices}, L={self.num_model_samples}, K={s['num_markers']}, "
                + ", ".join(f"{k}={s[k]!r}" for k in _SETTINGS if k != "num_markers"))

    # ------------------------------------------------------------------ build

    @classmethod
    def from_mesh(
        cls,
        model,
        *,
        num_model_samples: int = 150,
        model_target_vertices: int | None = 3000,
        template_backend: str = "exact",
        template_seed: int = 0,
        cache_dir=None,
        progress: bool = False,
        workers: int | None = None,
        dtype: torch.dtype = torch.float32,
        **settings,
    ) -> "PGSEMatcher":
        """Precompute the template (model mesh X) and build a matcher.

        Args:
            model: a :class:`Mesh`, path, trimesh or ``(vertices, faces)``.
            num_model_samples: L, round-1 model samples (paper 150).
            model_target_vertices: simplify the template to this many vertices (None: keep).
            template_backend: geodesic backend for the template's all-pairs distances.
            template_seed: farthest-point start on the template.
            cache_dir: if given, reuse/write the template tensors there, keyed by mesh
                content and these settings.
            progress: tqdm bar over the template's geodesic sources.
            workers: processes for the template's geodesics (default: CPU count).
            dtype: buffer dtype (geodesics are computed in float64).
            **settings: matcher settings (see the class docstring).
        """
        mesh = as_mesh(model)
        key = None
        if cache_dir is not None:
            key = os.fspath(template_path(cache_dir, mesh.content_hash(), num_model_samples, model_target_vertices,
                                          template_backend, template_seed, dtype))
            if os.path.exists(key):
                try:
                    logger.info("template cache hit: %s", key)
                    state = torch.load(key, map_location="cpu", weights_only=True)
                    state.pop("_extra_state", None)  # the cache holds tensors; settings are the caller's
                    matcher = cls.from_state_dict(state, **settings)
                    if "symmetry" not in state:  # written before the symmetry buffer existed: add it
                        matcher.save(key)
                    return matcher
                except Exception as exc:  # a corrupt cache file is rebuilt, not fatal
                    logger.warning("ignoring unreadable template cache %s (%s)", key, exc)
        t0 = time.perf_counter()
        prepared = prepare_mesh(mesh, model_target_vertices)
        n = prepared.num_vertices
        if n > MAX_TEMPLATE_VERTICES:
            raise ResourceError(
                f"{mesh.name}: template has {n} vertices; all-pairs geodesics would need "
                f"{n * n * 8 / 2**30:.1f} GiB: pass model_target_vertices (e.g. 3000) to simplify it"
            )
        if num_model_samples > n:
            raise MeshError(mesh.name, f"template has {n} vertices, fewer than num_model_samples={num_model_samples}")
        solver = GeodesicSolver(prepared.vertices, prepared.faces, template_backend, mesh.name)
        dist = solver.all_pairs(progress=progress, workers=workers)
        dist /= dist.max()
        samples, _, _ = farthest_point_sampling(lambda i: dist[i], n, num_model_samples, seed=template_seed)
        matcher = cls(
            torch.from_numpy(dist).to(dtype), torch.from_numpy(samples), torch.from_numpy(prepared.index),
            torch.from_numpy(prepared.vertices).to(dtype), torch.from_numpy(prepared.faces), prepared.num_original,
            **settings,
        )
        matcher.template_time = time.perf_counter() - t0
        logger.info("template %s: %d vertices, %d samples, %.1fs", mesh.name, n, num_model_samples, matcher.template_time)
        if key is not None:
            os.makedirs(os.fspath(cache_dir), exist_ok=True)
            matcher.save(key)
        return matcher

    # ------------------------------------------------------------------ data side

    def prepare(self, data, name: str | None = None) -> DataPrep:
        """Clean/simplify a data mesh, sample K markers and compute their geodesics."""
        mesh = as_mesh(data, name)
        t0 = time.perf_counter()
        prepared = prepare_mesh(mesh, self.target_vertices)
        n = prepared.num_vertices
        if self.geodesic_backend == "exact" and n > MAX_EXACT_DATA_VERTICES:
            raise ResourceError(
                f"{mesh.name}: {n} vertices is too many for exact geodesics (limit {MAX_EXACT_DATA_VERTICES}); "
                "set target_vertices (e.g. 3000) to simplify, or geodesic_backend='dijkstra'"
            )
        if n < self.num_markers:
            raise MeshError(mesh.name, f"mesh has {n} usable vertices, fewer than the {self.num_markers} markers requested")
        t1 = time.perf_counter()
        solver = GeodesicSolver(prepared.vertices, prepared.faces, self.geodesic_backend, mesh.name)
        markers, fields, start = farthest_point_sampling(solver.distances, n, self.num_markers, seed=self.seed)
        norm = max(float(fields.max()), float(start.max()))
        if not norm > 0:
            raise MeshError(mesh.name, "all geodesic distances are zero")
        fields /= norm
        dz = fields[:, markers]
        dz = 0.5 * (dz + dz.T)
        np.fill_diagonal(dz, 0.0)
        gz = fields.mean(axis=1)
        t2 = time.perf_counter()
        wz = None
        if self.descriptor == "wks":
            wz = wave_kernel_signature(prepared.vertices, prepared.faces, name=mesh.name)[markers]
        t3 = time.perf_counter()
        return DataPrep(prepared=prepared, markers=markers, fields=fields.astype(np.float32), dz=dz, gz=gz, wz=wz,
                        timings={"prepare": t1 - t0, "geodesics": t2 - t1, "descriptor": t3 - t2})

    # ------------------------------------------------------------------ inference

    def forward(self, data, errors: str = "raise"):
        """Match one data mesh (returns a :class:`MatchResult`) or a list (returns a list).

        Args:
            data: a mesh (Mesh, path, trimesh, (vertices, faces)), a :class:`DataPrep`, or a list of them.
            errors: for a list: "raise" re-raises the first bad mesh's error; "return"
                puts the exception in that mesh's place and matches the others.
        """
        single = not isinstance(data, (list, tuple)) or (
            isinstance(data, tuple) and len(data) == 2 and not isinstance(data[0], (Mesh, DataPrep, str, os.PathLike))
        )
        items = [data] if single else list(data)
        preps: list = []
        for item in items:
            try:
                preps.append(item if isinstance(item, DataPrep) else self.prepare(item))
            except PGSEError as exc:
                if errors == "raise" or single:
                    raise
                logger.warning("%s", exc)
                preps.append(exc)
        good = [p for p in preps if isinstance(p, DataPrep)]
        results = iter(self.match_prepared(good) if good else [])
        out = [p if isinstance(p, Exception) else next(results) for p in preps]
        return out[0] if single else out

    @torch.no_grad()
    def match_prepared(self, preps: list[DataPrep]) -> list[MatchResult]:
        """Run the two LBP rounds on a batch of prepared data meshes."""
        K = self.num_markers
        for p in preps:
            if len(p.markers) != K:
                raise ValueError(f"{p.name}: prepared with {len(p.markers)} markers, matcher expects {K}")
        B = len(preps)
        dtype = self.geodesics.dtype
        G = self.geodesics
        S = self.samples
        L = len(S)
        dz = torch.from_numpy(np.stack([p.dz for p in preps])).to(dtype)
        gz = torch.from_numpy(np.stack([p.gz for p in preps])).to(dtype)
        wz = None
        if self.descriptor != "none":
            if any(p.wz is None for p in preps):
                raise ValueError(f"descriptor={self.descriptor!r} but a DataPrep has no descriptors (prepared with descriptor='none')")
            wz = torch.from_numpy(np.stack([p.wz for p in preps])).to(dtype)
        a, b = pairwise_coefficients(dz, self.sigma_ratio, self.sigma_floor)
        lbp_kw = self._lbp_kwargs()

        t0 = time.perf_counter()
        v1, v2, conf, r1, r2, dom = self._solve(a, b, gz, wz, lbp_kw)
        polished = np.zeros(B, np.int64)
        for i in range(B):
            polished[i] = self._polish(i, v1, v2, conf, preps[i], a, b, gz, wz, lbp_kw)
        t1 = time.perf_counter()
        # handedness (orientation.py): a solution whose orientation score is under
        # orientation_min (mirrored, or half-mirrored: LBP mixes the two near-symmetric modes)
        # gets alternatives: a new LBP search without the first solution's round-1 samples,
        # anchored restarts (one extremity marker held at each of its most likely distinct model
        # samples, which breaks the tie between a solution and its mirror image) and, with
        # orientation="symmetry", the mirror image through the template's own symmetry.
        # The most probable orientation-preserving candidate wins (see _pick_oriented).
        scores = np.array([self._orientation(p, v2[i]) for i, p in enumerate(preps)])
        first_scores = scores.copy()
        searched = np.zeros(B, bool)
        flipped = np.zeros(B, bool)
        redo = [i for i in range(B) if scores[i] < self.orientation_min]
        anchored: dict = {}  # mesh -> its anchored starts (v1, v2, conf, False), each (1, starts, K)
        if self.orientation in ("search", "symmetry") and redo:
            ri = torch.tensor(redo)
            searched[redo] = True
            alternatives = []  # per kind: (v1, v2, conf, is_flip), each (len(redo), starts, K)
            if self.orientation == "symmetry" and self.symmetry.numel():
                f1 = self.symmetry[v1[ri]]
                f2, _, _ = self._refine(f1, a[ri], b[ri], gz[ri], _take(wz, ri), lbp_kw, radius_scale=1.5)
                alternatives.append((f1[:, None], f2[:, None], conf[ri][:, None], True))
            # exclude each marker's first round-1 sample, widen round 2 so markers on the
            # symmetry axis can come back next to where they were
            allowed = torch.ones(len(redo), K, L, dtype=torch.bool)
            first = torch.nonzero(S[None, None, :] == v1[ri][..., None])  # (n, 3): mesh, marker, state
            allowed[first[:, 0], first[:, 1], first[:, 2]] = False
            w1, w2, wconf, _, _, _ = self._solve(a[ri], b[ri], gz[ri], _take(wz, ri), lbp_kw, state_mask1=allowed, radius_scale=2.0)
            alternatives.append((w1[:, None], w2[:, None], wconf[:, None], False))
            if self.orientation_starts > 0:
                starts = self._anchored_starts(preps, redo, a, b, gz, wz, lbp_kw)
                alternatives.append(starts)
                # the turn search solves the very same anchored problems of these meshes: keep them
                for j, i in enumerate(redo):
                    anchored[i] = (starts[0][j:j + 1], starts[1][j:j + 1], starts[2][j:j + 1], False)
            for j, i in enumerate(redo):
                cands = [(v1[i], v2[i], conf[i], False)]
                cands += [(x1[j, t], x2[j, t], xc[j, t], f) for x1, x2, xc, f in alternatives for t in range(x1.shape[1])]
                crf = [self._crf_score(c[1], a[i], b[i], gz[i], _take(wz, i)) for c in cands]
                ori = [scores[i]] + [self._orientation(preps[i], c[1]) for c in cands[1:]]
                pick = self._pick_oriented(crf, ori)
                v1[i], v2[i], conf[i], flipped[i] = cands[pick]
                scores[i] = ori[pick]
                if pick > 0 and self._polish(i, v1, v2, conf, preps[i], a, b, gz, wz, lbp_kw):
                    scores[i] = self._orientation(preps[i], v2[i])
        turn = [{} for _ in range(B)]
        if self.turn_search:
            for i in range(B):
                turn[i] = self._turn_search(i, preps[i], v1, v2, conf, scores, a, b, gz, wz, lbp_kw, anchored.get(i))
        t2 = time.perf_counter()

        out = []
        model_index = self.model_index.numpy()
        dense = []
        for i, p in enumerate(preps):
            if self.dense:
                lab, dconf = dense_labels(torch.from_numpy(p.fields), G[v2[i]], tau=self.dense_tau)
                to_w = p.prepared.to_working
                dense.append((model_index[lab.numpy()[to_w]].astype(np.int64), dconf.numpy()[to_w]))
            else:
                dense.append((None, None))
        t3 = time.perf_counter()
        for i, p in enumerate(preps):
            info = {
                "data_vertices": p.prepared.num_original,
                "data_working_vertices": p.prepared.num_vertices,
                "model_working_vertices": self.num_model_vertices,
                "K": K,
                "L": L,
                "round1_iterations": int(r1.iterations[i]),
                "round1_converged": bool(r1.converged[i]),
                "round2_iterations": int(r2.iterations[i]) if r2 is not None else 0,
                "round2_converged": bool(r2.converged[i]) if r2 is not None else True,
                "round2_domain": int(dom.shape[2]) if dom is not None else 0,
                "lbp_chunk": r1.chunk_size,
                "lbp_work_bytes": max(r1.work_bytes, r2.work_bytes if r2 is not None else 0),
                "repairs": list(p.prepared.repairs),
                "polish_moves": int(polished[i]),
                "orientation_first": float(first_scores[i]),
                "orientation_searched": bool(searched[i]),
                "orientation_flipped": bool(flipped[i]),
                "template_symmetry": bool(self.symmetry.numel()),
                **turn[i],
            }
            timings = dict(p.timings)
            timings["lbp"] = (t1 - t0) / B
            timings["orientation"] = (t2 - t1) / B
            timings["dense"] = (t3 - t2) / B
            out.append(MatchResult(
                markers=p.prepared.index[p.markers].astype(np.int64),
                model_vertices=model_index[v2[i].numpy()].astype(np.int64),
                confidence=conf[i].numpy().astype(np.float32),
                round1_model_vertices=model_index[v1[i].numpy()].astype(np.int64),
                info=info, timings=timings, name=p.name, dense=dense[i][0], dense_confidence=dense[i][1],
                orientation=float(scores[i]),
            ))
        return out

    def _solve(self, a, b, gz, wz, lbp_kw, state_mask1=None, radius_scale=1.0):
        """Both LBP rounds for a batch: returns v1, v2 (B, K) model working vertices, confidence, LBP results, domains."""
        B, K = gz.shape
        S = self.samples
        L = len(S)
        unary1 = self._unary(S.expand(B, K, L), gz, wz)
        r1 = max_product_lbp(unary1, a, b, self.sample_geodesics, state_mask=state_mask1, **lbp_kw)
        best1 = r1.labels  # (B, K)
        conf = torch.softmax(r1.beliefs, dim=2).gather(2, best1[..., None])[..., 0]
        v1 = S[best1]
        if not self.refine:
            return v1, v1.clone(), conf, r1, None, None
        v2, r2, dom = self._refine(v1, a, b, gz, wz, lbp_kw, radius_scale)
        return v1, v2, conf, r1, r2, dom

    def _refine(self, v1, a, b, gz, wz, lbp_kw, radius_scale=1.0):
        """Round 2: each marker searches the model vertices near its round-1 vertex ``v1 (B, K)``."""
        if not self.refine:
            return v1.clone(), None, None
        dom, mask = self._round2_domains(v1, radius_scale)
        unary2 = self._unary(dom, gz, wz)
        r2 = max_product_lbp(unary2, a, b, self.geodesics, domains=dom, state_mask=mask, **lbp_kw)
        v2 = dom.gather(2, r2.labels[..., None])[..., 0]
        return v2, r2, dom

    @torch.no_grad()
    def find_symmetry(self, num_markers: int = 60, anchors: int = 4, partners: int = 2, min_separation: float = 0.15,
                      max_distortion: float = 0.025, max_involution: float = 0.05) -> torch.Tensor:
        """The template's intrinsic left/right symmetry, as a map of its working vertices.

        Geodesics cannot tell a shape from its mirror image, so on a bilaterally symmetric
        template the CRF has a mirrored solution next to the true one. Knowing the template's
        own orientation-reversing self-map ``s`` turns that mirrored solution into the true
        one: ``s[v]``. It is found with PGSE itself: the template's first ``num_markers``
        samples are matched to the template with one anchor sample held at a candidate mirror
        partner (a sample at least ``min_separation`` away whose sorted distances to all
        samples look most like the anchor's; ``partners`` tried for each of ``anchors``
        anchors), so LBP returns the best near-isometry that moves the anchor there. The first
        solution that is orientation-reversing (score < 0.3) and nearly isometric (mean
        distortion under ``max_distortion``) gives ``s`` at the samples, extended to every
        vertex by geodesic trilateration (:mod:`pgse_torch.dense`), and is kept only if
        ``s(s(x))`` comes back within ``max_involution`` of x on average.

        Returns:
            ``(N_X,) int64`` (empty if the template has no such symmetry).
        """
        G = self.geodesics
        S = self.samples
        L = len(S)
        k_s = min(num_markers, L // 2)
        if k_s < 8:
            return torch.empty(0, dtype=torch.int64)
        A = S[:k_s]
        dz = G[A][:, A].to(torch.float32)
        gz = self.signature[A][None].to(G.dtype)
        wx = self._model_descriptor()
        wz = None if wx is None else wx[A][None]
        a, b = pairwise_coefficients(dz[None], self.sigma_ratio, self.sigma_floor)
        a, b = a.to(G.dtype), b.to(G.dtype)
        kw = self._lbp_kwargs()
        verts = self.model_vertices.double().numpy()
        normals = self._model_normals()
        a_np = A.numpy()
        sg = self.sample_geodesics
        profile = torch.sort(sg, dim=1).values  # isometry-invariant: a mirror partner has the same
        tried = 0
        for anchor in range(min(anchors, k_s)):
            diff = (profile - profile[anchor]).abs().mean(1)
            diff[sg[anchor] < min_separation] = float("inf")
            for partner in torch.argsort(diff)[:partners].tolist():
                if not torch.isfinite(diff[partner]):
                    break
                tried += 1
                mask = _held_state_mask(k_s, L, anchor, partner)[None]
                _, v2, _, _, _, _ = self._solve(a, b, gz, wz, kw, state_mask1=mask)
                v = v2[0]
                score = orientation_score(verts[a_np], normals[a_np], verts[v.numpy()], normals[v.numpy()], dz.numpy())
                distortion = float((G[v][:, v] - G[A][:, A]).abs().mean())
                if score < 0.3 and distortion < max_distortion:
                    sym, _ = dense_labels(G[A], G[v])
                    involution = float(G[sym[sym], torch.arange(len(sym))].mean())
                    logger.info("template symmetry: anchor %d -> %d, orientation %.2f, distortion %.4f, involution %.4f",
                                anchor, partner, score, distortion, involution)
                    if involution < max_involution:
                        return sym
        logger.info("template has no left/right symmetry (%d anchor/partner pairs tried)", tried)
        return torch.empty(0, dtype=torch.int64)

    def _polish(self, i, v1, v2, conf, prep, a, b, gz, wz, lbp_kw) -> int:
        """Large-neighbourhood search on mesh ``i``'s solution (in place); returns the moves taken.

        LBP on these graphs can settle on a mixture of two near-symmetric modes: on a human
        scan, the legs matched the right way round and the upper body mirrored, with the seam
        at the waist; no single marker can move out of it. Here the markers are split into
        ``n`` regions (geodesic Voronoi cells of ``n`` farthest-point markers, from the most
        extreme one) for each ``n`` in ``polish``; each region is solved again by round-1 LBP
        conditioned on the other markers' current vertices (their pairwise terms become
        unaries), then round 2 runs for all markers, and the move is kept if the CRF log-score
        rises. Regions a half or a third of the shape wide are what moves a mirrored half
        back; the score can only go up. See :meth:`_polish_rows` (several solutions of one mesh at once).
        """
        sl = slice(i, i + 1)
        return self._polish_rows(v1[sl], v2[sl], conf[sl], prep, a[i], b[i], gz[i], _take(wz, i), lbp_kw)[0]

    def _polish_rows(self, v1, v2, conf, prep, ai, bi, gi, wi, lbp_kw) -> list[int]:
        """:meth:`_polish` for ``m`` solutions ``v1, v2, conf (m, K)`` of one data mesh (in place).

        ``ai, bi (K, K)``, ``gi (K,)``, ``wi (K, D)`` or None: that mesh's CRF terms. The regions
        depend on the data mesh only, so the solutions' LBP problems of a region are solved as
        one batch; LBP treats the meshes of a batch independently, so each solution ends as it
        would alone. Returns the moves taken per solution.
        """
        m = len(v2)
        if not self.polish or m == 0:
            return [0] * m
        S = self.samples
        L = len(S)
        G = self.geodesics
        dz = torch.from_numpy(prep.dz).to(G.dtype)
        A, Bc, Gz = ai.expand(m, *ai.shape), bi.expand(m, *bi.shape), gi.expand(m, *gi.shape)
        W = None if wi is None else wi.expand(m, *wi.shape)
        best = v2.clone()
        score = [self._crf_score(best[r], ai, bi, gi, wi) for r in range(m)]
        moves = [0] * m
        for n in self.polish:
            centres = [int(np.argmax(prep.gz))]
            d = dz[centres[0]].clone()
            for _ in range(int(n) - 1):
                centres.append(int(d.argmax()))
                d = torch.minimum(d, dz[centres[-1]])
            region = dz[centres].argmin(dim=0)
            for c in range(int(n)):
                C = torch.nonzero(region == c)[:, 0]
                O = torch.nonzero(region != c)[:, 0]
                if len(C) < 2 or len(O) == 0:
                    continue
                ac, bc = ai[C][:, O], bi[C][:, O]
                base = self._unary(S.expand(len(C), L), gi[C], None if wi is None else wi[C])
                un = []
                for r in range(m):
                    dx = G[S[:, None], best[r, O][None, :]]  # (L, |O|) sample -> fixed markers' vertices
                    cond = ((ac[:, None, :] * dx[None] + bc[:, None, :]) * dx[None]).sum(-1)  # (|C|, L)
                    un.append(base + cond)
                aC, bC = ai[C][:, C], bi[C][:, C]
                res = max_product_lbp(torch.stack(un), aC.expand(m, *aC.shape), bC.expand(m, *bC.shape),
                                      self.sample_geodesics, **lbp_kw)
                c1 = v1.clone()
                c1[:, O] = best[:, O]
                c1[:, C] = S[res.labels]
                c2, _, _ = self._refine(c1, A, Bc, Gz, W, lbp_kw)
                for r in range(m):
                    s2 = self._crf_score(c2[r], ai, bi, gi, wi)
                    if s2 > score[r]:
                        score[r], best[r] = s2, c2[r]
                        v1[r, C] = c1[r, C]
                        conf[r, C] = torch.softmax(res.beliefs[r], dim=1).gather(1, res.labels[r][:, None])[:, 0].to(conf.dtype)
                        moves[r] += 1
        v2.copy_(best)
        return moves

    def _pick_oriented(self, crf: list, ori: list) -> int:
        """Index of the candidate to keep; candidate 0 is the first solution.

        Candidates whose CRF log-score falls more than ``orientation_margin`` (relative) under
        the first's are never taken (a clearly less probable solution is a wrong one). Of the
        rest, the most probable one with an orientation score of at least ``orientation_min``
        wins; if there is none, the most probable one at least as probable as the first and
        better oriented (at least 0.5); else the first stays.
        """
        floor = crf[0] - self.orientation_margin * abs(crf[0])
        good = [j for j in range(len(crf)) if crf[j] >= floor and ori[j] >= self.orientation_min]
        if not good:  # nothing clearly oriented: no probability is traded for a little orientation
            good = [j for j in range(1, len(crf)) if crf[j] >= crf[0] and ori[j] >= 0.5 and ori[j] > ori[0]]
        return max(good, key=lambda j: crf[j]) if good else 0

    def _anchor_picks(self, prep, gz_i, wz_i, separation: float = 0.15):
        """The anchor marker of mesh ``prep`` (largest geodesic signature: an extremity) and its
        ``orientation_starts`` most likely model samples (by the unary) at least ``separation`` apart."""
        S = self.samples
        n = self.orientation_starts
        anchor = int(np.argmax(prep.gz))
        un = self._unary(S[None], gz_i[anchor:anchor + 1], None if wz_i is None else wz_i[anchor:anchor + 1])[0]
        picks: list[int] = []
        for st in torch.argsort(un, descending=True).tolist():
            if all(float(self.sample_geodesics[st, c]) >= separation for c in picks):
                picks.append(st)
                if len(picks) == n:
                    break
        while len(picks) < n:  # tiny templates: repeat the best start
            picks.append(picks[0])
        return anchor, picks

    def _anchored_starts(self, preps, redo, a, b, gz, wz, lbp_kw, picks=None):
        """Both LBP rounds with one marker held fixed, ``orientation_starts`` times per mesh.

        The anchor is the marker with the largest geodesic signature (an extremity: a hand, a
        foot, a tail tip); it is held at each of its ``orientation_starts`` most likely model
        samples (by the unary) that lie at least 0.15 apart (:meth:`_anchor_picks`). On a
        bilaterally symmetric shape the two modes put the anchor on different extremities, so
        one of the starts lands in the orientation-preserving mode. ``picks``: the
        ``(anchor, samples)`` of each mesh in ``redo`` if already computed.

        Returns ``(v1, v2, conf, False)`` with arrays ``(len(redo), starts, K)``.
        """
        K, L = self.num_markers, len(self.samples)
        n = self.orientation_starts
        masks, rows = [], []
        for j, i in enumerate(redo):
            anchor, starts = picks[j] if picks is not None else self._anchor_picks(preps[i], gz[i], _take(wz, i))
            for st in starts:
                masks.append(_held_state_mask(K, L, anchor, st))
                rows.append(i)
        ri = torch.tensor(rows)
        x1, x2, xc, _, _, _ = self._solve(a[ri], b[ri], gz[ri], _take(wz, ri), lbp_kw, state_mask1=torch.stack(masks))
        R = len(redo)
        return x1.reshape(R, n, K), x2.reshape(R, n, K), xc.reshape(R, n, K), False

    def _turn_search(self, i, prep, v1, v2, conf, scores, a, b, gz, wz, lbp_kw, starts=None) -> dict:
        """Look for the 180-degree turn on mesh ``i`` and undo it (in place); returns info entries.

        A human body has four near-isometric modes: the truth, its left/right mirror, its
        front/back mirror and the turn (both swaps). The orientation score rules out the two
        mirrors; the turn keeps the orientation, and on some pairs the CRF (geodesics and WKS,
        both intrinsic) prefers it to the truth. Candidates: the anchored restarts of
        :meth:`_anchored_starts`, each polished; a restart that lands mirrored (orientation
        under 0.5: typically the front/back mirror, with the anchor on the right extremity), and
        the answer itself if it scores under 0.5, is solved again with the anchor held and every
        other marker kept in an annulus around its vertex in that solution (``TURN_EXCLUSION``:
        0.05 to 0.22 away, about a body's thickness), where the front/back flip of that
        solution, the truth for a front/back mirror, is the nearest mode left. Of the
        candidates (and the answer) that score at least ``orientation_min``, the one whose
        dense map best carries the data's signed mean curvature over to the model
        (:func:`pgse_torch.orientation.curvature_discrepancy`: extrinsic, so it sees front from
        back; against the model's range within ``TURN_CURVATURE_TOLERANCE``, which forgives
        the candidates' imprecision) wins if its discrepancy is under the answer's times
        ``1 - turn_margin`` (:func:`_turn_choice`). An answer that scores mirrored (under 0.5)
        and is not replaced so may give way to a candidate scoring at least 0.5 whose front/back
        the judge confirms (:func:`_mirror_exit`), if the data mesh is nearly closed
        (:func:`pgse_torch.mesh.nearly_closed`).
        Measured in BENCHMARKS.md.
        """
        if self.orientation_starts <= 0:
            return {"turn_searched": False}
        S = self.samples
        n = self.orientation_starts
        ai, bi, gi, wi = a[i:i + 1], b[i:i + 1], gz[i:i + 1], _take(wz, slice(i, i + 1))

        def expand(t, m):
            return None if t is None else t.expand(m, *t.shape[1:])

        score_before = float(scores[i])
        anchor, picks = self._anchor_picks(prep, gz[i], _take(wz, i))
        # the orientation search may have solved these already (``starts``: the same problems, same results)
        x1, x2, xc, _ = starts or self._anchored_starts([prep], [0], ai, bi, gi, wi, lbp_kw, picks=[(anchor, picks)])
        # restarts that came back to the answer's basin (markers within 0.05 on average) or to an
        # earlier restart's add nothing: only the others are polished
        G = self.geodesics
        keep: list[int] = []
        for t in range(n):
            seen = [v2[i]] + [x2[0, u] for u in keep]
            if all(float(G[x2[0, t], w].mean()) > 0.05 for w in seen):
                keep.append(t)
        m = len(keep)
        c1, c2, cc = x1[0, keep].clone(), x2[0, keep].clone(), xc[0, keep].clone()
        self._polish_rows(c1, c2, cc, prep, a[i], b[i], gz[i], _take(wz, i), lbp_kw)  # one LBP batch, in place
        ori = [self._orientation(prep, c2[t]) for t in range(m)]
        cands = [(c1[t], c2[t], cc[t]) for t in range(m)]
        # mirrored solutions (a restart's, or the answer itself if it scores under 0.5) with the
        # sample their anchor sits at: each is solved again around its front/back flip
        flips = [(c2[t], picks[keep[t]]) for t in range(m) if ori[t] < 0.5]
        if score_before < 0.5:
            flips.insert(0, (v2[i].clone(), int(G[v2[i][anchor], S].argmin())))
        if flips:
            masks = []
            for w, st in flips:
                masks.append(_flip_restart_mask(G[w][:, S], anchor, st, *TURN_EXCLUSION))
            m = len(flips)
            y1, y2, yc, _, _, _ = self._solve(expand(ai, m), expand(bi, m), expand(gi, m), expand(wi, m), lbp_kw,
                                              state_mask1=torch.stack(masks))
            self._polish_rows(y1, y2, yc, prep, a[i], b[i], gz[i], _take(wz, i), lbp_kw)
            for t in range(m):
                cands.append((y1[t], y2[t], yc[t]))
                ori.append(self._orientation(prep, y2[t]))
        # judge: the answer and the orientation-preserving candidates, by the curvature the dense map carries over
        pm = prep.prepared
        discrepancy = self._curvature_judge(prep)
        ok = [j for j in range(len(cands)) if ori[j] >= self.orientation_min]
        cd = {j: discrepancy(cands[j][1]) for j in ok}
        answer, answer_cd, oriented = v2[i].clone(), discrepancy(v2[i]), score_before >= self.orientation_min
        pool = [(answer, answer_cd, oriented)] + [(cands[j][1], cd[j], True) for j in ok]
        j = _turn_choice(answer_cd, cd, self.turn_margin)
        if j is None and score_before < 0.5 and nearly_closed(pm.vertices, pm.faces):
            # a mirrored answer (no way out found by the orientation search): the curvature cannot
            # tell it from the truth (a left/right mirror fits alike), so it is not the judge's
            # to keep; a candidate that keeps the orientation more than not (at least 0.5) takes
            # its place if the judge confirms its front/back (see _mirror_exit). Only on a closed
            # or nearly closed data mesh: cleaning vouches for the outward orientation there
            # only, and on holed meshes (E5) the exit turned flagged answers into unflagged turns
            loose = [t for t in range(len(cands)) if t not in cd and ori[t] >= 0.5]
            cd.update({t: discrepancy(cands[t][1]) for t in loose})
            j = _mirror_exit(cd, lambda s, t: float(G[cands[s][1], cands[t][1]].mean()) > 0.1, self.turn_margin)
        switched = j is not None
        if switched:
            v1[i], v2[i], conf[i] = cands[j]
            scores[i] = ori[j]
        c_answer = cd[j] if switched else answer_cd
        # the margin: the best orientation-preserving candidate in another basin than the final answer
        # (markers 0.1 apart on average): near 1, front/back is uncertain
        other = [c for v, c, good in pool if good and float(G[v, v2[i]].mean()) > 0.1]
        ratio = min(other) / c_answer if other and c_answer > 0 else float("nan")
        return {"turn_searched": True, "turn_switched": switched, "turn_candidates": len(cands),
                "turn_choice": -1 if j is None else int(j),
                "turn_orientations": [round(float(o), 4) for o in ori],
                "turn_discrepancies": [round(cd[t], 5) if t in cd else float("nan") for t in range(len(cands))],
                "turn_ratio": float(ratio), "curvature_discrepancy": float(c_answer),
                "orientation_before_turn": score_before, "curvature_discrepancy_before_turn": float(answer_cd)}

    def _curvature_judge(self, prep: DataPrep):
        """The turn search's judge for data mesh ``prep``: a function of a solution ``v (K,)``
        giving the tolerant curvature discrepancy of its dense map (lower: fits better)."""
        pm = prep.prepared
        hz = mean_curvature(pm.vertices, pm.faces, time=TURN_CURVATURE_TIME)
        hx, near = self._model_curvature(), self._model_curvature_range()
        areas = vertex_areas(pm.vertices, pm.faces)
        fields = torch.from_numpy(prep.fields)

        def discrepancy(v: torch.Tensor) -> float:
            lab, _ = dense_labels(fields, self.geodesics[v], tau=self.dense_tau)
            return curvature_discrepancy(hz, hx, lab.numpy(), areas, model_range=near)
        return discrepancy

    def _model_curvature(self) -> np.ndarray:
        """``(N_X,)`` heat-smoothed signed mean curvature of the model (computed on first use)."""
        if self._curvature_cache is None:
            self._curvature_cache = mean_curvature(self.model_vertices.double().numpy(), self.model_faces.numpy(),
                                                   time=TURN_CURVATURE_TIME)
        return self._curvature_cache

    def _model_curvature_range(self) -> tuple[np.ndarray, np.ndarray]:
        """The model curvature's ``(lo, hi)`` within ``TURN_CURVATURE_TOLERANCE`` of each vertex (cached)."""
        if self._curvature_range_cache is None:
            self._curvature_range_cache = curvature_range(self._model_curvature(), self.geodesics,
                                                          TURN_CURVATURE_TOLERANCE)
        return self._curvature_range_cache

    def _lbp_kwargs(self, **overrides) -> dict:
        """The LBP schedule settings of this matcher, as keyword arguments of ``max_product_lbp``."""
        kw = dict(damping=self.damping, tol=self.tol, max_iter=self.max_iter, max_memory=self.max_memory, kernel=self.kernel,
                  schedule=self.schedule, patience=self.patience)
        kw.update(overrides)
        return kw

    def _crf_score(self, v: torch.Tensor, a: torch.Tensor, b: torch.Tensor, gz: torch.Tensor, wz: torch.Tensor | None) -> float:
        """The CRF's log-score (up to a constant) of model vertices ``v (K,)`` for one mesh."""
        un = self._unary(v[:, None], gz, wz).sum()
        d = self.geodesics[v][:, v]
        return float(un.double() + 0.5 * ((a * d + b) * d).double().sum())

    def _model_normals(self) -> np.ndarray:
        if getattr(self, "_normals_cache", None) is None:
            self._normals_cache = vertex_normals(self.model_vertices.double().numpy(), self.model_faces.numpy())
        return self._normals_cache

    def _orientation(self, prep: DataPrep, v2: torch.Tensor) -> float:
        """Orientation score of one solution (1: orientation-preserving, 0: mirrored)."""
        pm = prep.prepared
        normals = vertex_normals(pm.vertices, pm.faces)
        idx = v2.numpy()
        return orientation_score(pm.vertices[prep.markers], normals[prep.markers],
                                 self.model_vertices.double().numpy()[idx], self._model_normals()[idx], prep.dz)

    def _round2_domains(self, v1: torch.Tensor, radius_scale: float = 1.0):
        """``(B, K, M)`` model vertices within the round-2 radius of each round-1 solution, and a mask."""
        sg = self.sample_geodesics.clone()
        sg.fill_diagonal_(float("inf"))
        radius = radius_scale * self.radius_factor * float(sg.min(dim=1).values.mean())
        rows = self.geodesics[v1.reshape(-1)]  # (B*K, N_X)
        inside = rows <= radius
        counts = inside.sum(1)
        m = int(min(max(int(counts.max()), 1), self.max_domain))
        # nearest first (ties by index): sort by distance, outside vertices pushed to the end
        keyed = torch.where(inside, rows, torch.full_like(rows, float("inf")))
        order = torch.sort(keyed, dim=1, stable=True).indices[:, :m]
        mask = torch.gather(inside, 1, order)
        B, K = v1.shape
        return order.reshape(B, K, m), mask.reshape(B, K, m)


def _held_state_mask(K: int, L: int, marker: int, state: int) -> torch.Tensor:
    """``(K, L)`` round-1 state mask that holds ``marker`` at sample ``state`` and leaves the others free."""
    mask = torch.ones(K, L, dtype=torch.bool)
    mask[marker] = False
    mask[marker, state] = True
    return mask


def _flip_restart_mask(d: torch.Tensor, anchor: int, state: int, inner: float, outer: float) -> torch.Tensor:
    """``(K, L) bool`` allowed round-1 states of the turn search's restart around a mirrored solution.

    ``d (K, L)``: geodesic distance from each marker's vertex in that solution to each sample.
    The anchor is held at ``state``; every other marker must move off its sample (at least
    ``inner`` away, and off the nearest sample) but stay within ``outer``: the front/back flip
    of that solution, a body's thickness away, is then the nearest mode left. A marker with no
    sample in that annulus (a coarse template) only loses its nearest sample.
    """
    K, L = d.shape
    out = (d < inner) | (d > outer)
    out[torch.arange(K), d.argmin(dim=1)] = True
    out[anchor] = False
    empty = (~out).sum(dim=1) == 0
    out[empty] = False
    out[empty, d[empty].argmin(dim=1)] = True
    return _held_state_mask(K, L, anchor, state) & ~out


def _turn_choice(answer: float, candidates: dict, margin: float):
    """The turn search's rule: the key of the candidate (curvature discrepancies ``candidates``,
    all orientation-preserving) that replaces the answer (discrepancy ``answer``), or None.

    A candidate replaces the answer only if it fits the curvature clearly better (under
    ``(1 - margin) * answer``), whatever the answer's orientation score. When the curvature
    cannot tell the two apart, the answer stays with its own orientation score, so an answer
    that scores mirrored stays flagged instead of being replaced by a candidate the judge did
    not prefer. (Session 7 let an answer under orientation_min give way to any candidate under
    ``(1 + margin) * answer``, on the theory that a left/right mirror and the truth fit the
    curvature alike; measured on the protocol, that side of the margin only ever replaced a
    flagged front/back mirror by an unflagged turn, SCAPE mesh026 -> mesh008, and mesh005 ->
    mesh059 by a worse answer; and on TOSCA michael0 -> michael2 the mirrored answer fits the
    curvature 53% better than the truth's candidate, so the theory does not hold for the
    candidates LBP finds.)
    """
    if not candidates:
        return None
    j = min(candidates, key=candidates.get)
    return j if candidates[j] < (1 - margin) * answer else None


def _mirror_exit(candidates: dict, apart, margin: float):
    """The turn search's way out of a mirrored answer: the key of the candidate to take, or None.

    ``candidates``: curvature discrepancies of the candidates that keep the orientation more than
    not; ``apart(s, t)``: whether candidates ``s`` and ``t`` lie in different basins. The best
    fitting candidate is taken only if a candidate of another basin fits clearly worse (its
    discrepancy times ``1 - margin`` above the best's): the two orientation-preserving modes of
    a body are the truth and the turn, which differ front/back, and the curvature, which sees
    front from back, has then told them apart. With no such rival the best candidate may be the
    turn itself (the answer a front/back mirror, the truth not found: SCAPE mesh026 -> mesh008),
    and the flagged answer stays. TOSCA michael0 -> michael2: the answer a left/right mirror
    (orientation 0.30), the truth's candidate at 0.68 with discrepancy 0.93, three turns at
    0.69-0.72 from 5.4 up.
    """
    if not candidates:
        return None
    j = min(candidates, key=candidates.get)
    rivals = [candidates[t] for t in candidates if t != j and apart(j, t)]
    return j if any(candidates[j] < (1 - margin) * c for c in rivals) else None


def _take(x, i):
    return None if x is None else x[i]


def _rebuild_matcher(state):
    return PGSEMatcher.from_state_dict(state)


def match(model, data, **kwargs) -> MatchResult:
    """One-off PGSE match of ``data`` (Z) to ``model`` (X); same as building a matcher and calling it.

    Keyword arguments go to :meth:`PGSEMatcher.from_mesh`.
    """
    return PGSEMatcher.from_mesh(model, **kwargs)(data)
