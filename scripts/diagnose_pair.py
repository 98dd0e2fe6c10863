"""Is a wrong match a search failure (LBP missed the CRF's optimum) or a model failure (the CRF
prefers the wrong answer)? For pairs whose vertex ids correspond (SCAPE, or a TOSCA class), score
LBP's answer and the ground truth (each data marker's own vertex id on the model, then refined by
round 2) with the matcher's CRF.

    python scripts/diagnose_pair.py --dataset scape --pairs mesh021:mesh045,mesh062:mesh026

Prints, per pair, the CRF log-score (up to a constant), its unary (geodesic signature and
descriptor parts) and pairwise parts, and the orientation score of each solution. Needs ../shared.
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", choices=["scape", "tosca"], default="scape")
    ap.add_argument("--pairs", required=True, help="source:target,... (source = data, target = model)")
    ap.add_argument("--target-vertices", type=int, default=2000)
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    ap.add_argument("--descriptor", default="wks", choices=["wks", "none"])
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
        res = m.match_prepared([prep])[0]
        model_index = m.model_index.numpy()
        to_working = {int(o): w for w, o in enumerate(model_index)}
        working = m.model_vertices.numpy()
        truth = []
        for o in prep.prepared.index[prep.markers]:  # the data marker's id = its true model vertex id
            w = to_working.get(int(o))
            truth.append(w if w is not None else int(np.argmin(((working - X.vertices[o]) ** 2).sum(1))))
        truth = torch.tensor(truth)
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
