"""Record the matcher's outputs on a fixed set of pairs, to show that a change is bit-identical.

    python scripts/record_outputs.py --out results/outputs_ref.json          # record
    python scripts/record_outputs.py --compare results/outputs_ref.json      # compare (exit 1 on a difference)
    python scripts/record_outputs.py --compare REF --labels-only   # only the labels (a change of scores or info on purpose)

Pairs: the built-in synthetic hand pair of ``pgse demo`` (its template built here, including
its modes; its symmetry is recorded) and, where ``../shared/data`` is present, TOSCA cat1 -> cat0, TOSCA
michael2 -> michael0 and SCAPE mesh010 -> mesh000 at the default 3,000 vertices (templates cached
in ``--cache-dir``). For each: markers, model vertices, round-1 vertices, confidence, dense labels,
the orientation score and the info entries that describe the solution (iterations, searches,
turn search), as SHA-256 digests plus a few readable values.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from benchmarks import DATA

ROOT = Path(__file__).resolve().parents[1]
# info entries that are costs or sizes of the implementation, not part of the answer
COST_KEYS = {"lbp_chunk", "lbp_work_bytes"}
# info entries that describe the template's own search (its symmetry before algorithm 4, its modes
# since), not this pair's answer: not compared
TEMPLATE_KEYS = {"template_symmetry", "template_modes"}
# the entries that are the labels themselves (--labels-only compares only these)
LABEL_KEYS = {"symmetry", "markers", "model_vertices", "round1_model_vertices", "confidence", "dense", "first_model_vertices"}


def digest(a) -> str:
    a = np.ascontiguousarray(np.asarray(a))
    return hashlib.sha256(a.dtype.str.encode() + str(a.shape).encode() + a.tobytes()).hexdigest()[:16]


def describe(result) -> dict:
    info = {k: v for k, v in result.info.items() if k not in COST_KEYS | TEMPLATE_KEYS}
    return {
        "markers": digest(result.markers), "model_vertices": digest(result.model_vertices),
        "round1_model_vertices": digest(result.round1_model_vertices), "confidence": digest(result.confidence),
        "dense": digest(result.dense) if result.dense is not None else None,
        "orientation": float(result.orientation), "info": json.loads(json.dumps(info, default=str)),
        "first_model_vertices": result.model_vertices[:8].tolist(),
    }


def pairs():
    from pgse_torch import load_mesh
    from pgse_torch.synthetic import bend, hand

    model, _ = hand(0.1, name="hand-model")
    data0, rest_z = hand(0.075, jitter=0.3, seed=1, name="hand-data")
    yield "synthetic hand (demo)", model, bend(data0, rest_z, name="hand-data-curled"), False
    for tpl, src in (("tosca/cat0", "tosca/cat1"), ("tosca/michael0", "tosca/michael2"), ("scape/mesh000", "scape/mesh010")):
        if (DATA / f"{tpl}.off").exists():
            yield f"{src} -> {tpl}", load_mesh(DATA / f"{tpl}.off"), load_mesh(DATA / f"{src}.off"), True
        else:
            print(f"skipping {src} -> {tpl}: ../shared/data absent")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="write the record here")
    ap.add_argument("--compare", help="compare with this record")
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    ap.add_argument("--only", default="", help="comma-separated substrings of pair names to run")
    ap.add_argument("--added-info", default="",
                    help="comma-separated info entries added on purpose since the reference: not compared where it lacks them")
    ap.add_argument("--labels-only", action="store_true",
                    help="with --compare: fail only where the labels differ (other differences are listed)")
    args = ap.parse_args(argv)
    from pgse_torch import PGSEMatcher

    record = {"commit": os.popen(f"git -C {ROOT} rev-parse --short HEAD").read().strip(), "pairs": {}}
    for name, model, data, shared in pairs():
        if args.only and not any(s in name for s in args.only.split(",")):
            continue
        t = time.perf_counter()
        if shared:
            matcher = PGSEMatcher.from_mesh(model, cache_dir=args.cache_dir)
        else:
            matcher = PGSEMatcher.from_mesh(model, num_model_samples=120, num_markers=60)
            record["pairs"][name + " symmetry"] = {"symmetry": digest(matcher.symmetry.numpy())}
        result = matcher(data)
        record["pairs"][name] = describe(result)
        print(f"{name}: {time.perf_counter() - t:.1f} s, orientation {result.orientation:.3f}", flush=True)
    if args.out:
        Path(args.out).write_text(json.dumps(record, indent=1))
    if args.compare:
        ref = json.loads(Path(args.compare).read_text())["pairs"]
        for r in ref.values():  # records written before TEMPLATE_KEYS were left out
            if "info" in r:
                r["info"] = {k: v for k, v in r["info"].items() if k not in TEMPLATE_KEYS}
        added = {k for k in args.added_info.split(",") if k}
        bad = []
        for n, rec in record["pairs"].items():
            if n not in ref:
                continue
            if "info" in rec and "info" in ref[n]:
                rec = {**rec, "info": {k: v for k, v in rec["info"].items() if k in ref[n]["info"] or k not in added}}
            diff = [k for k in rec if ref[n].get(k) != rec[k]]
            for k in diff:
                print(f"DIFFERENT {n}: {k}: {ref[n].get(k)} -> {rec[k]}")
            if any(k in LABEL_KEYS or not args.labels_only for k in diff):
                bad.append(n)
        missing = [n for n in ref if n not in record["pairs"]]
        what = "labels identical" if args.labels_only else "identical"
        print(f"{len(record['pairs']) - len(bad)} of {len(record['pairs'])} {what}; not run: {missing}")
        return 1 if bad else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
