"""The isometry decision first, the search where it is not clear (``orientation="hybrid"``, the default).

The two decisions fail on different pairs (BENCHMARKS.md, "The option orientation="isometry"").
The isometry decision (:mod:`.isometry`) is about three times cheaper and rarely wrong when its
answer is clear: its refined map keeps the orientation decisively and no other candidate that keeps
the orientation comes near it in isometry. It fails where it must choose between the truth and the
turn by a residual that differs by a percent or two, and where the template has no modes (its pick
is then the orientation search's alone). There the default decision, the orientation search and
the turn search (:mod:`.search`, :mod:`.turn`), decides from the same first answer, and its answer
is kept unless its refined map scores mirrored (then the isometry decision's answer is taken, as
``isometry_fallback`` does; it is already made) or, with ``turn_check`` (the default), its refined
map is turned (:mod:`.chirality`), or out-read at the extremities by the isometry decision's
answer, where the isometry decision's is not turned.

An isometry answer is clear where the template has modes, its refined map scores at least
``isometry_accept`` and the next orientation-keeping candidate's residual is more than the margin
line (relative) larger: ``isometry_margin`` where the candidates were refined on the whole meshes
(the default), ``isometry_margin_subsets`` where they were judged on subsets (the option
``judge_vertices``: the subsets' residuals differ less). The lines were chosen on E2 and E4 (the
accept line and the full line offline on the 143 pairs of the runs at 6618f85 and a821fef,
``results/hybrid_offline.json``; the subsets' line on 94 first decisions of E2 + E4,
``scripts/probe_subsampled_judgment.py``); E5-E7 were held out (the figures of both groups are
in BENCHMARKS.md).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable

import numpy as np
import torch

from ..potentials import CRFBatch
from ..rounds import Solution
from .chirality import is_outread, is_turned, map_chirality
from .context import Context
from .isometry import decide_by_isometry
from .score import solution_orientation

__all__ = ["decide_hybrid", "isometry_margin", "is_clear", "margin_line"]


def isometry_margin(info: dict) -> float:
    """How much (relative) larger the residual (with ``twin_judge="curvature"``: the curvature
    discrepancy) of the next orientation-keeping candidate is than the chosen one's, from the
    isometry decision's info (inf where no other keeps the orientation,
    NaN where none was chosen)."""
    j, ori = info["handedness_choice"], info["handedness_orientations"]
    res = info.get("handedness_rigidity", info.get("handedness_curvatures", info["handedness_residuals"]))  # what the pick minimized
    if j < 0:
        return float("nan")
    others = [r for t, (o, r) in enumerate(zip(ori, res)) if t != j and o >= 0.5 and not np.isnan(r)]
    if not others:
        return float("inf")
    return (min(others) - res[j]) / res[j] if res[j] > 0 else float("inf")


def is_clear(info: dict, orientation: float, num_modes: int, accept: float, margin: float) -> bool:
    """Whether the isometry decision's answer is taken without the search (see the module docstring)."""
    return num_modes > 0 and orientation >= accept and isometry_margin(info) > margin


def margin_line(settings, info: dict) -> float:
    """The margin line for a decision's info: ``isometry_margin`` where its candidates were refined
    on the whole meshes, ``isometry_margin_subsets`` where judged on subsets (``handedness_judged_on``)."""
    return settings.isometry_margin_subsets if "handedness_judged_on" in info else settings.isometry_margin


def decide_hybrid(ctx: Context, sol: Solution, batch: CRFBatch, preps: list, search: Callable,
                  refined: Callable) -> tuple[np.ndarray, list[dict], list]:
    """The hybrid decision for a batch, in place on ``sol``: the isometry decision (``ctx``: with the
    template's modes), then ``search(sub_ctx, sub_sol, sub_batch, sub_preps)`` (the default
    decision, :func:`~pgse_torch.handedness.decide`) from the same first answers where its answer
    is not clear; ``refined(prep, v)``: the answer's refined map (stage 5's). Returns each mesh's
    orientation score, info entries and the answer's refined map."""
    s = ctx.settings
    B = len(preps)
    first = Solution(sol.v1.clone(), sol.v2.clone(), sol.conf.clone(), sol.r1, sol.r2)
    scores = np.array([solution_orientation(p, ctx.template, sol.v2[i]) for i, p in enumerate(preps)])
    marker_first = scores.copy()
    iso = replace(ctx, settings=replace(s, mode="isometry"))
    infos, chosen = decide_by_isometry(iso, sol, batch, preps, scores)
    infos = [{"orientation_first": float(marker_first[i]), **infos[i]} for i in range(B)]
    rest = [i for i in range(B) if not is_clear(infos[i], chosen[i].orientation, len(ctx.modes), s.isometry_accept,
                                                margin_line(s, infos[i]))]
    for i in range(B):
        infos[i]["hybrid_margin"] = round(isometry_margin(infos[i]), 5)
        infos[i]["hybrid_decision"] = "isometry"
    if not rest:
        return scores, infos, list(chosen)
    rows = torch.tensor(rest)
    sub = Solution(first.v1[rows].clone(), first.v2[rows].clone(), first.conf[rows].clone(), first.r1, first.r2)
    sub_preps = [preps[i] for i in rest]
    sub_scores, sub_infos, sub_decided = search(replace(ctx, settings=replace(s, mode="search")), sub, batch.take(rows),
                                                sub_preps)
    for r, i in enumerate(rest):
        answer = sub_decided[r] if sub_decided[r] is not None else refined(sub_preps[r], sub.v2[r])
        infos[i].update({f"search_{k}": v for k, v in sub_infos[r].items()})
        infos[i]["search_refined_orientation"] = round(float(answer.orientation), 4)
        if not answer.orientation >= s.mirrored:  # the search's answer scores mirrored: the isometry's stays
            infos[i]["hybrid_decision"] = "isometry (the search's answer scored mirrored)"
            continue
        if s.turn_check and infos[i]["handedness_choice"] >= 0:
            # the search's answer is turned (or the isometry's out-reads it at the extremities) and the
            # isometry's is not: the isometry's stays
            own = map_chirality(sub_preps[r], ctx.template, answer.labels)
            other = map_chirality(preps[i], ctx.template, chosen[i].labels)
            if (is_turned(own) or is_outread(own, other)) and not is_turned(other):
                infos[i]["hybrid_decision"] = "isometry (the search's answer is turned)"
                continue
        infos[i]["hybrid_decision"] = "search"
        sol.v1[i], sol.v2[i], sol.conf[i] = sub.v1[r], sub.v2[r], sub.conf[r]
        scores[i] = sub_scores[r]
        chosen[i] = answer
    return scores, infos, list(chosen)
