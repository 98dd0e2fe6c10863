"""A scan's holes closed for its intrinsic geometry (geodesics and spectrum), not for its labels.

A scan's holes change what every intrinsic term of a match reads: geodesics go around them and
the Laplace-Beltrami spectrum gets a boundary, while a body template is closed. :func:`fill_holes`
closes each boundary loop shorter than ``max_perimeter * sqrt(area)``, its new vertices appended
after the mesh's own and its faces oriented like those around it. Longer loops are a scan's
intended border and stay open. Two ways (``method``):

* ``"fan"``: a fan around the loop's centroid (one vertex per hole): a flat cap of long triangles.
* ``"faired"``: the patch of Liepa's hole filling (*Filling holes in meshes*, SGP 2003): rings of
  vertices at about the loop's edge length, so the patch is as finely sampled as the mesh around
  it, placed where the bi-Laplacian (umbrella operator) vanishes with the mesh's own vertices
  held: a smooth cap that continues the surface's slope across the rim rather than a flat one.
  The spectrum's eigenfunctions at the sizes ZoomOut reads (wavelengths of a few edge lengths)
  then see a surface rather than a single vertex where a hole was. Where a patch comes out with a
  degenerate face (a rim twisted so that the patch folds), the mesh's holes are closed by fans.

The matcher's option ``fill_holes`` computes the data's geodesics and spectrum on the filled mesh and reads them at the
mesh's own vertices only (:func:`pgse_torch.markers.prepare_data`); the labels, the markers and
the result are on the mesh's own vertices as before.
"""

from __future__ import annotations

import numpy as np

from .topology import face_areas, unique_edges

__all__ = ["HOLE_PERIMETER", "FILL_METHODS", "boundary_loops", "fill_holes"]

#: the ways :func:`fill_holes` closes a hole
FILL_METHODS = ("fan", "faired")

#: a boundary loop up to this times sqrt(surface area) long is a hole; longer ones are a border
HOLE_PERIMETER = 1.0


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """The boundary loops of a triangle mesh, each ``(m,) int64``: its vertices in the order of
    the directed boundary edges (an edge ``a -> b`` of a face whose reverse ``b -> a`` is in no
    face). A vertex on two loops (a bow-tie on the boundary) is followed once; meshes from
    :func:`~pgse_torch.mesh.prepare_mesh` have none."""
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) == 0:
        return []
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    n = int(faces.max()) + 1
    boundary = e[~np.isin(e[:, 0] * n + e[:, 1], e[:, 1] * n + e[:, 0])]
    nxt = dict(zip(boundary[:, 0].tolist(), boundary[:, 1].tolist()))
    loops, seen = [], set()
    for start in nxt:  # in the order the faces list their boundary edges: deterministic
        if start in seen:
            continue
        loop, v = [], start
        while v not in seen and v in nxt:
            seen.add(v)
            loop.append(v)
            v = nxt[v]
        if v == start and len(loop) >= 3:
            loops.append(np.array(loop, dtype=np.int64))
    return loops


def fill_holes(vertices: np.ndarray, faces: np.ndarray, max_perimeter: float = HOLE_PERIMETER,
               method: str = "fan") -> tuple[np.ndarray, np.ndarray, int]:
    """``(vertices, faces, filled)``: the mesh with each boundary loop shorter than
    ``max_perimeter * sqrt(area)`` closed (``method``: module docstring). The mesh's own vertices
    and faces come first, unchanged; ``filled`` new vertices (``"fan"``: one per hole) and their
    faces follow."""
    if method not in FILL_METHODS:
        raise ValueError(f"fill method must be one of {FILL_METHODS}, got {method!r}")
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    limit = max_perimeter * np.sqrt(float(face_areas(vertices, faces).sum()))
    new_v, new_f = [vertices], [faces]
    n = len(vertices)
    for loop in boundary_loops(faces):
        ring = vertices[loop]
        edges = np.linalg.norm(ring - np.roll(ring, -1, axis=0), axis=1)
        if edges.sum() > limit:
            continue
        first = n + sum(len(x) for x in new_v[1:])
        points, patch = (_fan if method == "fan" else _rings)(loop, ring, edges, first)
        new_v.append(points)
        new_f.append(patch)
    out_v, out_f = np.concatenate(new_v), np.concatenate(new_f)
    filled = len(out_v) - n
    if method == "faired" and filled:
        out_v = _faired(out_v, out_f, n)
        patch = face_areas(out_v, out_f[len(faces):])
        typical = float(np.mean(face_areas(vertices, faces))) if len(faces) else 0.0
        if not (np.all(np.isfinite(out_v)) and patch.min() > 1e-6 * typical):
            # a patch folded onto itself (a twisted rim): degenerate faces would break the
            # geodesics; the fan closes every hole without them
            return fill_holes(vertices, faces, max_perimeter, method="fan")
    return out_v, out_f, filled


def _fan(loop: np.ndarray, ring: np.ndarray, edges: np.ndarray, first: int) -> tuple[np.ndarray, np.ndarray]:
    """A fan around the loop's centroid: its vertex (numbered ``first``) and faces."""
    a, b = loop, np.roll(loop, -1)  # the boundary edges a -> b; the fan's faces hold b -> a
    return ring.mean(axis=0, keepdims=True), np.stack([b, a, np.full_like(a, first)], axis=1)


def _rings(loop: np.ndarray, ring: np.ndarray, edges: np.ndarray, first: int) -> tuple[np.ndarray, np.ndarray]:
    """Concentric rings inside the loop, about one boundary edge length apart, each with as many
    vertices as its share of the loop's length, zipped to their neighbours, and the centroid last:
    the new vertices (numbered from ``first``; placed on the way from the loop to its centroid,
    for :func:`_faired` to move) and the faces (oriented as the fan's)."""
    c = ring.mean(axis=0)
    m = len(loop)
    radius = float(np.linalg.norm(ring - c, axis=1).mean())
    count = max(0, int(round(radius / max(float(edges.mean()), 1e-300))) - 1)  # interior rings
    arc = np.concatenate([[0.0], np.cumsum(edges)]) / max(float(edges.sum()), 1e-300)  # (m + 1,)
    closed = np.concatenate([ring, ring[:1]])
    outer, t_outer = loop, arc[:-1]
    points, faces = [], []
    nxt = first
    for j in range(1, count + 1):
        s = 1.0 - j / (count + 1)
        k = max(3, int(round(m * s)))
        t = np.arange(k) / k
        on_loop = np.column_stack([np.interp(t, arc, closed[:, d]) for d in range(3)])
        inner = np.arange(nxt, nxt + k)
        nxt += k
        faces.append(_zip(outer, t_outer, inner, t))
        points.append(c + s * (on_loop - c))
        outer, t_outer = inner, t
    points.append(c[None, :])
    a, b = outer, np.roll(outer, -1)
    faces.append(np.stack([b, a, np.full_like(a, nxt)], axis=1))
    return np.concatenate(points), np.concatenate(faces)


def _zip(outer: np.ndarray, t_outer: np.ndarray, inner: np.ndarray, t_inner: np.ndarray) -> np.ndarray:
    """Faces of the strip between two closed polylines that run the same way (their vertices at
    parameters ``t`` in [0, 1)): the parameters merged, each step advancing the outer or the inner
    side by one vertex, oriented as the fan's faces (``(outer b, outer a, inner)`` for an outer
    edge ``a -> b``, ``(inner a, inner b, outer)`` for an inner one)."""
    no, ni = len(outer), len(inner)
    to, ti = np.append(t_outer, 1.0), np.append(t_inner, 1.0)
    i = j = 0
    faces = []
    while i < no or j < ni:
        if j >= ni or (i < no and to[i + 1] <= ti[j + 1]):
            faces.append((outer[(i + 1) % no], outer[i], inner[j % ni]))
            i += 1
        else:
            faces.append((inner[j], inner[(j + 1) % ni], outer[i % no]))
            j += 1
    return np.array(faces, dtype=np.int64)


def _faired(vertices: np.ndarray, faces: np.ndarray, n: int) -> np.ndarray:
    """``vertices`` with the new ones (from ``n`` on) moved where the bi-Laplacian of the uniform
    (umbrella) Laplacian vanishes, the mesh's own vertices held."""
    from scipy import sparse
    from scipy.sparse.linalg import spsolve

    total = len(vertices)
    e, _, _ = unique_edges(faces, total)
    A = sparse.coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                          shape=(total, total)).tocsr()
    deg = np.asarray(A.sum(axis=1)).ravel()
    L = sparse.identity(total, format="csr") - sparse.diags(1.0 / np.maximum(deg, 1)) @ A
    M = (L @ L).tocsr()
    free = np.arange(n, total)
    rows = M[free]
    lhs = rows[:, free].tocsc()
    rhs = -(rows[:, :n] @ vertices[:n])
    out = vertices.copy()
    out[n:] = np.column_stack([spsolve(lhs, rhs[:, d]) for d in range(3)])
    return out
