"""Probe for issues 19/21: the template's own modes, found once, applied to a pair's first answer.

    python scripts/probe_template_modes.py --dataset e4 --pairs michael18:mesh000,michael19:mesh000

The turn (front/back and left/right swapped) and the mirror of a solution are properties of the
template. Here they are looked for on the template alone: its first ``--markers`` samples are
matched to the template itself with one anchor held at a partner sample (as the symmetry search
of algorithm 3 did) and, new, every other marker kept at least ``--move``
from where it is (no near-identity), so LBP has to return a mode that moves the whole body. The
low-distortion answers are extended to every template vertex (geodesic trilateration). That
returns the turn T (orientation-preserving). The mirror S then comes from the turn search's
annulus restart run around T on the template (each marker kept 0.05-0.22 from its image under T,
the anchor held at its image: T's front/back flip, which is S), kept if it reverses the
orientation (score under 0.4) with a low distortion.

Then, per pair: the first answer (both rounds + polish, as the matcher starts) and each mode's
image of it (round 2 only, no polish). Printed per candidate: orientation score, curvature
discrepancy (the turn search's judge: lower fits better), mean geodesic distance to the default
matcher's final answer (0: the same answer) and CRF log-score relative to the first answer's.
Templates at 2,000 working vertices (the protocol's). A study, not part of the product: the
product's version is ``pgse_torch.handedness.modes`` (algorithm 4).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch
from benchmarks import DATA, protocol_pairs

from pgse_torch import PGSEMatcher, load_mesh
from pgse_torch.dense import solution_labels
from pgse_torch.handedness.curvature import CurvatureJudge
from pgse_torch.handedness.polish import polish_mesh
from pgse_torch.handedness.score import orientation_score, solution_orientation
from pgse_torch.handedness.search import held_state_mask
from pgse_torch.handedness.turn import flip_restart_mask
from pgse_torch.potentials import CRFBatch, pairwise_coefficients

ROOT = Path(__file__).resolve().parents[1]


def template_modes(m: PGSEMatcher, markers: int = 60, anchors: int = 6, partners: int = 3, move: float = 0.1,
                   max_distortion: float = 0.04) -> list[dict]:
    """The template's near-isometric self-maps that move every marker at least ``move``: dicts with
    ``orientation``, ``distortion``, ``displacement`` and ``map`` ((N_X,) int64), distinct ones only."""
    ctx, ut = m.handedness_context(), m.unary_terms()
    tpl = ctx.template
    G, S, L = tpl.geodesics, tpl.samples, tpl.num_samples
    A = S[:markers]
    dz = G[A][:, A].to(torch.float32)
    a, b = pairwise_coefficients(dz[None], m.config.sigma_ratio, m.config.sigma_floor)
    wx = ut.descriptor
    one = CRFBatch(a.to(G.dtype), b.to(G.dtype), tpl.signature[A][None].to(G.dtype),
                   None if wx is None else wx[A][None], ut, G)
    sg = tpl.sample_geodesics
    profile = torch.sort(sg, dim=1).values
    far = G[A][:, S] >= move  # (markers, L): states that move each marker away from itself
    masks = []
    for anchor in range(anchors):
        diff = (profile - profile[anchor]).abs().mean(1)
        diff[sg[anchor] < 0.15] = float("inf")
        for partner in torch.argsort(diff)[:partners].tolist():
            mk = far.clone()
            mk[anchor] = True
            masks.append(held_state_mask(markers, L, anchor, partner) & mk)
    found: list[dict] = []
    _collect(ctx, one, A, dz, masks, found, max_distortion, 1.0)
    if found:  # the mirror: T's front/back flip (the turn search's annulus restart, around T)
        T = max(found, key=lambda g: g["orientation"] - 10 * g["distortion"])["map"]
        flips = [flip_restart_mask(G[T[A]][:, S], anchor, int(G[T[A[anchor]], S].argmin()), 0.05, 0.22)
                 for anchor in range(min(anchors, 4))]
        _collect(ctx, one, A, dz, flips, found, max_distortion, 0.4)
    return found


def _collect(ctx, one, A, dz, masks, found: list, max_distortion: float, max_orientation: float) -> None:
    """Solve the template against itself under each of ``masks`` and add the distinct
    low-distortion answers scoring under ``max_orientation`` to ``found``."""
    tpl = ctx.template
    G = tpl.geodesics
    sol = ctx.rounds.solve(one.expand(len(masks)), state_mask=torch.stack(masks))
    a_np = A.numpy()
    for j in range(len(masks)):
        v = sol.v2[j]
        ori = orientation_score(tpl.vertices[a_np], tpl.normals()[a_np], tpl.vertices[v.numpy()],
                                tpl.normals()[v.numpy()], dz.double().numpy())
        dist = float((G[v][:, v] - G[A][:, A]).abs().mean())
        disp = float(G[v, A].mean())
        if dist < max_distortion and ori < max_orientation:
            f, _ = solution_labels(G[A], G, v)
            if all(float(G[f, g["map"]].mean()) > 0.05 for g in found):
                found.append({"orientation": ori, "distortion": dist, "displacement": disp, "map": f})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", default="e4", choices=["e4", "scape", "tosca", "e6"])
    ap.add_argument("--pairs", default="michael18:mesh000,michael19:mesh000,michael2:mesh000")
    ap.add_argument("--move", type=float, default=0.1)
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    _, src_set, tgt_set = protocol_pairs(args.dataset)
    rows, cache = [], {}
    for src, tgt in (x.split(":") for x in args.pairs.split(",")):
        if tgt not in cache:
            m = PGSEMatcher.from_mesh(load_mesh(DATA / tgt_set / f"{tgt}.off"), cache_dir=args.cache_dir,
                                      model_target_vertices=2000, target_vertices=2000)
            t = time.perf_counter()
            modes = template_modes(m, move=args.move)
            print(f"{tgt}: {len(modes)} modes in {time.perf_counter() - t:.1f}s: "
                  + ", ".join(f"orientation {g['orientation']:.2f} distortion {g['distortion']:.4f} "
                              f"displacement {g['displacement']:.3f}" for g in modes), flush=True)
            cache[tgt] = (m, modes)
        m, modes = cache[tgt]
        Z = load_mesh(DATA / src_set / f"{src}.off")
        full = m(Z)
        working = {int(o): w for w, o in enumerate(m.model_index.tolist())}
        final = torch.tensor([working[int(x)] for x in full.model_vertices])
        prep = m.prepare(Z)
        ctx, batch = m.handedness_context(), m.crf_batch([prep])
        sol = ctx.rounds.solve(batch)
        polish_mesh(ctx, sol, 0, prep, batch)
        v0, G = sol.v2[0].clone(), m.geodesics
        cands = [("first answer", v0)]
        for g in modes:
            img, _, _ = ctx.rounds.round2(batch, g["map"][sol.v1[0]][None], radius_scale=2.0)
            cands.append((f"mode {g['orientation']:.2f}/{g['displacement']:.2f}", img[0]))
        judge = CurvatureJudge(prep, ctx.template, 0.001, 0.03, m.config.dense_tau)
        s0 = batch.score(v0)
        out = [{"candidate": name, "orientation": round(solution_orientation(prep, ctx.template, v), 3),
                "curvature": round(judge(v), 4), "to_final": round(float(G[v, final].mean()), 3),
                "crf_relative": round(batch.score(v) / abs(s0), 4)} for name, v in cands]
        row = {"source": src, "target": tgt, "turn_switched": full.info.get("turn_switched"),
               "orientation_searched": full.info["orientation_searched"], "candidates": out}
        rows.append(row)
        print(json.dumps(row), flush=True)
        if args.out:
            Path(args.out).write_text(json.dumps({"args": vars(args), "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
