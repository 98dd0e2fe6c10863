"""Cost benchmark of the matcher: a whole match, per stage, and how it grows with K, L and vertices.

Run by hand (never a test):

    python scripts/bench_matcher.py --out results/bench_matcher.json

Uses TOSCA cat0 (model) and cat1 (data) from ../shared/data when present,
otherwise the built-in synthetic hand pair. Writes a JSON with every figure,
the machine and the commit, and prints Markdown tables for the README.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from benchmarks import DATA, machine, random_lbp_problem, rss_mb

from pgse_torch import PGSEMatcher, load_mesh
from pgse_torch.lbp import max_product_lbp

ROOT = Path(__file__).resolve().parents[1]



def pair():
    if (DATA / "tosca" / "cat0.off").exists():
        return load_mesh(DATA / "tosca" / "cat0.off"), load_mesh(DATA / "tosca" / "cat1.off"), "TOSCA cat1 -> cat0"
    from pgse_torch.synthetic import bend, hand

    m, _ = hand(0.035)
    d, rz = hand(0.033, jitter=0.3, seed=1)
    return m, bend(d, rz), "synthetic hand"


def lbp_sweep_time(K, L, kernel, budget="1GB", reps=3):
    unary, a, b, D = random_lbp_problem(K, L)
    max_product_lbp(unary, a, b, D, max_iter=1, kernel=kernel, max_memory=budget)  # warm-up / compile
    t = time.perf_counter()
    for _ in range(reps):
        r = max_product_lbp(unary, a, b, D, max_iter=1, kernel=kernel, max_memory=budget)
    return (time.perf_counter() - t) / reps, r.work_bytes


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "results" / "bench_matcher.json"))
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    ap.add_argument("--quick", action="store_true", help="skip the vertex-count sweep of the template")
    args = ap.parse_args(argv)
    out = {"machine": machine(), "when": time.strftime("%Y-%m-%d %H:%M:%S")}
    model, data, label = pair()
    out["pair"] = label
    print(f"pair: {label}; machine: {out['machine']}")

    # 1. a whole match, template precomputed (cached)
    t = time.perf_counter()
    matcher = PGSEMatcher.from_mesh(model, cache_dir=args.cache_dir, num_markers=100, num_model_samples=150)
    out["template_s_or_cache_load"] = time.perf_counter() - t
    out["template_build_s"] = getattr(matcher, "template_time", None)
    rss0 = rss_mb()
    runs = []
    for kernel in ("auto", "eager"):
        matcher.kernel = kernel
        matcher(data)  # warm-up (compilation)
        t = time.perf_counter()
        r = matcher(data)
        total = time.perf_counter() - t
        runs.append({"kernel": kernel, "total_s": total, **{k: float(v) for k, v in r.timings.items()},
                     "round1_sweeps": r.info["round1_iterations"], "round2_sweeps": r.info["round2_iterations"],
                     "round2_domain": r.info["round2_domain"], "lbp_work_mb": r.info["lbp_work_bytes"] / 2**20,
                     "data_vertices": r.info["data_working_vertices"], "model_vertices": r.info["model_working_vertices"]})
        print(runs[-1])
    out["match"] = runs
    out["peak_rss_mb"] = rss_mb()
    out["rss_before_match_mb"] = rss0

    # 2. LBP sweep time against K and L
    grid = []
    for K in (50, 100, 150):
        for L in (100, 150, 200):
            row = {"K": K, "L": L}
            for kernel in ("compiled", "eager"):
                try:
                    s, work = lbp_sweep_time(K, L, kernel)
                except Exception as exc:  # compiler missing
                    s, work = float("nan"), 0
                    print(f"{kernel} failed: {exc}")
                row[f"{kernel}_sweep_s"] = s
                row["work_mb"] = work / 2**20
            grid.append(row)
            print(row)
    out["lbp_sweep"] = grid

    # 3. data preparation (cleaning, simplification, K exact geodesics) against vertex count
    prep = []
    for n in (1000, 2000, 3000, 4000):
        m2 = PGSEMatcher.from_state_dict(matcher.state_dict(), target_vertices=n)
        t = time.perf_counter()
        p = m2.prepare(data)
        prep.append({"target_vertices": n, "prepare_s": p.timings["prepare"], "geodesics_s": p.timings["geodesics"],
                     "total_s": time.perf_counter() - t})
        print(prep[-1])
    out["data_prep"] = prep

    # 4. template precomputation against vertex count (2 processes)
    if not args.quick:
        tpl = []
        for n in (1000, 2000, 3000):
            t = time.perf_counter()
            PGSEMatcher.from_mesh(model, model_target_vertices=n)
            tpl.append({"template_vertices": n, "template_s": time.perf_counter() - t})
            print(tpl[-1])
        out["template"] = tpl
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
