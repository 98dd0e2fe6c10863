"""GMDS: generalized multidimensional scaling (Bronstein, Bronstein & Kimmel, PNAS 2006).

The baseline of the PGSE paper. The K data markers (the same farthest-point
markers PGSE uses) are embedded into the model surface X by minimizing the
generalized stress

    sigma(x_1..x_K) = sum_{i<j} (d_X(x_i, x_j) - d_Z(z_i, z_j))^2

over points ``x_i`` that move on the surface: each is a triangle and barycentric
coordinates in it. Model geodesics between two surface points are interpolated
from the all-pairs vertex geodesics the PGSE template already holds:
``d_X(x_i, x_j) = u_i^T G[t_i, t_j] u_j`` (bilinear in the barycentric
coordinates). For fixed other points the stress is then quadratic in ``u_i``,
so each sweep moves every point to the minimizer of its quadratic over its
triangle (a 3-variable QP, solved exactly: the interior KKT solution, else the
best point of the three edges); a point whose minimizer lies beyond an edge
crosses into the neighbouring triangle and continues there next sweep.

Initialization (GMDS needs one; the original uses a multi-resolution scheme and
several starts): ``starts`` greedy discrete embeddings on the template's
farthest-point samples, each started by sending the first marker to one of the
samples whose geodesic signature is closest to it, then placing the markers in
farthest-point order where they best fit the distances to those already
placed. Every start is refined continuously; the lowest stress wins.

What was simplified against the original: bilinear rather than its
per-triangle quadratic interpolation of the distance terms; a Jacobi sweep of
exact per-point minimizations (damped) rather than its Newton-type iteration;
greedy multi-start rather than its multi-resolution hierarchy. Distances are
normalized by each mesh's largest geodesic distance, as in PGSE (GMDS itself is
scale-dependent; the benchmark pairs share a scale within a class).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

__all__ = ["GMDSResult", "gmds_embed", "GMDSMatcher", "triangle_neighbours"]


@dataclass
class GMDSResult:
    """Embedding of K data markers on the model.

    Attributes:
        triangles: ``(K,) int64`` model face of each embedded point.
        barycentric: ``(K, 3) float64`` coordinates in that face.
        vertices: ``(K,) int64`` nearest face corner (largest coordinate), model working ids.
        stress: final generalized stress (normalized units).
        start: index of the start that won; ``start_stress`` the final stress of every start.
        sweeps: sweeps run by the winning start.
    """

    triangles: np.ndarray
    barycentric: np.ndarray
    vertices: np.ndarray
    stress: float
    start: int
    start_stress: list = field(default_factory=list)
    sweeps: int = 0


def triangle_neighbours(faces: np.ndarray) -> np.ndarray:
    """``(F, 3) int64``: the face across the edge opposite each corner (-1 on a boundary)."""
    f = np.asarray(faces, np.int64)
    nb = -np.ones((len(f), 3), np.int64)
    edges = {}
    for fi, tri in enumerate(f):
        for a in range(3):
            e = (min(tri[(a + 1) % 3], tri[(a + 2) % 3]), max(tri[(a + 1) % 3], tri[(a + 2) % 3]))
            if e in edges:
                gj, b = edges.pop(e)
                nb[fi, a] = gj
                nb[gj, b] = fi
            else:
                edges[e] = (fi, a)
    return nb


def vertex_faces(faces: np.ndarray, num_vertices: int | None = None) -> np.ndarray:
    """``(N,) int64``: one face containing each vertex (the last listed; 0 for a vertex in no face)."""
    f = np.asarray(faces, np.int64)
    vf = np.zeros(int(f.max()) + 1 if num_vertices is None else num_vertices, np.int64)
    vf[f.reshape(-1)] = np.repeat(np.arange(len(f)), 3)
    return vf


def _quad(Q, r, u):
    return np.einsum("...a,...ab,...b->...", u, Q, u) - 2 * np.einsum("...a,...a->...", r, u)


def _solve_points(Q, r):
    """Minimize u^T Q u - 2 r^T u over the triangle (sum u = 1, u >= 0), batched over points.

    Returns the constrained minimizer and, per point, the corner whose coordinate the
    unconstrained (plane) minimizer wants negative and that ends at 0 (-1 if inside).
    """
    K = len(Q)
    A = np.zeros((K, 4, 4))
    A[:, :3, :3] = 2 * Q + 1e-9 * np.eye(3)
    A[:, :3, 3] = 1
    A[:, 3, :3] = 1
    rhs = np.zeros((K, 4))
    rhs[:, :3] = 2 * r
    rhs[:, 3] = 1
    u_plane = np.linalg.solve(A, rhs[..., None])[..., 0][:, :3]
    inside = (u_plane >= 0).all(1)
    best = u_plane.copy()
    exit_corner = -np.ones(K, np.int64)
    out = ~inside
    if out.any():
        Qo, ro = Q[out], r[out]
        cands, vals = [], []
        for a in range(3):  # edge opposite corner a: u_a = 0, u_p = s, u_q = 1 - s
            p, q = (a + 1) % 3, (a + 2) % 3
            ep = np.zeros(3)
            ep[p] = 1
            eq = np.zeros(3)
            eq[q] = 1
            d = ep - eq  # u = eq + s d
            qa = np.einsum("a,kab,b->k", d, Qo, d)
            qb = 2 * np.einsum("a,kab,b->k", d, Qo, eq) - 2 * ro @ d
            s = np.clip(np.where(qa > 1e-15, -qb / (2 * np.maximum(qa, 1e-15)), 0.0), 0, 1)
            u = eq[None] + s[:, None] * d[None]
            cands.append(u)
            vals.append(_quad(Qo, ro, u))
        vals = np.stack(vals, 1)
        pick = vals.argmin(1)
        best[out] = np.stack(cands, 1)[np.arange(out.sum()), pick]
        # crossing: the chosen edge's opposite corner is the one the plane minimizer pushes below 0
        leaving = u_plane[out][np.arange(out.sum()), pick] < 0
        ec = np.where(leaving, pick, -1)
        exit_corner[out] = ec
    return best, exit_corner


def gmds_embed(G: torch.Tensor, faces: np.ndarray, dz: np.ndarray, init_vertices: np.ndarray, *, max_sweeps: int = 300,
               tol: float = 1e-6, damping: float = 0.5, patience: int = 10, neighbours: np.ndarray | None = None, vertex_face: np.ndarray | None = None):
    """Continuous GMDS from an initial vertex per marker.

    Args:
        G: ``(N, N)`` model geodesics (normalized).
        faces: ``(F, 3)`` model faces.
        dz: ``(K, K)`` data geodesics between the markers (normalized).
        init_vertices: ``(K,)`` model vertex to start each point at.
        max_sweeps, tol, patience: stop after ``max_sweeps`` or once the stress has not dropped by
            ``tol`` (relative) for ``patience`` sweeps.
        damping: weight of the old coordinates for a point that stays in its triangle.

    Returns:
        ``(triangles, barycentric, stress, sweeps)``.
    """
    f = np.asarray(faces, np.int64)
    nb = triangle_neighbours(f) if neighbours is None else neighbours
    if vertex_face is None:
        vertex_face = vertex_faces(f)
    Gd = G.double()
    D = np.asarray(dz, np.float64)
    K = len(D)
    t = vertex_face[np.asarray(init_vertices)]
    u = (f[t] == np.asarray(init_vertices)[:, None]).astype(np.float64)
    offdiag = ~np.eye(K, dtype=bool)
    c, d = _terms(Gd, f, t, u)
    s_best = _stress(d, D)
    best = (t.copy(), u.copy())
    sweeps = stale = 0
    for sweeps in range(1, max_sweeps + 1):
        cw = c * offdiag[:, None, :]
        Q = np.einsum("iaj,ibj->iab", cw, cw)
        r = np.einsum("iaj,ij->ia", cw, D)
        u_new, exit_corner = _solve_points(Q, r)
        t, u = _move(f, nb, t, u, u_new, exit_corner, damping)
        c, d = _terms(Gd, f, t, u)
        s = _stress(d, D)
        if s < s_best - tol * max(s_best, 1e-12):
            s_best = s
            best = (t.copy(), u.copy())
            stale = 0
        else:
            stale += 1
            if stale >= patience:
                break
    return best[0], best[1], s_best, sweeps


def _terms(Gd: torch.Tensor, f: np.ndarray, t: np.ndarray, u: np.ndarray):
    """``c (K, 3, K)`` with ``d_ij = u_i . c[i, :, j]``, and the distances ``d (K, K)`` of points ``(t, u)``."""
    K = len(t)
    vt = torch.from_numpy(f[t].reshape(-1))
    blk = Gd[vt][:, vt].numpy().reshape(K, 3, K, 3)
    c = np.einsum("iajb,jb->iaj", blk, u)
    d = np.einsum("ia,iaj->ij", u, c)
    return c, d


def _stress(d: np.ndarray, D: np.ndarray) -> float:
    return float(((d - D) ** 2)[np.triu_indices(len(D), 1)].sum())


def _move(f, nb, t, u, u_new, exit_corner, damping: float):
    """The points' next triangles and barycentric coordinates: a point whose optimum lies in its
    triangle moves there (damped); one whose optimum leaves it crosses into the neighbour across
    the exit edge (or stays on a boundary edge)."""
    stay = exit_corner < 0
    t_new = t.copy()
    u_next = u.copy()
    u_next[stay] = (1 - damping) * u_new[stay] + damping * u[stay]
    for i in np.nonzero(~stay)[0]:
        a = exit_corner[i]
        g = nb[t[i], a]
        if g < 0:  # a boundary edge: stay on it
            u_next[i] = u_new[i]
            continue
        w = dict(zip(f[t[i]].tolist(), u_new[i].tolist()))
        t_new[i] = g
        u_next[i] = np.array([w.get(v, 0.0) for v in f[g]])
        u_next[i] /= u_next[i].sum()
    u = np.clip(u_next, 0, None)
    u /= u.sum(1, keepdims=True)
    return t_new, u


class GMDSMatcher:
    """GMDS on the same template and the same data markers as a :class:`~pgse_torch.PGSEMatcher`.

    ``GMDSMatcher(pgse_matcher)(data)`` returns a :class:`~pgse_torch.MatchResult` (markers,
    their model vertices, dense labels by the same geodesic trilateration PGSE uses), with the
    embedding in ``result.info["gmds"]``.
    """

    def __init__(self, matcher, starts: int = 8, max_sweeps: int = 300):
        self.matcher = matcher
        self.starts = int(starts)
        self.max_sweeps = int(max_sweeps)
        faces = matcher.model_faces.numpy()
        self._nb = triangle_neighbours(faces)
        self._vf = vertex_faces(faces, matcher.num_model_vertices)

    def greedy_init(self, dz: np.ndarray, gz: np.ndarray, start: int) -> np.ndarray:
        """A discrete embedding on the template samples (farthest-point order, best distance fit)."""
        m = self.matcher
        S = m.samples.numpy()
        SG = m.sample_geodesics.double().numpy()
        sig = m.signature.double().numpy()[S]
        K = len(dz)
        first = np.argsort(np.abs(sig - gz[0]), kind="stable")[start]
        placed = [first]
        for i in range(1, K):
            cost = ((SG[:, placed] - dz[i, :i][None]) ** 2).sum(1)
            placed.append(int(np.argmin(cost)))
        return S[np.asarray(placed)]

    def embed(self, prep) -> GMDSResult:
        m = self.matcher
        dz = np.asarray(prep.dz, np.float64)
        gz = np.asarray(prep.gz, np.float64)
        faces = m.model_faces.numpy()
        results = []
        for s in range(self.starts):
            init = self.greedy_init(dz, gz, s)
            results.append(gmds_embed(m.geodesics, faces, dz, init, max_sweeps=self.max_sweeps, neighbours=self._nb,
                                      vertex_face=self._vf))
        stresses = [r[2] for r in results]
        w = int(np.argmin(stresses))
        t, u, st, sweeps = results[w]
        verts = faces[t][np.arange(len(t)), u.argmax(1)]
        return GMDSResult(triangles=t, barycentric=u, vertices=verts.astype(np.int64), stress=float(st), start=w,
                          start_stress=[float(x) for x in stresses], sweeps=int(sweeps))

    def __call__(self, data):
        from ..handedness.score import solution_orientation
        from ..markers import DataPrep
        from ..result import dense_on_original, make_result

        m = self.matcher
        prep = data if isinstance(data, DataPrep) else m.prepare(data)
        t0 = time.perf_counter()
        emb = self.embed(prep)
        t1 = time.perf_counter()
        v = torch.from_numpy(emb.vertices)
        dense = dense_on_original(prep, m.geodesics, m.model_index.numpy(), v, m.dense_tau)
        info = {"data_vertices": prep.prepared.num_original, "K": len(emb.vertices),
                "gmds": {"stress": emb.stress, "start": emb.start, "start_stress": emb.start_stress, "sweeps": emb.sweeps,
                         "collapsed_markers": int(len(emb.vertices) - len(np.unique(emb.vertices)))},
                "repairs": list(prep.prepared.repairs)}
        timings = {**prep.timings, "gmds": t1 - t0}
        return make_result(prep, m.model_index.numpy(), emb.vertices, emb.vertices, np.ones(len(emb.vertices), np.float32),
                           solution_orientation(prep, m.template, v), info, timings, dense)
