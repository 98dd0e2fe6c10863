"""The handedness decision by the template's modes (``orientation="modes"``, an option; the turn
search of ``"search"``, part of the default ``"hybrid"``, is more accurate on SCAPE: BENCHMARKS.md).

The answer ``v`` (both rounds and the polish, and the orientation search's pick if the first
answer scored under ``orientation_min``: :mod:`.search`; without it, templates on which no mirror
is found, the cats of TOSCA, keep mirrored answers, and on E4 the curvature cannot tell a
mirrored answer's two oriented images apart) and its images under the template's modes
(:mod:`.modes`: the mirror S, the turn T, the front/back mirror; each solved again in its basin)
are the candidates. Every one is a near-isometric twin of ``v``, so the CRF cannot choose
between them, but the surfaces are oriented and embedded:

1. the side: ``v`` and the images under the orientation-preserving modes keep ``v``'s
   orientation, the images under the reversing ones swap it; the reversing side is taken if
   ``v`` scores mirrored and one of its images scores higher (the orientation score,
   :mod:`.score`, is near 1 for a map that keeps left and right and near 0 for a mirrored one);
2. of that side's candidates not scoring mirrored, the side's own one (the first answer, or
   its image under the mirror) stays unless the curvature judge
   (:class:`~.curvature.CurvatureJudge`: extrinsic, it tells a chest from a back; ``turn_judge``
   picks :class:`~.rigidity.RigidJudge` instead) finds another
   whose dense map carries the data's curvature clearly (``turn_margin``) better: the turn of
   the first answer, or the front/back mirror of a front/back-mirrored one.

A candidate that is taken is polished like the first answer. A turn (any candidate but the
side's own) must then be confirmed (:func:`turn_confirmed`: by the curvature again, and by the
CRF where the curvature's verdict is narrow), else the side's own candidate is taken. If the
polish takes it to the mirror (a mixture of two modes) while the first answer kept the
orientation, the first answer stays. If no candidate keeps the orientation, the first answer
stays, scored (and flagged) as mirrored. With ``turn_search`` off
step 2 is skipped (the side's best oriented candidate, ``v`` on its own side). Cost per mesh:
one LBP solve per mode (one batch for all meshes and modes), a dense map per judged candidate,
and a polish when the answer changes.
"""

from __future__ import annotations

import numpy as np

from ..potentials import CRFBatch
from ..rounds import Solution
from .context import Context
from .modes import mode_images, mode_orientations
from .polish import polish_mesh
from .score import solution_orientation
from .turn import front_back_judge

__all__ = ["decide_by_modes", "pick_candidate", "turn_confirmed"]


def decide_by_modes(ctx: Context, sol: Solution, batch: CRFBatch, preps: list, scores: np.ndarray) -> list[dict]:
    """Choose each mesh's answer among its first answer and its mode images (in place in ``sol``
    and ``scores``); returns the info entries of each mesh."""
    s, n = ctx.settings, len(ctx.modes)
    stats = mode_orientations(ctx.template, ctx.modes, s)
    reversing = [False] + [o < s.mirrored for o, _ in stats]
    # each side's own candidate: the first answer; the image under the mirror (the reversing mode
    # that moves the most), which is the truth when the first answer is mirrored, the common case
    rev = [j for j in range(1, n + 1) if reversing[j]]
    own = [0] + ([max(rev, key=lambda j: (stats[j - 1][1], -j))] if rev else [])
    alt = mode_images(ctx, sol, batch, ctx.modes) if n else None
    infos = []
    for i, prep in enumerate(preps):
        cands = [(sol.v1[i], sol.v2[i], sol.conf[i])]
        cands += [(alt.v1[r], alt.v2[r], alt.conf[r]) for r in range(i * n, (i + 1) * n)]
        ori = [float(scores[i])] + [solution_orientation(prep, ctx.template, c[1]) for c in cands[1:]]
        fit = [float("nan")] * len(cands)
        side = _side(ori, reversing, s.mirrored)
        if s.turn_search:
            judge = front_back_judge(ctx, prep)
            fit = [judge(c[1]) if reversing[j] == side and ori[j] >= s.mirrored else float("nan")
                   for j, c in enumerate(cands)]
        j = pick_candidate(ori, fit, reversing, s.mirrored, own, s.turn_margin)
        mine = _own_candidate(own, fit, _eligible(ori, reversing, side, s.mirrored))
        mine = j if mine is None else mine
        first = [x.clone() for x in cands[0]]  # cands[0] are views of the answer, which changes
        cands[0] = tuple(first)
        reverted = confirmed = False
        if j > 0:
            _take(ctx, sol, i, prep, batch, cands[j])
            scores[i] = solution_orientation(prep, ctx.template, sol.v2[i])
            if j != mine and s.turn_search:  # a turn: confirmed after its polish, or not taken
                confirmed = turn_confirmed(judge(sol.v2[i]), batch.score(sol.v2[i], i), fit[mine],
                                           batch.score(cands[mine][1], i), s.turn_margin)
                if not confirmed:
                    j = mine
                    sol.v1[i], sol.v2[i], sol.conf[i] = first
                    if j > 0:
                        _take(ctx, sol, i, prep, batch, cands[j])
                    scores[i] = solution_orientation(prep, ctx.template, sol.v2[i])
            if scores[i] < s.mirrored <= ori[0]:  # a mixture that its polish took to the mirror: not taken
                sol.v1[i], sol.v2[i], sol.conf[i] = first
                scores[i], j, reverted = ori[0], 0, True
        infos.append({"handedness_candidates": len(cands), "handedness_choice": int(j),
                      "handedness_switched": bool(j > 0), "handedness_reverted": reverted,
                      "handedness_turn_confirmed": confirmed,
                      "handedness_orientations": [round(o, 4) for o in ori],
                      "handedness_reversing": reversing,
                      "handedness_discrepancies": [round(f, 5) for f in fit],
                      "curvature_discrepancy": fit[j]})
    return infos


def _take(ctx: Context, sol: Solution, i: int, prep, batch: CRFBatch, cand) -> None:
    """Make ``cand = (v1, v2, conf)`` mesh ``i``'s answer and polish it."""
    sol.v1[i], sol.v2[i], sol.conf[i] = cand
    polish_mesh(ctx, sol, i, prep, batch)


def turn_confirmed(fit: float, crf: float, own_fit: float, own_crf: float, margin: float) -> bool:
    """Whether a polished turn candidate (curvature discrepancy ``fit``, CRF log-score ``crf``)
    replaces its side's own answer (``own_fit``, ``own_crf``).

    The curvature alone is not decisive where the data's body differs from the template's (on E4,
    SCAPE's template against TOSCA's michael, turns fit 4-7% better than a right answer, and right
    turns 7-15% better than a wrong one). The turn is taken if it fits more than ``margin`` better
    and is at least as probable under the CRF, or fits more than twice ``margin`` better whatever
    the CRF says (a front/back swap the curvature sees clearly).
    """
    return (fit < (1 - margin) * own_fit and crf >= own_crf) or fit < (1 - 2 * margin) * own_fit


def _side(orientation: list, reversing: list, mirrored: float) -> bool:
    """Whether the reversing side (the images that swap the answer's orientation) wins: only if the
    answer scores mirrored (a half-mirrored mixture, near 0.5, has mixtures as images, and their
    scores differ by noise) and an image scores higher."""
    other = [o for o, r in zip(orientation, reversing) if r]
    return bool(other) and orientation[0] < mirrored and max(other) > orientation[0]


def pick_candidate(orientation: list, fit: list, reversing: list, mirrored: float, own: list = (0,),
                   margin: float = 0.0) -> int:
    """Index of the candidate to keep (0: the first answer).

    ``orientation``: each candidate's orientation score; ``fit``: its curvature discrepancy
    (lower fits better; NaN where not judged); ``reversing``: whether it is the image under an
    orientation-reversing mode (False for the first answer); ``own``: each side's own candidate
    (the first answer; the mirror's image). On the winning side (:func:`_side`), of the
    candidates scoring at least ``mirrored``: the side's own candidate, unless another fits the
    curvature more than ``margin`` (relative) better; with no fits, the best oriented one (the
    first answer on its own side). With none scoring at least ``mirrored``, the first answer.
    """
    ok = _eligible(orientation, reversing, _side(orientation, reversing, mirrored), mirrored)
    if not ok:
        return 0
    judged = [j for j in ok if not np.isnan(fit[j])]
    if not judged:
        return 0 if 0 in ok else max(ok, key=lambda j: (orientation[j], -j))
    best = min(judged, key=lambda j: (fit[j], j))
    mine = _own_candidate(own, fit, ok)
    if mine is not None and fit[best] >= (1 - margin) * fit[mine]:
        return mine
    return best


def _eligible(orientation: list, reversing: list, side: bool, mirrored: float) -> list[int]:
    """The candidates on ``side`` that do not score mirrored."""
    return [j for j, (o, r) in enumerate(zip(orientation, reversing)) if r == side and o >= mirrored]


def _own_candidate(own, fit: list, eligible: list):
    """The first of the sides' own candidates that is eligible and judged, or None."""
    return next((j for j in own if j in eligible and not np.isnan(fit[j])), None)
