"""Probe for issues 19/21: does a unary term on signed mean curvature keep LBP off the turn?

    python scripts/probe_curvature_unary.py --dataset e4 --weights 0,1 --no-turn-search --out results/probe_curvature_e4.json

A human body's turn (front/back and left/right swapped) is orientation-preserving and nearly
isometric, so the CRF (geodesics, WKS: intrinsic) can land in it, and the turn search (anchored
restarts, polish, a curvature judge) runs on every pair to undo it: most of a match's LBP work.
Mean curvature is extrinsic and tells a chest from a back; here it joins the unary as
``-weight * mean_t min(|c_X(x)_t - c_Z(k)_t| / s_t, cap)^2`` over heat times ``--times``
(``s_t``: the template's standard deviation of channel t). If the first answer then keeps
front/back, the turn search is not needed. Weight 0 with the turn search on is today's default.

Errors are on the working template (2,000 vertices, exact geodesics there, normalized by its
area): close to the protocol's full-resolution figures, and the same for every variant. A
subclass of the matcher, not a package setting: nothing here is part of the product.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from benchmarks import DATA, corrs, protocol_pairs

from pgse_torch import PGSEMatcher, load_mesh
from pgse_torch.geodesics import GeodesicSolver
from pgse_torch.handedness.curvature import mean_curvature
from pgse_torch.mesh import face_areas
from pgse_torch.metrics import feature_point_errors
from pgse_torch.potentials import UnaryTerms

ROOT = Path(__file__).resolve().parents[1]


@dataclasses.dataclass(frozen=True)
class CurvatureUnary(UnaryTerms):
    """The unary plus the curvature term: the descriptors' last ``channels`` columns are the
    scaled curvatures, compared by a truncated quadratic of weight ``weight``."""

    weight: float = 0.0
    channels: int = 0
    cap: float = 2.0

    def __call__(self, idx, gz, wz):
        E = self.descriptor.shape[1] - self.channels
        base = UnaryTerms(self.signature, self.descriptor[:, :E], self.sigma_k, self.sigma_d, self.descriptor_cap)
        un = base(idx, gz, wz[..., :E])
        d = (self.descriptor[idx][..., E:] - wz[..., None, E:]).abs().clamp(max=self.cap)
        return un - self.weight * (d * d).mean(-1)


class CurvatureMatcher(PGSEMatcher):
    """The matcher with the curvature term (``curvature_weight`` 0: unchanged)."""

    curvature_weight = 0.0
    curvature_times = (0.003, 0.01)

    def _scales(self):
        tpl = self.template
        c = np.stack([tpl.curvature(t) for t in self.curvature_times], 1)
        return c, c.std(axis=0)

    def unary_terms(self):
        base = super().unary_terms()
        if self.curvature_weight <= 0 or base.descriptor is None:
            return base
        c, s = self._scales()
        desc = torch.cat([base.descriptor, torch.from_numpy(c / s).to(base.descriptor.dtype)], 1)
        return CurvatureUnary(base.signature, desc, base.sigma_k, base.sigma_d, base.descriptor_cap,
                              weight=self.curvature_weight, channels=len(self.curvature_times))

    def prepare(self, data, name=None):
        p = super().prepare(data, name)
        if self.curvature_weight > 0:
            pm = p.prepared
            _, s = self._scales()
            c = np.stack([mean_curvature(pm.vertices, pm.faces, t) for t in self.curvature_times], 1) / s
            p.wz = np.concatenate([p.wz, c[p.markers].astype(p.wz.dtype)], 1)
        return p


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", default="e4", choices=["e4", "scape", "tosca", "e6"])
    ap.add_argument("--weights", default="0,1")
    ap.add_argument("--times", default="0.003,0.01")
    ap.add_argument("--turn-search", action=argparse.BooleanOptionalAction, default=True)
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--offset", type=int, default=0)
    ap.add_argument("--pairs", default="", help="only these, e.g. mesh001:mesh002")
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    pairs, src_set, tgt_set = protocol_pairs(args.dataset)
    if args.pairs:
        want = {tuple(x.split(":")) for x in args.pairs.split(",")}
        pairs = [p for p in pairs if (p["source"], p["target"]) in want]
    pairs = pairs[args.offset::args.every]
    times = tuple(float(t) for t in args.times.split(","))
    rows, models = [], {}
    for w in [float(x) for x in args.weights.split(",")]:
        for p in pairs:
            src, tgt = p["source"], p["target"]
            if tgt not in models:
                X = load_mesh(DATA / tgt_set / f"{tgt}.off")
                models[tgt] = (X, CurvatureMatcher.from_mesh(X, cache_dir=args.cache_dir, model_target_vertices=2000,
                                                             target_vertices=2000))
            X, matcher = models[tgt]
            matcher.curvature_weight, matcher.curvature_times = w, times
            matcher.turn_search = args.turn_search
            t = time.perf_counter()
            r = matcher(load_mesh(DATA / src_set / f"{src}.off"))
            dt = time.perf_counter() - t
            _, pid_s, sym = corrs(src_set, src)
            _, pid_t, _ = corrs(tgt_set, tgt)
            working = {int(o): i for i, o in enumerate(matcher.model_index.tolist())}
            V = matcher.model_vertices.double().numpy()
            solver = GeodesicSolver(V, matcher.model_faces.numpy(), name=tgt)
            area = float(face_areas(V, matcher.model_faces.numpy()).sum())

            def to_w(ids):
                return np.array([working[int(o)] if int(o) in working else int(np.argmin(((V - X.vertices[o]) ** 2).sum(1)))
                                 for o in ids])

            fe = feature_point_errors(solver, to_w(r.dense[pid_s]), to_w(pid_t), sym, area)
            row = {"weight": w, "times": times, "turn_search": args.turn_search, "source": src, "target": tgt,
                   "orientation_first": r.info["orientation_first"], "orientation": float(r.orientation),
                   "searched": r.info["orientation_searched"], "turn_switched": r.info.get("turn_switched"),
                   "flip_allowed": float(fe.errors.mean()), "no_flip": float(fe.direct.mean()),
                   "mirrored": bool(fe.flipped), "match_s": dt}
            rows.append(row)
            print(json.dumps(row), flush=True)
            if args.out:
                Path(args.out).write_text(json.dumps({"args": vars(args), "rows": rows}, indent=1))
    for w in sorted({r["weight"] for r in rows}):
        sel = [r for r in rows if r["weight"] == w]
        print(f"weight {w}: {len(sel)} pairs, flip allowed {np.mean([r['flip_allowed'] for r in sel]):.4f}, no flip "
              f"{np.mean([r['no_flip'] for r in sel]):.4f}, mirrored {sum(r['mirrored'] for r in sel)}, turn switched "
              f"{sum(bool(r['turn_switched']) for r in sel)}, first under 0.7 {sum(r['orientation_first'] < 0.7 for r in sel)}, "
              f"match {np.median([r['match_s'] for r in sel]):.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
