"""The mirrored answer's fallback (``orientation="search"`` with ``isometry_fallback=True``; the
default ``"hybrid"`` does the same within its own decision).

The default decision (orientation search, turn search, :mod:`.search`, :mod:`.turn`) ends with an
answer whose dense map stage 5 refines (ZoomOut). That refined map's orientation score separates
right answers from mirrored ones far better than the CRF markers' score (right 0.69-0.90,
mirrored 0.08-0.24 on the probed pairs, :mod:`.isometry`). Where it scores mirrored (under
``mirrored``, a majority of marker triples reversed), the default decision has failed, typically on
meshes with holes or of another subject (E5, E7); the answer is then decided again from the first
answer by :func:`~.isometry.decide_by_isometry` (the template's modes' images judged on their
refined maps), and that decision's answer is taken.

On the protocol runs at 6618f85 (default) and a821fef (``orientation="isometry"``), this rule,
computed pair by pair (``scripts/compare_runs.py --fallback-below 0.5``), changed 17 of 500
answers (E2 1, E5 11, E7 5; none on E4, E6): mirrored answers 32 -> 24, none made mirrored that
was not. Nothing was chosen on those pairs: the line is the score's own mirrored line.

Cost: one ZoomOut per answer, which stage 5 reuses (so none), and, only where the fallback runs,
the template's modes once (a few seconds; kept in the template cache where they were saved with
it) and the isometry decision (one LBP batch and a ZoomOut per candidate).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable

import numpy as np
import torch

from ..potentials import CRFBatch
from ..rounds import Solution
from .context import Context
from .isometry import RefinedCandidate, decide_by_isometry, refined_candidate
from .score import solution_orientation

__all__ = ["isometry_fallback", "refined_answer"]


def refined_answer(ctx: Context, prep, v: torch.Tensor) -> RefinedCandidate:
    """The answer ``v (K,)``'s dense map refined as stage 5 refines it (``ctx.refinement``), with
    its orientation score (no residual: NaN)."""
    return refined_candidate(ctx, prep, v, ctx.refinement, residual=False)


def isometry_fallback(ctx: Context, sol: Solution, first: Solution, batch: CRFBatch, preps: list, scores: np.ndarray,
                      infos: list[dict], decided: list, modes: Callable[[], torch.Tensor]) -> None:
    """Refine each answer (``decided[i]``, where the decision has not), and decide again from the
    first answer (``first``: after the rounds and the polish) by the isometry decision where the
    refined map scores mirrored. In place: ``sol``, ``scores`` (the refined map's score where the
    fallback ran), ``infos``, ``decided``. ``modes()``: the template's modes (searched on first use)."""
    s = ctx.settings
    for i, prep in enumerate(preps):
        if decided[i] is None:
            decided[i] = refined_answer(ctx, prep, sol.v2[i])
    low = [i for i in range(len(preps)) if not decided[i].orientation >= s.mirrored]
    for i in range(len(preps)):
        infos[i]["fallback"] = i in low
    if not low:
        return
    iso = replace(ctx, settings=replace(s, mode="isometry"), modes=modes())
    rows = torch.tensor(low)
    sub = Solution(first.v1[rows].clone(), first.v2[rows].clone(), first.conf[rows].clone(), first.r1, first.r2)
    sub_preps = [preps[i] for i in low]
    sub_scores = np.array([solution_orientation(p, ctx.template, sub.v2[r]) for r, p in enumerate(sub_preps)])
    got, chosen = decide_by_isometry(iso, sub, batch.take(rows), sub_preps, sub_scores)
    for r, i in enumerate(low):
        infos[i].update({"fallback_from_orientation": round(float(decided[i].orientation), 4),
                         **{f"fallback_{k}": v for k, v in got[r].items()}})
        sol.v1[i], sol.v2[i], sol.conf[i] = sub.v1[r], sub.v2[r], sub.conf[r]
        scores[i] = sub_scores[r]
        decided[i] = chosen[r]
