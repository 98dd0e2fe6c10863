"""Probe for issue 21: which signal tells the right answer from its mirror and its turn, on pairs
that nothing was tuned on?

    python scripts/probe_candidates.py --dataset e6 --pairs mesh055:michael0,mesh070:michael0 --out results/probe_candidates_e6.json
    python scripts/probe_candidates.py --dataset e7 --variant holes=0.03 --pairs michael3:mesh000

Per pair: the first answer (both rounds + polish, as the matcher starts) and its images under the
template's modes (mirror, turn, front/back mirror: ``pgse_torch.handedness.modes``), each solved
again in its basin and polished. For every candidate, the signals a decision could use, and its
true error (feature points on the full-resolution target, no flip, the protocol's metric):

* ``orientation``: the orientation score (signed marker triples; data-carried, untuned);
* ``crf``: the CRF log-score relative to the first answer's (the CRF's own preference);
* ``curvature``: the turn search's curvature discrepancy (extrinsic; tuned on E2/E4); ``curv_ref``:
  the same of the refined map (at k = 100);
* ``lap``: the refined map's Laplacian-commutativity residual ``||L_Z C - C L_X|| / ||C||``
  (ZoomOut from the candidate's dense map, 20 -> 100 by 4, then C at k = 100, eigenvalues scaled
  to unit area): an isometry commutes with the Laplacian, the mirror nearly does on a symmetric
  body, the turn (toes to heels, face to the back of the head) does not;
* ``spectral``: the refined map's mean spectral nearest-neighbour distance at k = 100 (ZoomOut's
  own residual);
* ``distortion``: mean change of the markers' geodesics under the refined map.
* ``turn_wks`` / ``turn_wks_hi``: the refined map's WKS disagreement (data vertex against its
  template label) weighted by how much the template's turn mode changes the WKS at the label
  (``w(x) = |WKS(x) - WKS(turn(x))|``: toes against heels, face against the back of the head), all
  32 energies / the upper 16 (local); NaN where the template has no orientation-keeping mode.

A study, not part of the product. Needs ../shared. The E5/E7 holes are cut with the seed that
``benchmark.py`` uses for that row in a full run of its experiment.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from benchmarks import SHARED, corrs, cut_holes, protocol_pairs

from pgse_torch import PGSEMatcher, load_mesh, prepare_mesh
from pgse_torch.dense import solution_labels
from pgse_torch.descriptors import wave_kernel_signature
from pgse_torch.geodesics import GeodesicSolver
from pgse_torch.handedness.curvature import CurvatureJudge, curvature_discrepancy
from pgse_torch.handedness.modes import mode_images, mode_orientations
from pgse_torch.handedness.polish import polish
from pgse_torch.handedness.score import solution_orientation
from pgse_torch.mesh import face_areas
from pgse_torch.metrics import feature_point_errors
from pgse_torch.refine import embedding_distances, zoomout
from pgse_torch.result import labels_on_original

ROOT = Path(__file__).resolve().parents[1]


def spectral_signals(prep, template, labels: torch.Tensor, sizes=(40, 60, 100)) -> dict:
    """ZoomOut from ``labels`` up to each of ``sizes`` and the refined map's residuals there
    (module docstring): ``{"T": the map at the largest size, "lap_k", "spec_k" for each k}``."""
    ds, ms = prep.spectrum, template.spectrum()
    out: dict = {}
    for k in sizes:
        T = zoomout(ds, ms, labels, 20, k, 4)
        pz, px = torch.from_numpy(ds.vectors[:, :k]), torch.from_numpy(ms.vectors[:, :k])
        C = pz.T @ (torch.from_numpy(ds.mass)[:, None] * px[T])
        lz, lx = torch.from_numpy(ds.values[:k]), torch.from_numpy(ms.values[:k])
        lap = torch.linalg.norm(lz[:, None] * C - C * lx[None, :]) / torch.linalg.norm(lz[:, None] * C)
        out[f"lap_{k}"] = float(lap)
        d = embedding_distances(ds, ms, T, k) / np.sqrt(k)  # the mean is refine.map_residual
        out[f"spec_{k}"] = float(d.mean())
        out[f"specmed_{k}"] = float(d.median())  # robust to the vertices around holes
        out[f"spectrim_{k}"] = float(torch.sort(d).values[:int(0.9 * len(d))].mean())
        out["T"] = T
        out[f"oriref_{k}"] = solution_orientation(prep, template, T[torch.from_numpy(prep.markers)])
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", choices=["tosca", "scape", "e4", "e5", "e6", "e7"], default="e6")
    ap.add_argument("--pairs", required=True, help="source:target[@variant],... e.g. michael3:mesh000@holes=0.03")
    ap.add_argument("--target-vertices", type=int, default=2000, help="template and data working vertices (the protocol's)")
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    ap.add_argument("--out", default=None)
    ap.add_argument("--polish-all", action="store_true", help="polish the mode images too (the matcher polishes only what it takes)")
    args = ap.parse_args(argv)
    if not (SHARED / "data").is_dir():
        sys.exit(f"../shared/data not found at {SHARED / 'data'}")
    pairs, src_set, tgt_set = protocol_pairs(args.dataset)
    index = {(p["source"], p["target"]): n for n, p in enumerate(pairs)}
    nvar = {"e5": 3, "e7": 4}.get(args.dataset, 1)  # the variants per pair of the full runs (run_protocol.sh)
    var_pos = {("holes", 0.01): 0, ("holes", 0.03): 1, ("holes", 0.05): 2} if args.dataset == "e5" else \
        {("data_vertices", 1000): 0, ("data_vertices", 2000): 1, ("data_vertices", 4000): 2, ("holes", 0.03): 3}
    out = []
    truth_fields: dict = {}  # target -> the truth's geodesic fields (shared by its pairs)
    for spec in args.pairs.split(","):
        name, _, var = spec.partition("@")
        src, tgt = name.split(":")
        vkind, vval = (var.split("=")[0], float(var.split("=")[1])) if var else (None, None)
        if vkind == "data_vertices":
            vval = int(vval)
        seed = index[(src, tgt)] * nvar + (var_pos[(vkind, vval)] if vkind else 0)
        t0 = time.perf_counter()
        X = load_mesh(SHARED / "data" / tgt_set / f"{tgt}.off")
        Z = load_mesh(SHARED / "data" / src_set / f"{src}.off")
        kept = None
        if vkind == "holes":
            Z, kept = cut_holes(Z, vval, seed=seed)
        over = {"target_vertices": vval if vkind == "data_vertices" else args.target_vertices}  # the data, as benchmark.py
        m = PGSEMatcher.from_mesh(X, cache_dir=args.cache_dir, model_target_vertices=args.target_vertices,
                                  orientation="modes", **over)
        ctx = m.handedness_context()
        prep = m.prepare(Z)
        batch = m.crf_batch([prep])
        sol = ctx.rounds.solve(batch)
        polish(ctx, batch.row(0), prep, sol.v1, sol.v2, sol.conf)  # the first answer, as the matcher has it
        modes = ctx.modes
        alt = mode_images(ctx, sol, batch, modes) if len(modes) else None
        v1 = torch.cat([sol.v1] + ([alt.v1] if alt is not None else []))
        v2 = torch.cat([sol.v2] + ([alt.v2] if alt is not None else []))
        cf = torch.cat([sol.conf] + ([alt.conf] if alt is not None else []))
        if args.polish_all and len(v2) > 1:
            polish(ctx, batch.row(0), prep, v1[1:], v2[1:], cf[1:])  # views: in place

        kinds = ["answer"] + [f"mode{j} ori={o:.2f} move={d:.2f}" for j, (o, d) in
                              enumerate(mode_orientations(m.template, modes, ctx.settings))]
        # evaluation on the full-resolution target
        Xp = prepare_mesh(X)
        solver = GeodesicSolver(Xp.vertices, Xp.faces, name=tgt)
        area = float(face_areas(Xp.vertices, Xp.faces).sum())
        tw = Xp.to_working
        _, pid_s, sym = corrs(src_set, src)
        _, pid_t, _ = corrs(tgt_set, tgt)
        keep = np.ones(len(pid_s), bool) if kept is None else kept[pid_s]
        judge = CurvatureJudge(prep, m.template, ctx.settings.curvature_time, ctx.settings.curvature_tolerance,
                               m.config.dense_tau)
        fields = torch.from_numpy(prep.fields)
        wz = torch.from_numpy(wave_kernel_signature(None, None, spectrum=prep.spectrum)).double()
        wx = torch.from_numpy(wave_kernel_signature(None, None, spectrum=m.template.spectrum())).double()
        turns = [g for g, (o, _) in zip(modes, mode_orientations(m.template, modes, ctx.settings)) if o > 0.5]
        wturn = [(wx - wx[turns[0]]).pow(2)[:, e].mean(1).sqrt() if turns else None for e in (slice(None), slice(16, None))]

        def turn_wks(T, e, w):
            if w is None:
                return float("nan")
            d = (wz[:, e] - wx[T][:, e]).pow(2).mean(1).sqrt()
            return float((w[T] * d).sum() / w[T].sum())
        crf0 = batch.score(v2[0], 0)
        fc = truth_fields.setdefault(tgt, {})
        cands = []
        for j in range(len(v2)):
            labels, conf = solution_labels(fields, m.geodesics, v2[j], m.config.dense_tau)
            sp = spectral_signals(prep, m.template, labels)
            G = m.geodesics
            mk = torch.from_numpy(prep.markers)
            T = sp.pop("T")
            dist = float((G[T[mk]][:, T[mk]] - torch.as_tensor(prep.dz, dtype=G.dtype)).abs().mean())
            row = {"kind": kinds[j], "orientation": solution_orientation(prep, m.template, v2[j]),
                   "crf": (batch.score(v2[j], 0) - crf0) / abs(crf0), "curvature": judge(v2[j]),
                   "curv_ref": curvature_discrepancy(judge.data_curvature, judge.model_curvature, T.numpy(),
                                                     judge.areas, model_range=judge.model_range), **sp,
                   "distortion": dist, "turn_wks": turn_wks(T, slice(None), wturn[0]),
                   "turn_wks_hi": turn_wks(T, slice(16, None), wturn[1]), "wks_all": turn_wks(T, slice(None), torch.ones(len(wx), dtype=wx.dtype))}
            for name_, lab in (("pgse", labels), ("refined", T)):
                dense, _ = labels_on_original(prep, m.model_index.numpy(), lab, conf)
                fe = feature_point_errors(solver, tw[dense[pid_s]], tw[pid_t], sym, area, fc)
                row[f"err_{name_}"] = float(fe.direct[keep].mean())
                row[f"err_{name_}_flip"] = float(fe.errors[keep].mean())
            cands.append(row)
        best = int(np.argmin([c["err_refined"] for c in cands]))
        print(f"{src}->{tgt}{'@' + var if var else ''} ({time.perf_counter() - t0:.0f}s): right = {best}", flush=True)
        for j, c in enumerate(cands):
            print(f"  {'*' if j == best else ' '} {c['kind']:<26} ori {c['orientation']:.2f}/{c['oriref_60']:.2f}/{c['oriref_100']:.2f} crf {c['crf']:+.4f} "
                  f"curv {c['curvature']:.3f} lap {c['lap_40']:.3f}/{c['lap_100']:.3f} "
                  f"spec {c['spec_40']:.4f}/{c['spec_60']:.4f}/{c['spec_100']:.4f} dist {c['distortion']:.4f} "
                  f"twks {c['turn_wks']:.4f}/{c['turn_wks_hi']:.4f}/{c['wks_all']:.4f} "
                  f"| err {c['err_pgse']:.3f} refined {c['err_refined']:.3f} (flip {c['err_refined_flip']:.3f})", flush=True)
        out.append({"source": src, "target": tgt, "variant": var, "right": best, "candidates": cands})
        if args.out:
            Path(args.out).write_text(json.dumps({"dataset": args.dataset, "pairs": out}, indent=1))


if __name__ == "__main__":
    main()
