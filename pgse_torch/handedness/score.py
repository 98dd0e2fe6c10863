"""The orientation score: is a correspondence orientation-preserving or mirrored?

Geodesic distances cannot tell a left hand from a right hand, so PGSE's CRF has
two (near-)equally good solutions on a bilaterally symmetric shape: the true
one and the left/right-swapped one. The meshes are oriented surfaces embedded
in 3D, so the sense of rotation around a point is observable on both: for a
marker k and two of its nearest markers l, m, the sign of
``det[z_l - z_k, z_m - z_k, n_Z(z_k)]`` on the data mesh and of the same triple
of their images on the model (with the model's normal) agree for an
orientation-preserving map and disagree for a mirrored one.

:func:`orientation_score` is the fraction of such triples that agree (1: the
map keeps the orientation, 0: mirrored). Both meshes must be consistently oriented
the same way (outward): cleaning does this for closed and nearly closed surfaces
(:func:`pgse_torch.mesh.orient_faces`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["vertex_normals", "orientation_score", "solution_orientation"]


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


def solution_orientation(prep, template, v) -> float:
    """Orientation score of the solution ``v (K,)`` (model working vertices of the markers of the
    data mesh ``prep``, a :class:`~pgse_torch.markers.DataPrep`) against ``template``."""
    pm = prep.prepared
    normals = prep.normals()
    idx = v.numpy()
    return orientation_score(pm.vertices[prep.markers], normals[prep.markers], template.vertices[idx],
                             template.normals()[idx], prep.dz)
