"""Two hubs voting (:class:`pgse_torch.hub.HubCheck` with a second hub): on the rows where the
first hub disagrees with the direct answer, does a second hub side with the right route? (A probe
for issue 21.)

    python scripts/probe_hub_vote.py results/probe_hub_vote/e5.json --experiment e5 [--rows flagged|all]

The rule (``HubCheck(matcher, hub, second)``): where the first hub agrees with the direct answer,
nothing else is asked (so ``--rows flagged`` reads those rows from ``scripts/probe_hub.py``'s
results, results/probe_hub/, and runs only the others); else the second hub's route is compared
with both: agreeing with the direct answer keeps it, with the first hub's route corrects it to the
hubs' map refined by ZoomOut, with neither leaves it split (flagged). The hubs, fixed before any
run: the two null poses of the shared data, SCAPE mesh000 then TOSCA michael0, the target left
out; where the target is one of them, the other, then the next mesh of the target's own set
(mesh001, michael1). Recorded per row: the direct answer's, the first hub's and the answer's errors
at the feature points (the protocol's), the verdict and the routes' disagreements.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from benchmarks import FeatureTruth, protocol_rows, protocol_template, row_data

from pgse_torch import PGSEMatcher
from pgse_torch.hub import HUB_FLAG, HubCheck

ROOT = Path(__file__).resolve().parents[1]
NULL_POSES = (("scape", "mesh000"), ("tosca", "michael0"))


def hubs_for(tgt_set: str, target: str, n: int = 2) -> list[tuple[str, str]]:
    """The ``n`` hubs of a human target: the null poses but the target, then the target's own set's
    meshes in order (mesh001, mesh002, ...; michael1, ...), the target left out."""
    hubs = [h for h in NULL_POSES if h != (tgt_set, target)]
    k = 1
    while len(hubs) < n:
        h = (tgt_set, f"mesh{k:03d}" if tgt_set == "scape" else f"michael{k}")
        if h[1] != target and h not in hubs:
            hubs.append(h)
        k += 1
    return hubs


#: E7's variants as ``benchmark.py --dataset e7`` runs them (its default --resolutions and --e7-holes)
E7_VARIANTS = (("data_vertices", 4000), ("data_vertices", 2000), ("data_vertices", 1000), ("holes", 0.03))


def e7_rows() -> tuple[list, str, str]:
    """E7's rows: ``([(source, target, holes, hole seed, data vertices or None)], source set, target set)``."""
    pairs, src_set, tgt_set = protocol_rows("e4")
    rows = [(src, tgt, val if kind == "holes" else 0.0, n * len(E7_VARIANTS) + k, val if kind == "data_vertices" else None)
            for n, (src, tgt, _, _) in enumerate(pairs) for k, (kind, val) in enumerate(E7_VARIANTS)]
    return rows, src_set, tgt_set


WRONG = 0.15  # an answer is wrong: mirrored, or over this no flip (as in probe_hub.py)
NAMES = {"scape": "E2 SCAPE", "tosca": "E2 TOSCA", "e3": "E3", "e4": "E4", "e5": "E5", "e6": "E6", "e7": "E7",
         "e8": "E8"}


def pooled(folder: Path, experiment: str) -> list[dict]:
    """Every row of an experiment with the vote's answer: this probe's rows (``<experiment>_*.json``
    in ``folder``, or in ``folder/<experiment>_all`` where every row ran), and for the rows where the
    first hub agreed (not run again: the vote cannot change them), results/probe_hub's, answer = direct."""
    every = sorted((folder / f"{experiment}_all").glob("*.json"))
    mine = [r for f in (every or sorted(folder.glob(f"{experiment}_*.json"))) for r in json.loads(f.read_text())]
    if every or experiment in ("e3", "e7"):
        return mine
    first = [r for f in sorted((ROOT / "results" / "probe_hub").glob(f"{experiment}_*.json")) for r in json.loads(f.read_text())]
    voted = {(r["source"], r["target"], r["holes"]): r for r in mine}
    out = []
    for r in first:
        key = (r["source"], r["target"], r["holes"])
        if r["flagged"]:
            out.append(voted[key])  # KeyError: a flagged row this probe has not run
        else:
            out.append({"source": r["source"], "target": r["target"], "holes": r["holes"], "verdict": "agrees",
                        "flagged": False, "direct": r["direct"], "hub": r["hub"], "answer": r["direct"]})
    return out


def summary(folder: Path, over: Path | None = None) -> list[str]:
    """Markdown table of the vote over every row of each experiment in ``folder`` (with ``over``: the
    rows of ``over``, those ``folder`` has replaced by its own)."""
    out = ["| experiment | rows | direct: no flip / wrong / mirrored | the vote's answer: no flip / wrong / mirrored "
           "| agrees / corrected / confirmed / kept / split | wrong answers flagged | right answers flagged |",
           "| --- | --- | --- | --- | --- | --- | --- |"]
    for e, label in NAMES.items():
        try:
            rows = pooled(over or folder, e) or (pooled(folder, e) if over is not None else [])
        except KeyError:
            continue
        if over is not None:
            mine = {(r["source"], r["target"], r["holes"], r.get("data_vertices")): r
                    for f in sorted(folder.glob(f"{e}_*.json")) for r in json.loads(f.read_text())}
            rows = [mine.get((r["source"], r["target"], r["holes"], r.get("data_vertices")), r) for r in rows]
        if not rows:
            continue

        def bad(r, k):
            return r[k]["flipped"] or r[k]["no_flip"] > WRONG

        def route(k):
            return (f"{np.mean([r[k]['no_flip'] for r in rows]):.4f} / {sum(bad(r, k) for r in rows)} / "
                    f"{sum(r[k]['flipped'] for r in rows)}")

        verdicts = " / ".join(str(sum(r["verdict"] == v for r in rows))
                              for v in ("agrees", "corrected", "confirmed", "kept", "split"))
        for r in rows:  # the opinion's flag, from its verdict (the first runs recorded it by an earlier rule)
            if r.get("ask") != "all":
                r["flagged"] = asked_flag(r)
        wrong = [r for r in rows if bad(r, "answer")]
        right = [r for r in rows if not bad(r, "answer")]
        out.append(f"| {label} | {len(rows)} | {route('direct')} | {route('answer')} | {verdicts} | "
                   f"{sum(r['flagged'] for r in wrong)} of {len(wrong)} | {sum(r['flagged'] for r in right)} of "
                   f"{len(right)} ({np.mean([r['flagged'] for r in right]):.1%}) |")
    return out


def vote_asked(r: dict) -> int:
    """How many hubs the vote (``ask="needed"``) asked on a row, from its verdict and the disagreements
    it recorded (``ask="all"`` rows record every hub: this counts the vote's)."""
    n = len(r["hubs"])
    d = r.get("disagreements", {"direct/0": 0})
    if r["verdict"] in ("agrees", "disagrees"):
        return 1
    if r["verdict"] in ("kept", "split"):
        return n
    if r["verdict"] == "confirmed":  # the second later hub for the direct answer
        return next(k + 1 for k in range(1, n) if sum(d[f"direct/{j}"] <= HUB_FLAG for j in range(1, k + 1)) == 2)
    # corrected by the first pair of hubs that agree with each other against the direct answer
    return next(k + 1 for k in range(1, n) if d[f"direct/{k}"] > HUB_FLAG and any(
        d[f"{j}/{k}"] <= HUB_FLAG for j in range(k) if d[f"direct/{j}"] > HUB_FLAG))


def asked_flag(r: dict) -> bool:
    """The flag of ``ask="needed"``: not every hub the vote asked agrees with the answer."""
    return r["verdict"] in ("disagrees", "kept", "split", "confirmed") or (r["verdict"] == "corrected"
                                                                         and vote_asked(r) > 2)


def majority_asked(r: dict) -> int:
    """How many hubs ``ask="majority"`` matches on an ``ask="all"`` row: in order until most agree
    with the answer or can no longer, and at least those the vote asked."""
    n, key = len(r["hubs"]), "answer" if r["verdict"] == "corrected" else "direct"
    agree = k = 0
    while k < n and not (2 * agree > n or 2 * (agree + n - k) <= n):
        agree += r["disagreements"][f"{key}/{k}"] <= HUB_FLAG
        k += 1
    return max(k, vote_asked(r))


def agreeing_hubs(r: dict) -> int:
    """How many hubs agree with the answer given (an ``ask="all"`` row)."""
    key = "answer" if r["verdict"] == "corrected" else "direct"
    return sum(r["disagreements"][f"{key}/{k}"] <= HUB_FLAG for k in range(len(r["hubs"])))


#: the flags compared on ``ask="all"`` rows: as the vote asks (``ask="needed"``), unless every hub
#: agrees (``"all"``), unless most hubs agree, and the vote's flag or unless most agree (``"majority"``:
#: fixed after E5's rows and before E3's, which are held out from it)
FLAG_RULES = {"needed": asked_flag, "all": lambda r: agreeing_hubs(r) < len(r["hubs"]),
              "most agree": lambda r: 2 * agreeing_hubs(r) <= len(r["hubs"]),
              "majority": lambda r: asked_flag(r) or 2 * agreeing_hubs(r) <= len(r["hubs"])}


def flag_table(folder: Path) -> list[str]:
    """Markdown table of the flag rules (:data:`FLAG_RULES`) on a folder of ``--ask all`` rows, each
    experiment and all pooled: wrong answers flagged, right answers flagged."""
    out = ["| experiment | rows | wrong (mirrored) | hub matches per row: needed / majority | " + " | ".join(
        f"{k}: wrong flagged / right flagged" for k in FLAG_RULES) + " |",
           "| --- | --- | --- | --- |" + " --- |" * len(FLAG_RULES)]
    pool: list = []
    counts: list = []
    for e, label in [*NAMES.items(), ("pooled", "pooled (E3 not)")]:
        rows = pool if e == "pooled" else [r for f in sorted(folder.glob(f"{e}_*.json")) + sorted((folder / f"{e}_all").glob("*.json"))
                                           for r in json.loads(f.read_text())]
        if not rows:
            continue
        if e != "pooled" and e != "e3":  # E3 is held out: not pooled
            pool.extend(rows)
        wrong = [r for r in rows if r["answer"]["flipped"] or r["answer"]["no_flip"] > WRONG]
        right = [r for r in rows if not (r["answer"]["flipped"] or r["answer"]["no_flip"] > WRONG)]
        cells = [f"{sum(map(rule, wrong))} of {len(wrong)} / {sum(map(rule, right))} ({np.mean([rule(r) for r in right]):.1%})"
                 for rule in FLAG_RULES.values()]
        out.append(f"| {label} | {len(rows)} | {len(wrong)} ({sum(r['answer']['flipped'] for r in wrong)}) | "
                   f"{np.mean([vote_asked(r) for r in rows]):.2f} / {np.mean([majority_asked(r) for r in rows]):.2f} | "
                   + " | ".join(cells) + " |")
        counts.append((label, wrong, right))
    n = max(len(r["hubs"]) for _, w, ok in counts for r in w + ok)
    out += ["", "How many hubs agree with the answer given, wrong answers / right answers:", "",
            "| experiment | " + " | ".join(f"{k} agree" for k in range(n + 1)) + " |", "| --- |" + " --- |" * (n + 1)]
    for label, wrong, right in counts:
        out.append(f"| {label} | " + " | ".join(f"{sum(agreeing_hubs(r) == k for r in wrong)} / "
                                             f"{sum(agreeing_hubs(r) == k for r in right)}" for k in range(n + 1)) + " |")
    return out


def e3_rows() -> tuple[list, str, str]:
    """E3's rows (E2 SCAPE's pairs, the data at each of ``benchmark.py``'s default --resolutions), as
    :func:`e7_rows` gives them."""
    pairs, src_set, tgt_set = protocol_rows("scape")
    return [(src, tgt, 0.0, 0, n) for src, tgt, _, _ in pairs for n in (4000, 2000, 1000)], src_set, tgt_set


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--experiment", choices=["scape", "e3", "e4", "e5", "e6", "e7", "e8"], default="scape",
                    help="e7: E4's pairs with the data at 4,000 / 2,000 / 1,000 working vertices and with 3%% holes, "
                         "as benchmark.py --dataset e7 cuts them; e3: E2 SCAPE's pairs with the data at 4,000 / "
                         "2,000 / 1,000 (neither has results/probe_hub rows: use --rows all)")
    ap.add_argument("--rows", choices=["flagged", "all", "unsettled"], default="flagged",
                    help="flagged: only the rows where results/probe_hub/ has the first hub disagreeing; unsettled: "
                         "only those two hubs left kept or split (results/probe_hub_vote/, for --hubs 3)")
    ap.add_argument("--hubs", type=int, default=2, help="how many hubs (hubs_for)")
    ap.add_argument("--ask", choices=["needed", "all"], default="needed",
                    help="HubCheck(ask=...): all asks every hub on every row and records every route's errors")
    ap.add_argument("--over", default=None, help="with --summary: the folder of a run this one's rows replace (--rows unsettled)")
    ap.add_argument("--shard", default="0/1", help="i/n: every n-th target's rows from the i-th")
    ap.add_argument("--summary", action="store_true", help="print the table of a folder of this probe's JSONs (OUT)")
    ap.add_argument("--flags", action="store_true", help="print the flag rules' table of a folder of --ask all JSONs (OUT)")
    args = ap.parse_args()
    if args.summary:
        print("\n".join(summary(Path(args.out), args.over and Path(args.over))))
        return
    if args.flags:
        print("\n".join(flag_table(Path(args.out))))
        return
    torch.set_num_threads(1)
    todo, src_set, tgt_set = (e7_rows() if args.experiment == "e7" else e3_rows() if args.experiment == "e3"
                              else protocol_rows(args.experiment))
    todo = [j if len(j) == 5 else (*j, None) for j in todo]  # (source, target, holes, hole seed, data vertices)
    if args.rows == "flagged":
        first = [r for f in sorted((ROOT / "results" / "probe_hub").glob(f"{args.experiment}_*.json"))
                 for r in json.loads(f.read_text())]
        wanted = {(r["source"], r["target"], r["holes"]) for r in first if r["flagged"]}
        todo = [j for j in todo if (j[0], j[1], j[2]) in wanted]
    elif args.rows == "unsettled":
        wanted = {(r["source"], r["target"], r["holes"], r.get("data_vertices"))
                for r in pooled(ROOT / "results" / "probe_hub_vote", args.experiment) if r["verdict"] in ("kept", "split")}
        todo = [j for j in todo if (j[0], j[1], j[2], j[4]) in wanted]
    shard, shards = (int(x) for x in args.shard.split("/"))
    targets = list(dict.fromkeys(j[1] for j in todo))
    mine = set(targets[shard::shards]) if len(targets) > 1 else None  # one target: every n-th row
    todo = [j for n, j in enumerate(todo) if (j[1] in mine if mine is not None else n % shards == shard)]
    cache = str(ROOT / "results" / "cache")
    rows: list = []
    state: dict = {}
    for src, tgt, holes, hole_seed, data_vertices in todo:
        if state.get("target") != tgt:
            matcher, _ = protocol_template(tgt_set, tgt, cache)
            names = hubs_for(tgt_set, tgt, args.hubs)
            hubs = [protocol_template(s, n, cache)[0] for s, n in names]
            state = {"target": tgt, "check": HubCheck(matcher, *hubs, ask=args.ask), "hubs": [n for _, n in names],
                     "truth": FeatureTruth(tgt_set, tgt)}
        Z, pid_s, pid_t, sym, keep = row_data(src_set, src, tgt_set, tgt, holes, hole_seed)
        check = state["check"]
        if data_vertices is not None:  # the data at another working resolution (the hubs prepare their own)
            # the target's maps onto the hubs do not depend on the data
            check = HubCheck(PGSEMatcher.from_state_dict(check.matcher.state_dict(), target_vertices=data_vertices),
                             *(r.hub for r in check.routes), maps=check.maps(), ask=args.ask)
        t0 = time.perf_counter()
        result, opinion = check.match(Z)
        dt = time.perf_counter() - t0
        row = {"source": src, "target": tgt, "holes": holes, "data_vertices": data_vertices, "hubs": state["hubs"],
               "ask": args.ask, "verdict": opinion.verdict,
               "flagged": opinion.flagged, "disagreements": opinion.disagreements, "time_s": dt}
        for name, labels in (("direct", result.dense), ("hub", opinion.labels), ("answer", opinion.answer)):
            row[name] = state["truth"].errors(labels, pid_s, pid_t, sym, keep)
        row["routes"] = [None if labels is None else state["truth"].errors(labels, pid_s, pid_t, sym, keep)
                         for labels in opinion.route_labels]
        rows.append(row)
        Path(args.out).write_text(json.dumps(rows, indent=1))
        print(src, tgt, holes, opinion.verdict, " ".join(
            f"{k} {row[k]['no_flip']:.3f}{' M' if row[k]['flipped'] else ''}" for k in ("direct", "hub", "answer")),
            {k: round(v, 3) for k, v in opinion.disagreements.items()}, f"{dt:.1f}s", flush=True)


if __name__ == "__main__":
    main()
