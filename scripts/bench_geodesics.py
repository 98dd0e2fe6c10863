"""Speed of the exact geodesic solvers (native, pygeodesic's MMP) and the "dijkstra" backend's error, on shared meshes.

Per mesh, the same random sources: the native exact solver (``pgse_torch.exact``, what the
"exact" backend computes full fields with where it is built), pygeodesic's MMP (the fallback, and
the reference: the largest difference between the two over the mesh's size), and Dijkstra along
the edges (its overestimate against exact).

    python scripts/bench_geodesics.py --out results/bench_geodesics.json

Falls back to a synthetic hand where ../shared is absent. Never a test.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from benchmarks import DATA, machine

from pgse_torch import load_mesh, prepare_mesh
from pgse_torch.geodesics import GeodesicSolver

ROOT = Path(__file__).resolve().parents[1]



def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "results" / "bench_geodesics.json"))
    ap.add_argument("--sources", type=int, default=20)
    args = ap.parse_args(argv)
    meshes = []
    if DATA.is_dir():
        for rel in ("tosca/cat0.off", "tosca/michael0.off", "scape/mesh000.off"):
            m = load_mesh(DATA / rel)
            meshes += [(f"{rel} full", prepare_mesh(m)), (f"{rel} at 3000", prepare_mesh(m, 3000))]
    else:
        from pgse_torch.synthetic import hand

        meshes = [("hand", prepare_mesh(hand(0.03, jitter=0.3)[0]))]
    rows = []
    rng = np.random.default_rng(0)
    for name, p in meshes:
        src = rng.choice(p.num_vertices, args.sources, replace=False)
        ex, dj = GeodesicSolver(p.vertices, p.faces, "exact"), GeodesicSolver(p.vertices, p.faces, "dijkstra")
        mmp = GeodesicSolver(p.vertices, p.faces, "exact", native=False)
        t = time.perf_counter()
        e = ex.from_sources(src)
        te = (time.perf_counter() - t) / len(src)
        t = time.perf_counter()
        m = mmp.from_sources(src)
        tm = (time.perf_counter() - t) / len(src)
        size = float(np.linalg.norm(p.vertices.max(0) - p.vertices.min(0)))
        t = time.perf_counter()
        d = dj.from_sources(src)
        td = (time.perf_counter() - t) / len(src)
        far = e > 0.05 * e.max()
        rel = (d[far] - e[far]) / e[far]
        norm = np.abs(d / d.max() - e / e.max())  # after each is normalized by its own maximum
        rows.append({"mesh": name, "vertices": p.num_vertices, "exact_s_per_source": te, "native": ex._native is not None,
                     "pygeodesic_s_per_source": tm, "exact_vs_pygeodesic_max_over_size": float(np.abs(e - m).max() / size),
                     "dijkstra_s_per_source": td,
                     "rel_over_mean": float(rel.mean()), "rel_over_p95": float(np.quantile(rel, 0.95)),
                     "normalized_abs_err_mean": float(norm.mean()), "normalized_abs_err_max": float(norm.max())})
        print(rows[-1], flush=True)
    out = {"machine": machine(), "when": time.strftime("%Y-%m-%d %H:%M:%S"), "rows": rows}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
