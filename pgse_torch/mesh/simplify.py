"""Topology-preserving quadric simplification (Garland & Heckbert) by half-edge collapses.

Kept vertices keep their input positions, so every simplified vertex is an input vertex and the
maps back to the caller's ids stay exact.
"""

from __future__ import annotations

import logging

import numpy as np
from scipy import sparse

from . import _native
from .topology import unique_edges

logger = logging.getLogger(__name__)

__all__ = ["simplify_mesh"]


#: the native loops (``_native.c``), or None where the extension was not built (the numpy code
#: below computes the same bits, slower)
_NATIVE = _native.LIB


def _quadrics(v, f, boundary_weight=10.0, native: bool = True):
    """Per-vertex error quadrics ``(n, 4, 4)`` of the face planes (area weighted) and boundary planes.

    Each term is added to its vertex's quadric in turn: each face's at its corners 0, 1, 2, then
    each boundary side's at its two ends (the order of one np.add.at call after another), natively
    where ``_native.c`` is built, else through one np.bincount per entry: the same additions in the
    same order from 0, so the same bits."""
    n = len(v)
    a = v[f[:, 1]] - v[f[:, 0]]
    b = v[f[:, 2]] - v[f[:, 0]]
    nrm = np.cross(a, b)
    area2 = np.linalg.norm(nrm, axis=1)
    nrm = nrm / np.maximum(area2, 1e-300)[:, None]
    d = -np.einsum("ij,ij->i", nrm, v[f[:, 0]])
    p = np.concatenate([nrm, d[:, None]], 1)
    # boundary edges: a plane through the edge perpendicular to its face, heavily weighted
    sides = f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    edges, face_edge, counts = unique_edges(f, n)
    bnd = counts[face_edge.reshape(-1)] == 1
    s = sides[bnd]
    fn = nrm[np.nonzero(bnd)[0] // 3]
    e = v[s[:, 1]] - v[s[:, 0]]
    elen = np.linalg.norm(e, axis=1)
    bn = np.cross(e, fn)
    bn = bn / np.maximum(np.linalg.norm(bn, axis=1), 1e-300)[:, None]
    bd = -np.einsum("ij,ij->i", bn, v[s[:, 0]])
    bp = np.concatenate([bn, bd[:, None]], 1)
    weight = boundary_weight * (elen**2)
    if native and _NATIVE is not None:
        q = np.empty((n, 4, 4))
        fc, sc = np.ascontiguousarray(f, np.int64), np.ascontiguousarray(s, np.int64)
        area2, p, weight, bp = (np.ascontiguousarray(x, np.float64) for x in (area2, p, weight, bp))
        _NATIVE.pgse_quadrics(fc.ctypes.data, area2.ctypes.data, p.ctypes.data, len(fc), sc.ctypes.data,
                              weight.ctypes.data, bp.ctypes.data, len(sc), n, q.ctypes.data)
        return q
    kf = 0.5 * area2[:, None, None] * p[:, :, None] * p[:, None, :]
    kb = weight[:, None, None] * bp[:, :, None] * bp[:, None, :]
    index = np.concatenate([f[:, 0], f[:, 1], f[:, 2], s[:, 0], s[:, 1]])
    q = np.empty((n, 4, 4))
    for i in range(4):
        for j in range(4):
            q[:, i, j] = np.bincount(index, np.concatenate([kf[:, i, j]] * 3 + [kb[:, i, j]] * 2), minlength=n)
    return q


def _corner_index(f, n):
    """Faces around each vertex: ``(order, ptr)``, the corners of vertex ``i`` are
    ``order[ptr[i]:ptr[i + 1]]`` (corner ``c`` is face ``c // 3``)."""
    corner_v = f.reshape(-1)
    fast = _native.stable_buckets(corner_v, n)
    if fast is not None:
        return fast
    order = np.argsort(corner_v, kind="stable")
    return order, np.searchsorted(corner_v[order], np.arange(n + 1))


def _geometry(v, tri, native: bool = True):
    """Per triangle of ``tri (T, 3)``: ``(normal * 2 area, 2 area, quality)``; quality is 1 for an
    equilateral triangle and falls toward 0 for slivers. ``native``: the same bits from
    ``_native.c`` where it is built (``v (n, 3)`` C-contiguous float64)."""
    if native and _NATIVE is not None:
        t = np.ascontiguousarray(tri, np.int64)
        nrm, area2, quality = np.empty((len(t), 3)), np.empty(len(t)), np.empty(len(t))
        _NATIVE.pgse_face_geometry(v.ctypes.data, t.ctypes.data, len(t), nrm.ctypes.data, area2.ctypes.data,
                                   quality.ctypes.data)
        return nrm, area2, quality
    p0, p1, p2 = v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]]
    e0, e1, e2 = p1 - p0, p2 - p1, p0 - p2
    nrm = np.cross(e0, -e2)
    area2 = np.sqrt(np.einsum("ij,ij->i", nrm, nrm))
    perim2 = np.einsum("ij,ij->i", e0, e0) + np.einsum("ij,ij->i", e1, e1) + np.einsum("ij,ij->i", e2, e2)
    return nrm, area2, np.sqrt(3) * area2 / np.maximum(perim2, 1e-300)


def _collapse_ok(v, f, corners, faces_now, u_all, w_all, min_cos=0.2, min_quality=0.05, native: bool = True):
    """For each half-edge collapse ``u -> w``: no moved face flips, degenerates or becomes a sliver
    (``corners``: :func:`_corner_index` of ``f``; ``faces_now``: :func:`_geometry` of ``f``).

    A face that moves may get worse only down to ``min_quality`` (1 for an
    equilateral triangle), or not at all if it was already below. ``native``: the same answers
    from ``_native.c`` where it is built (the same float operations per face, in numpy's order).
    """
    order, ptr = corners
    if native and _NATIVE is not None:
        o, p = np.ascontiguousarray(order, np.int64), np.ascontiguousarray(ptr, np.int64)
        fc, (nrm, area2, quality) = np.ascontiguousarray(f, np.int64), faces_now
        u, w = np.ascontiguousarray(u_all, np.int64), np.ascontiguousarray(w_all, np.int64)
        ok = np.empty(len(u), np.uint8)
        _NATIVE.pgse_collapse_ok(v.ctypes.data, fc.ctypes.data, o.ctypes.data, p.ctypes.data, nrm.ctypes.data,
                                 area2.ctypes.data, quality.ctypes.data, u.ctypes.data, w.ctypes.data, len(u),
                                 float(min_cos), float(min_quality), ok.ctypes.data)
        return ok.astype(bool)
    deg = ptr[u_all + 1] - ptr[u_all]
    cand = np.repeat(np.arange(len(u_all)), deg)
    starts = np.repeat(ptr[u_all], deg)
    offs = np.arange(len(cand)) - np.repeat(np.cumsum(deg) - deg, deg)
    face = order[starts + offs] // 3
    fo = f[face]
    w = w_all[cand]
    keep = ~(fo == w[:, None]).any(1)  # faces on the edge disappear
    fo, cand, w = fo[keep], cand[keep], w[keep]
    fn = np.where(fo == u_all[cand][:, None], w[:, None], fo)
    n_old, a_old, q_old = (x[face[keep]] for x in faces_now)
    n_new, a_new, q_new = _geometry(v, fn)
    cosang = np.einsum("ij,ij->i", n_old, n_new) / np.maximum(a_old * a_new, 1e-300)
    bad = (cosang < min_cos) | (a_new <= 1e-12 * np.maximum(a_old, 1e-300)) | (q_new < np.minimum(min_quality, q_old))
    return np.bincount(cand[bad], minlength=len(u_all)) == 0


def simplify_mesh(vertices: np.ndarray, faces: np.ndarray, target_vertices: int, *, name: str = "<mesh>",
                  max_passes: int = 200, candidate_fraction: float = 0.4):
    """Topology-preserving quadric simplification by half-edge collapses.

    Each pass picks an independent set of cheap edges (no two within one ring of
    each other), checks each collapse ``u -> v`` for the link condition (keeps
    the surface a manifold of the same genus and boundary count), for face
    flips and for slivers, and applies the good ones at once. Kept vertices keep
    their original positions, so every simplified vertex is an input vertex.

    Args:
        vertices: ``(N, 3) float64``; faces: ``(F, 3) int64``, manifold.
        target_vertices: stop at or below this count (a warning if it cannot be reached).

    Returns:
        ``vertices (n, 3)``, ``faces (f, 3)``, ``kept (n,) int64`` input id of each
        output vertex, ``collapse (N,) int64`` output vertex each input vertex went into.
    """
    v = np.ascontiguousarray(vertices, np.float64)
    f = np.asarray(faces, np.int64).copy()
    n = len(v)
    parent = np.arange(n)
    alive = np.zeros(n, bool)
    alive[f.reshape(-1)] = True
    q = _quadrics(v, f)
    n_alive = int(alive.sum())
    for _pass in range(max_passes):
        if n_alive <= target_vertices:
            break
        logger.debug('pass %d: %d vertices, fraction %.2f', _pass, n_alive, candidate_fraction)
        u_all, w_all, adj = _collapse_directions(f, n)
        if u_all is None:  # tiny closed meshes: never go below a tetrahedron
            break
        order = _cheapest(v, q, u_all, w_all, candidate_fraction)
        sel_u, sel_w = _independent_collapses(v, f, order, u_all, w_all, adj, n, n_alive - target_vertices)
        if not sel_u:  # no candidate collapse is allowed: look at more of them
            if candidate_fraction >= 1.0:
                break
            candidate_fraction = min(1.0, 2 * candidate_fraction)
            continue
        # the selected collapses touch disjoint sets of faces, so they can be applied at once
        sel_u = np.asarray(sel_u)
        sel_w = np.asarray(sel_w)
        mapping = np.arange(n)
        mapping[sel_u] = sel_w
        nf = mapping[f]
        dead = (nf[:, 0] == nf[:, 1]) | (nf[:, 1] == nf[:, 2]) | (nf[:, 0] == nf[:, 2])
        f = nf[~dead]
        q[sel_w] += q[sel_u]
        parent[sel_u] = sel_w
        alive[sel_u] = False
        n_alive -= len(sel_u)
    if n_alive > target_vertices:
        logger.warning("%s: simplification stopped at %d vertices (target %d): no more collapses keep the topology", name, n_alive, target_vertices)
    return _compact(v, f, parent, alive)


def _collapse_directions(f: np.ndarray, n: int):
    """The half-edge collapses ``u -> w`` allowed on faces ``f``: the link condition holds, the
    opposite vertices keep degree 3, a boundary ``u`` only slides along a boundary edge.

    Returns ``(u (C,), w (C,), vertex adjacency (CSR indptr, indices))``, or ``(None, None, None)`` if
    none is allowed.
    """
    edges, face_edge, counts = unique_edges(f, n)
    ne = len(edges)
    bvert = np.zeros(n, bool)
    bvert[edges[counts == 1].reshape(-1)] = True
    adj, common = _edge_links(edges, n)
    deg = np.diff(adj[0])
    link_ok = common == counts
    # opposite vertices must keep degree >= 3 after losing one edge
    opp_ok = np.ones(ne, bool)
    fe = face_edge.reshape(-1)
    opp = f[:, [2, 0, 1]].reshape(-1)  # vertex opposite each side
    low = deg[opp] <= 3
    opp_ok[fe[low]] = False
    cand = link_ok & opp_ok
    u_all = np.concatenate([edges[:, 0], edges[:, 1]])
    w_all = np.concatenate([edges[:, 1], edges[:, 0]])
    e_all = np.concatenate([np.arange(ne), np.arange(ne)])
    allowed = cand[e_all] & (~bvert[u_all] | (counts[e_all] == 1))
    if not allowed.any():
        return None, None, None
    return u_all[allowed], w_all[allowed], adj


def _collapse_costs(v, q, u_all, w_all, native: bool = True) -> np.ndarray:
    """The quadric error of each collapse ``u -> w`` (``w``'s position under ``q[u] + q[w]``), plus
    a tiny edge-length term that prefers short edges on flat parts. ``native``: the same bits from
    ``_native.c`` where it is built (``v (n, 3)``, ``q (n, 4, 4)`` C-contiguous float64)."""
    if native and _NATIVE is not None:
        out = np.empty(len(u_all))
        u, w = np.ascontiguousarray(u_all, np.int64), np.ascontiguousarray(w_all, np.int64)
        _NATIVE.pgse_collapse_costs(v.ctypes.data, q.ctypes.data, u.ctypes.data, w.ctypes.data, len(u), out.ctypes.data)
        return out
    ph = np.concatenate([v[w_all], np.ones((len(w_all), 1))], 1)
    qs = q[u_all] + q[w_all]
    cost = np.einsum("ij,ijk,ik->i", ph, qs, ph)
    return cost + 1e-12 * np.sum((v[u_all] - v[w_all]) ** 2, 1)


def _edge_links(edges: np.ndarray, n: int, native: bool = True):
    """The vertex adjacency of ``edges (E, 2)`` (CSR ``(indptr, indices)``: each vertex's
    neighbours) and, per edge, the number of neighbours its two ends share: ``(adj, common (E,))``.
    ``native``: from ``_native.c`` where it is built (the same counts; each row's neighbours in
    edge order instead of sorted)."""
    ne = len(edges)
    if native and _NATIVE is not None:
        e = np.ascontiguousarray(edges, np.int64)
        indptr, indices, common = np.empty(n + 1, np.int64), np.empty(2 * ne, np.int64), np.empty(ne, np.int64)
        if _NATIVE.pgse_edge_links(e.ctypes.data, ne, n, indptr.ctypes.data, indices.ctypes.data, common.ctypes.data) != 0:
            raise MemoryError("the simplification's adjacency could not allocate its working memory")
        return (indptr, indices), common
    adj = sparse.coo_matrix((np.ones(2 * ne), (np.concatenate([edges[:, 0], edges[:, 1]]), np.concatenate([edges[:, 1], edges[:, 0]]))), shape=(n, n)).tocsr()
    common = np.asarray(adj[edges[:, 0]].multiply(adj[edges[:, 1]]).sum(1)).reshape(-1)
    return (adj.indptr, adj.indices), common


def _cheapest(v, q, u_all, w_all, candidate_fraction: float) -> np.ndarray:
    """Indices of the ``candidate_fraction`` cheapest collapses by quadric error, cheapest first."""
    cost = _collapse_costs(v, q, u_all, w_all)
    k = max(1, int(candidate_fraction * len(cost)))
    if k >= len(cost):
        return np.argsort(cost, kind="stable")
    # the k smallest, ties by index, as a stable sort of all would give (without sorting the rest)
    kth = np.partition(cost, k - 1)[k - 1]
    low = np.nonzero(cost <= kth)[0]
    return low[np.argsort(cost[low], kind="stable")][:k]


def _independent_collapses(v, f, order, u_all, w_all, adj, n: int, need: int, chunk: int = 4096):
    """Greedily, cheapest first (``order``), up to ``need`` allowed collapses (:func:`_collapse_ok`)
    no two of which lie within one ring.

    The checks run a chunk of candidates at a time and skip those an earlier pick already
    ruled out; a check does not depend on the other candidates, so the picks are those of
    checking every candidate first.
    """
    marked = np.zeros(n, bool)
    indptr, indices = (np.ascontiguousarray(x, np.int64) for x in adj)
    u_all, w_all = np.ascontiguousarray(u_all, np.int64), np.ascontiguousarray(w_all, np.int64)
    corners, faces_now = _corner_index(f, n), _geometry(v, f)
    sel_u, sel_w = np.empty(need, np.int64), np.empty(need, np.int64)
    have = 0
    for s in range(0, len(order), chunk):
        part = order[s:s + chunk]
        part = part[~(marked[u_all[part]] | marked[w_all[part]])]
        if len(part) == 0:
            continue
        part = np.ascontiguousarray(part[_collapse_ok(v, f, corners, faces_now, u_all[part], w_all[part])], np.int64)
        have = _pick(part, u_all, w_all, indptr, indices, marked, need, have, sel_u, sel_w)
        if have >= need:
            break
    return sel_u[:have].tolist(), sel_w[:have].tolist()


def _pick(part, u_all, w_all, indptr, indices, marked, need: int, have: int, sel_u, sel_w) -> int:
    """The greedy pick of one chunk: each candidate of ``part`` in turn whose ends are both
    unmarked is selected (into ``sel_u``, ``sel_w`` from ``have``), and its ends and their
    neighbours are marked, until ``need`` are selected; returns the new count. Natively in
    ``_native.c`` where it is built (the same picks)."""
    if _NATIVE is not None:
        return _NATIVE.pgse_pick_collapses(part.ctypes.data, len(part), u_all.ctypes.data, w_all.ctypes.data,
                                           indptr.ctypes.data, indices.ctypes.data, marked.ctypes.data, need, have,
                                           sel_u.ctypes.data, sel_w.ctypes.data)
    for i in part.tolist():
        if have >= need:
            break
        a, b = u_all[i], w_all[i]
        if marked[a] or marked[b]:
            continue
        sel_u[have], sel_w[have] = a, b
        have += 1
        marked[indices[indptr[a]:indptr[a + 1]]] = True
        marked[indices[indptr[b]:indptr[b + 1]]] = True
        marked[a] = marked[b] = True
    return have


def _compact(v, f, parent, alive):
    """Resolve collapse chains and renumber: ``(vertices, faces, kept, collapse)`` of :func:`simplify_mesh`."""
    n = len(v)
    root = parent.copy()
    while True:
        nxt = root[root]
        if np.array_equal(nxt, root):
            break
        root = nxt
    kept = np.nonzero(alive)[0]
    remap = -np.ones(n, np.int64)
    remap[kept] = np.arange(len(kept))
    collapse = remap[root]
    return v[kept], remap[f], kept, collapse
