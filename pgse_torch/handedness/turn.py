"""The turn search: find the 180-degree turn on a mesh and undo it.

A human body has four near-isometric modes: the truth, its left/right mirror, its front/back
mirror and the turn (both swaps). The orientation score rules out the two mirrors; the turn
keeps the orientation, and on some pairs the CRF (geodesics and WKS, both intrinsic) prefers it
to the truth. Candidates: the anchored restarts (:func:`~.search.anchored_starts`), each
polished; a restart that lands mirrored (typically the front/back mirror, with the anchor on
the right extremity), and the answer itself if it scores mirrored, is solved again with the
anchor held and every other marker kept in an annulus around its vertex in that solution
(``turn_annulus``), where the front/back flip of that solution, the truth for a front/back
mirror, is the nearest mode left. The orientation-preserving candidates and the answer are
judged by the curvature their dense maps carry over (:class:`~.curvature.CurvatureJudge`:
extrinsic, so it sees front from back; with ``turn_judge="rigid"``, by their patches' misfit to a
proper rotation, :class:`~.rigidity.RigidJudge`): :func:`turn_choice`, and for a mirrored answer on
a nearly closed mesh :func:`mirror_exit`.
"""

from __future__ import annotations

import torch

from ..mesh import nearly_closed
from ..potentials import CRFBatch
from ..rounds import Solution
from .context import Context
from .curvature import CurvatureJudge
from .polish import polish
from .rigidity import RigidJudge
from .score import solution_orientation
from .search import anchor_picks, anchored_starts, held_state_mask

__all__ = ["turn_search", "turn_choice", "mirror_exit", "flip_restart_mask", "front_back_judge"]


def front_back_judge(ctx: Context, prep):
    """The judge of orientation-keeping candidates on ``prep`` (``turn_judge``): the curvature their
    dense maps carry over (default) or their patches' misfit to a proper rotation ("rigid")."""
    s = ctx.settings
    if s.turn_judge == "rigid":
        return RigidJudge(prep, ctx.template, s.rigid_radius, ctx.dense_tau)
    return CurvatureJudge(prep, ctx.template, s.curvature_time, s.curvature_tolerance, ctx.dense_tau)


def turn_search(ctx: Context, sol: Solution, i: int, prep, batch: CRFBatch, scores, starts=None) -> dict:
    """Look for the turn on mesh ``i`` and undo it (in place in ``sol`` and ``scores``); returns
    its info entries. ``starts``: the mesh's anchored starts if the orientation search solved them."""
    s = ctx.settings
    if s.starts <= 0:
        return {"turn_searched": False}
    one = batch.row(i)
    G, S = ctx.template.geodesics, ctx.template.samples
    score_before = float(scores[i])
    anchor, picks = anchor_picks(ctx, prep, one)
    x1, x2, xc = starts or anchored_starts(ctx, one, [0], [(anchor, picks)])
    keep = _new_basins(ctx, sol.v2[i], x2[0])
    c1, c2, cc = x1[0, keep].clone(), x2[0, keep].clone(), xc[0, keep].clone()
    polish(ctx, one, prep, c1, c2, cc)  # one LBP batch, in place
    ori = [solution_orientation(prep, ctx.template, c2[t]) for t in range(len(keep))]
    cands = [(c1[t], c2[t], cc[t]) for t in range(len(keep))]
    # mirrored solutions with the sample their anchor sits at: each is solved again around its front/back flip
    flips = [(c2[t], picks[keep[t]]) for t in range(len(keep)) if ori[t] < s.mirrored]
    if score_before < s.mirrored:
        flips.insert(0, (sol.v2[i].clone(), int(G[sol.v2[i][anchor], S].argmin())))
    if flips:
        for c in _flip_restarts(ctx, one, prep, anchor, flips):
            cands.append(c)
            ori.append(solution_orientation(prep, ctx.template, c[1]))
    judge = front_back_judge(ctx, prep)
    return _judge_and_switch(ctx, sol, i, prep, scores, cands, ori, judge, score_before)


def _new_basins(ctx: Context, answer: torch.Tensor, x2: torch.Tensor) -> list[int]:
    """Restarts ``x2 (n, K)`` that did not come back to the answer's basin or an earlier restart's."""
    G = ctx.template.geodesics
    keep: list[int] = []
    for t in range(len(x2)):
        seen = [answer] + [x2[u] for u in keep]
        if all(float(G[x2[t], w].mean()) > ctx.settings.same_basin for w in seen):
            keep.append(t)
    return keep


def _flip_restarts(ctx: Context, one: CRFBatch, prep, anchor: int, flips: list) -> list:
    """Both rounds (then polish) around each mirrored solution's front/back flip: one candidate
    ``(v1, v2, conf)`` per ``(solution, anchor sample)`` in ``flips``."""
    G, S = ctx.template.geodesics, ctx.template.samples
    masks = [flip_restart_mask(G[w][:, S], anchor, st, *ctx.settings.turn_annulus) for w, st in flips]
    y = ctx.rounds.solve(one.expand(len(flips)), state_mask=torch.stack(masks))
    polish(ctx, one, prep, y.v1, y.v2, y.conf)
    return [(y.v1[t], y.v2[t], y.conf[t]) for t in range(len(flips))]


def _judge_and_switch(ctx: Context, sol: Solution, i: int, prep, scores, cands, ori, judge, score_before) -> dict:
    """Judge the answer and the candidates by curvature, switch if the rules say so, report."""
    s, G = ctx.settings, ctx.template.geodesics
    ok = [j for j in range(len(cands)) if ori[j] >= s.orientation_min]
    cd = {j: judge(cands[j][1]) for j in ok}
    answer, answer_cd, oriented = sol.v2[i].clone(), judge(sol.v2[i]), score_before >= s.orientation_min
    pool = [(answer, answer_cd, oriented)] + [(cands[j][1], cd[j], True) for j in ok]
    j = turn_choice(answer_cd, cd, s.turn_margin)
    pm = prep.prepared
    if j is None and score_before < s.mirrored and nearly_closed(pm.vertices, pm.faces):
        # a mirrored answer the curvature cannot tell from the truth (a left/right mirror fits
        # alike): a candidate that keeps the orientation more than not may take its place if the
        # judge confirms its front/back. Only on a nearly closed mesh, where cleaning vouches for
        # the outward orientation
        loose = [t for t in range(len(cands)) if t not in cd and ori[t] >= s.mirrored]
        cd.update({t: judge(cands[t][1]) for t in loose})
        j = mirror_exit(cd, lambda a, b: float(G[cands[a][1], cands[b][1]].mean()) > s.other_basin, s.turn_margin)
    switched = j is not None
    if switched:
        sol.v1[i], sol.v2[i], sol.conf[i] = cands[j]
        scores[i] = ori[j]
    c_answer = cd[j] if switched else answer_cd
    # the best orientation-preserving candidate in another basin than the final answer: near 1, front/back is uncertain
    other = [c for v, c, good in pool if good and float(G[v, sol.v2[i]].mean()) > s.other_basin]
    ratio = min(other) / c_answer if other and c_answer > 0 else float("nan")
    return {"turn_searched": True, "turn_switched": switched, "turn_candidates": len(cands),
            "turn_choice": -1 if j is None else int(j),
            "turn_orientations": [round(float(o), 4) for o in ori],
            "turn_discrepancies": [round(cd[t], 5) if t in cd else float("nan") for t in range(len(cands))],
            "turn_ratio": float(ratio), "curvature_discrepancy": float(c_answer),
            "orientation_before_turn": score_before, "curvature_discrepancy_before_turn": float(answer_cd)}


def flip_restart_mask(d: torch.Tensor, anchor: int, state: int, inner: float, outer: float) -> torch.Tensor:
    """``(K, L) bool`` allowed round-1 states of the restart around a mirrored solution.

    ``d (K, L)``: geodesic distance from each marker's vertex in that solution to each sample.
    The anchor is held at ``state``; every other marker must move off its sample (at least
    ``inner`` away, and off the nearest sample) but stay within ``outer``. A marker with no
    sample in that annulus (a coarse template) only loses its nearest sample.
    """
    K, L = d.shape
    out = (d < inner) | (d > outer)
    out[torch.arange(K), d.argmin(dim=1)] = True
    out[anchor] = False
    empty = (~out).sum(dim=1) == 0
    out[empty] = False
    out[empty, d[empty].argmin(dim=1)] = True
    return held_state_mask(K, L, anchor, state) & ~out


def turn_choice(answer: float, candidates: dict, margin: float):
    """The key of the candidate (curvature discrepancies ``candidates``, all orientation-preserving)
    that replaces the answer (discrepancy ``answer``), or None.

    A candidate replaces the answer only if it fits the curvature clearly better (under
    ``(1 - margin) * answer``), whatever the answer's orientation score: when the curvature
    cannot tell the two apart, the answer stays with its own score, so a mirrored answer stays
    flagged instead of being replaced by a candidate the judge did not prefer.
    """
    if not candidates:
        return None
    j = min(candidates, key=candidates.get)
    return j if candidates[j] < (1 - margin) * answer else None


def mirror_exit(candidates: dict, apart, margin: float):
    """The way out of a mirrored answer: the key of the candidate to take, or None.

    ``candidates``: curvature discrepancies of the candidates that keep the orientation more than
    not; ``apart(s, t)``: whether candidates ``s`` and ``t`` lie in different basins. The best
    fitting candidate is taken only if a candidate of another basin fits clearly worse (its
    discrepancy times ``1 - margin`` above the best's): the two orientation-preserving modes of
    a body are the truth and the turn, which differ front/back, and the curvature has then told
    them apart. With no such rival the best candidate may be the turn itself, and the flagged
    answer stays.
    """
    if not candidates:
        return None
    j = min(candidates, key=candidates.get)
    rivals = [candidates[t] for t in candidates if t != j and apart(j, t)]
    return j if any(candidates[j] < (1 - margin) * c for c in rivals) else None
