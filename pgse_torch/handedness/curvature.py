"""Signed mean curvature, the extrinsic quantity that tells front from back.

The geodesics and the WKS are intrinsic: a body and its 180-degree turn (front/back and
left/right swapped together) look the same to them. The mean curvature does not: it bulges on a
chest and hollows on a back. :class:`CurvatureJudge` measures how well a solution's dense map
carries the data's curvature onto the model's, tolerant of the solution's imprecision.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.sparse.linalg import spsolve

from ..dense import solution_labels
from ..descriptors import cotangent_laplacian
from ..mesh import vertex_areas
from .score import vertex_normals

__all__ = ["mean_curvature", "curvature_range", "curvature_discrepancy", "CurvatureJudge"]


def mean_curvature(vertices: np.ndarray, faces: np.ndarray, time: float = 0.01) -> np.ndarray:
    """``(N,) float64`` signed mean curvature of the mesh scaled to unit area, heat-smoothed.

    ``H = <A^-1 W x, n> / 2`` (cotangent Laplacian ``W``, lumped mass ``A``, outward normal
    ``n``): positive where the surface bulges out (``sqrt(4 pi)`` on a unit-area sphere),
    negative in hollows. Then smoothed by one implicit heat step ``(A + time W) c = A H`` so it
    describes the shape over a patch (``time`` in unit-area units: 0.01 is a disc of radius
    about 0.1, a body part) rather than the tessellation. Unlike the geodesics and the WKS it
    is extrinsic: it tells the chest from the back, the front of a knee from its hollow, and
    it is unchanged by bending wherever the surface itself does not stretch or fold.
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    total = float(vertex_areas(v, f).sum())
    v = (v - v.mean(axis=0)) / np.sqrt(max(total, 1e-300))
    W, A = cotangent_laplacian(v, f)
    mass = np.maximum(A.diagonal(), 1e-12)
    c = 0.5 * np.einsum("ij,ij->i", (W @ v) / mass[:, None], vertex_normals(v, f))
    c = np.clip(c, -50.0, 50.0)  # needles and slivers: a few vertices must not dominate
    if time > 0:
        c = spsolve((A + time * W).tocsc(), A @ c)
    return np.asarray(c, np.float64)


def curvature_range(curvature: np.ndarray, geodesics, radius: float, chunk: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)``, each ``(N,) float64``: the least and greatest ``curvature`` within geodesic
    ``radius`` of each vertex (``geodesics (N, N)``, array or tensor; rows taken ``chunk`` at a time,
    so the working memory is ``chunk * N`` values)."""
    c = np.asarray(curvature, np.float64)
    n = len(c)
    lo, hi = np.empty(n), np.empty(n)
    for s in range(0, n, chunk):
        rows = np.asarray(geodesics[s:s + chunk], np.float64)
        near = rows <= radius
        near[np.arange(len(rows)), np.arange(s, s + len(rows))] = True  # a vertex is in its own patch
        lo[s:s + len(rows)] = np.where(near, c[None, :], np.inf).min(axis=1)
        hi[s:s + len(rows)] = np.where(near, c[None, :], -np.inf).max(axis=1)
    return lo, hi


def curvature_discrepancy(data_curvature: np.ndarray, model_curvature: np.ndarray, labels: np.ndarray,
                          areas: np.ndarray, model_range: tuple[np.ndarray, np.ndarray] | None = None) -> float:
    """Area-weighted mean squared difference between each data vertex's mean curvature and that of
    its model vertex under a dense map ``labels`` (lower: the map puts bulges on bulges).

    With ``model_range = (lo, hi)`` (:func:`curvature_range`), a data vertex is compared with the
    range of model curvature near its image instead (zero inside the range): the discrepancy then
    forgives a map that is off by up to that radius, and still sees one that puts a chest on a back.
    """
    a = np.asarray(areas, np.float64)
    cz = np.asarray(data_curvature, np.float64)
    lab = np.asarray(labels)
    if model_range is None:
        d = cz - np.asarray(model_curvature, np.float64)[lab]
    else:
        lo, hi = (np.asarray(x, np.float64)[lab] for x in model_range)
        d = np.maximum(np.maximum(lo - cz, cz - hi), 0.0)
    return float((a * d * d).sum() / max(float(a.sum()), 1e-300))


class CurvatureJudge:
    """The tolerant curvature discrepancy of solutions on one data mesh (lower: fits better).

    ``judge(v)``: the dense map of the solution ``v (K,)`` compares each data vertex's
    curvature with the range of the model's curvature within ``tolerance`` of its image
    (:func:`curvature_discrepancy`), heat-smoothed for ``time`` on both meshes.
    """

    def __init__(self, prep, template, time: float, tolerance: float, dense_tau: float):
        pm = prep.prepared
        self.template = template
        self.data_curvature = mean_curvature(pm.vertices, pm.faces, time=time)
        self.model_curvature = template.curvature(time)
        self.model_range = template.curvature_range(time, tolerance)
        self.areas = vertex_areas(pm.vertices, pm.faces)
        self.fields = torch.from_numpy(prep.fields)
        self.dense_tau = dense_tau

    def __call__(self, v: torch.Tensor) -> float:
        lab, _ = solution_labels(self.fields, self.template.geodesics, v, self.dense_tau)
        return curvature_discrepancy(self.data_curvature, self.model_curvature, lab.numpy(), self.areas,
                                     model_range=self.model_range)
