"""The fast mode's rows (benchmark.py --geodesics dijkstra, any split of E2 / E4 files) against the
default's rows of the same pairs in a protocol run.

    python scripts/compare_fast_mode.py results/fast_88bac96 results/protocol_54b8903

Per experiment: the pairs in both, feature-point error flip allowed / no flip / mirrored pairs, and
the median match time of each (each run's own load).
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path


def rows(files) -> dict:
    out = {}
    for f in files:
        for r in json.loads(Path(f).read_text())["pairs"]:
            out[(r["source"], r["target"])] = r
    return out


def main() -> None:
    fast, default = Path(sys.argv[1]), Path(sys.argv[2])
    for name, stem in [("E2 SCAPE", "e2_scape"), ("E2 TOSCA", "e2_tosca"), ("E4", "e4")]:
        a, b = rows(sorted(fast.glob(f"{stem}*.json"))), rows(sorted(default.glob(f"{stem}.json")))
        keys = [k for k in a if k in b]
        if not keys:
            continue

        def mean(run, key):
            return statistics.mean(run[k][key]["mean"] for k in keys)

        def median_time(run):
            return statistics.median(run[k]["time_match_s"] for k in keys)

        print(f"{name}: {len(keys)} pairs; fast {mean(a, 'feature_flip_allowed'):.4f} / {mean(a, 'feature_no_flip'):.4f} / "
              f"{sum(a[k]['flipped'] for k in keys)} mirrored, median match {median_time(a):.1f} s; default "
              f"{mean(b, 'feature_flip_allowed'):.4f} / {mean(b, 'feature_no_flip'):.4f} / {sum(b[k]['flipped'] for k in keys)} "
              f"mirrored, median match {median_time(b):.1f} s")
        for k in keys:
            if a[k]["flipped"] != b[k]["flipped"]:
                print(f"  {k[0]} -> {k[1]}: no flip {b[k]['feature_no_flip']['mean']:.4f} -> {a[k]['feature_no_flip']['mean']:.4f}"
                      f"{' (mirrored)' if a[k]['flipped'] else ''}")


if __name__ == "__main__":
    main()
