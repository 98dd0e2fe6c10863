"""The data side (Z): a data mesh cleaned, simplified, and sampled with K markers.

:func:`prepare_data` is the first stage of a match: clean and simplify (:mod:`pgse_torch.mesh`),
K geodesic farthest-point markers with their distance fields (:mod:`pgse_torch.sampling`,
:mod:`pgse_torch.geodesics`), and the markers' descriptors (:mod:`pgse_torch.descriptors`).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from .descriptors import Spectrum, unit_area_spectrum, wave_kernel_signature
from .errors import MeshError, ResourceError
from .geodesics import GeodesicSolver
from .handedness.score import vertex_normals
from .mesh import Mesh, PreparedMesh, face_areas, prepare_mesh
from .mesh.holes import boundary_loops
from .mesh.holes import fill_holes as close_holes
from .sampling import DATA_TIE

__all__ = ["DataPrep", "prepare_data", "MAX_EXACT_DATA_VERTICES"]

#: exact single-source geodesics on a data mesh above this many vertices are refused
MAX_EXACT_DATA_VERTICES = 150000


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
        spectrum: the working mesh's Laplace-Beltrami eigenpairs (the WKS's; the spectral
            refinement's basis), or None (neither is used).
        timings: seconds per stage.
        unit: the length (in the mesh's coordinates) of one unit of ``fields``, ``dz`` and ``gz``:
            as prepared, the largest distance from a marker (the diameter, near enough);
            :meth:`in_units` gives them in another.
        area: the area of the mesh the geodesics were computed on (its holes closed where
            ``fill_holes`` closed them).
        own: where this is :meth:`in_units`'s copy, the preparation in its own unit; else None.
        open (property): the working mesh has a boundary (holes, filled for the geodesics or not,
            or a border); computed on first use.
    """

    prepared: PreparedMesh
    markers: np.ndarray
    fields: np.ndarray
    dz: np.ndarray
    gz: np.ndarray
    timings: dict = field(default_factory=dict)
    wz: np.ndarray | None = None
    spectrum: Spectrum | None = None
    unit: float = 1.0
    area: float = float("nan")
    own: DataPrep | None = None

    def in_units(self, unit: float) -> DataPrep:
        """The preparation with its geodesics (``fields``, ``dz``, ``gz``) in ``unit``: the one in
        its own unit where that is it (unchanged, bit for bit), else a copy scaled from it."""
        base = self.own if self.own is not None else self
        if unit == base.unit:
            return base
        f = base.unit / float(unit)
        return dataclasses.replace(base, fields=base.fields * np.float32(f), dz=base.dz * f, gz=base.gz * f,
                                   unit=float(unit), own=base)

    @property
    def open(self) -> bool:
        if getattr(self, "_open", None) is None:
            self._open = bool(boundary_loops(self.prepared.faces))
        return self._open

    @property
    def name(self) -> str:
        return self.prepared.name

    def normals(self) -> np.ndarray:
        """``(N_Z, 3)`` unit vertex normals of the working mesh (computed once)."""
        if getattr(self, "_normals", None) is None:
            self._normals = vertex_normals(self.prepared.vertices, self.prepared.faces)
        return self._normals


def _holes(faces: np.ndarray, filled_faces: np.ndarray) -> int:
    """The number of holes closed: boundary loops of ``faces`` that ``filled_faces`` closed."""
    return len(boundary_loops(faces)) - len(boundary_loops(filled_faces))


def prepare_data(mesh: Mesh, num_markers: int, target_vertices: int | None = 3000, backend: str = "exact",
                 seed: int = 0, descriptor: str = "wks", spectrum: bool = False, workers: int = 1,
                 fill_holes: bool = False, fill_method: str = "fan") -> DataPrep:
    """Clean/simplify a data mesh, sample ``num_markers`` markers and compute their geodesics (and
    the mesh's spectrum where the descriptor or ``spectrum=True``, for the refinement, needs it).

    ``fill_holes``: the geodesics and the spectrum are computed on the working mesh with its holes
    closed (:func:`~pgse_torch.mesh.fill_holes`) and read at its own vertices only: no marker on a
    fill vertex, the fields and the refinement's basis over the working vertices (the WKS from the
    filled mesh's spectrum). A mesh without holes gets exactly what it gets without the option.

    The markers are farthest point samples on the data's geodesic fields (ties within
    :data:`~pgse_torch.sampling.DATA_TIE` go to the lowest index, so the exact solver's rounding
    decides none on an exactly symmetric mesh), with their full fields
    (:meth:`~pgse_torch.geodesics.GeodesicSolver.farthest_point_fields`; ``workers`` > 1 without
    the native solver: a forked process computes the fields meanwhile). The same markers and
    fields with any ``workers``."""
    t0 = time.perf_counter()
    prepared = prepare_mesh(mesh, target_vertices)
    n = prepared.num_vertices
    if backend == "exact" and n > MAX_EXACT_DATA_VERTICES:
        raise ResourceError(
            f"{mesh.name}: {n} vertices is too many for exact geodesics (limit {MAX_EXACT_DATA_VERTICES}); "
            "set target_vertices (e.g. 3000) to simplify, or geodesic_backend='dijkstra'"
        )
    if n < num_markers:
        raise MeshError(mesh.name, f"mesh has {n} usable vertices, fewer than the {num_markers} markers requested")
    vertices, faces, filled = prepared.vertices, prepared.faces, 0
    if fill_holes:
        vertices, faces, filled = close_holes(prepared.vertices, prepared.faces, method=fill_method)
        if filled:
            what = (f"{filled} hole(s) filled" if fill_method == "fan" else
                    f"{_holes(prepared.faces, faces)} hole(s) filled ({fill_method}, {filled} vertices added)")
            prepared.repairs.append(f"geodesics and spectrum on the mesh with {what}")
    t1 = time.perf_counter()
    solver = GeodesicSolver(vertices, faces, backend, mesh.name)
    markers, fields, start = solver.farthest_point_fields(num_markers, seed=seed, workers=workers if num_markers > 2 else 1,
                                                          tie=DATA_TIE, samples_below=n if filled else None)
    fields, start = fields[:, :n], start[:n]
    norm = max(float(fields.max()), float(start.max()))
    if not norm > 0:
        raise MeshError(mesh.name, "all geodesic distances are zero")
    fields /= norm
    dz = fields[:, markers]
    dz = 0.5 * (dz + dz.T)
    np.fill_diagonal(dz, 0.0)
    gz = fields.mean(axis=1)
    t2 = time.perf_counter()
    wz = spec = None
    if descriptor == "wks" or spectrum:
        spec = unit_area_spectrum(vertices, faces, name=mesh.name)
    if descriptor == "wks":
        wz = wave_kernel_signature(vertices, faces, name=mesh.name, spectrum=spec)[markers]
    if filled and spec is not None:  # the refinement's basis at the working vertices
        spec = Spectrum(spec.values, np.ascontiguousarray(spec.vectors[:n]), np.ascontiguousarray(spec.mass[:n]))
    t3 = time.perf_counter()
    return DataPrep(prepared=prepared, markers=markers, fields=fields.astype(np.float32), dz=dz, gz=gz, wz=wz,
                    spectrum=spec, unit=norm, area=float(face_areas(vertices, faces).sum()),
                    timings={"prepare": t1 - t0, "geodesics": t2 - t1, "descriptor": t3 - t2})
