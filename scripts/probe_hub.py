"""The hub's second opinion (:class:`pgse_torch.hub.HubCheck`) on every row of an experiment: does the
route through a neutral template disagree with the direct answer where, and only where, one of
them is wrong? (A probe for issue 21.)

    python scripts/probe_hub.py results/probe_hub/scape.json --experiment scape [--shard 0/2]

Every row is matched directly with the default settings of the protocol runs (2,000 working
vertices, templates cached in results/cache) and through the hub: the data onto the hub, carried
to the target by the target's own map onto the hub (the check's, computed once per target). The
hub is a template in a neutral pose: SCAPE mesh000 for SCAPE targets, TOSCA michael0 where the target
is mesh000 itself (E4, E8), the class's mesh 0 on TOSCA (its mesh 1 where the target is mesh 0: so
michael1 for E6's michael0). Recorded per row: both routes' errors at the feature points (no flip, flip
allowed, mirrored; the protocol's, on the full-resolution target), their disagreement and the flag
(:data:`pgse_torch.hub.HUB_FLAG`), and the times. E5's rows cut their holes as the protocol runs do.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from benchmarks import SHARED, FeatureTruth, protocol_rows, protocol_template, row_data

from pgse_torch.hub import HubCheck

ROOT = Path(__file__).resolve().parents[1]


def hub_for(tgt_set: str, target: str) -> tuple[str, str]:
    """The hub's ``(set, name)`` for a target (module docstring)."""
    if tgt_set == "scape":
        return ("tosca", "michael0") if target == "mesh000" else ("scape", "mesh000")
    cls = "".join(c for c in target if c.isalpha())
    if cls == "michael" and target != "michael0":
        return "tosca", "michael0"
    ids = sorted(int(p.stem[len(cls):]) for p in (SHARED / "data" / "tosca").glob(f"{cls}*.off")
                 if p.stem[len(cls):].isdigit())
    return "tosca", f"{cls}{ids[1] if f'{cls}{ids[0]}' == target else ids[0]}"


WRONG = 0.15  # an answer is wrong: mirrored, or over this no flip (the protocol runs' count of wrong answers)


def summary(folder: Path) -> list[str]:
    """Markdown table of a folder of this probe's JSONs (``<experiment>_<shard>.json``)."""
    names = {"scape": "E2 SCAPE", "tosca": "E2 TOSCA", "e4": "E4", "e5": "E5", "e6": "E6", "e8": "E8"}
    out = ["| experiment | rows | direct: no flip / wrong / mirrored | through the hub: no flip / wrong / mirrored "
           "| wrong direct answers flagged | right direct answers flagged | both wrong |",
           "| --- | --- | --- | --- | --- | --- | --- |"]
    quant: list = []
    for e, label in names.items():
        rows = [r for f in sorted(folder.glob(f"{e}_*.json")) for r in json.loads(f.read_text())]
        if not rows:
            continue
        bad = {k: [r[k]["flipped"] or r[k]["no_flip"] > WRONG for r in rows] for k in ("direct", "hub")}
        wrong = [r for r, b in zip(rows, bad["direct"]) if b]
        right = [r for r, b in zip(rows, bad["direct"]) if not b]

        def route(k):
            return (f"{np.mean([r[k]['no_flip'] for r in rows]):.4f} / {sum(bad[k])} / "
                    f"{sum(r[k]['flipped'] for r in rows)}")

        out.append(f"| {label} | {len(rows)} | {route('direct')} | {route('hub')} | "
                   f"{sum(r['flagged'] for r in wrong)} of {len(wrong)} | {sum(r['flagged'] for r in right)} of {len(right)} "
                   f"({np.mean([r['flagged'] for r in right]):.1%}) | {sum(a and b for a, b in zip(bad['direct'], bad['hub']))} |")
        dr = np.array([r["disagreement"] for r in right])
        dw = np.array([r["disagreement"] for r in wrong])
        quant.append(f"| {label} | {np.median(dr):.3f} / {np.quantile(dr, 0.95):.3f} / {dr.max():.3f} | "
                     + (f"{dw.min():.3f} / {np.median(dw):.3f}" if len(dw) else "-") + " |")
    return out + ["", "Disagreement (the template's geodesics over its diameter; flag line 0.1):", "",
                  "| experiment | right direct answers: median / 95% / max | wrong ones: min / median |",
                  "| --- | --- | --- |"] + quant


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", help="the JSON to write (with --summary: the folder of JSONs to read)")
    ap.add_argument("--summary", action="store_true", help="print the table of a folder of this probe's JSONs")
    ap.add_argument("--experiment", choices=["scape", "tosca", "e4", "e5", "e6", "e8"], default="scape")
    ap.add_argument("--shard", default="0/1", help="i/n: every n-th target's rows from the i-th (run n processes; "
                    "one target: every n-th row)")
    args = ap.parse_args()
    if args.summary:
        print("\n".join(summary(Path(args.out))))
        return
    torch.set_num_threads(1)
    todo, src_set, tgt_set = protocol_rows(args.experiment)
    shard, shards = (int(x) for x in args.shard.split("/"))
    targets = list(dict.fromkeys(t for _, t, _, _ in todo))  # a target's rows stay in one shard (its check is built once)
    mine = set(targets[shard::shards]) if len(targets) > 1 else None
    todo = [j for n, j in enumerate(todo) if (j[1] in mine if mine is not None else n % shards == shard)]
    cache = str(ROOT / "results" / "cache")
    rows: list = []
    state: dict = {}
    for src, tgt, holes, hole_seed in todo:
        if state.get("target") != tgt:
            matcher, _ = protocol_template(tgt_set, tgt, cache)
            hub_set, hub_name = hub_for(tgt_set, tgt)
            hub, _ = protocol_template(hub_set, hub_name, cache)
            t0 = time.perf_counter()
            check = HubCheck(matcher, hub)
            state = {"target": tgt, "check": check, "hub": hub_name, "check_s": time.perf_counter() - t0,
                     "truth": FeatureTruth(tgt_set, tgt)}
        Z, pid_s, pid_t, sym, keep = row_data(src_set, src, tgt_set, tgt, holes, hole_seed)
        t0 = time.perf_counter()
        result, opinion = state["check"].match(Z)
        dt = time.perf_counter() - t0
        row = {"source": src, "target": tgt, "holes": holes, "hub_name": state["hub"], "disagreement": opinion.disagreement,
               "flagged": opinion.flagged, "time_s": dt, "direct_s": float(sum(result.timings.values())),
               "check_build_s": state["check_s"], "orientation": result.orientation}
        for name, labels in (("direct", result.dense), ("hub", opinion.labels)):
            row[name] = state["truth"].errors(labels, pid_s, pid_t, sym, keep)
        rows.append(row)
        Path(args.out).write_text(json.dumps(rows, indent=1))
        print(src, tgt, holes, f"direct {row['direct']['no_flip']:.3f}{' M' if row['direct']['flipped'] else ''} "
              f"hub {row['hub']['no_flip']:.3f}{' M' if row['hub']['flipped'] else ''} "
              f"disagreement {opinion.disagreement:.3f}{' FLAGGED' if opinion.flagged else ''} {dt:.1f}s", flush=True)


if __name__ == "__main__":
    main()
