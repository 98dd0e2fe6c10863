"""The units' second opinion on every row of a ``benchmark.py --units-check`` run: how often the flag
(the two geodesic units' answers disagree, :class:`pgse_torch.crosscheck.UnitsCheck`) catches a
wrong answer, how often it flags a right one, and the other unit's own figures.

    python scripts/units_flags.py results/units_e43800a > results/units_e43800a/flags.md

Reads the folder's ``<experiment>.json`` and ``<experiment>_b.json`` (each experiment's halves,
pooled; E2 SCAPE / TOSCA, E3-E8, whichever the folder has). A wrong answer: mirrored, or over 0.15 no flip (the protocol runs' count of wrong answers).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

WRONG = 0.15
NAMES = {"e2_scape": "E2 SCAPE", "e2_tosca": "E2 TOSCA", "e4": "E4", "e5": "E5", "e6": "E6", "e7": "E7", "e3": "E3",
         "e8": "E8"}


def bad(r: dict) -> bool:
    return bool(r["flipped"] or r["feature_no_flip"]["mean"] > WRONG)


def rows_of(folder: Path, name: str) -> list:
    out = []
    for f in (folder / f"{name}.json", folder / f"{name}_b.json"):
        if f.exists():
            out += json.loads(f.read_text())["pairs"]
    return out


def tables(folder: Path) -> list[str]:
    flags = ["| experiment | rows | wrong answers (mirrored) | wrong flagged | right flagged | "
             "wrong unflagged: the other unit wrong alike |", "| --- | --- | --- | --- | --- | --- |"]
    units = ["| experiment | diameter (default): flip allowed / no flip / wrong / mirrored | "
             "area: flip allowed / no flip / wrong / mirrored |", "| --- | --- | --- |"]
    dis = ["| experiment | right answers: median / 95% / max | wrong answers: min / median |", "| --- | --- | --- |"]
    totals = np.zeros(4, int)
    missed: list[str] = []
    for name, label in NAMES.items():
        rows = [r for r in rows_of(folder, name) if "units" in r]
        if not rows:
            continue
        wrong = [r for r in rows if bad(r)]
        right = [r for r in rows if not bad(r)]
        wf = sum(r["units"]["flagged"] for r in wrong)
        rf = sum(r["units"]["flagged"] for r in right)
        both = sum(bad(r["units"]) for r in wrong if not r["units"]["flagged"])
        totals += [len(wrong), wf, len(right), rf]
        flags.append(f"| {label} | {len(rows)} | {len(wrong)} ({sum(r['flipped'] for r in wrong)}) | {wf} of {len(wrong)} | "
                     f"{rf} of {len(right)} ({rf / max(len(right), 1):.1%}) | {both} |")
        missed += [f"{label} {r['source']} -> {r['target']}" + "".join(f" {k} {r[k]}" for k in ("holes", "data_vertices") if k in r)
                   + f": {r['feature_no_flip']['mean']:.3f}{' mirrored' if r['flipped'] else ''}, area "
                   f"{r['units']['feature_no_flip']['mean']:.3f}{' mirrored' if r['units']['flipped'] else ''}, "
                   f"disagreement {r['units']['disagreement']:.3f}" for r in wrong if not r["units"]["flagged"]]

        def figures(get) -> str:
            got = [get(r) for r in rows]
            return (f"{np.mean([g['feature_flip_allowed']['mean'] for g in got]):.4f} / "
                    f"{np.mean([g['feature_no_flip']['mean'] for g in got]):.4f} / {sum(bad(g) for g in got)} / "
                    f"{sum(g['flipped'] for g in got)}")

        units.append(f"| {label} | {figures(lambda r: r)} | {figures(lambda r: r['units'])} |")
        dr = np.array([r["units"]["disagreement"] for r in right])
        dw = np.array([r["units"]["disagreement"] for r in wrong])
        dis.append(f"| {label} | {np.median(dr):.3f} / {np.quantile(dr, 0.95):.3f} / {dr.max():.3f} | "
                   + (f"{dw.min():.3f} / {np.median(dw):.3f}" if len(dw) else "-") + " |")
    w, wf, r, rf = totals
    flags.append(f"| all | {w + r} | {w} | {wf} of {w} | {rf} of {r} ({rf / max(r, 1):.1%}) | |")
    return (["Flags (the two units' images of the markers more than 0.1 of the template's diameter apart):", ""] + flags
            + ["", "Wrong answers left unflagged:", ""] + [f"- {m}" for m in missed]
            + ["", "Each unit's answers on the same rows:", ""] + units
            + ["", "Disagreement (the template's geodesics over its diameter; flag line 0.1):", ""] + dis)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder")
    args = ap.parse_args()
    print("\n".join(tables(Path(args.folder))))


if __name__ == "__main__":
    main()
