"""E2 of ../shared/benchmarks/PROTOCOL.md: the published benchmark pairs, feature-point error.

    python scripts/benchmark.py --dataset tosca --limit 5 --out results/e2_tosca.json

For each pair (source = data Z, target = model X): builds (or loads from the
cache) the target's template, matches the source, takes the dense labels at the
source's feature points, and measures the geodesic error on the full-resolution
target (exact geodesics), flip allowed and without the flip, next to the
published systems on the same pair. Records times per stage, peak memory,
settings, commit and machine. Never a test; needs ../shared.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pgse_torch import PGSEMatcher, load_mesh, prepare_mesh  # noqa: E402
from pgse_torch.geodesics import GeodesicSolver  # noqa: E402
from pgse_torch.mesh import face_areas  # noqa: E402
from pgse_torch.metrics import feature_point_errors, read_sym_info, summarize, symmetry_permutation  # noqa: E402

SHARED = ROOT.parent / "shared"
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_matcher import machine  # noqa: E402


def corrs(dataset: str, name: str):
    d = SHARED / "data" / dataset / "corrs"
    cls = "1" if dataset == "scape" else "".join(c for c in name if c.isalpha())
    pid = np.loadtxt(d / f"{cls}.pid", ndmin=2)[:, 0].astype(np.int64)
    pairs, _ = read_sym_info(d / f"{cls}.sym.info")
    return cls, pid, symmetry_permutation(len(pid), pairs)


def dense_errors(Xp, Z, dense, area, n, to_working):
    """Dense no-flip error at ``n`` farthest-point samples of the source (ids correspond within a class).

    The samples are Euclidean farthest points (seeded); distances on the full-resolution target
    are edge-graph Dijkstra (exact geodesics from 1,000 sources would take ~30 min per pair here;
    the "dijkstra" backend's overestimate is reported in the README).
    """
    from scipy.sparse import csgraph

    v = Z.vertices
    rng = np.random.default_rng(0)
    pick = [int(rng.integers(len(v)))]
    d = np.linalg.norm(v - v[pick[0]], axis=1)
    for _ in range(n - 1):
        pick.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(v - v[pick[-1]], axis=1))
    pick = np.asarray(pick)
    g = GeodesicSolver(Xp.vertices, Xp.faces, "dijkstra")._graph
    dist = csgraph.dijkstra(g, directed=False, indices=to_working[pick])
    return dist[np.arange(len(pick)), dense[pick]] / np.sqrt(area)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", choices=["tosca", "scape", "e4"], default="tosca",
                    help="e4: SCAPE mesh000 as the model, each TOSCA michael as the data (PROTOCOL E4)")
    ap.add_argument("--limit", type=int, default=0, help="first N pairs (0: all)")
    ap.add_argument("--every", type=int, default=1, help="every n-th pair (spread a subset over the classes)")
    ap.add_argument("--pairs", default="", help="only these pairs, e.g. mesh012:mesh060,cat0:cat6")
    ap.add_argument("--out", default=None)
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    ap.add_argument("--markers", type=int, default=100)
    ap.add_argument("--samples", type=int, default=150)
    ap.add_argument("--target-vertices", type=int, default=3000)
    ap.add_argument("--dense-samples", type=int, default=1000, help="dense no-flip error at this many source samples (0: skip)")
    args = ap.parse_args(argv)
    if not (SHARED / "data").is_dir():
        sys.exit(f"../shared/data not found at {SHARED / 'data'}: nothing to benchmark")
    if args.dataset == "e4":
        src_dir, tgt_dir = SHARED / "data" / "tosca", SHARED / "data" / "scape"
        pairs = [{"source": f"michael{i}", "target": "mesh000", "algorithms": {}} for i in range(20)
                 if (src_dir / f"michael{i}.off").exists()]
        src_set, tgt_set = "tosca", "scape"
    else:
        pub = json.loads((SHARED / "benchmarks" / f"published_bim_{args.dataset}.json").read_text())
        src_dir = tgt_dir = SHARED / "data" / args.dataset
        pairs = [p for p in pub["pairs"] if (src_dir / f"{p['source']}.off").exists() and (tgt_dir / f"{p['target']}.off").exists()]
        src_set = tgt_set = args.dataset
    if args.pairs:
        want = [tuple(x.split(":")) for x in args.pairs.split(",")]
        pairs = [p for p in pairs if (p["source"], p["target"]) in want]
    pairs = pairs[::args.every]
    if args.limit:
        pairs = pairs[:args.limit]
    out_path = Path(args.out or ROOT / "results" / f"e2_{args.dataset}.json")
    settings = dict(num_markers=args.markers, target_vertices=args.target_vertices)
    record = {"experiment": "E2", "dataset": args.dataset, "machine": machine(), "settings": {**settings, "num_model_samples": args.samples},
              "when": time.strftime("%Y-%m-%d %H:%M:%S"), "pairs": []}
    t_start = time.perf_counter()
    for i, p in enumerate(pairs):
        src, tgt = p["source"], p["target"]
        t0 = time.perf_counter()
        X = load_mesh(tgt_dir / f"{tgt}.off")
        Z = load_mesh(src_dir / f"{src}.off")
        matcher = PGSEMatcher.from_mesh(X, cache_dir=args.cache_dir, num_model_samples=args.samples,
                                        model_target_vertices=args.target_vertices, **settings)
        t1 = time.perf_counter()
        res = matcher(Z)
        t2 = time.perf_counter()
        cls, pid_s, sym = corrs(src_set, src)
        _, pid_t, _ = corrs(tgt_set, tgt)
        # the full-resolution target, cleaned but not simplified (SCAPE has bow-tie vertices that
        # pygeodesic cannot take: they are split, every copy keeping its id); ids map through to_working
        Xp = prepare_mesh(X)
        solver = GeodesicSolver(Xp.vertices, Xp.faces, name=str(tgt))
        area = float(face_areas(Xp.vertices, Xp.faces).sum())
        tw = Xp.to_working
        fe = feature_point_errors(solver, tw[res.dense[pid_s]], tw[pid_t], sym, area)
        t3 = time.perf_counter()
        same_ids = src_set == tgt_set  # dense ground truth only within a dataset (vertex ids correspond)
        dense = dense_errors(Xp, Z, tw[res.dense], area, args.dense_samples, tw) if args.dense_samples and same_ids else None
        t4 = time.perf_counter()
        row = {
            "source": src, "target": tgt, "class": cls,
            "feature_flip_allowed": summarize(fe.errors), "feature_no_flip": summarize(fe.direct),
            "flipped": fe.flipped, "orientation": res.orientation, "errors_flip_allowed": fe.errors.round(5).tolist(),
            "dense_no_flip": summarize(dense) if dense is not None else None, "time_dense_eval_s": t4 - t3,
            "time_template_or_cache_s": t1 - t0, "time_match_s": t2 - t1, "time_eval_s": t3 - t2,
            "timings": {k: round(float(v), 4) for k, v in res.timings.items()}, "info": {k: v for k, v in res.info.items() if k != "repairs"},
            "repairs": res.info["repairs"], "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "published": {k: v["feature_summary"]["mean"] for k, v in p["algorithms"].items() if "feature_summary" in v},
            "published_dense": {k: v["fine_1024_no_flip"]["mean"] for k, v in p["algorithms"].items() if "fine_1024_no_flip" in v},
        }
        record["pairs"].append(row)
        print(f"[{i + 1}/{len(pairs)}] {src}->{tgt}: flip-allowed {fe.errors.mean():.4f} no-flip {fe.direct.mean():.4f} "
              f"dense {row['dense_no_flip']['mean'] if dense is not None else float('nan'):.4f} "
              f"(flipped={fe.flipped}); published GMDS {row['published'].get('BronsteinGMDS', float('nan')):.4f} "
              f"BIM {row['published'].get('BlendedMap', float('nan')):.4f}; match {t2 - t1:.1f}s", flush=True)
        record["total_s"] = time.perf_counter() - t_start
        out_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = out_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(record, indent=1))
        os.replace(tmp, out_path)
    rows = record["pairs"]
    if rows:
        ours = np.concatenate([r["errors_flip_allowed"] for r in rows])
        print("pooled (feature points, flip allowed):", summarize(ours))
        for alg in rows[0]["published"]:
            print(f"  published {alg} on the same pairs: mean of pair means {np.mean([r['published'][alg] for r in rows]):.4f}")
        print(f"  ours: mean of pair means {np.mean([r['feature_flip_allowed']['mean'] for r in rows]):.4f}, "
              f"no flip {np.mean([r['feature_no_flip']['mean'] for r in rows]):.4f}, mirrored pairs {sum(r['flipped'] for r in rows)}")


if __name__ == "__main__":
    main()
