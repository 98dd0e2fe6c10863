"""The orientation at the template's extremities (``info["chirality"]``) of chosen protocol rows,
with ``turn_check`` off (the decision before algorithm 10) and on, one JSON line per row.

    python scripts/probe_chirality.py --rows rows.json --out results/probe_chirality/rows.jsonl

``rows.json``: a list of ``{"exp", "source", "target", "holes", "data_vertices"}`` (``exp``: scape,
tosca, e4, e5, e6 or e7; the holes and resolutions as the protocol runs cut them). Each line: the
row, and per setting the no-flip feature error, whether the map is mirrored, the orientation
score, the chirality, the hybrid's route and each candidate's chirality (with ``turn_check``).
How the session-37 study chose the constants of :mod:`pgse_torch.handedness.chirality`: on the
protocol run's wrong rows and a spread of right ones (BENCHMARKS.md, "The extremities'
orientation"). Needs ../shared.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch
from benchmarks import E7_RESOLUTIONS, FeatureTruth, hole_seed, protocol_rows, protocol_template, row_data, shared_available

from pgse_torch import PGSEMatcher

ROOT = Path(__file__).resolve().parents[1]


def row_seed(exp: str, todo: list, source: str, target: str, holes: float) -> int:
    """The seed the protocol runs cut this row's holes with (its place in the experiment's list)."""
    if exp == "e5":
        return next(sd for a, b, h, sd in todo if a == source and b == target and h == holes)
    if exp == "e7" and holes:  # the resolutions' variants, then the holes
        n = next(n for n, (a, b, _, _) in enumerate(todo) if a == source and b == target)
        return hole_seed(n, len(E7_RESOLUTIONS), len(E7_RESOLUTIONS) + 1)
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    args = ap.parse_args(argv)
    if not shared_available():
        sys.exit("../shared/data is absent: this probe needs the shared benchmark data")
    torch.set_num_threads(1)
    rows = json.loads(Path(args.rows).read_text())
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    templates, truths = {}, {}
    with open(args.out, "a") as out:
        for r in rows:
            exp, s, t = r["exp"], r["source"], r["target"]
            holes, dv = r.get("holes") or 0.0, r.get("data_vertices")
            todo, ss, ts = protocol_rows(exp)
            if t not in templates:
                templates[t] = protocol_template(ts, t, args.cache_dir)[0]
                truths[t] = FeatureTruth(ts, t)
            Z, pid_s, pid_t, sym, keep = row_data(ss, s, ts, t, holes, row_seed(exp, todo, s, t, holes))
            rec = dict(r)
            for check in (False, True):
                m = PGSEMatcher.from_state_dict(templates[t].state_dict(), turn_check=check,
                                                **({"target_vertices": dv} if dv else {}))
                t0 = time.perf_counter()
                res = m(m.prepare(Z))
                fe = truths[t].errors(res.dense, pid_s, pid_t, sym, keep)
                i = res.info
                rec["turn_check" if check else "without"] = {
                    "no_flip": fe["no_flip"], "flip_allowed": fe["flip_allowed"], "mirrored": bool(fe["flipped"]),
                    "orientation": res.orientation, "chirality": i["chirality"], "decision": i.get("hybrid_decision"),
                    "candidates_chirality": i.get("handedness_chirality"), "choice": i.get("handedness_choice"),
                    "seconds": round(time.perf_counter() - t0, 2)}
            out.write(json.dumps(rec) + "\n")
            out.flush()
            a, b = rec["without"], rec["turn_check"]
            print(f"{exp} {s}->{t} holes={holes} vertices={dv}: without {a['no_flip']:.4f} mirrored={a['mirrored']} "
                  f"chirality {a['chirality']:.3f}; turn_check {b['no_flip']:.4f} mirrored={b['mirrored']} "
                  f"({b['decision']})", flush=True)


if __name__ == "__main__":
    main()
