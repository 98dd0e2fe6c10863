"""Probe for issue 21: does a unary term on the orientation-aware pseudo-scalar of
``probe_signed_wks.py`` make LBP's first answer keep the orientation?

    python scripts/probe_signed_unary.py --weights 0,2,5 --pairs michael2,michael5,michael6 --out results/probe_signed_unary.json

E4 pairs (TOSCA michael as the data, SCAPE mesh000 as the template, 2,000 working vertices, the
protocol's other settings). The term, added to every unary: ``-weight * mean_c (s_X(x)_c - s_Z(k)_c)^2``
over the channel pairs of ``probe_signed_wks.CHANNELS`` or ``--channels`` (s in [-1, 1]). Weight 0 is today's
default (a check: its rows must equal the protocol run's). Reports per pair the orientation
score of LBP's first answer (``info["orientation_first"]``: under 0.7 the orientation search runs),
the final score, the feature-point error (flip allowed / no flip) and the match time. A subclass
of the matcher, not a package setting: nothing here is part of the product.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
import probe_signed_wks
import torch
from benchmarks import DATA as SHARED
from probe_signed_wks import pseudo_scalar_fields

from pgse_torch import PGSEMatcher, load_mesh
from pgse_torch.descriptors import wave_kernel_signature
from pgse_torch.geodesics import GeodesicSolver
from pgse_torch.mesh import face_areas, prepare_mesh
from pgse_torch.metrics import feature_point_errors, read_sym_info, symmetry_permutation
from pgse_torch.potentials import UnaryTerms, descriptor_log_potential, unary_log_potential

ROOT = Path(__file__).resolve().parents[1]


@dataclasses.dataclass(frozen=True)
class SignedUnary(UnaryTerms):
    """The unary with the pseudo-scalar term: the descriptors' last ``channels`` columns are the
    pseudo-scalars, compared by ``-weight * mean (s_X - s_Z)^2`` instead of the WKS term."""

    weight: float = 0.0
    channels: int = 0

    def __call__(self, idx, gz, wz):
        wx = self.descriptor[idx]
        E = wx.shape[-1] - self.channels
        un = unary_log_potential(self.signature[idx], gz, self.sigma_k)
        un = un + descriptor_log_potential(wx[..., :E], wz[..., :E], self.sigma_d, self.descriptor_cap)
        d2 = ((wx[..., E:] - wz[..., None, E:]) ** 2).mean(-1)
        return un - self.weight * d2


class SignedMatcher(PGSEMatcher):
    """The matcher with the pseudo-scalar term in its unary (``signed_weight`` 0: unchanged)."""

    signed_weight = 0.0

    def unary_terms(self):
        base = super().unary_terms()
        if self.signed_weight <= 0 or base.descriptor is None:
            return base
        if getattr(self, "_signed_cache", None) is None:
            tpl = self.template
            s = pseudo_scalar_fields(tpl.vertices, tpl.faces, base.descriptor.double().numpy())
            self._signed_cache = torch.cat([base.descriptor, torch.from_numpy(s).to(base.descriptor.dtype)], 1)
        return SignedUnary(base.signature, self._signed_cache, base.sigma_k, base.sigma_d, base.descriptor_cap,
                           weight=self.signed_weight, channels=len(probe_signed_wks.CHANNELS))

    def prepare(self, data, name=None):
        p = super().prepare(data, name)
        if self.signed_weight > 0:
            pm = p.prepared
            s = pseudo_scalar_fields(pm.vertices, pm.faces, wave_kernel_signature(pm.vertices, pm.faces).astype(np.float64))
            p.wz = np.concatenate([p.wz, s[p.markers].astype(p.wz.dtype)], 1)
        return p


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", default="0,2,5")
    ap.add_argument("--pairs", default="michael2,michael5,michael6,michael8,michael13")
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    ap.add_argument("--channels", default="", help="WKS channel pairs, e.g. 0:2,0:4 (default: probe_signed_wks.CHANNELS)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    if args.channels:
        probe_signed_wks.CHANNELS = [tuple(int(c) for c in x.split(":")) for x in args.channels.split(",")]
    X = load_mesh(SHARED / "scape" / "mesh000.off")
    Xp = prepare_mesh(X)
    solver = GeodesicSolver(Xp.vertices, Xp.faces, name="mesh000")
    area = float(face_areas(Xp.vertices, Xp.faces).sum())
    pid_t = np.loadtxt(SHARED / "scape" / "corrs" / "1.pid", ndmin=2)[:, 0].astype(np.int64)
    pid_s = np.loadtxt(SHARED / "tosca" / "corrs" / "michael.pid", ndmin=2)[:, 0].astype(np.int64)
    sym = symmetry_permutation(len(pid_s), read_sym_info(SHARED / "tosca" / "corrs" / "michael.sym.info")[0])
    rows = []
    for w in [float(x) for x in args.weights.split(",")]:
        matcher = SignedMatcher.from_mesh(X, cache_dir=args.cache_dir, model_target_vertices=2000, target_vertices=2000)
        matcher.signed_weight = w
        for src in args.pairs.split(","):
            t = time.perf_counter()
            r = matcher(load_mesh(SHARED / "tosca" / f"{src}.off"))
            dt = time.perf_counter() - t
            fe = feature_point_errors(solver, Xp.to_working[r.dense[pid_s]], Xp.to_working[pid_t], sym, area)
            row = {"weight": w, "channels": probe_signed_wks.CHANNELS, "source": src, "orientation_first": r.info["orientation_first"], "orientation": r.orientation,
                   "searched": r.info["orientation_searched"], "flip_allowed": float(fe.errors.mean()),
                   "no_flip": float(fe.direct.mean()), "mirrored": fe.flipped, "match_s": dt}
            rows.append(row)
            print(json.dumps(row), flush=True)
    if args.out:
        Path(args.out).write_text(json.dumps({"rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
