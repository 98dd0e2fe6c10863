"""Is a wrong match a search failure (LBP missed the CRF's optimum) or a model failure (the CRF
prefers the wrong answer)? For pairs whose vertex ids correspond (SCAPE, or a TOSCA class), score
LBP's answer and the ground truth (each data marker's own vertex id on the model, then refined by
round 2) with the matcher's CRF.

    python scripts/diagnose_pair.py --dataset scape --pairs mesh021:mesh045,mesh062:mesh026

Prints, per pair, the CRF log-score (up to a constant), its unary (geodesic signature and
descriptor parts) and pairwise parts, the orientation score and the curvature judge's
discrepancy of each solution, and the turn search's info. Needs ../shared.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import torch
from benchmarks import SHARED, truth_markers

from pgse_torch import PGSEMatcher, load_mesh
from pgse_torch.handedness.curvature import CurvatureJudge
from pgse_torch.handedness.score import solution_orientation

ROOT = Path(__file__).resolve().parents[1]


def describe(m: PGSEMatcher, prep, v: torch.Tensor, truth: torch.Tensor) -> str:
    """One solution's CRF score split into its parts, its error, orientation and curvature fit."""
    batch = m.crf_batch([prep])
    geometric = dataclasses.replace(batch, wz=None)  # the signature term alone
    crf = batch.score(v)
    un = float(batch.unary(v[None, :, None]).sum())
    geo = float(geometric.unary(v[None, :, None]).sum())
    ctx = m.handedness_context()
    s = ctx.settings
    judge = CurvatureJudge(prep, m.template, s.curvature_time, s.curvature_tolerance, m.dense_tau)
    return (f"crf {crf:11.1f}  unary {un:8.1f} (signature {geo:7.1f}, descriptor {un - geo:7.1f})  "
            f"pairwise {crf - un:11.1f}  error {float(m.geodesics[v, truth].mean()):.4f}  "
            f"orientation {solution_orientation(prep, m.template, v):.3f}  discrepancy {judge(v):.3f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", choices=["scape", "tosca"], default="scape")
    ap.add_argument("--pairs", required=True, help="source:target,... (source = data, target = model)")
    ap.add_argument("--target-vertices", type=int, default=2000)
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    ap.add_argument("--descriptor", default="wks", choices=["wks", "none"])
    args = ap.parse_args(argv)
    d = SHARED / "data" / args.dataset
    if not d.is_dir():
        sys.exit(f"{d} is absent: this diagnostic needs the shared benchmark data")
    for pair in args.pairs.split(","):
        src, tgt = pair.split(":")
        X, Z = load_mesh(d / f"{tgt}.off"), load_mesh(d / f"{src}.off")
        m = PGSEMatcher.from_mesh(X, cache_dir=args.cache_dir, num_model_samples=150, model_target_vertices=args.target_vertices,
                                  target_vertices=args.target_vertices, descriptor=args.descriptor)
        prep = m.prepare(Z)
        truth = truth_markers(m, X, prep)
        res = m.match_prepared([prep])[0]
        to_working = {int(o): w for w, o in enumerate(m.model_index.numpy())}
        answer = torch.tensor([to_working[int(o)] for o in res.model_vertices])
        refined, _, _ = m.rounds().round2(m.crf_batch([prep]), truth[None])
        for name, v in (("LBP answer", answer), ("truth", truth), ("truth, round 2", refined[0])):
            print(f"{src}->{tgt} {name:15s} {describe(m, prep, v, truth)}")
        print({k: res.info[k] for k in ("orientation_first", "turn_choice", "turn_orientations", "turn_discrepancies")
               if k in res.info})


if __name__ == "__main__":
    main()
