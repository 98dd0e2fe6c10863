"""A scan's holes closed for its intrinsic geometry (geodesics and spectrum), not for its labels.

A scan's holes change what every intrinsic term of a match reads: geodesics go around them and
the Laplace-Beltrami spectrum gets a boundary, while a body template is closed. :func:`fill_holes`
closes each boundary loop shorter than ``max_perimeter * sqrt(area)`` by a fan around the loop's
centroid (one vertex per hole, appended after the mesh's own, faces oriented like those around
it). Longer loops are a scan's intended border and stay open. The matcher's option
``fill_holes`` computes the data's geodesics and spectrum on the filled mesh and reads them at the
mesh's own vertices only (:func:`pgse_torch.markers.prepare_data`); the labels, the markers and
the result are on the mesh's own vertices as before.
"""

from __future__ import annotations

import numpy as np

from .topology import face_areas

__all__ = ["HOLE_PERIMETER", "boundary_loops", "fill_holes"]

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


def fill_holes(vertices: np.ndarray, faces: np.ndarray,
               max_perimeter: float = HOLE_PERIMETER) -> tuple[np.ndarray, np.ndarray, int]:
    """``(vertices, faces, filled)``: the mesh with each boundary loop shorter than
    ``max_perimeter * sqrt(area)`` closed by a fan around its centroid. The mesh's own vertices
    and faces come first, unchanged; ``filled`` new vertices (one per hole) and their faces follow."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    limit = max_perimeter * np.sqrt(float(face_areas(vertices, faces).sum()))
    new_v, new_f = [vertices], [faces]
    n = len(vertices)
    for loop in boundary_loops(faces):
        ring = vertices[loop]
        if np.linalg.norm(ring - np.roll(ring, -1, axis=0), axis=1).sum() > limit:
            continue
        c = n + len(new_v) - 1
        new_v.append(ring.mean(axis=0, keepdims=True))
        a, b = loop, np.roll(loop, -1)  # the boundary edges a -> b; the fan's faces hold b -> a
        new_f.append(np.stack([b, a, np.full_like(a, c)], axis=1))
    return np.concatenate(new_v), np.concatenate(new_f), len(new_v) - 1
