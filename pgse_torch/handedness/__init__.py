"""Handedness: keep the map from being mirrored or turned (the stage after the rounds).

Geodesics and the WKS are intrinsic, so the CRF cannot tell a solution from its mirror image
(left/right swapped) or from the turn (front/back and left/right swapped). Every answer is
scored for orientation (:mod:`.score`); one scoring under ``orientation_min`` gets alternatives,
and the most probable one that keeps the orientation is taken and polished (:mod:`.search`,
:mod:`.polish`). The default (``orientation="hybrid"``, :mod:`.hybrid`) first decides by the
template's own near-isometries, found once when it is built (:mod:`.modes`): the answer and its
twins (mirror, turn) are refined by ZoomOut and judged by the refined maps' orientation and by how
nearly isometric they are (:mod:`.isometry`); where that answer is not clear, the search decides
from the same first answer (``orientation="search"``: the orientation search, then the turn search,
restarts judged by curvature: :mod:`.turn`, :mod:`.curvature`), and its answer is kept unless its
refined map scores mirrored or, where the isometry decision's is not, turned. Turned: the
orientation at the template's extremities (:mod:`.chirality`) is reversed, as a turn of a body
reverses it at the hands and feet, or another candidate whose residual ties reads clearly higher
there; with ``turn_check`` (the default) such a candidate does not
count as keeping the orientation. Other options: ``"isometry"`` alone; ``"modes"`` (the twins judged by
orientation and curvature, :mod:`.decision`); ``"search"`` with ``isometry_fallback=True`` (the
search's answer decided again by the isometry decision where its refined map scores mirrored,
:mod:`.fallback`, run by the matcher after :func:`decide`).
Every threshold is in :class:`~.settings.HandednessSettings`.
"""

from __future__ import annotations

import numpy as np

from ..potentials import CRFBatch
from ..rounds import Solution
from .context import Context
from .decision import decide_by_modes
from .fallback import refined_answer
from .hybrid import decide_hybrid
from .isometry import decide_by_isometry
from .score import solution_orientation
from .search import orientation_search
from .settings import HandednessSettings
from .turn import turn_search

__all__ = ["Context", "HandednessSettings", "decide"]


def decide(ctx: Context, sol: Solution, batch: CRFBatch, preps: list) -> tuple[np.ndarray, list[dict], list]:
    """The handedness stage for a batch: changes ``sol`` in place where a search finds a better
    oriented answer; returns each mesh's final orientation score, its info entries and the
    answer's refined dense map where the decision made one (``orientation="isometry"`` and
    ``"hybrid"``; else None)."""
    if ctx.settings.mode == "hybrid":
        return decide_hybrid(ctx, sol, batch, preps, decide, lambda prep, v: refined_answer(ctx, prep, v))
    B = len(preps)
    scores = np.array([solution_orientation(p, ctx.template, sol.v2[i]) for i, p in enumerate(preps)])
    first = scores.copy()
    if ctx.settings.mode == "isometry":
        infos, chosen = decide_by_isometry(ctx, sol, batch, preps, scores)
        return scores, [{"orientation_first": float(first[i]), **infos[i]} for i in range(B)], chosen
    searched, flipped, anchored = orientation_search(ctx, sol, batch, preps, scores)
    if ctx.settings.mode == "modes":
        infos = decide_by_modes(ctx, sol, batch, preps, scores)
        return scores, [{"orientation_first": float(first[i]), "orientation_searched": bool(searched[i]),
                         **infos[i]} for i in range(B)], [None] * B
    turn = [{} for _ in range(B)]
    if ctx.settings.turn_search:
        for i in range(B):
            turn[i] = turn_search(ctx, sol, i, preps[i], batch, scores, anchored.get(i))
    infos = [{"orientation_first": float(first[i]), "orientation_searched": bool(searched[i]),
              "orientation_flipped": bool(flipped[i]), **turn[i]} for i in range(B)]
    return scores, infos, [None] * B
