"""The hybrid decision (orientation="hybrid") computed offline from two whole-protocol runs.

    python scripts/hybrid_offline.py results/protocol_6618f85 results/isometry_a821fef --out results/hybrid_offline.json

For every row that both runs hold (E2, E4, E5, E6, E7): the isometry run's answer where it is
clear (:func:`pgse_torch.handedness.hybrid.is_clear`: the template has modes, the refined map
scores at least ``accept``, the next orientation-keeping candidate's residual is more than
``margin`` larger), else the default run's answer, or the isometry run's where the default's
refined map scores mirrored (the fallback). Both runs start from the same first answer, so these
are the answers the hybrid gives, if each decision is what it was in its run (checked on rows
by ``benchmark.py --orientation hybrid --pairs ...``). A grid of both lines, chosen on E2 + E4
(``--tune``) with E5-E7 held out; times are the runs' own (two streams on two cores), the hybrid's
the isometry run's plus the default's where the search runs.

With a hybrid default run (since 2af2915) the default's answer where the isometry run is not clear
is the search's only where the default itself searched (``info["hybrid_decision"]``); elsewhere it
is the default's own isometry answer, so the figures are then an approximation. With an isometry
run of ``twin_judge="rigid"`` the margin is read on the twins' rigidity (``isometry_margin``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from benchmarks import run_rows

from pgse_torch.handedness.hybrid import is_clear, isometry_margin

EXPERIMENTS = ("E2", "E4", "E5", "E6", "E7")


def rows(folder: Path) -> dict:
    """``{(experiment, source, target, data_vertices, holes, variant): row}`` of the run's E2, E4-E7 rows."""
    return {(e,) + k: r for (e, _), rs in run_rows(folder, EXPERIMENTS).items() for k, r in rs.items()}


def combine(D: dict, I: dict, keys: list, accept: float, margin: float) -> list[dict]:
    out = []
    for k in keys:
        d, i = D[k], I[k]
        inf = i["info"]
        clear = is_clear(inf, inf.get("refined_orientation", i["orientation"]), inf.get("template_modes") or 0, accept, margin)
        d_ref = d["info"].get("refined_orientation", d["orientation"])
        src = "isometry" if clear else ("isometry (search mirrored)" if not d_ref >= 0.5 else "search")
        take = i if src.startswith("isometry") else d
        out.append({"experiment": k[0], "source": k[1], "target": k[2], "data_vertices": k[3], "holes": k[4],
                    "decision": src, "margin": isometry_margin(inf), "flipped": bool(take["flipped"]),
                    "no_flip": take["feature_no_flip"]["mean"], "flip_allowed": take["feature_flip_allowed"]["mean"],
                    "time_s": i["time_match_s"] + (0.0 if clear else d["time_match_s"]),
                    "default_time_s": d["time_match_s"], "default_flipped": bool(d["flipped"]),
                    "default_no_flip": d["feature_no_flip"]["mean"]})
    return out


def summary(rs: list[dict]) -> dict:
    return {"pairs": len(rs), "isometry_only": float(np.mean([r["decision"] == "isometry" for r in rs])),
            "mirrored": int(sum(r["flipped"] for r in rs)), "no_flip": float(np.mean([r["no_flip"] for r in rs])),
            "flip_allowed": float(np.mean([r["flip_allowed"] for r in rs])),
            "mean_time_s": float(np.mean([r["time_s"] for r in rs])),
            "default_mirrored": int(sum(r["default_flipped"] for r in rs)),
            "default_no_flip": float(np.mean([r["default_no_flip"] for r in rs])),
            "default_mean_time_s": float(np.mean([r["default_time_s"] for r in rs]))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("default")
    ap.add_argument("isometry")
    ap.add_argument("--tune", default="E2,E4", help="experiments the lines are chosen on; the rest are held out")
    ap.add_argument("--margins", default="0,0.02,0.05,0.1", help="the margin lines of the grid")
    ap.add_argument("--out", default="")
    args = ap.parse_args(argv)
    D, I = rows(Path(args.default)), rows(Path(args.isometry))
    keys = [k for k in D if k in I]
    tune = set(args.tune.split(","))
    grid = []
    for accept in (0.8, 0.85, 0.9):
        for margin in (float(x) for x in args.margins.split(",")):
            rs = combine(D, I, keys, accept, margin)
            t = summary([r for r in rs if r["experiment"] in tune])
            h = summary([r for r in rs if r["experiment"] not in tune])
            grid.append({"accept": accept, "margin": margin, "tuned": t, "held_out": h})
            print(f"accept {accept} margin {margin}: tuned {t['mirrored']} mirrored, no-flip {t['no_flip']:.4f}, "
                  f"{t['mean_time_s']:.1f} s (default {t['default_mirrored']}, {t['default_no_flip']:.4f}, "
                  f"{t['default_mean_time_s']:.1f} s); held out {h['mirrored']} mirrored, no-flip {h['no_flip']:.4f}, "
                  f"{h['mean_time_s']:.1f} s (default {h['default_mirrored']}, {h['default_no_flip']:.4f}, "
                  f"{h['default_mean_time_s']:.1f} s); isometry alone on {t['isometry_only']:.0%} / {h['isometry_only']:.0%}")
    from pgse_torch.handedness.settings import HandednessSettings as H
    chosen = combine(D, I, keys, H.isometry_accept, H.isometry_margin)
    if args.out:
        Path(args.out).write_text(json.dumps({"default": args.default, "isometry": args.isometry, "tune": sorted(tune),
                                              "grid": grid, "chosen": {"accept": H.isometry_accept, "margin": H.isometry_margin},
                                              "rows": chosen}, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
