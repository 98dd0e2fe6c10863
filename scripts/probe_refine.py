"""Probe for issue 22: does re-solving round 2 around the final answer (re-centred domains, wider
domains) sharpen the markers and the dense labels?

    python scripts/probe_refine.py --dataset scape --every 7 --out results/probe_refine_scape.json

For each E2 pair (every ``--every``-th, 2,000 working vertices, default settings) the default match,
then from its final markers: round 2 again with domains centred on them (``passes`` times, or until
no marker moves), with the radius scaled by ``--scales``; each evaluated like the protocol at the
dense tau 0.15 and 0.1. A probe: nothing here is part of the product.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import torch
from benchmarks import SHARED, corrs, machine, protocol_pairs, truth_markers

from pgse_torch import PGSEMatcher, load_mesh, prepare_mesh
from pgse_torch.dense import solution_labels
from pgse_torch.descriptors import unit_area_spectrum
from pgse_torch.geodesics import GeodesicSolver
from pgse_torch.mesh import face_areas
from pgse_torch.metrics import geodesic_errors
from pgse_torch.refine import zoomout

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", default="scape", choices=["scape", "tosca", "e4"])
    ap.add_argument("--every", type=int, default=7)
    ap.add_argument("--offset", type=int, default=0)
    ap.add_argument("--variants", default="1:1:32,4:1:32,1:2:64,4:2:64", help="passes:radius_scale:max_domain,...")
    ap.add_argument("--taus", default="0.15,0.1")
    ap.add_argument("--zoomout", default="", help="k0:k1:step,... from the base map and from the last variant")
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    pairs, src_set, tgt_set = protocol_pairs(args.dataset)
    pairs = pairs[args.offset::args.every]
    variants = [(int(a), float(b), int(c)) for a, b, c in (v.split(":") for v in args.variants.split(",") if v)]
    taus = [float(t) for t in args.taus.split(",")]
    rows = []
    for p in pairs:
        src, tgt = p["source"], p["target"]
        X = load_mesh(SHARED / "data" / tgt_set / f"{tgt}.off")
        Z = load_mesh(SHARED / "data" / src_set / f"{src}.off")
        m = PGSEMatcher.from_mesh(X, cache_dir=args.cache_dir, model_target_vertices=2000, target_vertices=2000)
        prep = m.prepare(Z)
        res = m(prep)
        to_working = {int(o): w for w, o in enumerate(m.model_index.numpy())}
        v2 = torch.tensor([to_working[int(o)] for o in res.model_vertices])
        _, pid_s, sym = corrs(src_set, src)
        _, pid_t, _ = corrs(tgt_set, tgt)
        Xp = prepare_mesh(X)
        solver = GeodesicSolver(Xp.vertices, Xp.faces, name=tgt)
        area = float(face_areas(Xp.vertices, Xp.faces).sum())
        cache: dict = {}
        mi, tz, tx = m.model_index.numpy(), prep.prepared.to_working, Xp.to_working
        fields = torch.from_numpy(prep.fields)
        truth = truth_markers(m, X, prep) if src_set == tgt_set == "scape" else None

        def score(v, tau, labels=None):
            if labels is None:
                labels = solution_labels(fields, m.geodesics, v, tau)[0]
            pred = tx[mi[labels.numpy()[tz]][pid_s]]
            direct = geodesic_errors(solver, pred, tx[pid_t], area, cache)
            swapped = geodesic_errors(solver, pred, tx[pid_t][sym], area, cache)
            flipped = bool(swapped.mean() < direct.mean())
            e = swapped if flipped else direct
            out = {"flip_allowed": float(e.mean()), "no_flip": float(direct.mean()), "mirrored": flipped,
                   "lt_0.05": float(np.mean(e < 0.05))}
            if truth is not None and v is not None:
                out["marker_error"] = float(m.geodesics[v, truth].mean())
            return out

        row = {"source": src, "target": tgt, "orientation": res.orientation,
               "check_equals_protocol_dense": bool(np.array_equal(mi[solution_labels(fields, m.geodesics, v2, m.dense_tau)[0].numpy()[tz]], res.dense))}
        for tau in taus:
            row[f"base_tau{tau}"] = score(v2, tau)
        batch = m.crf_batch([prep])
        for passes, scale, mdom in variants:
            rounds = dataclasses.replace(m.rounds(), max_domain=mdom)
            t0 = time.perf_counter()
            v = v2[None].clone()
            done = 0
            for _ in range(passes):
                nv, _, _ = rounds.round2(batch, v, scale)
                done += 1
                if torch.equal(nv, v):
                    break
                v = nv
            dt = time.perf_counter() - t0
            for tau in taus:
                row[f"r2_{passes}_{scale}_{mdom}_tau{tau}"] = {**score(v[0], tau), "time_s": dt, "passes": done}
        if args.zoomout:
            sz = unit_area_spectrum(prep.prepared.vertices, prep.prepared.faces)
            sx = m.template.spectrum()
            for sched in args.zoomout.split(","):
                k0, k1, st = (int(x) for x in sched.split(":"))
                for name, vv in (("base", v2), ("last", v[0])):
                    for tau in taus:
                        lab0 = solution_labels(fields, m.geodesics, vv, tau)[0]
                        t0 = time.perf_counter()
                        lab = zoomout(sz, sx, lab0, k0, k1, st)
                        row[f"zo_{sched}_{name}_tau{tau}"] = {**score(None, tau, lab), "time_s": time.perf_counter() - t0}
        rows.append(row)
        print(json.dumps({k: (round(v["flip_allowed"], 4) if isinstance(v, dict) else v) for k, v in row.items()}), flush=True)
        if args.out:
            Path(args.out).write_text(json.dumps({"machine": machine(), "dataset": args.dataset, "rows": rows}, indent=1))
    for key in [k for k in rows[0] if isinstance(rows[0][k], dict)]:
        extra = f" markers {np.mean([r[key]['marker_error'] for r in rows]):.4f}" if "marker_error" in rows[0][key] else ""
        print(f"{key}: flip-allowed {np.mean([r[key]['flip_allowed'] for r in rows]):.4f} "
              f"no-flip {np.mean([r[key]['no_flip'] for r in rows]):.4f} mirrored {sum(r[key]['mirrored'] for r in rows)} "
              f"<0.05 {np.mean([r[key]['lt_0.05'] for r in rows]):.3f}{extra}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
