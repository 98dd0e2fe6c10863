"""Handedness: keep the map from being mirrored or turned (the stage after the rounds).

Geodesics and the WKS are intrinsic, so the CRF cannot tell a solution from its mirror image
(left/right swapped) or from the turn (front/back and left/right swapped). Every answer is
scored for orientation (:mod:`.score`); one scoring under ``orientation_min`` gets alternatives,
and the most probable one that keeps the orientation is taken and polished (:mod:`.search`,
:mod:`.polish`). Then the default (``orientation="search"``) looks for the turn on every pair with
restarts judged by curvature (:mod:`.turn`, :mod:`.curvature`). The faster option
(``orientation="modes"``): the template's own near-isometries, found once when it is built
(:mod:`.modes`), carry the answer to its twins (the turn above all), judged by orientation and
curvature: :mod:`.decision`; with ``orientation="isometry"`` the same twins are judged by
orientation and by how nearly isometric their refined maps are, no turn search, no curvature:
:mod:`.isometry`. With ``isometry_fallback=True`` (the default) the search's answer is decided
again that way where its refined map scores mirrored (:mod:`.fallback`, run by the matcher after
:func:`decide`). ``orientation="hybrid"``: the isometry decision first, the search where its
answer is not clear (:mod:`.hybrid`).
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
