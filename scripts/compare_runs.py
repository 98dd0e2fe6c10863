"""Compare two protocol runs pair by pair (e.g. the default against an option), as markdown.

    python scripts/compare_runs.py results/protocol_6618f85 results/isometry_a821fef \
        --names default,isometry > /tmp/compare.md

Each run is a folder of ``benchmark.py`` JSONs; files of the same experiment and dataset (halves
such as ``e5.json`` and ``e5_b.json``) are pooled. Only pairs present in both runs are compared.
Per experiment and variant (data resolution, holes): flip-allowed / no-flip error (mean of pair
means), mirrored pairs and the median match time (under whatever load each run had). Then every
pair whose mirrored status differs, or whose no-flip error differs by more than ``--delta``.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from benchmarks import run_rows


def variant(key) -> str:
    _, _, vertices, holes, name = key
    if holes is not None:
        return f"{holes:.0%} holes"
    if vertices is not None:
        return f"{vertices} vertices"
    return name or ""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_a")
    ap.add_argument("run_b")
    ap.add_argument("--names", default="A,B", help="the two runs' names in the tables")
    ap.add_argument("--delta", type=float, default=0.03, help="list pairs whose no-flip error differs by more")
    ap.add_argument("--fallback-below", type=float, default=None,
                    help="add a column: A's answer unless A's refined map scores under this (info refined_orientation), "
                         "then B's (what a design that runs B only for A's flagged answers would give)")
    args = ap.parse_args(argv)
    na, nb = args.names.split(",")
    a, b = run_rows(Path(args.run_a)), run_rows(Path(args.run_b))
    fb = args.fallback_below
    head = (f"| experiment | pairs | {na}: flip allowed / no flip / mirrored | {na}: median match | "
            f"{nb}: flip allowed / no flip / mirrored | {nb}: median match |"
            + (f" {na}, {nb} where {na}'s refined score < {fb} (taken) |" if fb is not None else ""))
    print(head)
    print("| --- | --- | --- | --- | --- | --- |" + (" --- |" if fb is not None else ""))
    diffs = []
    for exp in sorted(set(a) & set(b)):
        ra, rb = a[exp], b[exp]
        keys = [k for k in rb if k in ra]
        groups: dict = {}
        for k in keys:
            groups.setdefault(variant(k), []).append(k)
        for name, ks in sorted(groups.items()):
            def cell(rows):
                fa = statistics.fmean(rows[k]["feature_flip_allowed"]["mean"] for k in ks)
                nf = statistics.fmean(rows[k]["feature_no_flip"]["mean"] for k in ks)
                return f"{fa:.4f} / {nf:.4f} / {sum(bool(rows[k]['flipped']) for k in ks)}"

            def median_time(rows):
                return statistics.median(rows[k]["time_match_s"] for k in ks)
            label = exp[0] + ("" if exp[1].lower() == exp[0].lower() else f" {exp[1].upper()}") + (f", {name}" if name else "")
            row = f"| {label} | {len(ks)} | {cell(ra)} | {median_time(ra):.1f} s | {cell(rb)} | {median_time(rb):.1f} s |"
            if fb is not None:
                taken = {k for k in ks if ra[k]["info"].get("refined_orientation", ra[k]["orientation"]) < fb}
                both = {k: rb[k] if k in taken else ra[k] for k in ks}
                row += f" {cell(both)} ({len(taken)}) |"
            print(row)
            for k in ks:
                x, y = ra[k], rb[k]
                ex, ey = x["feature_no_flip"]["mean"], y["feature_no_flip"]["mean"]
                if bool(x["flipped"]) != bool(y["flipped"]) or abs(ex - ey) > args.delta:
                    diffs.append(f"- {label}: {k[0]} -> {k[1]}: {na} {ex:.4f}{' (mirrored)' if x['flipped'] else ''}, "
                                 f"{nb} {ey:.4f}{' (mirrored)' if y['flipped'] else ''}")
    if diffs:
        print(f"\nPairs whose mirrored status differs or whose no-flip error differs by more than {args.delta}:\n")
        print("\n".join(diffs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
