"""Probe for issue 21: is ``n . (grad f_i x grad f_j)`` of two WKS channels an orientation-aware
descriptor (the same at corresponding points, opposite at mirror-image points)?

    python scripts/probe_signed_wks.py [SMOOTH]     # SMOOTH: heat time of an implicit smoothing step (0: none)

SCAPE meshes share vertex ids, so at the 36 feature points the pseudo-scalar of mesh A is compared
with mesh B's at the same point (the truth) and at its left/right partner (the mirror), for 5 channel
pairs, on 6 meshes simplified to 2,000 vertices (15 pairs); points on the symmetry plane are left
out. Prints the fraction of (point, channel pair) signs that agree. Measured 2026-12-16
(docs/notes.md): truth 0.634, mirror 0.408 unsmoothed; smoothing did not help.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from benchmarks import DATA
from scipy.sparse.linalg import splu

from pgse_torch import load_mesh
from pgse_torch.descriptors import cotangent_laplacian, wave_kernel_signature
from pgse_torch.handedness.score import vertex_normals
from pgse_torch.mesh import prepare_mesh
from pgse_torch.metrics import read_sym_info

ROOT = Path(__file__).resolve().parents[1]

SCAPE = DATA / "scape"
CHANNELS = [(0, 16), (4, 24), (8, 31), (2, 12), (10, 20)]
MESHES = ["mesh000", "mesh010", "mesh020", "mesh037", "mesh050", "mesh064"]


def vertex_gradients(v: np.ndarray, f: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``(N, 3, C)`` area-weighted vertex averages of the per-face gradients of the columns of ``F (N, C)``."""
    edges = (v[f[:, 2]] - v[f[:, 1]], v[f[:, 0]] - v[f[:, 2]], v[f[:, 1]] - v[f[:, 0]])
    normal = np.cross(edges[2], -edges[1])
    double_area = np.linalg.norm(normal, axis=1)
    unit = normal / double_area[:, None]
    g = np.zeros((len(f), 3, F.shape[1]))
    for corner, e in enumerate(edges):
        g += np.cross(unit, e)[:, :, None] * F[f[:, corner]][:, None, :]
    g /= double_area[:, None, None]
    out = np.zeros((len(v), 3, F.shape[1]))
    weight = np.zeros(len(v))
    for corner in range(3):
        np.add.at(out, f[:, corner], g * double_area[:, None, None])
        np.add.at(weight, f[:, corner], double_area)
    return out / weight[:, None, None]


def pseudo_scalar_fields(v: np.ndarray, f: np.ndarray, W: np.ndarray, smooth: float = 0.0) -> np.ndarray:
    """``(N, len(CHANNELS))``: for each channel pair (i, j) of ``W (N, E)``, the sine of the angle from
    grad W_i to grad W_j about the outward normal (flips sign under a mirror)."""
    G = vertex_gradients(v, f, W)
    n = vertex_normals(v, f)
    G = G - np.einsum("nd,ndc->nc", n, G)[:, None, :] * n[:, :, None]  # tangential part
    solve = None
    if smooth > 0:
        lap, mass = cotangent_laplacian(v, f)
        mass = mass / mass.diagonal().sum()
        solve = splu((mass + smooth * lap).tocsc())
    out = []
    for i, j in CHANNELS:
        s = np.einsum("nd,nd->n", n, np.cross(G[:, :, i], G[:, :, j]))
        s /= np.linalg.norm(G[:, :, i], axis=1) * np.linalg.norm(G[:, :, j], axis=1) + 1e-12
        out.append(solve.solve(mass @ s) if solve is not None else s)
    return np.stack(out, 1)


def pseudo_scalars(mesh, smooth: float):
    """:func:`pseudo_scalar_fields` on ``mesh`` simplified to 2,000 vertices, and the prepared mesh."""
    p = prepare_mesh(mesh, 2000)
    W = wave_kernel_signature(p.vertices, p.faces).astype(np.float64)
    return pseudo_scalar_fields(p.vertices, p.faces, W, smooth), p


def main() -> int:
    if not SCAPE.is_dir():
        print(f"{SCAPE} not found: this probe needs ../shared")
        return 1
    smooth = float(sys.argv[1]) if len(sys.argv) > 1 else 0.0
    pid = np.loadtxt(SCAPE / "corrs" / "1.pid", ndmin=2)[:, 0].astype(int)
    pairs, _ = read_sym_info(SCAPE / "corrs" / "1.sym.info")
    partner = np.arange(len(pid))
    for a, b in pairs:
        partner[a], partner[b] = b, a
    off_plane = partner != np.arange(len(pid))
    at_points = {}
    for name in MESHES:
        s, p = pseudo_scalars(load_mesh(SCAPE / f"{name}.off"), smooth)
        at_points[name] = s[p.to_working[pid]]
    truth, mirror = [], []
    for a in MESHES:
        for b in MESHES:
            if a >= b:
                continue
            sa, sb = at_points[a], at_points[b]
            t = (np.sign(sa) == np.sign(sb))[off_plane].mean()
            m = (np.sign(sa) == np.sign(sb[partner]))[off_plane].mean()
            truth.append(t)
            mirror.append(m)
            print(f"{a} {b}: sign agreement truth {t:.2f}, mirror {m:.2f}")
    print(f"mean sign agreement: truth {np.mean(truth):.3f}, mirror {np.mean(mirror):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
