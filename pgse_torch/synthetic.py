"""Synthetic shapes with known correspondences (the demo and the tests build meshes here).

The main example is a flat "hand": a palm with three fingers of different
lengths and a thumb, with no symmetry, triangulated on a grid of any spacing.
:func:`bend` curls the fingers and the thumb by rolling the sheet around
cylinders, an exact isometry (geodesic distances are preserved), so a pose
change with known ground truth: two meshes correspond where their flat
(rest-pose) coordinates agree.
"""

from __future__ import annotations

import numpy as np

from .mesh import Mesh

__all__ = ["hand", "bend", "ground_truth", "mirror", "HAND_RECTS", "SYMMETRIC_HAND_RECTS"]

#: the hand as a union of axis-aligned rectangles (x0, x1, y0, y1) in the flat rest pose
HAND_RECTS = (
    (0.0, 2.0, 0.0, 1.4),  # palm
    (0.0, 0.4, 1.4, 3.0),  # finger 1
    (0.8, 1.2, 1.4, 3.4),  # finger 2 (longest)
    (1.6, 2.0, 1.4, 2.6),  # finger 3 (shortest)
    (2.0, 3.0, 0.2, 0.6),  # thumb
)

#: a left/right symmetric "hand" (about x = 1.5): the case where geodesics alone cannot tell
#: the true correspondence from its mirror image (bend it with ``thumb_radius=None``)
SYMMETRIC_HAND_RECTS = (
    (0.0, 3.0, 0.0, 1.4),  # palm
    (0.0, 0.4, 1.4, 2.6),  # outer finger
    (1.3, 1.7, 1.4, 3.4),  # middle finger (longest)
    (2.6, 3.0, 1.4, 2.6),  # outer finger
)


def hand(spacing: float = 0.1, jitter: float = 0.0, seed: int = 0, name: str | None = None,
         rects=HAND_RECTS) -> tuple[Mesh, np.ndarray]:
    """The flat hand triangulated on a grid of ``spacing``.

    Args:
        spacing: grid step; about 5.9 / spacing**2 vertices (0.1 -> ~650, 0.05 -> ~2,500).
        jitter: random in-plane displacement of interior vertices, as a fraction of ``spacing``
            (gives an irregular triangulation that differs from any other).
        seed: jitter seed.
        rects: the outline as rectangles (x0, x1, y0, y1); :data:`SYMMETRIC_HAND_RECTS` gives a
            mirror-symmetric shape (its grid triangulation is symmetric too).

    Returns:
        ``mesh`` (z = 0 everywhere) and ``rest (N, 2) float64`` its flat coordinates.
    """
    x0 = min(r[0] for r in rects)
    x1 = max(r[1] for r in rects)
    y0 = min(r[2] for r in rects)
    y1 = max(r[3] for r in rects)
    nx = int(round((x1 - x0) / spacing))
    ny = int(round((y1 - y0) / spacing))
    xs = np.linspace(x0, x1, nx + 1)
    ys = np.linspace(y0, y1, ny + 1)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel()], 1)
    vid = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    faces = []
    for i in range(nx):
        for j in range(ny):
            cx, cy = 0.5 * (xs[i] + xs[i + 1]), 0.5 * (ys[j] + ys[j + 1])
            if not any(r[0] <= cx <= r[1] and r[2] <= cy <= r[3] for r in rects):
                continue
            a, b, c, d = vid[i, j], vid[i + 1, j], vid[i + 1, j + 1], vid[i, j + 1]
            if (i + j) % 2 == 0:
                faces += [(a, b, c), (a, c, d)]
            else:
                faces += [(a, b, d), (b, c, d)]
    faces = np.asarray(faces, np.int64)
    used = np.unique(faces)
    remap = -np.ones(len(pts), np.int64)
    remap[used] = np.arange(len(used))
    faces = remap[faces]
    rest = pts[used].copy()
    if jitter > 0:
        rng = np.random.default_rng(seed)
        # only interior vertices move, so the outline stays the same
        e = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        _, counts = np.unique(e, axis=0, return_counts=True)
        ue = np.unique(e, axis=0)
        boundary = np.zeros(len(rest), bool)
        boundary[ue[counts == 1].ravel()] = True
        delta = rng.uniform(-jitter, jitter, size=rest.shape) * spacing
        rest[~boundary] += delta[~boundary]
    verts = np.concatenate([rest, np.zeros((len(rest), 1))], 1)
    return Mesh(verts, faces, name or f"hand(spacing={spacing})"), rest


def _roll(t, start, radius):
    """Arc-length parametrized roll: t <= start stays flat, beyond it winds on a circle."""
    s = np.maximum(t - start, 0.0)
    ang = s / radius
    along = np.where(t > start, start + radius * np.sin(ang), t)
    up = np.where(t > start, radius * (1 - np.cos(ang)), 0.0)
    return along, up


def bend(mesh: Mesh, rest: np.ndarray, finger_radius: float = 0.7, thumb_radius: float | None = 0.5,
         name: str | None = None) -> Mesh:
    """Curl the fingers (y > 1.4) and the thumb (x > 2.0) of a hand: an exact isometry.

    The fingers roll up around an axis parallel to x, the thumb around an
    axis parallel to y; the two regions are disjoint, so the map is isometric.
    ``thumb_radius=None`` rolls the fingers only (for the symmetric hand).
    """
    x, y = rest[:, 0], rest[:, 1]
    v = np.zeros((len(rest), 3))
    yy, zf = _roll(y, 1.4, finger_radius)
    if thumb_radius is None:
        xx, zt = x.copy(), np.zeros_like(x)
    else:
        xx, zt = _roll(x, 2.0, thumb_radius)
    v[:, 0] = xx
    v[:, 1] = yy
    v[:, 2] = zf - zt
    return Mesh(v, mesh.faces.copy(), name or f"{mesh.name}-bent")


def mirror(mesh: Mesh, name: str | None = None) -> Mesh:
    """The mirror image of an oriented surface: x negated and the winding reversed (so the
    normals are the mirrored normals). Same intrinsic geometry, opposite handedness."""
    return Mesh(mesh.vertices * np.array([-1.0, 1.0, 1.0]), mesh.faces[:, ::-1].copy(), name or f"{mesh.name}-mirrored")


def ground_truth(rest_data: np.ndarray, rest_model: np.ndarray) -> np.ndarray:
    """``(N_Z,) int64``: the model vertex nearest (in rest coordinates) to each data vertex."""
    from scipy.spatial import cKDTree

    return cKDTree(rest_model).query(rest_data)[1].astype(np.int64)
