"""Handedness: is a correspondence orientation-preserving or mirrored?

Geodesic distances cannot tell a left hand from a right hand, so PGSE's CRF has
two (near-)equally good solutions on a bilaterally symmetric shape: the true
one and the left/right-swapped one. The meshes are oriented surfaces embedded
in 3D, so the sense of rotation around a point is observable on both: for a
marker k and two of its nearest markers l, m, the sign of
``det[z_l - z_k, z_m - z_k, n_Z(z_k)]`` on the data mesh and of the same triple
of their images on the model (with the model's normal) agree for an
orientation-preserving map and disagree for a mirrored one.

:func:`orientation_score` is the fraction of such triples that agree (1: the
map keeps the orientation, 0: mirrored); the matcher uses it to reject a
mirrored solution and search again (see ``PGSEMatcher`` ``orientation``).
Both meshes must be consistently oriented the same way (outward): cleaning
does this for closed and nearly closed surfaces (:func:`pgse_torch.mesh.orient_faces`).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse.linalg import spsolve

from .descriptors import cotangent_laplacian
from .mesh import vertex_areas

__all__ = ["vertex_normals", "orientation_score", "mean_curvature", "curvature_range", "curvature_discrepancy"]


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(N, 3) float64`` area-weighted unit vertex normals (follow the face winding)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v)
    for j in range(3):
        np.add.at(n, f[:, j], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def _signed(p, n, k, l, m):
    e1 = p[l] - p[k]
    e2 = p[m] - p[k]
    det = np.einsum("ij,ij->i", np.cross(e1, e2), n[k])
    size = np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
    return det / np.maximum(size, 1e-300)


def orientation_score(data_points: np.ndarray, data_normals: np.ndarray, model_points: np.ndarray,
                      model_normals: np.ndarray, dz: np.ndarray, neighbours: int = 4, min_sine: float = 0.1) -> float:
    """Fraction of marker triples whose orientation the map keeps.

    Args:
        data_points, data_normals: ``(K, 3)`` the markers on Z and Z's normals there.
        model_points, model_normals: ``(K, 3)`` their images on X and X's normals there.
        dz: ``(K, K)`` geodesic distances between the markers on Z (to pick neighbours).
        neighbours: triples (k, l, m) use l, m among k's nearest ``neighbours`` markers.
        min_sine: triples flatter than this (on either mesh) are ignored.

    Returns:
        Score in [0, 1] (NaN if no triple is usable): near 1 orientation-preserving, near 0 mirrored.
    """
    K = len(dz)
    d = np.asarray(dz, float).copy()
    np.fill_diagonal(d, np.inf)
    nn = np.argsort(d, axis=1)[:, :neighbours]
    ii, jj = np.triu_indices(neighbours, 1)
    k = np.repeat(np.arange(K), len(ii))
    l = nn[:, ii].reshape(-1)
    m = nn[:, jj].reshape(-1)
    sd = _signed(data_points, data_normals, k, l, m)
    sm = _signed(model_points, model_normals, k, l, m)
    use = (np.abs(sd) > min_sine) & (np.abs(sm) > min_sine)
    if not use.any():
        return float("nan")
    return float(np.mean(np.sign(sd[use]) == np.sign(sm[use])))


def mean_curvature(vertices: np.ndarray, faces: np.ndarray, time: float = 0.01) -> np.ndarray:
    """``(N,) float64`` signed mean curvature of the mesh scaled to unit area, heat-smoothed.

    ``H = <M^-1 W x, n> / 2`` (cotangent Laplacian ``W``, lumped mass ``M``, outward normal
    ``n``): positive where the surface bulges out (``sqrt(4 pi)`` on a unit-area sphere),
    negative in hollows. Then smoothed by one implicit heat step ``(M + time W) h = M H`` so it
    describes the shape over a patch (``time`` in unit-area units: 0.01 is a disc of radius
    about 0.1, a body part) rather than the tessellation. Unlike the geodesics and the WKS it
    is extrinsic: it tells the chest from the back, the front of a knee from its hollow, and
    it is unchanged by bending wherever the surface itself does not stretch or fold.
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    total = float(vertex_areas(v, f).sum())
    v = (v - v.mean(axis=0)) / np.sqrt(max(total, 1e-300))
    W, M = cotangent_laplacian(v, f)
    mass = np.maximum(M.diagonal(), 1e-12)
    h = 0.5 * np.einsum("ij,ij->i", (W @ v) / mass[:, None], vertex_normals(v, f))
    h = np.clip(h, -50.0, 50.0)  # needles and slivers: a few vertices must not dominate
    if time > 0:
        h = spsolve((M + time * W).tocsc(), M @ h)
    return np.asarray(h, np.float64)


def curvature_range(curvature: np.ndarray, geodesics, radius: float, chunk: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)``, each ``(N,) float64``: the least and greatest ``curvature`` within geodesic
    ``radius`` of each vertex (``geodesics (N, N)``, array or tensor; rows taken ``chunk`` at a time,
    so the working memory is ``chunk * N`` values)."""
    h = np.asarray(curvature, np.float64)
    n = len(h)
    lo, hi = np.empty(n), np.empty(n)
    for s in range(0, n, chunk):
        rows = np.asarray(geodesics[s:s + chunk], np.float64)
        near = rows <= radius
        near[np.arange(len(rows)), np.arange(s, s + len(rows))] = True  # a vertex is in its own patch
        lo[s:s + len(rows)] = np.where(near, h[None, :], np.inf).min(axis=1)
        hi[s:s + len(rows)] = np.where(near, h[None, :], -np.inf).max(axis=1)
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
    hz = np.asarray(data_curvature, np.float64)
    lab = np.asarray(labels)
    if model_range is None:
        d = hz - np.asarray(model_curvature, np.float64)[lab]
    else:
        lo, hi = (np.asarray(x, np.float64)[lab] for x in model_range)
        d = np.maximum(np.maximum(lo - hz, hz - hi), 0.0)
    return float((a * d * d).sum() / max(float(a.sum()), 1e-300))
