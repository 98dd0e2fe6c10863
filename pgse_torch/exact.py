"""Exact geodesic distances on a triangle mesh, natively (``_geodesic.c``): what the ``"exact"``
backend of :class:`~pgse_torch.geodesics.GeodesicSolver` computes full fields with where the
extension is built (pygeodesic's MMP where it is not).

The algorithm is triangle-oriented window propagation, written from the rules of Qin et al.
(SIGGRAPH 2016, "VTP"): a window is an interval of an edge lit by straight lines from one source
or pseudo-source (saddle and boundary vertices, where shortest paths can bend), unfolded into the
plane of the face it enters. The windows of each (edge, side) travel as one list; vertices are
settled in order of their distance, and the lists around a settled vertex are propagated across
their faces, dropping what the edge's vertices already reach sooner and sending each window only
to the side of the list's best path to the face's third vertex where it can still be shortest
(``_geodesic.c`` states the rules). No window is cut by another, so each step is a few products
and roots. Against pygeodesic's MMP (Kirsanov's implementation of Mitchell, Mount and
Papadimitriou) the distances agree to about 1e-15 of the mesh's size (``tests/test_exact.py``),
and a field takes about a third of the time at 3,000 vertices, 0.4-0.9 of it on 12k-53k-vertex
meshes (``scripts/bench_geodesics.py``).

The mesh must be manifold with consistently usable topology (checked by the caller,
:func:`pgse_torch.mesh.check_manifold`): at most two faces per edge, no bow-tie vertices.
"""

from __future__ import annotations

import ctypes

import numpy as np

from ._extension import load_extension

__all__ = ["AVAILABLE", "ExactGeodesics"]

_P, _I = ctypes.c_void_p, ctypes.c_int64
SIGNATURES = {"pgse_geodesic_field": (ctypes.c_int64, [_I, _I, _P, _P, _P, _P, _P, _P, _P, _P, _I, _P])}
_LIB = load_extension("pgse_torch._geodesic_native", SIGNATURES, "pygeodesic")
AVAILABLE = _LIB is not None


class ExactGeodesics:
    """The native exact solver on one mesh.

    Args:
        vertices: ``(N, 3) float64``.
        faces: ``(F, 3) int64``, a manifold mesh (every vertex on a face).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        if _LIB is None:
            raise RuntimeError("the native geodesic extension is not built")
        v = np.ascontiguousarray(vertices, np.float64)
        f = np.ascontiguousarray(faces, np.int64)
        n, m = len(v), len(f)
        self.n = n
        # half-edges (face, corner i): a = f[i], b = f[i + 1], the third vertex c = f[i + 2]
        a, b, c = f.reshape(-1), f[:, [1, 2, 0]].reshape(-1), f[:, [2, 0, 1]].reshape(-1)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        keys, edge_of, counts = np.unique(lo * n + hi, return_inverse=True, return_counts=True)
        if counts.max(initial=0) > 2:
            raise ValueError("an edge has more than two faces (the mesh must be a manifold)")
        ne = len(keys)
        ev = np.stack([keys // n, keys % n], 1).astype(np.int64)
        order = np.argsort(edge_of, kind="stable")
        first = np.ones(3 * m, bool)
        first[order[1:]] = edge_of[order[1:]] != edge_of[order[:-1]]
        side = np.where(first, 0, 1).astype(np.int64)  # the half-edge's side of its edge
        eface = -np.ones((ne, 2), np.int64)
        eopp = -np.ones((ne, 2), np.int64)
        face = np.repeat(np.arange(m), 3)
        eface[edge_of, side] = face
        eopp[edge_of, side] = c
        # the third vertex in each edge's frame: x along the edge from ev[0], y > 0 toward it
        p0, p1 = v[ev[:, 0]], v[ev[:, 1]]
        elen = np.linalg.norm(p1 - p0, axis=1)
        u = (p1 - p0) / np.maximum(elen, 1e-300)[:, None]
        ec = np.zeros((ne, 2, 2))
        rel = v[c] - p0[edge_of]
        ec[edge_of, side, 0] = np.einsum("ij,ij->i", rel, u[edge_of])
        ec[edge_of, side, 1] = np.maximum(np.linalg.norm(np.cross(u[edge_of], rel), axis=1), 1e-300)
        # per (edge, side): the face's edges (ev[0], c) and (c, ev[1]), each with its side away
        # from this face (-1 where that edge is on the boundary)
        fe = edge_of.reshape(m, 3)  # fe[f, i]: the edge of corner i -> i + 1
        corner = np.tile(np.arange(3), m)
        e_bc = fe[face, (corner + 1) % 3]
        e_ca = fe[face, (corner + 2) % 3]
        a_is_v0 = a == ev[edge_of, 0]
        left = np.where(a_is_v0, e_ca, e_bc)
        right = np.where(a_is_v0, e_bc, e_ca)

        def away(e):
            s = np.where(eface[e, 0] == face, 1, 0)
            return np.where(eface[e, s] >= 0, s, -1)

        child = np.zeros((ne, 2, 4), np.int64)
        child[edge_of, side, 0] = left
        child[edge_of, side, 1] = away(left)
        child[edge_of, side, 2] = right
        child[edge_of, side, 3] = away(right)
        # per vertex, the edges opposite it, with the side of the face that holds it
        order = np.argsort(c, kind="stable")
        vptr = np.zeros(n + 1, np.int64)
        np.cumsum(np.bincount(c, minlength=n), out=vptr[1:])
        vopp = np.stack([edge_of[order], side[order]], 1).astype(np.int64)
        # pseudo-sources: saddle vertices (angles summing to 2 pi or more, with a margin: a
        # pseudo-source too many costs a little time, one too few a wrong distance) and boundary ones
        e1, e2 = v[b] - v[a], v[c] - v[a]
        norms = np.maximum(np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1), 1e-300)
        angle = np.bincount(a, np.arccos(np.clip(np.einsum("ij,ij->i", e1, e2) / norms, -1.0, 1.0)), minlength=n)
        boundary = np.zeros(n, bool)
        boundary[ev[counts == 1].reshape(-1)] = True
        pseudo = ((angle >= 2 * np.pi - 1e-6) | boundary).astype(np.uint8)
        self._arrays = [np.ascontiguousarray(x) for x in (ev, elen, eopp, ec, child, vptr, vopp, pseudo)]
        self.windows = 0

    def distances(self, source: int) -> np.ndarray:
        """``(N,) float64`` distances from vertex ``source`` (inf where unreachable)."""
        out = np.empty(self.n)
        made = _LIB.pgse_geodesic_field(self.n, len(self._arrays[0]), *(x.ctypes.data for x in self._arrays),
                                        int(source), out.ctypes.data)
        if made < 0:
            raise MemoryError("the exact geodesic solver ran out of memory")
        self.windows = int(made)
        return out
