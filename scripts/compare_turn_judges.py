"""Which benchmark pairs does a change of the turn search's judge touch? Runs the default matcher
(match only, no evaluation) and records, per pair, the candidates of the turn search with their
orientation scores, the judge's choice of this code (tolerant curvature discrepancy,
``TURN_CURVATURE_TOLERANCE``) and the choice the previous judge (9b5eb1e: the plain discrepancy,
the same 5% rule) makes on the same candidates, and, where the vertex ids correspond (within
SCAPE, within a TOSCA class), each candidate's mean marker error against the truth.

The candidates do not depend on the judge, so a pair whose two choices agree has the same answer
as a benchmark run of the previous judge: only the pairs whose choices differ need a new
benchmark run (``scripts/benchmark.py --pairs ...``), pooled with ``~`` by report.py.

    python scripts/compare_turn_judges.py --dataset scape --out results/turn_judges_scape.json

Needs ../shared. Same matcher settings as benchmark.py's defaults (2,000 vertices, K=100, L=150).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import pgse_torch.matcher as M  # noqa: E402
from pgse_torch import PGSEMatcher, load_mesh  # noqa: E402
from pgse_torch.dense import dense_labels  # noqa: E402
from pgse_torch.mesh import vertex_areas  # noqa: E402
from pgse_torch.orientation import curvature_discrepancy, mean_curvature  # noqa: E402

SHARED = ROOT.parent / "shared"
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_matcher import machine  # noqa: E402
from benchmark import protocol_pairs  # noqa: E402
from diagnose_pair import truth_markers  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", choices=["tosca", "scape", "e4"], required=True)
    ap.add_argument("--pairs", default="", help="source:target,... (default: all of the protocol's)")
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--offset", type=int, default=0)
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    if not (SHARED / "data").is_dir():
        sys.exit(f"../shared/data not found at {SHARED / 'data'}: nothing to compare")
    pub, src_set, tgt_set = protocol_pairs(args.dataset)
    pairs = [(p["source"], p["target"]) for p in pub]
    if args.pairs:
        want = [tuple(x.split(":")) for x in args.pairs.split(",")]
        pairs = [p for p in pairs if p in want]
    pairs = pairs[args.offset::args.every]
    mach = machine()
    record = {"dataset": args.dataset, "commit": mach["commit"], "machine": mach, "tolerance": M.TURN_CURVATURE_TOLERANCE,
              "when": time.strftime("%Y-%m-%d %H:%M:%S"), "pairs": []}
    for src, tgt in pairs:
        X = load_mesh(SHARED / "data" / tgt_set / f"{tgt}.off")
        Z = load_mesh(SHARED / "data" / src_set / f"{src}.off")
        m = PGSEMatcher.from_mesh(X, cache_dir=args.cache_dir, num_model_samples=150, model_target_vertices=2000,
                                  target_vertices=2000)
        prep = m.prepare(Z)
        seen = {"on": False, "answer": None, "cands": []}
        orientation, turn_search = m._orientation, m._turn_search

        def spy(p, v2):
            s = orientation(p, v2)
            if seen["on"]:
                seen["cands"].append(v2.clone())
            return s

        def spied_turn_search(i, p, v1, v2, *rest):
            seen["on"], seen["answer"] = True, v2[i].clone()
            try:
                return turn_search(i, p, v1, v2, *rest)
            finally:
                seen["on"] = False

        m._orientation, m._turn_search = spy, spied_turn_search
        t0 = time.perf_counter()
        res = m.match_prepared([prep])[0]
        t_match = time.perf_counter() - t0
        info = res.info
        cands = seen["cands"]
        assert len(cands) == info["turn_candidates"], (len(cands), info["turn_candidates"])
        # the previous judge on the same candidates: plain discrepancy, the same rule
        G, pm = m.geodesics, prep.prepared
        hz = mean_curvature(pm.vertices, pm.faces, time=M.TURN_CURVATURE_TIME)
        hx = m._model_curvature()
        areas = vertex_areas(pm.vertices, pm.faces)
        fields = torch.from_numpy(prep.fields)

        def plain(v):
            return curvature_discrepancy(hz, hx, dense_labels(fields, G[v], tau=m.dense_tau)[0].numpy(), areas)

        ori = info["turn_orientations"]
        old_cd = {j: plain(cands[j]) for j in range(len(cands)) if ori[j] >= m.orientation_min}
        old_answer = plain(seen["answer"])
        old = M._turn_choice(old_answer, old_cd, m.turn_margin)
        row = {"source": src, "target": tgt, "choice": info["turn_choice"], "previous_choice": -1 if old is None else int(old),
               "orientation_before_turn": info["orientation_before_turn"], "orientations": ori,
               "discrepancies": info["turn_discrepancies"], "answer_discrepancy": info["curvature_discrepancy_before_turn"],
               "previous_discrepancies": [round(old_cd[j], 5) if j in old_cd else float("nan") for j in range(len(cands))],
               "previous_answer_discrepancy": old_answer, "time_match_s": t_match}
        if src_set == tgt_set:  # vertex ids correspond: each candidate's mean marker error
            truth = truth_markers(m, X, prep)
            row["answer_error"] = float(G[seen["answer"], truth].mean())
            row["errors"] = [round(float(G[c, truth].mean()), 4) for c in cands]
        record["pairs"].append(row)
        Path(args.out).write_text(json.dumps(record, indent=1))
        flag = "CHANGED" if row["choice"] != row["previous_choice"] else ""
        print(f"{src} -> {tgt}: choice {row['choice']} (previous {row['previous_choice']}) {flag}  {t_match:.1f} s", flush=True)


if __name__ == "__main__":
    main()
