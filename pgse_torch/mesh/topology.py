"""Topology of triangle meshes: edges, fans, manifoldness, areas, closedness and orientation.

Arrays in, arrays out: ``vertices (N, 3) float64``, ``faces (F, 3) int64``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from ..errors import MeshError
from . import _native

__all__ = ["Topology", "used_vertices", "unique_edges", "mesh_topology", "check_manifold", "face_areas", "vertex_areas",
           "nearly_closed", "orient_faces", "NEARLY_CLOSED"]


def used_vertices(faces: np.ndarray, n: int) -> np.ndarray:
    """``np.unique(faces)`` for face indices in ``[0, n)``: the sorted ids of the vertices the faces
    use, through a mask (the same array, without sorting every corner)."""
    mask = np.zeros(n, bool)
    mask[np.asarray(faces).reshape(-1)] = True
    return np.flatnonzero(mask)


def unique_edges(faces: np.ndarray, n: int):
    """Unique undirected edges of ``faces``.

    Returns ``edges (E, 2) int64`` sorted per row, ``face_edge (F, 3)`` the edge of
    each face side (side j joins corners j and j+1), ``counts (E,)`` faces per edge.
    """
    fast = _native.unique_edges(faces, n)
    if fast is not None:
        return fast
    sides = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    lo = sides.min(1)
    hi = sides.max(1)
    key = lo * n + hi
    uniq, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    edges = np.stack([uniq // n, uniq % n], axis=1)
    return edges, inv.reshape(-1, 3), counts


@dataclass
class Topology:
    """Counts describing a mesh's topology (see :func:`mesh_topology`)."""

    num_vertices: int
    num_faces: int
    num_edges: int
    boundary_edges: int
    nonmanifold_edges: np.ndarray  # (k, 2) int64
    bowtie_vertices: np.ndarray  # (k,) int64
    components: int
    euler: int

    @property
    def is_manifold(self) -> bool:
        return len(self.nonmanifold_edges) == 0 and len(self.bowtie_vertices) == 0


def _corner_components(faces: np.ndarray, n: int):
    """Group the face corners around each vertex into fans.

    Two corners of the same vertex are joined when their faces share a manifold
    edge that contains the vertex. Returns ``labels (3F,)`` the fan id of each
    corner (corner c = 3 f + j).
    """
    nf = len(faces)
    edges, face_edge, counts = unique_edges(faces, n)
    flat_edge = face_edge.reshape(-1)  # side index s = 3 f + j -> edge id
    order = np.argsort(flat_edge, kind="stable")
    sorted_e = flat_edge[order]
    # manifold interior edges: exactly two sides
    starts = np.searchsorted(sorted_e, np.arange(len(edges)))
    two = np.nonzero(counts == 2)[0]
    s1 = order[starts[two]]
    s2 = order[starts[two] + 1]
    f1, j1 = s1 // 3, s1 % 3
    f2, j2 = s2 // 3, s2 % 3
    rows, cols = [], []
    for a_end in (0, 1):
        # vertex at this end of side s1
        va = faces[f1, (j1 + a_end) % 3]
        # find the corner of f2 holding the same vertex
        c2 = np.where(faces[f2, j2] == va, 3 * f2 + j2, 3 * f2 + (j2 + 1) % 3)
        c1 = 3 * f1 + (j1 + a_end) % 3
        rows.append(c1)
        cols.append(c2)
    rows = np.concatenate(rows) if rows else np.zeros(0, np.int64)
    cols = np.concatenate(cols) if cols else np.zeros(0, np.int64)
    graph = sparse.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(3 * nf, 3 * nf))
    _, labels = csgraph.connected_components(graph, directed=False)
    return labels


def vertex_fans(corner_vertex: np.ndarray, labels: np.ndarray, return_inverse: bool = False):
    """The distinct ``(vertex, fan)`` pairs of the corners, sorted (vertex first), as
    ``np.unique(np.stack([corner_vertex, labels], 1), axis=0)`` gives them (with
    ``return_inverse``: and each corner's pair), through one integer key per corner (a
    one-dimensional unique is several times faster than unique rows)."""
    width = int(labels.max()) + 1 if len(labels) else 1
    key = corner_vertex.astype(np.int64) * width + labels
    if return_inverse:
        uniq, inv = np.unique(key, return_inverse=True)
        return np.stack([uniq // width, uniq % width], 1), inv.reshape(-1)
    uniq = np.unique(key)
    return np.stack([uniq // width, uniq % width], 1)


def _bowtie_fans(faces: np.ndarray, n: int):
    """Per corner, a fan id; plus the vertices whose corners form more than one fan."""
    labels = _corner_components(faces, n)
    pairs = vertex_fans(faces.reshape(-1), labels)
    fans_per_vertex = np.bincount(pairs[:, 0], minlength=n)
    return labels, np.nonzero(fans_per_vertex > 1)[0]


def mesh_topology(vertices: np.ndarray, faces: np.ndarray) -> Topology:
    """Edges, boundary, non-manifold edges and vertices, components, Euler characteristic."""
    n = len(vertices)
    edges, face_edge, counts = unique_edges(faces, n)
    nonmanifold = edges[counts > 2]
    if len(nonmanifold) == 0:
        _, bowties = _bowtie_fans(faces, n)
    else:
        bowties = np.zeros(0, np.int64)
    used = used_vertices(faces, n)
    graph = sparse.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    ncomp, labels = csgraph.connected_components(graph, directed=False)
    ncomp = len(np.unique(labels[used]))
    return Topology(
        num_vertices=len(used),
        num_faces=len(faces),
        num_edges=len(edges),
        boundary_edges=int(np.sum(counts == 1)),
        nonmanifold_edges=nonmanifold,
        bowtie_vertices=bowties,
        components=ncomp,
        euler=int(len(used) - len(edges) + len(faces)),
    )


def check_manifold(vertices: np.ndarray, faces: np.ndarray, name: str = "<mesh>") -> None:
    """Raise :class:`MeshError` unless the mesh is safe for native geodesic code.

    Safe means: finite coordinates, face indices in range, no repeated index in
    a face, no zero-area face, every edge in at most two faces, no bow-tie
    vertex. pygeodesic aborts the whole process on some of these.
    """
    n = len(vertices)
    if n == 0 or len(faces) == 0:
        raise MeshError(name, "mesh is empty")
    if not np.all(np.isfinite(vertices)):
        raise MeshError(name, "vertex coordinates are not all finite")
    if faces.min() < 0 or faces.max() >= n:
        raise MeshError(name, f"face indices must lie in [0, {n - 1}], got [{faces.min()}, {faces.max()}]")
    if np.any((faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])):
        raise MeshError(name, "a face repeats a vertex")
    area = face_areas(vertices, faces)
    scale = max(np.ptp(vertices, axis=0).max(), 1e-300)
    if np.any(area <= 1e-14 * scale * scale):
        raise MeshError(name, f"{int(np.sum(area <= 1e-14 * scale * scale))} zero-area face(s)")
    topo = mesh_topology(vertices, faces)
    if len(topo.nonmanifold_edges):
        e = topo.nonmanifold_edges[0]
        raise MeshError(name, f"{len(topo.nonmanifold_edges)} non-manifold edge(s), e.g. ({e[0]}, {e[1]}) is shared by more than two faces")
    if len(topo.bowtie_vertices):
        raise MeshError(name, f"{len(topo.bowtie_vertices)} non-manifold (bow-tie) vertex/vertices, e.g. {topo.bowtie_vertices[0]}")


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(F,) float64`` triangle areas."""
    a = vertices[faces[:, 1]] - vertices[faces[:, 0]]
    b = vertices[faces[:, 2]] - vertices[faces[:, 0]]
    return 0.5 * np.linalg.norm(np.cross(a, b), axis=1)


def vertex_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(N,) float64``: one third of the area of the adjacent triangles."""
    fa = face_areas(vertices, faces) / 3.0
    out = np.zeros(len(vertices))
    for j in range(3):
        np.add.at(out, faces[:, j], fa)
    return out


#: A surface counts as nearly closed when its boundary is short against its area:
#: (boundary length)^2 < NEARLY_CLOSED * area (a closed body with a few small holes, e.g. TOSCA's
#: ~0.02; three holes of 1% of a body's area already give ~0.5).
NEARLY_CLOSED = 0.05


def _closed_enough(vertices: np.ndarray, boundary: np.ndarray, area: float) -> bool:
    """The :data:`NEARLY_CLOSED` test for a surface of ``area`` whose boundary edges are ``boundary (B, 2)``."""
    length = float(np.linalg.norm(vertices[boundary[:, 0]] - vertices[boundary[:, 1]], axis=1).sum())
    return length * length < NEARLY_CLOSED * area


def nearly_closed(vertices: np.ndarray, faces: np.ndarray) -> bool:
    """Whether the whole surface is closed or nearly so (see :data:`NEARLY_CLOSED`)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    edges, _, counts = unique_edges(f, len(v))
    return _closed_enough(v, edges[counts == 1], float(face_areas(v, f).sum()))


def _consistent(faces: np.ndarray, n: int) -> bool:
    """True if every edge between two faces runs in opposite directions in them."""
    sides = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    key = np.sort(sides[:, 0] * n + sides[:, 1])  # no directed side twice (a sort, not a hash unique: faster)
    return not bool(np.any(key[1:] == key[:-1]))


def orient_faces(vertices: np.ndarray, faces: np.ndarray):
    """Make the winding consistent across each connected surface.

    Returns ``(faces, orientable, n_flipped)``. On a closed or nearly closed
    surface (small holes) the result is outward (positive signed volume);
    an open sheet keeps its given orientation. Non-orientable input is returned as is.
    """
    n = len(vertices)
    edges, face_edge, counts = unique_edges(faces, n)
    flip, comp, ncomp = _consistent_flips(faces, edges, face_edge, counts)
    out = faces.copy()
    out[flip] = out[flip][:, ::-1]
    # verify (side indices change when a face is reversed, so recompute them)
    if not _consistent(out, n):
        return faces, False, 0
    _make_outward(vertices, out, flip, comp, ncomp, edges[counts == 1])
    return out, True, int(flip.sum())


def _consistent_flips(faces: np.ndarray, edges, face_edge, counts):
    """Which faces to reverse so that every interior edge runs opposite ways in its two faces.

    A breadth-first walk over each component's face adjacency: a face is flipped relative to
    its parent when their shared edge runs the same way in both. Returns ``(flip (F,) bool,
    component of each face, number of components)``.
    """
    nf = len(faces)
    sides = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    flat = face_edge.reshape(-1)
    order = np.argsort(flat, kind="stable")
    starts = np.searchsorted(flat[order], np.arange(len(edges)))
    two = np.nonzero(counts == 2)[0]
    s1 = order[starts[two]]
    s2 = order[starts[two] + 1]
    same_dir = sides[s1, 0] == sides[s2, 0]
    f1, f2 = s1 // 3, s2 // 3
    adj = sparse.coo_matrix((np.ones(2 * len(f1)), (np.concatenate([f1, f2]), np.concatenate([f2, f1]))), shape=(nf, nf)).tocsr()
    pair_key = np.concatenate([np.minimum(f1, f2) * nf + np.maximum(f1, f2)])
    korder = np.argsort(pair_key)
    pair_key = pair_key[korder]
    pair_same = same_dir[korder]
    ncomp, comp = csgraph.connected_components(adj, directed=False)
    flip = np.zeros(nf, bool)
    for c in range(ncomp):
        root = int(np.argmax(comp == c))
        order_bfs, pred = csgraph.breadth_first_order(adj, root, directed=False, return_predecessors=True)
        if len(order_bfs) < 2:
            continue
        child = order_bfs[1:]
        par = pred[child]
        key = np.minimum(par, child) * nf + np.maximum(par, child)
        parity = pair_same[np.searchsorted(pair_key, key)]
        pos = np.empty(nf, np.int64)
        pos[order_bfs] = np.arange(len(order_bfs))
        # flip[child] = flip[parent] ^ parity, in BFS order (parents come first)
        fl = [False] * len(order_bfs)
        ppos = pos[par].tolist()
        for i, (pp, pr) in enumerate(zip(ppos, parity.tolist())):
            fl[i + 1] = fl[pp] ^ pr
        flip[order_bfs] = fl
    return flip, comp, ncomp


def _make_outward(vertices, out, flip, comp, ncomp, boundary) -> None:
    """Reverse (in place, in ``out`` and ``flip``) each nearly closed component of negative volume.

    An open sheet keeps the orientation it was given: outward means nothing there.
    """
    for c in range(ncomp):
        sel = comp == c
        fv = vertices[out[sel]]
        area = 0.5 * np.linalg.norm(np.cross(fv[:, 1] - fv[:, 0], fv[:, 2] - fv[:, 0]), axis=1).sum()
        cverts = used_vertices(out[sel], len(vertices))
        cb = boundary[np.isin(boundary[:, 0], cverts)]
        if not _closed_enough(vertices, cb, area):
            continue
        fv = fv - fv.reshape(-1, 3).mean(0)
        vol = np.einsum("ij,ij->i", fv[:, 0], np.cross(fv[:, 1], fv[:, 2])).sum()
        if vol < 0:
            out[sel] = out[sel][:, ::-1]
            flip[sel] = ~flip[sel]
