"""Probe for issue 22: how much does a ZoomOut refinement (Melzi et al. 2019) of PGSE's dense map
gain at the protocol's feature points, and what does it cost?

    python scripts/probe_zoomout.py --dataset scape --every 7 --out results/probe_zoomout_scape.json

For each E2 pair (every ``--every``-th, 2,000 working vertices, default settings): PGSE's dense map
on the working meshes, then ZoomOut from it for each ``--schedules`` entry (``k0:k1:step``: the
functional map grown from ``k0`` to ``k1`` Laplace-Beltrami eigenfunctions), each refined map
evaluated like the protocol (feature points, flip allowed and not, mirrored). The eigenpairs are
the WKS's (100 per working mesh), recomputed here. Needs ../shared. A probe: nothing here is
part of the product.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from benchmarks import SHARED, corrs, machine, protocol_pairs, truth_markers

from pgse_torch import PGSEMatcher, load_mesh, prepare_mesh
from pgse_torch.dense import solution_labels
from pgse_torch.descriptors import laplacian_eigenpairs
from pgse_torch.geodesics import GeodesicSolver
from pgse_torch.mesh import face_areas, vertex_areas
from pgse_torch.metrics import geodesic_errors

ROOT = Path(__file__).resolve().parents[1]


def spectrum(vertices, faces, k=100):
    """Eigenpairs of the mesh scaled to unit area, and its (unit-area) vertex masses."""
    v = np.asarray(vertices, np.float64)
    total = float(vertex_areas(v, faces).sum())
    v = (v - v.mean(0)) / np.sqrt(total)
    lam, phi = laplacian_eigenpairs(v, faces, k)
    return torch.from_numpy(phi), torch.from_numpy(vertex_areas(v, faces))


def nearest(points: torch.Tensor, queries: torch.Tensor, chunk: int = 4096) -> torch.Tensor:
    out = torch.empty(len(queries), dtype=torch.int64)
    for s in range(0, len(queries), chunk):
        out[s:s + chunk] = torch.cdist(queries[s:s + chunk], points).argmin(1)
    return out


def zoomout(phi_z, mass_z, phi_x, labels, k0, k1, step):
    """ZoomOut from the point map ``labels`` (data working vertex -> model working vertex)."""
    T = labels.clone()
    for k in range(k0, k1 + 1, step):
        pz, px = phi_z[:, :k], phi_x[:, :k]
        C = pz.T @ (mass_z[:, None] * px[T])  # (k, k): functions on X -> on Z
        T = nearest(px.float(), (pz @ C).float())
    return T


def refine_markers(G, dz, v, tau=0.15, radius=0.06, iters=10):
    """Each marker moved, within ``radius`` of where LBP put it, to the model vertex whose geodesic
    distances to the other markers' vertices fit the data's best (weights toward near markers, width
    ``tau``); all markers at once, ``iters`` times."""
    D = torch.from_numpy(np.asarray(dz)).to(G.dtype)
    W = torch.exp(-D ** 2 / (2 * tau * tau))
    W.fill_diagonal_(0.0)
    W = W / W.sum(1, keepdim=True)
    allowed = G[v] <= radius  # (K, N_X)
    cur = v.clone()
    for _ in range(iters):
        Gv = G[:, cur]  # (N_X, K)
        cost = W @ (Gv * Gv).T - 2 * (W * D) @ Gv.T  # (K, N_X), up to a constant per marker
        cost = torch.where(allowed, cost, torch.full_like(cost, float("inf")))
        nxt = cost.argmin(1)
        if torch.equal(nxt, cur):
            break
        cur = nxt
    return cur


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", default="scape", choices=["scape", "tosca", "e4"])
    ap.add_argument("--every", type=int, default=7)
    ap.add_argument("--offset", type=int, default=0)
    ap.add_argument("--schedules", default="10:60:5,20:100:5,30:100:2")
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    ap.add_argument("--marker-refine", default="", help="tau:radius,... of the marker refinement")
    ap.add_argument("--oracle", action="store_true", help="also the dense map from the true markers (SCAPE)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    pairs, src_set, tgt_set = protocol_pairs(args.dataset)
    pairs = pairs[args.offset::args.every]
    schedules = [tuple(int(x) for x in s.split(":")) for s in args.schedules.split(",") if s]
    rows = []
    for p in pairs:
        src, tgt = p["source"], p["target"]
        X = load_mesh(SHARED / "data" / tgt_set / f"{tgt}.off")
        Z = load_mesh(SHARED / "data" / src_set / f"{src}.off")
        m = PGSEMatcher.from_mesh(X, cache_dir=args.cache_dir, model_target_vertices=2000, target_vertices=2000)
        prep = m.prepare(Z)
        t0 = time.perf_counter()
        res = m(prep)
        t_match = time.perf_counter() - t0
        to_working = {int(o): w for w, o in enumerate(m.model_index.numpy())}
        v2 = torch.tensor([to_working[int(o)] for o in res.model_vertices])
        base, _ = solution_labels(torch.from_numpy(prep.fields), m.geodesics, v2, m.dense_tau)
        t0 = time.perf_counter()
        phi_z, mass_z = spectrum(prep.prepared.vertices, prep.prepared.faces)
        phi_x, _ = spectrum(m.model_vertices.double().numpy(), m.model_faces.numpy())
        t_spec = time.perf_counter() - t0
        _, pid_s, sym = corrs(src_set, src)
        _, pid_t, _ = corrs(tgt_set, tgt)
        Xp = prepare_mesh(X)
        solver = GeodesicSolver(Xp.vertices, Xp.faces, name=tgt)
        area = float(face_areas(Xp.vertices, Xp.faces).sum())
        cache: dict = {}
        mi, tz, tx = m.model_index.numpy(), prep.prepared.to_working, Xp.to_working

        def score(labels):
            pred = tx[mi[labels.numpy()[tz]][pid_s]]
            direct = geodesic_errors(solver, pred, tx[pid_t], area, cache)
            swapped = geodesic_errors(solver, pred, tx[pid_t][sym], area, cache)
            flipped = bool(swapped.mean() < direct.mean())
            e = swapped if flipped else direct
            return {"flip_allowed": float(e.mean()), "no_flip": float(direct.mean()), "mirrored": flipped,
                    "lt_0.05": float(np.mean(e < 0.05))}

        row = {"source": src, "target": tgt, "match_s": t_match, "spectra_s": t_spec, "pgse": score(base),
               "check_equals_protocol_dense": bool(np.array_equal(mi[base.numpy()[tz]], res.dense))}
        if args.oracle:  # SCAPE: ids correspond, so each marker's true model vertex is known
            truth = truth_markers(m, X, prep)
            fields = torch.from_numpy(prep.fields)
            for tau in (0.15, 0.1, 0.07):
                row[f"truth_markers_tau{tau}"] = score(solution_labels(fields, m.geodesics, truth, tau)[0])
                if tau != 0.15:
                    row[f"pgse_tau{tau}"] = score(solution_labels(fields, m.geodesics, v2, tau)[0])
            refined, _, _ = m.rounds().round2(m.crf_batch([prep]), truth[None])
            row["truth_round2"] = score(solution_labels(fields, m.geodesics, refined[0], m.dense_tau)[0])
            row["pgse_marker_error"] = float(m.geodesics[v2, truth].mean())
        fields = torch.from_numpy(prep.fields)
        for tau_m, rad in [(float(a), float(b)) for a, b in (x.split(":") for x in args.marker_refine.split(",") if x)]:
            t0 = time.perf_counter()
            vr = refine_markers(m.geodesics, prep.dz, v2, tau_m, rad)
            dt = time.perf_counter() - t0
            for tau in (0.15, 0.1, 0.07):
                row[f"markers_{tau_m}_{rad}_tau{tau}"] = {**score(solution_labels(fields, m.geodesics, vr, tau)[0]), "time_s": dt}
            if args.oracle:
                row[f"markers_{tau_m}_{rad}_error"] = float(m.geodesics[vr, truth].mean())
        for k0, k1, step in schedules:
            t0 = time.perf_counter()
            lab = zoomout(phi_z, mass_z, phi_x, base, k0, k1, step)
            row[f"zoomout_{k0}_{k1}_{step}"] = {**score(lab), "time_s": time.perf_counter() - t0}
        rows.append(row)
        print(json.dumps(row), flush=True)
        if args.out:
            Path(args.out).write_text(json.dumps({"machine": machine(), "dataset": args.dataset, "rows": rows}, indent=1))
    for key in [k for k in rows[0] if k.endswith("_error")]:
        print(f"{key}: {np.mean([r[key] for r in rows]):.4f}")
    for key in [k for k in rows[0] if isinstance(rows[0][k], dict)]:
        print(f"{key}: flip-allowed {np.mean([r[key]['flip_allowed'] for r in rows]):.4f} "
              f"no-flip {np.mean([r[key]['no_flip'] for r in rows]):.4f} mirrored {sum(r[key]['mirrored'] for r in rows)} "
              f"<0.05 {np.mean([r[key]['lt_0.05'] for r in rows]):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
