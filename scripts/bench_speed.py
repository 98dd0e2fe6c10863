"""Cost of a match, in one run: this checkout against a baseline commit, the LBP sweep against a
fused-kernel ceiling, the demo in a fresh process, and the pyFM peer on the same pairs.

    python scripts/bench_speed.py --baseline 7a526a7 --out results/bench_speed.json

    python scripts/bench_speed.py --baseline 7a526a7 --threads 1 --default-only --repeats 3 --out results/bench_speed_1thread.json

Run by hand on a quiet machine (never a test): it records wall times, and each match's CPU time
(``time.process_time``: all the process's threads, not forked children). ``--threads 1`` times
the matches as a labelling worker runs them (one thread, nothing forked), where the CPU time is
the cost and drifts less than the wall time on a shared machine.

* Per pair (template cached, data simplified to 3,000 vertices, default settings; ``--repeats``
  runs of each version, interleaved, median per pair): each code
  version runs in its own fresh process, as a user's labelling script would: load the cached
  template, then prepare and match every pair once (whatever that process pays for its first
  call, compilation included, is in its figures). The baseline runs from a temporary git
  worktree at ``--baseline`` (its own code, its own default kernel). Pairs: TOSCA cat1 -> cat0,
  michael2 -> michael0, SCAPE mesh010 -> mesh000 (``../shared``), else the built-in hand pair.
* The options, the same pairs (``OPTIONS``): ``orientation="search"`` (the previous default: the
  orientation and turn searches with the fallback), ``"modes"`` (the template's modes judged by
  curvature), ``"isometry"`` (the modes' images judged on refined maps, no search),
  ``judge_vertices=1000`` (the default's twins judged on ZoomOuts of vertex subsets).
* The fast mode: the same pairs with ``pgse_torch.FAST`` (data geodesics along edges, the twins
  judged on 1,000-vertex subsets).
* One round-1 sweep (K = 100, L = 150) of the native sequential sweep and of the eager kernel,
  against the ceiling: every message of a sweep as one fused max-plus expression under
  ``torch.compile`` (the arithmetic alone, no schedule), measured here after its compilation.
* ``pgse demo`` wall time in a fresh process, template building included, for both versions.
* pyFM (``pip install pyfmaps``; ``scripts/peer_pyfm.py``) on the same pairs, if installed.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from benchmarks import DATA, machine
from benchmarks.baseline import baseline_checkout

from pgse_torch import FAST

ROOT = Path(__file__).resolve().parents[1]
# the options timed beside the default: (key in the JSON, settings, what it is)
OPTIONS = [("search", {"orientation": "search"}, "orientation=search (the orientation and turn searches, the fallback)"),
           ("modes", {"orientation": "modes"}, "orientation=modes"),
           ("isometry", {"orientation": "isometry"}, "orientation=isometry"),
           ("subsets", {"judge_vertices": 1000}, "judge_vertices=1000 (the twins judged on subsets)"),
           ("fast", dict(FAST), "fast mode (pgse_torch.FAST)")]
PAIRS = [("tosca", "cat1", "cat0"), ("tosca", "michael2", "michael0"), ("scape", "mesh010", "mesh000")]

# run in a fresh process with the code under test first on sys.path
WORKER = r"""
import json, sys, time
args = json.loads(sys.argv[1])
sys.path.insert(0, args["root"])
import torch
if args["threads"]:
    torch.set_num_threads(args["threads"])
from pgse_torch import PGSEMatcher, load_mesh
out = []
for model_path, data_path in args["pairs"]:
    data = load_mesh(data_path)
    if args.get("input_vertices"):  # a 3,000-vertex input: simplified beforehand, outside the timing
        from pgse_torch import Mesh, prepare_mesh
        p = prepare_mesh(data, args["input_vertices"])
        data = Mesh(p.vertices, p.faces, name=data_path)
    t0 = time.perf_counter()
    matcher = PGSEMatcher.from_mesh(load_mesh(model_path), cache_dir=args["cache_dir"], **args["settings"])
    t1 = time.perf_counter()
    c1 = time.process_time()
    r = matcher(data)
    t2 = time.perf_counter()
    out.append({"model": model_path, "data": data_path, "template_load_s": t1 - t0, "match_s": t2 - t1,
                "cpu_s": time.process_time() - c1,
                "timings": {k: float(v) for k, v in r.timings.items()}, "orientation": float(r.orientation),
                "model_vertices": r.model_vertices.tolist()})
print("RESULT " + json.dumps(out))
"""


def pair_files():
    if (DATA / "tosca" / "cat0.off").exists():
        return [(str(DATA / ds / f"{m}.off"), str(DATA / ds / f"{d}.off"), f"{ds} {d} -> {m}") for ds, d, m in PAIRS]
    return []


def run_worker(root: Path, pairs, cache_dir: str, settings: dict, env=None, threads: int = 0, input_vertices: int = 0) -> list:
    arg = json.dumps({"root": str(root), "pairs": [(m, d) for m, d, _ in pairs], "cache_dir": cache_dir, "settings": settings,
                      "threads": threads, "input_vertices": input_vertices})
    p = subprocess.run([sys.executable, "-c", WORKER, arg], capture_output=True, text=True, cwd=str(root), env=env)
    if p.returncode != 0:
        raise RuntimeError(f"worker in {root} failed:\n{p.stderr[-3000:]}")
    line = [x for x in p.stdout.splitlines() if x.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


def demo_wall(root: Path, env=None) -> float:
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "pgse_torch.cli", "demo", "--picture", ""], capture_output=True, text=True,
                       cwd=str(root), env=env)
    if p.returncode != 0:
        raise RuntimeError(f"demo in {root} failed:\n{p.stderr[-3000:]}")
    return time.perf_counter() - t


def sweep_times(K: int = 100, L: int = 150, reps: int = 5) -> dict:
    import torch
    from benchmarks import random_lbp_problem

    from pgse_torch.lbp import max_product_lbp

    unary, a, b, D = random_lbp_problem(K, L)
    g = torch.Generator().manual_seed(1)
    out = {"K": K, "L": L, "threads": torch.get_num_threads()}

    def best(fn):
        fn()
        ts = []
        for _ in range(reps):
            t = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t)
        return min(ts)

    # one sweep inside max_product_lbp (setup and scoring included), per kernel
    for kernel in ("native", "eager"):
        one = best(lambda: max_product_lbp(unary, a, b, D, max_iter=1, kernel=kernel))
        out[f"{kernel}_sweep_s"] = one
    # the ceiling: all K*K messages of a sweep from fixed cavities, one fused expression
    cav = torch.randn(K * K, L, generator=g)
    av, bv = a.reshape(-1), b.reshape(-1)

    def fused(cav, av, bv, D):
        return (((D[None] * av[:, None, None]) + bv[:, None, None]) * D[None] + cav[:, :, None]).amax(dim=1)

    try:
        comp = torch.compile(fused)
        t = time.perf_counter()
        comp(cav, av, bv, D)
        out["ceiling_compile_s"] = time.perf_counter() - t
        out["ceiling_sweep_s"] = best(lambda: comp(cav, av, bv, D))
    except Exception as exc:  # no compiler: no ceiling
        out["ceiling_error"] = f"{type(exc).__name__}: {exc}"
    if "ceiling_sweep_s" in out:
        out["native_over_ceiling"] = out["native_sweep_s"] / out["ceiling_sweep_s"]
    return out


def pyfm_times(pairs) -> list:
    try:
        import pyFM  # noqa: F401
    except ImportError:
        return []
    from peer_pyfm import pyfm_dense_map

    from pgse_torch import load_mesh

    rows = []
    for m, d, name in pairs:
        _, s = pyfm_dense_map(load_mesh(m), load_mesh(d))
        rows.append({"pair": name, "pyfm_s": s})
        print(f"pyFM {name}: {s:.1f} s", flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=None, help="git revision to time beside this checkout (e.g. 7a526a7)")
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    ap.add_argument("--out", default=str(ROOT / "results" / "bench_speed.json"))
    ap.add_argument("--no-pyfm", action="store_true")
    ap.add_argument("--repeats", type=int, default=2, help="interleaved runs of each version's default (median)")
    ap.add_argument("--threads", type=int, default=0,
                    help="torch threads in the timed processes (default: torch's, the cores); 1: as a labelling worker")
    ap.add_argument("--input-vertices", type=int, default=0,
                    help="match data meshes simplified to this many vertices beforehand, outside the timing (as "
                         "bench_labelling's inputs are; default 0: the files as they are, simplified in the match)")
    ap.add_argument("--option", action="append", default=[], metavar="NAME=JSON",
                    help='also time these settings, e.g. --option \'fast_polish2={"geodesic_backend": "dijkstra", '
                         '"judge_vertices": 1000, "polish": [2]}\' (repeatable; after the built-in options)')
    ap.add_argument("--option-repeats", type=int, default=1, help="interleaved runs of each option (median)")
    ap.add_argument("--only-options", action="store_true", help="of the built-in options, time none (only --option's)")
    ap.add_argument("--default-only", action="store_true",
                    help="only the versions' defaults (no options, demo, sweep or pyFM): a CPU-time comparison")
    args = ap.parse_args(argv)
    options = [] if args.only_options else list(OPTIONS)
    for spec in args.option:
        name, _, settings = spec.partition("=")
        options.append((name, json.loads(settings), f"{name} {settings}"))
    pairs = pair_files()
    if not pairs:
        print("../shared/data absent: only the sweep and the demo are timed")
    rec = {"machine": machine(), "when": time.strftime("%Y-%m-%d %H:%M:%S"), "pairs": [p[2] for p in pairs],
           "input_vertices": args.input_vertices or None}
    versions = [("current", ROOT)]
    with contextlib.ExitStack() as stack:
        if args.baseline:
            versions.append((f"baseline {args.baseline}", stack.enter_context(baseline_checkout(ROOT, args.baseline))))
        if pairs:
            # build (or find) the templates once, outside the timed runs
            from pgse_torch import PGSEMatcher, load_mesh

            for m, _, _ in pairs:  # with the template's modes (searched once, stored in the cache)
                PGSEMatcher.from_mesh(load_mesh(m), cache_dir=args.cache_dir, orientation="modes")
        # the default of every version, interleaved (A B A B ...): this shared machine's speed
        # drifts over minutes, so each version's figure is the median over its repeats
        runs: dict = {label: [] for label, _ in versions}
        for rep in range(args.repeats if pairs else 0):
            for label, root in versions:
                got = run_worker(root, pairs, args.cache_dir, {}, dict(os.environ, PYTHONPATH=str(root)), args.threads,
                                 args.input_vertices)
                runs[label].append(got)
                for r in got:
                    print(f"{label} (run {rep + 1}): {Path(r['data']).stem} -> {Path(r['model']).stem}: match "
                          f"{r['match_s']:.1f} s, CPU {r['cpu_s']:.1f} s (template load {r['template_load_s']:.1f} s)",
                          flush=True)
        for label, root in versions:
            env = dict(os.environ, PYTHONPATH=str(root))
            entry = {"root": str(root)}
            if pairs:
                entry["default_runs"] = runs[label]
                entry["default"] = [dict(r, match_s=statistics.median(x[j]["match_s"] for x in runs[label]),
                                         cpu_s=statistics.median(x[j]["cpu_s"] for x in runs[label]))
                                    for j, r in enumerate(runs[label][0])]
                if args.default_only:
                    rec[label] = entry
                    continue
                if label == "current":
                    entry["option_settings"] = {key: settings for key, settings, _ in options}
                    option_runs: dict = {key: [] for key, _, _ in options}
                    for rep in range(args.option_repeats):  # interleaved like the defaults
                        for key, settings, what in options:
                            got = run_worker(root, pairs, args.cache_dir, settings, env, args.threads, args.input_vertices)
                            option_runs[key].append(got)
                            for r in got:
                                print(f"{label} {what} (run {rep + 1}): {Path(r['data']).stem}: match {r['match_s']:.1f} s",
                                      flush=True)
                    for key, got in option_runs.items():
                        entry[key] = [dict(r, match_s=statistics.median(x[j]["match_s"] for x in got),
                                           cpu_s=statistics.median(x[j]["cpu_s"] for x in got))
                                      for j, r in enumerate(got[0])]
                        if args.option_repeats > 1:
                            entry[f"{key}_runs"] = got
            entry["demo_wall_s"] = demo_wall(root, env)
            print(f"{label}: pgse demo {entry['demo_wall_s']:.1f} s wall", flush=True)
            rec[label] = entry
        if pairs and args.baseline:
            cur, base = rec["current"]["default"], rec[versions[1][0]]["default"]
            rec["same_labels_as_baseline"] = [c["model_vertices"] == b["model_vertices"] for c, b in zip(cur, base)]
            rec["speedup_median"] = statistics.median(b["match_s"] / c["match_s"] for c, b in zip(cur, base))
            rec["cpu_ratio_median"] = statistics.median(b["cpu_s"] / c["cpu_s"] for c, b in zip(cur, base))
        rec["threads"] = args.threads or None
        if args.default_only:
            Path(args.out).write_text(json.dumps(rec, indent=1))
            print(f"wrote {args.out}")
            return 0
        rec["sweep"] = sweep_times()
        print(f"sweep: {rec['sweep']}", flush=True)
        if pairs and not args.no_pyfm:
            rec["pyfm"] = pyfm_times(pairs)
            if rec["pyfm"]:
                rec["median_match_s"] = statistics.median(r["match_s"] for r in rec["current"]["default"])
                rec["median_pyfm_s"] = statistics.median(r["pyfm_s"] for r in rec["pyfm"])
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(rec, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
