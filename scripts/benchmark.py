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
from collections import OrderedDict
from pathlib import Path

import numpy as np
import torch
from benchmarks import SHARED, corrs, cut_holes, dense_errors, e1_pairs, hole_seed, machine, protocol_pairs

from pgse_torch import PGSEMatcher, load_mesh, prepare_mesh
from pgse_torch.baselines import GMDSMatcher
from pgse_torch.geodesics import GeodesicSolver
from pgse_torch.mesh import face_areas
from pgse_torch.metrics import feature_point_errors, summarize, voronoi_error
from pgse_torch.result import dense_on_original

ROOT = Path(__file__).resolve().parents[1]


def job_key(row: dict) -> tuple:
    """(source, target, variant kind, variant value) of a result row (the variant of E3, E5, E7)."""
    for kind in ("data_vertices", "holes"):
        if kind in row:
            return row["source"], row["target"], kind, row[kind]
    return row["source"], row["target"], None, None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", choices=["tosca", "scape", "e1", "e3", "e4", "e5", "e6", "e7", "e8"], default="tosca",
                    help="tosca / scape: E2 pairs; e1: TOSCA class meshes to the class's mesh 0 with T_e (PROTOCOL E1); "
                         "e3: SCAPE E2 pairs with the data at --resolutions vertices; "
                         "e4: SCAPE mesh000 as the model, each TOSCA michael as the data (PROTOCOL E4); "
                         "e5: SCAPE E2 pairs with --holes of the data's area cut out; "
                         "e6: TOSCA michael0 as the model, every SCAPE mesh as the data (the reverse of E4); "
                         "e7: SCAPE mesh000 as the model, each TOSCA michael as the data at --resolutions vertices and "
                         "at the default resolution with --e7-holes of its area cut out; "
                         "e8: SCAPE mesh000 as the model, every other SCAPE mesh as the data (one neutral template)")
    ap.add_argument("--e7-holes", type=float, default=0.03, help="e7: fraction of the data's area removed in its holed variant")
    ap.add_argument("--resolutions", default="4000,2000,1000", help="e3: data-mesh vertex counts")
    ap.add_argument("--holes", default="0,0.01,0.03,0.05", help="e5: fractions of the data's area removed (3 holes)")
    ap.add_argument("--limit", type=int, default=0, help="first N pairs (0: all)")
    ap.add_argument("--every", type=int, default=1, help="every n-th pair (spread a subset over the classes)")
    ap.add_argument("--offset", type=int, default=0, help="with --every n: start at this pair (0..n-1), e.g. the other half")
    ap.add_argument("--pairs", default="", help="only these pairs, e.g. mesh012:mesh060,cat0:cat6")
    ap.add_argument("--out", default=None)
    ap.add_argument("--resume", action="store_true",
                    help="keep the rows of --out if it was written at this commit with these settings, and run only the missing pairs")
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    ap.add_argument("--markers", type=int, default=100)
    ap.add_argument("--orientation", default="hybrid", choices=["hybrid", "search", "isometry", "modes", "symmetry", "report"],
                    help="the matcher's orientation mode (default hybrid, as in the matcher)")
    ap.add_argument("--descriptor", default="wks", choices=["wks", "none"], help="the matcher's unary descriptor (default wks; none: the paper's)")
    ap.add_argument("--sigma-d", type=float, default=0.05, help="the descriptor term's sigma")
    ap.add_argument("--sigma-ratio", type=float, default=None, help="sigma_kl / h(k,l;Z) of the pairwise term (default: the matcher's)")
    ap.add_argument("--descriptor-cap", type=float, default=0.2, help="truncation of the descriptor difference (<= 0: none)")
    ap.add_argument("--orientation-min", type=float, default=0.7, help="orientation score under which alternatives are searched")
    ap.add_argument("--orientation-starts", type=int, default=4, help="anchored LBP restarts in the orientation search")
    ap.add_argument("--turn-search", action=argparse.BooleanOptionalAction, default=True,
                    help="the matcher's turn_search (180-degree turn check on every pair; default on, as in the matcher)")
    ap.add_argument("--isometry-fallback", action=argparse.BooleanOptionalAction, default=True,
                    help="the matcher's isometry_fallback (decide again where the refined map scores mirrored; default on, as in the matcher)")
    ap.add_argument("--geodesics", choices=["exact", "dijkstra"], default="exact",
                    help="the data meshes' geodesic backend (the matcher's geodesic_backend; templates stay exact)")
    ap.add_argument("--judge-vertices", type=int, default=0,
                    help="the matcher's judge_vertices (the isometry decision's candidates judged on this many vertices; 0: whole meshes)")
    ap.add_argument("--turn-check", action=argparse.BooleanOptionalAction, default=True,
                    help="the matcher's turn_check (default on, as in the matcher)")
    ap.add_argument("--polish-twin", action="store_true", help="the matcher's polish_twin")
    ap.add_argument("--twin-judge", choices=["residual", "curvature", "trimmed", "median", "rigid"], default="residual",
                    help="the matcher's twin_judge (what the isometry decision picks its orientation-keeping twin by)")
    ap.add_argument("--turn-judge", choices=["curvature", "rigid"], default="curvature",
                    help="the matcher's turn_judge (what the turn search judges its orientation-keeping candidates by)")
    ap.add_argument("--polish", default="2,3", help="region counts of the matcher's polish step ('' for none)")
    ap.add_argument("--zoomout", default="20:100:4", help="the refinement's start:stop:step ('off': none)")
    ap.add_argument("--samples", type=int, default=150)
    ap.add_argument("--target-vertices", type=int, default=3000)
    ap.add_argument("--dense-samples", type=int, default=1000, help="dense no-flip error at this many source samples (0: skip)")
    ap.add_argument("--gmds", action="store_true", help="also run the GMDS baseline (pgse_torch.baselines) on the same markers")
    ap.add_argument("--pyfm", action="store_true", help="also run pyFM (pip install pyfmaps) on the same pairs")
    ap.add_argument("--voronoi", action="store_true", help="also compute T_e (default for e1)")
    ap.add_argument("--no-features", action="store_true",
                    help="skip the feature-point errors (exact geodesics on the full-resolution target; E1 needs only T_e)")
    ap.add_argument("--fill-holes", action=argparse.BooleanOptionalAction, default=True,
                    help="the matcher's fill_holes (holes of data and template closed for their geodesics and spectrum; default on)")
    ap.add_argument("--hole-fill", choices=["fan", "faired"], default="fan", help="the matcher's hole_fill")
    ap.add_argument("--geodesic-units", choices=["diameter", "area"], default="diameter",
                    help="the matcher's geodesic_units (the data's geodesics over its diameter, or scaled to the template's area)")
    ap.add_argument("--units-check", action="store_true",
                    help="also match each row in the other geodesic unit (pgse_torch.crosscheck.UnitsCheck): its errors, "
                         "the disagreement and the flag in the row's 'units' (the row's own answer unchanged)")
    ap.add_argument("--fast", action="store_true",
                    help="the fast mode (pgse_torch.FAST: --geodesics dijkstra --judge-vertices 1000 --polish 2 --zoomout 20:100:8)")
    args = ap.parse_args(argv)
    if args.fast:
        from pgse_torch import FAST

        args.geodesics, args.judge_vertices = FAST["geodesic_backend"], FAST["judge_vertices"]
        args.polish = ",".join(str(n) for n in FAST["polish"])
        args.zoomout = ":".join(str(n) for n in FAST["zoomout"])
    if not (SHARED / "data").is_dir():
        sys.exit(f"../shared/data not found at {SHARED / 'data'}: nothing to benchmark")
    if args.dataset == "e1":
        pairs = e1_pairs()
        src_set = tgt_set = "tosca"
        args.voronoi = True
    else:
        pairs, src_set, tgt_set = protocol_pairs(args.dataset)
    src_dir, tgt_dir = SHARED / "data" / src_set, SHARED / "data" / tgt_set
    position = {(p["source"], p["target"]): n for n, p in enumerate(pairs)}  # in the experiment's full list
    if args.pairs:
        want = [tuple(x.split(":")) for x in args.pairs.split(",")]
        pairs = [p for p in pairs if (p["source"], p["target"]) in want]
    pairs = pairs[args.offset::args.every]
    if args.limit:
        pairs = pairs[:args.limit]
    experiment = {"e1": "E1", "e3": "E3", "e4": "E4", "e5": "E5", "e6": "E6", "e7": "E7", "e8": "E8"}.get(args.dataset, "E2")
    if args.dataset == "e3":
        variants = [("data_vertices", int(x)) for x in args.resolutions.split(",")]
    elif args.dataset == "e7":
        variants = [("data_vertices", int(x)) for x in args.resolutions.split(",")] + [("holes", args.e7_holes)]
    elif args.dataset == "e5":
        variants = [("holes", float(x)) for x in args.holes.split(",")]
    else:
        variants = [(None, None)]
    jobs = [(p, v) for p in pairs for v in variants]
    out_path = Path(args.out or ROOT / "results" / (f"{args.dataset}.json" if experiment != "E2" else f"e2_{args.dataset}.json"))
    settings = dict(num_markers=args.markers, target_vertices=args.target_vertices, orientation=args.orientation,
                    descriptor=args.descriptor, sigma_d=args.sigma_d,
                    descriptor_cap=args.descriptor_cap if args.descriptor_cap > 0 else None, orientation_min=args.orientation_min,
                    orientation_starts=args.orientation_starts, turn_search=args.turn_search,
                    isometry_fallback=args.isometry_fallback, judge_vertices=args.judge_vertices,
                    twin_judge=args.twin_judge, polish_twin=args.polish_twin, geodesic_backend=args.geodesics,
                    polish=tuple(int(x) for x in args.polish.split(",") if x),
                    zoomout=() if args.zoomout == "off" else tuple(int(x) for x in args.zoomout.split(":")))
    if args.sigma_ratio is not None:
        settings["sigma_ratio"] = args.sigma_ratio
    settings["fill_holes"] = args.fill_holes
    if args.hole_fill != "fan":  # the default leaves the settings as they were before the option
        settings["hole_fill"] = args.hole_fill
    if args.turn_judge != "curvature":  # likewise
        settings["turn_judge"] = args.turn_judge
    if args.geodesic_units != "diameter":  # likewise
        settings["geodesic_units"] = args.geodesic_units
    settings["turn_check"] = args.turn_check
    record = {"experiment": experiment, "dataset": args.dataset, "machine": machine(),
              "settings": {**settings, "num_model_samples": args.samples}, "when": time.strftime("%Y-%m-%d %H:%M:%S"),
              "methods": ["pgse"] + (["gmds"] if args.gmds else []) + (["pyfm"] if args.pyfm else []), "pairs": []}
    done, resumed_s = set(), 0.0
    if args.resume and out_path.exists():
        old = json.loads(out_path.read_text())
        same = (old["machine"]["commit"] == record["machine"]["commit"] and not old["machine"]["dirty"]
                and not record["machine"]["dirty"] and old["settings"] == json.loads(json.dumps(record["settings"]))
                and old["methods"] == record["methods"])
        if not same:
            sys.exit(f"--resume: {out_path} was written at another commit, with other settings or from a dirty tree; "
                     "move it away or drop --resume")
        record["pairs"] = old["pairs"]
        record["when"] = old["when"]
        record["resumed"] = old.get("resumed", []) + [time.strftime("%Y-%m-%d %H:%M:%S")]
        done, resumed_s = {job_key(r) for r in old["pairs"]}, old.get("total_s", 0.0)
        print(f"--resume: {len(done)} of {len(jobs)} rows already in {out_path}", flush=True)
    t_start = time.perf_counter() - resumed_s
    truth_fields: OrderedDict = OrderedDict()  # target -> its truth's geodesic fields, shared by the pairs of that target
    for i, (p, (vkind, vval)) in enumerate(jobs):
        src, tgt = p["source"], p["target"]
        if (src, tgt, vkind, vval) in done:
            continue
        t0 = time.perf_counter()
        X = load_mesh(tgt_dir / f"{tgt}.off")
        Z = load_mesh(src_dir / f"{src}.off")
        kept = None
        if vkind == "holes" and vval > 0:
            full_area = float(face_areas(Z.vertices, Z.faces).sum())
            # seeded by the row's place in the experiment's full run, so a subset (--every, --pairs)
            # cuts the same holes as the full run
            Z, kept = cut_holes(Z, vval, seed=hole_seed(position[(src, tgt)], variants.index((vkind, vval)), len(variants)))
            removed_area = 1 - float(face_areas(Z.vertices, Z.faces).sum()) / full_area
        over = {"target_vertices": vval} if vkind == "data_vertices" else {}
        matcher = PGSEMatcher.from_mesh(X, cache_dir=args.cache_dir, num_model_samples=args.samples,
                                        model_target_vertices=args.target_vertices, **{**settings, **over})
        t1 = time.perf_counter()
        prep = matcher.prepare(Z)
        res = matcher(prep)
        t2 = time.perf_counter()
        cls, pid_s, sym = corrs(src_set, src)
        _, pid_t, _ = corrs(tgt_set, tgt)
        # the full-resolution target, cleaned but not simplified (SCAPE has bow-tie vertices that
        # pygeodesic cannot take: they are split, every copy keeping its id); ids map through to_working
        Xp = prepare_mesh(X)
        solver = GeodesicSolver(Xp.vertices, Xp.faces, name=str(tgt))
        area = float(face_areas(Xp.vertices, Xp.faces).sum())
        tw = Xp.to_working
        same_ids = src_set == tgt_set  # dense ground truth only within a dataset (vertex ids correspond)
        model_working = {int(o): w for w, o in enumerate(matcher.model_index.tolist())}
        vor = {}
        if args.voronoi:
            vor["data"] = GeodesicSolver(prep.prepared.vertices, prep.prepared.faces, name=src)
            vor["model"] = GeodesicSolver(matcher.model_vertices.double().numpy(), matcher.model_faces.numpy(), name=tgt)

        # the truth's geodesic fields on the full-resolution target depend on the target only: shared by
        # every map of the pair and by the other pairs of the same target (E4-E7: one target, E5: 3 cuts)
        fields_cache = truth_fields.setdefault(tgt, {})
        truth_fields.move_to_end(tgt)
        while len(truth_fields) > 4:
            truth_fields.popitem(last=False)
        dense_cache: dict = {}  # the dense samples' fields: shared by every map of the pair

        def evaluate(result, dense_map):
            """Errors of one method's map (dense_map: target original id per source original vertex)."""
            te = time.perf_counter()
            out = {}
            if not args.no_features:
                fe = feature_point_errors(solver, tw[dense_map[pid_s]], tw[pid_t], sym, area, fields_cache)
                if kept is not None:  # E5: only the feature points that remain on the cut mesh
                    keep = kept[pid_s]
                    fe.errors, fe.direct = fe.errors[keep], fe.direct[keep]
                out = {"feature_flip_allowed": summarize(fe.errors), "feature_no_flip": summarize(fe.direct), "flipped": fe.flipped,
                       "errors_flip_allowed": fe.errors.round(5).tolist()}
            dense = dense_errors(Xp, Z, tw[dense_map], area, args.dense_samples, tw, dense_cache) if args.dense_samples and same_ids else None
            out["dense_no_flip"] = summarize(dense) if dense is not None else None
            if vor and result is not None:
                dm = prep.prepared.to_working[result.markers]
                mm = np.array([model_working[int(v)] for v in result.model_vertices])
                v = voronoi_error(vor["data"], dm, vor["model"], mm)
                out["T_e"] = v["T_e"]
                out["T_e_collapsed"] = v["collapsed"]
            out["time_eval_s"] = time.perf_counter() - te
            return out

        ev = evaluate(res, res.dense)
        if matcher.zoomout:  # the same answer without the refinement, to show the stage's gain
            v2 = torch.tensor([model_working[int(v)] for v in res.model_vertices])
            plain = dense_on_original(prep, matcher.geodesics, matcher.model_index.numpy(), v2, matcher.dense_tau)[0]
            ev["unrefined"] = {k: v for k, v in evaluate(None, plain).items() if k != "errors_flip_allowed"}
        row = {
            "source": src, "target": tgt, "class": cls, **({vkind: vval} if vkind else {}),
            **({"removed_area": removed_area} if kept is not None else {}), **ev, "orientation": res.orientation,
            "time_template_or_cache_s": t1 - t0, "time_match_s": t2 - t1,
            "timings": {k: round(float(v), 4) for k, v in res.timings.items()}, "info": {k: v for k, v in res.info.items() if k != "repairs"},
            "repairs": res.info["repairs"],
            "published": {k: v["feature_summary"]["mean"] for k, v in p["algorithms"].items() if "feature_summary" in v},
            "published_dense": {k: v["fine_1024_no_flip"]["mean"] for k, v in p["algorithms"].items() if "fine_1024_no_flip" in v},
        }
        line = (f"[{i + 1}/{len(jobs)}] {src}->{tgt}" + (f" {vkind}={vval}" if vkind else "") + ":"
                + (f" flip-allowed {ev['feature_flip_allowed']['mean']:.4f} no-flip {ev['feature_no_flip']['mean']:.4f} "
                   f"(flipped={ev['flipped']})" if "flipped" in ev else "")
                + (f" (unrefined {ev['unrefined']['feature_flip_allowed']['mean']:.4f})"
                   if "flipped" in ev and "unrefined" in ev else "")
                + (f" T_e {ev['T_e']:.3f}" if "T_e" in ev else "") + f"; match {t2 - t1:.1f}s")
        if args.units_check:
            from pgse_torch.crosscheck import UnitsCheck

            tu = time.perf_counter()
            op = UnitsCheck(matcher)(prep, res)
            u_time = time.perf_counter() - tu
            row["units"] = {**{k: v for k, v in evaluate(None, op.labels).items() if k != "errors_flip_allowed"},
                            "units": op.units, "disagreement": op.disagreement, "flagged": op.flagged,
                            "time_match_s": u_time, "orientation": op.result.orientation}
            line += (f" | {op.units}: " + (f"no-flip {row['units']['feature_no_flip']['mean']:.4f}"
                                           f"{' M' if row['units']['flipped'] else ''} " if "flipped" in row["units"] else "")
                     + f"disagreement {op.disagreement:.3f}{' FLAGGED' if op.flagged else ''} {u_time:.1f}s")
        if args.gmds:
            tg = time.perf_counter()
            gres = GMDSMatcher(matcher)(prep)
            g_time = time.perf_counter() - tg + prep.timings["prepare"] + prep.timings["geodesics"]
            row["gmds"] = {**evaluate(gres, gres.dense), "time_match_s": g_time, "orientation": gres.orientation,
                           "stress": gres.info["gmds"]["stress"], "collapsed_markers": gres.info["gmds"]["collapsed_markers"]}
            line += " | GMDS" + (f" {row['gmds']['feature_flip_allowed']['mean']:.4f}" if "flipped" in row["gmds"] else "") + (
                f" T_e {row['gmds']['T_e']:.3f}" if "T_e" in row["gmds"] else "") + f" {g_time:.1f}s"
        if args.pyfm:
            from peer_pyfm import pyfm_dense_map

            pd, p_time = pyfm_dense_map(X, Z)
            row["pyfm"] = {**evaluate(None, pd), "time_match_s": p_time}
            row["time_ratio_ours_pyfm"] = (t2 - t1) / p_time
            line += f" | pyFM {row['pyfm']['feature_flip_allowed']['mean']:.4f} {p_time:.1f}s"
        pub = row["published"]
        if pub:
            line += f"; published GMDS {pub.get('BronsteinGMDS', float('nan')):.4f} BIM {pub.get('BlendedMap', float('nan')):.4f}"
        row["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        record["pairs"].append(row)
        print(line, flush=True)
        record["total_s"] = time.perf_counter() - t_start
        out_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = out_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(record, indent=1))
        os.replace(tmp, out_path)
    rows = record["pairs"]
    if rows and args.voronoi:
        print(f"  T_e ours {np.mean([r['T_e'] for r in rows]):.4f}"
              + (f", GMDS {np.mean([r['gmds']['T_e'] for r in rows]):.4f}" if args.gmds else ""))
    if rows and not args.no_features:
        ours = np.concatenate([r["errors_flip_allowed"] for r in rows])
        print("pooled (feature points, flip allowed):", summarize(ours))
        for alg in rows[0]["published"]:
            print(f"  published {alg} on the same pairs: mean of pair means {np.mean([r['published'][alg] for r in rows]):.4f}")
        print(f"  ours: mean of pair means {np.mean([r['feature_flip_allowed']['mean'] for r in rows]):.4f}, "
              f"no flip {np.mean([r['feature_no_flip']['mean'] for r in rows]):.4f}, mirrored pairs {sum(r['flipped'] for r in rows)}")


if __name__ == "__main__":
    main()
