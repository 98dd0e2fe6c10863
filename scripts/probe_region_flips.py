"""Are the E5 answers that are neither right nor a clean twin (errors 0.13-0.25) *mixtures* of the
truth and one of its twins, and does the CRF itself prefer the consistent answer once the mixture's
regions are put back? (A probe for issue 21; nothing in the matcher uses it.)

    python scripts/probe_region_flips.py results/probe_region_flips.json [--regions 6] [--shard 0/2] [--limit N]

Every E5 row of ``--run`` (SCAPE pairs with 1% / 3% / 5% holes, the protocol's cuts, 2,000 working
vertices, default settings, templates cached in results/cache) is matched with default settings. At
the isometry decision's first call, the first answer ``v`` (polished) is split into ``--regions``
regions (each marker to the nearest of the first farthest-point markers, by the data's geodesics),
and for every template mode ``M`` and every set of regions, the recombined answer (``M(v)`` on those
regions, ``v`` elsewhere) is scored by the CRF (:meth:`~pgse_torch.potentials.CRFBatch.score`) and
by its true marker error (SCAPE meshes share vertex ids). Recorded per row: the first answer's
error and score, the best recombination by the truth (the oracle: is it a mixture of modes at all?)
and the recombination the CRF scores highest, with its error. The oracle's recombination and the
CRF's are also solved again in their basins (both rounds with every marker's round-1 states within
``mode_basin`` of its recombined vertex, as a mode's image is) and polished: their scores and errors
then (``oracle_solved``, ``crf_solved``) say whether the CRF would prefer the unmixed answer once it
is settled, which a search over recombinations needs.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

import numpy as np
import torch
from benchmarks import SHARED, cut_holes, protocol_pairs, protocol_template

from pgse_torch import load_mesh
from pgse_torch.handedness import isometry as I
from pgse_torch.handedness.modes import guided_masks
from pgse_torch.handedness.polish import polish

ROOT = Path(__file__).resolve().parents[1]
HOLES = [0.01, 0.03, 0.05]


def regions_of(dz: np.ndarray, count: int) -> np.ndarray:
    """``(K,)`` region of each marker: the nearest of the first ``count`` markers (the markers are in
    farthest-point order, so those are the data's extremities first)."""
    return np.argmin(np.asarray(dz)[:, :count], axis=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--run", default=str(ROOT / "results" / "protocol_4654faa" / "e5.json"))
    ap.add_argument("--regions", type=int, default=6)
    ap.add_argument("--limit", type=int, default=1000)
    ap.add_argument("--shard", default="0/1", help="i/n: every n-th row from the i-th")
    ap.add_argument("--only", default="", help="only these rows, e.g. mesh035:mesh047:0.01,mesh059:mesh052:0.03")
    args = ap.parse_args()
    torch.set_num_threads(1)
    done = json.loads(Path(args.run).read_text())["pairs"]
    jobs = [(r["source"], r["target"], r["holes"], r["flipped"], r["feature_no_flip"]["mean"]) for r in done]
    if args.only:
        wanted = {(s, t, float(h)) for s, t, h in (x.split(":") for x in args.only.split(","))}
        jobs = [j for j in jobs if (j[0], j[1], j[2]) in wanted]
    shard, shards = (int(x) for x in args.shard.split("/"))
    jobs = jobs[:args.limit][shard::shards]
    pairs, src_set, tgt_set = protocol_pairs("e5")
    position = {(p["source"], p["target"]): n for n, p in enumerate(pairs)}
    state: dict = {}
    orig = I._decide

    def spy(ctx, sol, batch, preps, scores, rows, schedule, finish=True):
        rows = list(rows)
        if "first" not in state:  # the first call: the first answers
            i = rows[0]
            prep = preps[i]
            G = ctx.template.geodesics
            truth = torch.from_numpy(state["truth_working"][prep.prepared.index[prep.markers]])
            v = sol.v2[i].clone()
            reg = regions_of(prep.dz, args.regions)
            err = lambda u: float(G[u, truth].mean())  # noqa: E731
            base = batch.score(v, i)
            combos = []
            for m, mode in enumerate(ctx.modes):
                image = mode[v]
                for subset in itertools.product([0, 1], repeat=args.regions):
                    if not any(subset):
                        continue
                    take = torch.from_numpy(np.asarray(subset, bool)[reg])
                    u = torch.where(take, image, v)
                    combos.append({"mode": m, "regions": list(subset), "error": err(u),
                                   "score": batch.score(u, i) - base})
            state["first"] = {"error": err(v), "combos": len(combos),
                              "oracle": min(combos, key=lambda c: c["error"]) if combos else None,
                              "crf": max(combos, key=lambda c: c["score"]) if combos else None,
                              "full_modes": [c for c in combos if all(c["regions"])]}

            def settled(c):  # the recombination solved again in its basin and polished
                take = torch.from_numpy(np.asarray(c["regions"], bool)[reg])
                u = torch.where(take, ctx.modes[c["mode"]][v], v)
                one = batch.row(i)
                s = ctx.rounds.solve(one, state_mask=guided_masks(ctx.template, u[None], ctx.settings.mode_basin))
                polish(ctx, one, prep, s.v1, s.v2, s.conf)
                return {"error": err(s.v2[0]), "score": batch.score(s.v2[0], i) - base}
            if combos and args.only:
                state["first"]["oracle_solved"] = settled(state["first"]["oracle"])
                state["first"]["crf_solved"] = settled(state["first"]["crf"])
        return orig(ctx, sol, batch, preps, scores, rows, schedule, finish)

    I._decide = spy
    cache = str(ROOT / "results" / "cache")
    out, matcher = [], None
    for src, tgt, holes, flipped, no_flip in jobs:
        if matcher is None or state.get("target") != tgt:
            matcher, nearest = protocol_template(tgt_set, tgt, cache)
            state.update(target=tgt, truth_working=nearest)
        Z = load_mesh(SHARED / "data" / src_set / f"{src}.off")
        Z, _ = cut_holes(Z, holes, seed=position[(src, tgt)] * len(HOLES) + HOLES.index(holes))
        state.pop("first", None)
        res = matcher(Z)
        out.append({"source": src, "target": tgt, "holes": holes, "flipped": flipped, "no_flip": no_flip,
                    "decision": res.info.get("hybrid_decision"), **state.get("first", {})})
        Path(args.out).write_text(json.dumps(out, indent=1))
        f = state.get("first", {})
        if f.get("oracle"):
            print(src, tgt, holes, f"first {f['error']:.3f} oracle {f['oracle']['error']:.3f} "
                  f"crf {f['crf']['error']:.3f} ({f['crf']['score']:+.1f})", flush=True)


if __name__ == "__main__":
    sys.exit(main())
