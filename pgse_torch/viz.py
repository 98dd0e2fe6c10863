"""Pictures of a correspondence: corresponding regions in the same colour (the paper's Figures 1 and 4).

The model's vertices are coloured by position (a smooth colour field); each data
vertex takes the colour of its dense label, so matching regions look alike.
:func:`render_pair` draws both meshes side by side from a few viewpoints with a
small numpy z-buffer rasterizer (headless: no display, no GPU, no extra
dependency) and writes a PNG; :func:`export_colored` writes coloured PLY files
for any mesh viewer.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

__all__ = ["model_colors", "data_colors", "render_pair", "export_colored", "write_png"]


def model_colors(vertices: np.ndarray) -> np.ndarray:
    """``(N, 3) uint8``: a smooth colour field over the model (normalized principal coordinates)."""
    v = np.asarray(vertices, float) - np.mean(vertices, axis=0)
    _, _, vt = np.linalg.svd(v, full_matrices=False)
    p = v @ vt.T
    p = (p - p.min(0)) / np.maximum(np.ptp(p, axis=0), 1e-12)
    rgb = np.stack([p[:, 0], 0.5 * (p[:, 1] + 1 - p[:, 0]), 1 - p[:, 2] * 0.8], 1)
    return (255 * np.clip(rgb, 0, 1)).astype(np.uint8)


def data_colors(model_rgb: np.ndarray, dense: np.ndarray) -> np.ndarray:
    """``(N_Z, 3) uint8``: each data vertex gets its label's colour."""
    return model_rgb[np.asarray(dense, np.int64)]


def write_png(path, image: np.ndarray) -> None:
    """Write an ``(H, W, 3) uint8`` image as PNG (zlib only)."""
    h, w, _ = image.shape
    raw = b"".join(b"\x00" + image[y].astype(np.uint8).tobytes() for y in range(h))

    def chunk(tag, data):
        c = struct.pack(">I", len(data)) + tag + data
        return c + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    Path(path).write_bytes(png)


def _rotation(azimuth_deg: float, elevation_deg: float = 15.0) -> np.ndarray:
    a, e = np.radians(azimuth_deg), np.radians(elevation_deg)
    ry = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    rx = np.array([[1, 0, 0], [0, np.cos(e), -np.sin(e)], [0, np.sin(e), np.cos(e)]])
    return rx @ ry


def _up_frame(up: int) -> np.ndarray:
    """A rotation (det +1, so the picture is never mirrored) taking coordinate axis ``up`` to vertical."""
    return {0: np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], float), 1: np.eye(3),
            2: np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]], float)}[int(up)]


def _render(vertices, faces, colors, rot, size, points=None, up: int = 1):
    """Rasterize one mesh (orthographic, Lambert shading, z-buffer) into a ``(size, size, 3)`` image."""
    v = (np.asarray(vertices, float) - np.mean(vertices, axis=0)) @ (rot @ _up_frame(up)).T
    v -= 0.5 * (v.min(0) + v.max(0))
    scale = 0.92 * size / max(np.ptp(v[:, 0]), np.ptp(v[:, 1]), 1e-12)
    xy = v[:, :2] * scale
    xy[:, 0] += size / 2
    xy[:, 1] = size / 2 - xy[:, 1]
    z = v[:, 2]
    img = np.full((size, size, 3), 255.0)
    zbuf = np.full((size, size), -np.inf)
    f = np.asarray(faces, np.int64)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    shade = 0.35 + 0.65 * np.abs(n[:, 2])  # two-sided light from the viewer
    fcol = colors[f].mean(1) * shade[:, None]
    for t in range(len(f)):
        p = xy[f[t]]
        x0, y0 = np.floor(p.min(0)).astype(int)
        x1, y1 = np.ceil(p.max(0)).astype(int)
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, size - 1), min(y1, size - 1)
        if x1 < x0 or y1 < y0:
            continue
        gx, gy = np.meshgrid(np.arange(x0, x1 + 1) + 0.5, np.arange(y0, y1 + 1) + 0.5)
        d = (p[1, 1] - p[2, 1]) * (p[0, 0] - p[2, 0]) + (p[2, 0] - p[1, 0]) * (p[0, 1] - p[2, 1])
        if abs(d) < 1e-12:
            continue
        w0 = ((p[1, 1] - p[2, 1]) * (gx - p[2, 0]) + (p[2, 0] - p[1, 0]) * (gy - p[2, 1])) / d
        w1 = ((p[2, 1] - p[0, 1]) * (gx - p[2, 0]) + (p[0, 0] - p[2, 0]) * (gy - p[2, 1])) / d
        w2 = 1 - w0 - w1
        inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
        if not inside.any():
            continue
        zz = w0 * z[f[t, 0]] + w1 * z[f[t, 1]] + w2 * z[f[t, 2]]
        sub = zbuf[y0:y1 + 1, x0:x1 + 1]
        upd = inside & (zz > sub)
        sub[upd] = zz[upd]
        img[y0:y1 + 1, x0:x1 + 1][upd] = fcol[t]
    if points is not None:
        for i in np.asarray(points, np.int64):
            cx, cy = int(xy[i, 0]), int(xy[i, 1])
            if 0 <= cx < size and 0 <= cy < size and z[i] >= zbuf[cy, cx] - 0.02 * np.ptp(z):
                img[max(cy - 2, 0):cy + 3, max(cx - 2, 0):cx + 3] = 0
    return img.astype(np.uint8)


def render_pair(path, model_vertices, model_faces, data_vertices, data_faces, dense, model_markers=None,
                data_markers=None, views=(0.0, 90.0, 180.0), size: int = 320) -> np.ndarray:
    """Model (top row) and data (bottom row) from several azimuths, regions coloured alike; writes a PNG.

    Both are drawn with the model's longest coordinate axis vertical.

    Args:
        dense: ``(N_Z,) int64`` model vertex of every data vertex (``MatchResult.dense``).
        model_markers, data_markers: ``(K,)`` vertex ids drawn as dots (optional).

    Returns the ``(2 * size, len(views) * size, 3) uint8`` image.
    """
    mc = model_colors(model_vertices).astype(float)
    dc = data_colors(mc, dense)
    up = int(np.argmax(np.ptp(np.asarray(model_vertices, float), axis=0)))  # the model's longest axis, for both
    rows = []
    for verts, faces, col, pts in ((model_vertices, model_faces, mc, model_markers), (data_vertices, data_faces, dc, data_markers)):
        rows.append(np.concatenate([_render(verts, faces, col, _rotation(a), size, pts, up) for a in views], axis=1))
    img = np.concatenate(rows, axis=0)
    write_png(path, img)
    return img


def export_colored(out_dir, name: str, model_vertices, model_faces, data_vertices, data_faces, dense) -> tuple[Path, Path]:
    """Write ``{name}_model.ply`` and ``{name}_data.ply`` with per-vertex colours (corresponding regions alike)."""
    import trimesh

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    mc = model_colors(model_vertices)
    dc = data_colors(mc, dense)
    pm, pd = out / f"{name}_model.ply", out / f"{name}_data.ply"
    trimesh.Trimesh(model_vertices, model_faces, vertex_colors=mc, process=False).export(pm)
    trimesh.Trimesh(data_vertices, data_faces, vertex_colors=dc, process=False).export(pd)
    return pm, pd
