"""Does a second solve from other markers agree with the first where the first is right, and not
where it is wrong? A flag that needs no judge (a probe for issue 21; nothing in the matcher uses it).

    python scripts/probe_seed_agreement.py results/probe_seed_agreement/scape.json --experiment scape [--shard 0/2]

Every row of the experiment (``scape``: E2's 69 SCAPE pairs; ``e5``: them with the protocol's 1% /
3% / 5% holes, cut as the protocol runs cut them; ``e8``: every other SCAPE mesh onto mesh000;
``e6``: every SCAPE mesh onto TOSCA michael0; ``e4``: TOSCA michael onto SCAPE mesh000, which are
also E7's 2,000-vertex rows) is matched with the default settings of the protocol runs (2,000 working vertices,
templates cached in results/cache) and again with ``seed=1`` (the data's farthest-point markers
start elsewhere: other markers, another CRF, the same template). Recorded per row: each answer's
error at the feature points (no flip, flip allowed, mirrored), and their disagreement, the mean
distance between the two answers' images of the source's feature points, read on the template's
working geodesics (the matcher's, normalized as the CRF's are; the images at their nearest
working vertices): a user can compute it, no truth needed. The ambiguous pose pairs are wrong under some conditions
and right under others (BENCHMARKS.md), so a second solve may land elsewhere where the first is
wrong; where the first is right, both should.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from benchmarks import FeatureTruth, protocol_rows, protocol_template, row_data

from pgse_torch import PGSEMatcher

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--experiment", choices=["scape", "e4", "e5", "e6", "e8"], default="scape")
    ap.add_argument("--seed", type=int, default=1, help="the second solve's farthest-point seed")
    ap.add_argument("--shard", default="0/1", help="i/n: every n-th row from the i-th (run n processes)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    todo, src_set, tgt_set = protocol_rows(args.experiment)
    shard, shards = (int(x) for x in args.shard.split("/"))
    todo = todo[shard::shards]
    rows: list = []
    state: dict = {}
    for src, tgt, holes, hole_seed in todo:
        if state.get("target") != tgt:
            matcher, nearest = protocol_template(tgt_set, tgt, str(ROOT / "results" / "cache"))
            state = {"target": tgt, "matcher": matcher, "nearest": nearest,
                     "other": PGSEMatcher.from_state_dict(matcher.state_dict(), seed=args.seed), "truth": FeatureTruth(tgt_set, tgt)}
        Z, pid_s, pid_t, sym, keep = row_data(src_set, src, tgt_set, tgt, holes, hole_seed)
        row = {"source": src, "target": tgt, "holes": holes}
        images = []
        for name, m in (("first", state["matcher"]), ("second", state["other"])):
            res = m(Z)
            row[name] = {**state["truth"].errors(res.dense, pid_s, pid_t, sym, keep), "orientation": float(res.orientation),
                         "decision": res.info.get("hybrid_decision")}
            images.append(res.dense[pid_s][keep])  # the template's original vertex ids
        G = state["matcher"].geodesics
        w0, w1 = (torch.from_numpy(np.asarray(state["nearest"][img], np.int64)) for img in images)
        row["disagreement"] = float(G[w0, w1].mean())
        rows.append(row)
        Path(args.out).write_text(json.dumps(rows, indent=1))
        print(src, tgt, holes, f"first {row['first']['no_flip']:.3f} second {row['second']['no_flip']:.3f} "
              f"disagreement {row['disagreement']:.3f}", flush=True)


if __name__ == "__main__":
    main()
