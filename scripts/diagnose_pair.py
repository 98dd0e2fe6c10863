"""Is a wrong match a search failure (LBP missed the CRF's optimum) or a model failure (the CRF
prefers the wrong answer)? For pairs whose vertex ids correspond (SCAPE, or a TOSCA class), score
LBP's answer and the ground truth (each data marker's own vertex id on the model, then refined by
round 2) with the matcher's CRF.

    python scripts/diagnose_pair.py --dataset scape --pairs mesh021:mesh045,mesh062:mesh026

Prints, per pair, the CRF log-score (up to a constant), its unary (geodesic signature and
descriptor parts) and pairwise parts, and the orientation score of each solution. Needs ../shared.

``--trace`` also follows the search: every polish call's solutions before and after (mean
marker error against the truth, orientation score, the turn search's tolerant curvature
discrepancy, CRF log-score), the answer entering the turn search and the turn search's info.
That is how session 10 saw SCAPE mesh026 -> mesh008's orientation-search pick (orientation
0.72) polished into the front/back mirror (0.30).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pgse_torch.matcher import PGSEMatcher  # noqa: E402
from pgse_torch.mesh import load_mesh  # noqa: E402
from pgse_torch.potentials import pairwise_coefficients  # noqa: E402

SHARED = ROOT.parent / "shared" / "data"


def truth_markers(m: PGSEMatcher, X, prep) -> torch.Tensor:
    """``(K,)`` the true model working vertex of each data marker of ``prep``, for pairs whose vertex
    ids correspond (the marker's own id on the model; the nearest working vertex to that id's
    position where simplification dropped it)."""
    to_working = {int(o): w for w, o in enumerate(m.model_index.tolist())}
    working = m.model_vertices.numpy()
    return torch.tensor([to_working[int(o)] if int(o) in to_working else int(np.argmin(((working - X.vertices[o]) ** 2).sum(1)))
                         for o in prep.prepared.index[prep.markers]])


def trace(m: PGSEMatcher, prep, truth: torch.Tensor) -> None:
    """Wrap ``m``'s polish and turn search (this instance only) to print what they do on ``prep``."""
    G = m.geodesics
    discrepancy = m._curvature_judge(prep)
    polish_rows, turn_search = m._polish_rows, m._turn_search
    where = {"phase": "first solution and orientation search"}

    def describe(v, crf_terms, tag):
        print(f"  {tag}: error {float(G[v, truth].mean()):.4f}  orientation {m._orientation(prep, v):.3f}  "
              f"discrepancy {discrepancy(v):.3f}  crf {m._crf_score(v, *crf_terms):.1f}", flush=True)

    def traced_polish(v1, v2, conf, p, ai, bi, gi, wi, lbp_kw):
        before = v2.clone()
        moves = polish_rows(v1, v2, conf, p, ai, bi, gi, wi, lbp_kw)
        print(f"polish ({where['phase']}): {len(v2)} solution(s), moves {moves}")
        for r in range(len(v2)):
            describe(before[r], (ai, bi, gi, wi), f"{r} before")
            describe(v2[r], (ai, bi, gi, wi), f"{r} after ")
        return moves

    def traced_turn_search(i, p, v1, v2, conf, scores, a, b, gz, wz, lbp_kw):
        where["phase"] = "turn search"
        print("answer entering the turn search:")
        describe(v2[i], (a[i], b[i], gz[i], None if wz is None else wz[i]), "answer")
        info = turn_search(i, p, v1, v2, conf, scores, a, b, gz, wz, lbp_kw)
        print({k: info[k] for k in ("turn_choice", "turn_orientations", "turn_discrepancies") if k in info})
        return info

    m._polish_rows, m._turn_search = traced_polish, traced_turn_search


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", choices=["scape", "tosca"], default="scape")
    ap.add_argument("--pairs", required=True, help="source:target,... (source = data, target = model)")
    ap.add_argument("--target-vertices", type=int, default=2000)
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    ap.add_argument("--descriptor", default="wks", choices=["wks", "none"])
    ap.add_argument("--trace", action="store_true", help="follow the polish calls and the turn search")
    args = ap.parse_args(argv)
    if not SHARED.is_dir():
        sys.exit(f"{SHARED} is absent: this diagnostic needs the shared benchmark data")
    d = SHARED / args.dataset
    for pair in args.pairs.split(","):
        src, tgt = pair.split(":")
        X, Z = load_mesh(d / f"{tgt}.off"), load_mesh(d / f"{src}.off")
        m = PGSEMatcher.from_mesh(X, cache_dir=args.cache_dir, num_model_samples=150, model_target_vertices=args.target_vertices,
                                  target_vertices=args.target_vertices, descriptor=args.descriptor)
        prep = m.prepare(Z)
        truth = truth_markers(m, X, prep)
        if args.trace:
            trace(m, prep, truth)
        res = m.match_prepared([prep])[0]
        to_working = {int(o): w for w, o in enumerate(m.model_index.numpy())}
        answer = torch.tensor([to_working[int(o)] for o in res.model_vertices])
        dz = torch.from_numpy(prep.dz[None]).to(m.geodesics.dtype)
        a, b = pairwise_coefficients(dz, m.sigma_ratio, m.sigma_floor)
        gz = torch.from_numpy(prep.gz[None]).to(m.geodesics.dtype)
        wz = None if prep.wz is None else torch.from_numpy(prep.wz[None]).to(m.geodesics.dtype)
        refined, _, _ = m._refine(truth[None], a, b, gz, wz, m._lbp_kwargs())
        for name, v in (("LBP answer", answer), ("truth", truth), ("truth, round 2", refined[0])):
            un = m._unary(v[None, :, None], gz, wz).sum()
            geo = m._unary(v[None, :, None], gz, None).sum()
            crf = m._crf_score(v, a[0], b[0], gz[0], None if wz is None else wz[0])
            pw = crf - float(un)  # the matcher's own score, split: pairwise = total - unary
            print(f"{src}->{tgt} {name:15s} crf {crf:11.1f}  unary {float(un):8.1f} (signature {float(geo):7.1f}, "
                  f"descriptor {float(un - geo):7.1f})  pairwise {float(pw):11.1f}  orientation {m._orientation(prep, v):.3f}")


if __name__ == "__main__":
    main()
