"""The model side (X): building a template's tensors, and what is derived from them on first use.

A template is the expensive, reusable part of matching: the all-pairs normalized geodesics of
the (simplified) model mesh and its L round-1 samples. :func:`build_template` computes them;
:class:`Template` is the read-only view the pipeline's stages work with (the matcher's buffers,
plus the model's WKS, normals and curvature, each computed once).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import torch

from .descriptors import Spectrum, unit_area_spectrum, wave_kernel_signature
from .errors import MeshError, ResourceError
from .geodesics import GeodesicSolver
from .handedness.chirality import extremities
from .handedness.curvature import curvature_range, mean_curvature
from .handedness.score import vertex_normals
from .mesh import Mesh, face_areas, prepare_mesh, unique_edges
from .mesh.holes import fill_holes as close_holes
from .sampling import farthest_point_sampling

logger = logging.getLogger(__name__)

__all__ = ["Template", "TemplateTensors", "build_template", "MAX_TEMPLATE_VERTICES"]

#: exact all-pairs geodesics above this many template vertices are refused (N^2 float64)
MAX_TEMPLATE_VERTICES = 12000


@dataclass
class TemplateTensors:
    """What :func:`build_template` computes: the constructor arguments of a matcher."""

    geodesics: torch.Tensor  # (N_X, N_X) normalized
    samples: torch.Tensor  # (L,) int64 working vertex ids
    model_index: torch.Tensor  # (N_X,) int64 original id of each working vertex
    model_vertices: torch.Tensor  # (N_X, 3)
    model_faces: torch.Tensor  # (F_X, 3) int64
    model_num_original: int
    seconds: float
    holes_filled: int = 0  # holes closed for the geodesics (``fill_holes``): fill vertices not in the tensors


def build_template(mesh: Mesh, num_model_samples: int = 150, model_target_vertices: int | None = 3000,
                   backend: str = "exact", seed: int = 0, progress: bool = False, workers: int | None = None,
                   dtype: torch.dtype = torch.float32, fill_holes: bool = False,
                   fill_method: str = "fan") -> TemplateTensors:
    """Clean and simplify the model mesh, compute its all-pairs geodesics (normalized by their
    maximum, in float64, stored as ``dtype``) and its ``num_model_samples`` farthest-point samples.

    ``fill_holes``: the geodesics are computed with the mesh's holes closed
    (:func:`~pgse_torch.mesh.fill_holes`, as the data's are with the matcher's ``fill_holes``) and
    kept between the mesh's own vertices only; a closed mesh gets exactly what it gets without.
    ``fill_method``: how (:data:`~pgse_torch.mesh.holes.FILL_METHODS`)."""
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
    # pygeodesic's MMP for the template, as every cached template was made: the native solver gives
    # the same distances to rounding, but the template's modes search can turn on rounding where a
    # shape is exactly symmetric (the demo's synthetic hand lost its mode that way)
    vertices, faces, filled = prepared.vertices, prepared.faces, 0
    if fill_holes:
        vertices, faces, filled = close_holes(prepared.vertices, prepared.faces, method=fill_method)
    solver = GeodesicSolver(vertices, faces, backend, mesh.name, native=False)
    dist = solver.all_pairs(progress=progress, workers=workers)
    if filled:
        dist = np.ascontiguousarray(dist[:n, :n])
    dist /= dist.max()
    samples, _, _ = farthest_point_sampling(lambda i: dist[i], n, num_model_samples, seed=seed)
    seconds = time.perf_counter() - t0
    logger.info("template %s: %d vertices, %d samples, %.1fs", mesh.name, n, num_model_samples, seconds)
    return TemplateTensors(
        geodesics=torch.from_numpy(dist).to(dtype), samples=torch.from_numpy(samples),
        model_index=torch.from_numpy(prepared.index), model_vertices=torch.from_numpy(prepared.vertices).to(dtype),
        model_faces=torch.from_numpy(prepared.faces), model_num_original=prepared.num_original, seconds=seconds,
        holes_filled=filled)


class Template:
    """The model side of the CRF, as the stages read it.

    Attributes:
        geodesics: ``(N_X, N_X)`` normalized all-pairs geodesics (the matcher's buffer).
        samples: ``(L,) int64`` round-1 samples.
        signature: ``(N_X,)`` geodesic signature g of every vertex (mean of its row).
        sample_geodesics: ``(L, L)`` geodesics between the samples.
        vertices: ``(N_X, 3) float64`` numpy positions; faces ``(F_X, 3) int64``.
        holes_filled: the number of vertices added to close the holes for the geodesics
            (:func:`build_template`'s ``fill_holes``; with the "fan" fill one per hole): the
            spectrum is then the filled mesh's too (:meth:`full_spectrum`), filled by ``fill_method``.
    """

    def __init__(self, geodesics: torch.Tensor, samples: torch.Tensor, signature: torch.Tensor,
                 sample_geodesics: torch.Tensor, vertices: torch.Tensor, faces: torch.Tensor,
                 spectrum: Spectrum | None = None, holes_filled: int = 0, fill_method: str = "fan"):
        self.geodesics = geodesics
        self.samples = samples
        self.signature = signature
        self.sample_geodesics = sample_geodesics
        self.vertices = vertices.double().numpy()
        self.faces = faces.numpy()
        self._wks: torch.Tensor | None = None
        self.holes_filled = int(holes_filled)
        self.fill_method = fill_method
        self._full: Spectrum | None = spectrum  # the filled mesh's where holes_filled; computed on first use where not given
        self._spectrum: Spectrum | None = None
        self._normals: np.ndarray | None = None
        self._curvature: dict = {}
        self._curvature_range: dict = {}
        self._unit_ratio: float | None = None
        self._extremities: np.ndarray | None = None

    @property
    def num_samples(self) -> int:
        return int(self.samples.shape[0])

    @property
    def num_vertices(self) -> int:
        return int(self.geodesics.shape[0])

    def full_spectrum(self) -> Spectrum:
        """The Laplace-Beltrami eigenpairs (unit area; :func:`~pgse_torch.descriptors.unit_area_spectrum`)
        of the mesh the geodesics were computed on: the working mesh, or where :attr:`holes_filled`
        the working mesh with its holes closed (its fill vertices' rows last)."""
        if self._full is None:
            self._full = unit_area_spectrum(*self.geodesic_mesh(), name="template")
        return self._full

    def geodesic_mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """``(vertices, faces)`` of the mesh the geodesics were computed on: the working mesh, or
        where :attr:`holes_filled` the working mesh with its holes closed (its fill vertices last)."""
        v, f = self.vertices, self.faces
        if self.holes_filled:
            v, f, filled = close_holes(v, f, method=self.fill_method)
            if filled != self.holes_filled:
                raise ValueError(f"template: {filled} holes to fill, but its geodesics were computed with "
                                 f"{self.holes_filled}")
        return v, f

    def unit_ratio(self) -> float:
        """The length of one unit of :attr:`geodesics` (their largest distance, in the mesh's
        coordinates) over the square root of the area of :meth:`geodesic_mesh`. The unit is read
        off the edges: an edge is its own geodesic, so ``|edge| / geodesics[edge]`` is the unit on
        every edge up to float rounding (their median is taken)."""
        if self._unit_ratio is None:
            e = unique_edges(self.faces, len(self.vertices))[0]
            g = self.geodesics[torch.from_numpy(e[:, 0]), torch.from_numpy(e[:, 1])].double().numpy()
            length = np.linalg.norm(self.vertices[e[:, 0]] - self.vertices[e[:, 1]], axis=1)
            self._unit_ratio = float(np.median(length / g) / np.sqrt(face_areas(*self.geodesic_mesh()).sum()))
        return self._unit_ratio

    def spectrum(self) -> Spectrum:
        """:meth:`full_spectrum` at the working mesh's own vertices (the refinement's basis)."""
        if self._spectrum is None:
            s, n = self.full_spectrum(), len(self.vertices)
            self._spectrum = s if len(s.mass) == n else Spectrum(
                s.values, np.ascontiguousarray(s.vectors[:n]), np.ascontiguousarray(s.mass[:n]))
        return self._spectrum

    def wks(self) -> torch.Tensor:
        """``(N_X, E)`` wave kernel signature of every vertex (on :meth:`full_spectrum`, as the
        data's is with ``fill_holes``), in the geodesics' dtype."""
        if self._wks is None:
            w = wave_kernel_signature(self.vertices, self.faces, name="template", spectrum=self.full_spectrum())
            self._wks = torch.from_numpy(w[: len(self.vertices)]).to(self.geodesics.dtype)
        return self._wks

    def normals(self) -> np.ndarray:
        """``(N_X, 3)`` unit vertex normals."""
        if self._normals is None:
            self._normals = vertex_normals(self.vertices, self.faces)
        return self._normals

    def extremities(self) -> np.ndarray:
        """``(N_X,) bool`` the template's extremities (:func:`~pgse_torch.handedness.chirality.extremities`)."""
        if self._extremities is None:
            self._extremities = extremities(self.geodesics.numpy())
        return self._extremities

    def curvature(self, time: float) -> np.ndarray:
        """``(N_X,)`` heat-smoothed signed mean curvature (:func:`~pgse_torch.handedness.curvature.mean_curvature`)."""
        if time not in self._curvature:
            self._curvature[time] = mean_curvature(self.vertices, self.faces, time=time)
        return self._curvature[time]

    def curvature_range(self, time: float, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """The curvature's ``(lo, hi)`` within geodesic ``radius`` of each vertex."""
        key = (time, radius)
        if key not in self._curvature_range:
            self._curvature_range[key] = curvature_range(self.curvature(time), self.geodesics, radius)
        return self._curvature_range[key]
