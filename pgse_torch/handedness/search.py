"""The orientation search: alternatives for a solution that scores mirrored.

A solution scoring under ``orientation_min`` (mirrored, or half-mirrored: LBP mixes two
near-symmetric modes) gets alternatives: a new LBP search without the first solution's round-1
samples (the exclusion search), anchored restarts (one extremity marker held at each of its
most likely distinct model samples, which breaks the tie between a solution and its mirror
image) and, with ``orientation="symmetry"``, the mirror image through the template's own
symmetry. :func:`pick_oriented` chooses among them.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from ..potentials import CRFBatch
from ..rounds import Solution
from .context import Context
from .polish import polish_mesh
from .score import solution_orientation
from .settings import HandednessSettings

__all__ = ["orientation_search", "pick_oriented", "anchor_picks", "anchored_starts", "held_state_mask"]


def orientation_search(ctx: Context, sol: Solution, batch: CRFBatch, preps: list, scores: np.ndarray,
                       rows: list[int] | None = None, first: dict[int, Callable[[], float]] | None = None):
    """Search alternatives for every mesh scoring under ``orientation_min`` (or for the meshes
    ``rows``, whatever their scores) and keep the chosen one (in place in ``sol`` and ``scores``).
    ``first``: for some meshes, their solution's score computed on demand instead of read from
    ``scores`` (it is asked only where the choice depends on it; see :func:`pick_oriented`).
    Returns ``(searched (B,) bool, flipped (B,) bool, anchored)``: ``anchored`` maps a searched mesh
    to its anchored starts ``(v1, v2, conf)``, each ``(1, starts, K)``, which the turn search
    reuses (the same problems)."""
    B, s = len(batch), ctx.settings
    searched, flipped = np.zeros(B, bool), np.zeros(B, bool)
    anchored: dict = {}
    redo = [i for i in range(B) if scores[i] < s.orientation_min] if rows is None else list(rows)
    if s.mode not in ("isometry", "modes", "search", "symmetry") or not redo:
        return searched, flipped, anchored
    searched[redo] = True
    ri = torch.tensor(redo)
    sub = batch.take(ri)
    alternatives = []  # per kind: (v1, v2, conf, is_flip), each (len(redo), n, K)
    if s.mode == "symmetry" and ctx.symmetry.numel():
        f1 = ctx.symmetry[sol.v1[ri]]
        f2, _, _ = ctx.rounds.round2(sub, f1, radius_scale=s.symmetry_radius_scale)
        alternatives.append((f1[:, None], f2[:, None], sol.conf[ri][:, None], True))
    alternatives.append(_exclusion_search(ctx, sol, sub, ri))
    if s.starts > 0:
        picks = [anchor_picks(ctx, preps[i], batch.row(i)) for i in redo]
        x1, x2, xc = anchored_starts(ctx, batch, redo, picks)
        alternatives.append((x1, x2, xc, False))
        for j, i in enumerate(redo):
            anchored[i] = (x1[j:j + 1], x2[j:j + 1], xc[j:j + 1])
    for j, i in enumerate(redo):
        flipped[i] = _choose(ctx, sol, i, j, preps[i], batch, scores, alternatives, (first or {}).get(i))
    return searched, flipped, anchored


def _exclusion_search(ctx: Context, sol: Solution, sub: CRFBatch, ri: torch.Tensor):
    """Both rounds again with each marker's first round-1 sample excluded and round 2 widened, so
    markers on the symmetry axis can come back next to where they were."""
    S = ctx.template.samples
    allowed = torch.ones(len(ri), sub.num_markers, len(S), dtype=torch.bool)
    first = torch.nonzero(S[None, None, :] == sol.v1[ri][..., None])  # (n, 3): mesh, marker, state
    allowed[first[:, 0], first[:, 1], first[:, 2]] = False
    w = ctx.rounds.solve(sub, state_mask=allowed, radius_scale=ctx.settings.exclusion_radius_scale)
    return w.v1[:, None], w.v2[:, None], w.conf[:, None], False


def _choose(ctx: Context, sol: Solution, i: int, j: int, prep, batch: CRFBatch, scores, alternatives,
            first: Callable[[], float] | None = None) -> bool:
    """Keep mesh ``i``'s chosen candidate (its row ``j`` in ``alternatives``); polish it if it is
    new. Returns whether it is a symmetric image. ``first``: the solution's own score on demand
    (else ``scores[i]``)."""
    v1, v2, conf = sol.v1, sol.v2, sol.conf
    cands = [(v1[i], v2[i], conf[i], False)]
    cands += [(x1[j, t], x2[j, t], xc[j, t], f) for x1, x2, xc, f in alternatives for t in range(x1.shape[1])]
    crf = [batch.score(c[1], i) for c in cands]
    ori = [None if first is not None else scores[i]] + [solution_orientation(prep, ctx.template, c[1]) for c in cands[1:]]
    pick = pick_oriented(crf, ori, ctx.settings)
    if pick < 0:  # the choice depends on the solution's own score: now it is computed
        ori[0] = first()
        pick = pick_oriented(crf, ori, ctx.settings)
    v1[i], v2[i], conf[i], flip = cands[pick]
    scores[i] = ori[pick]
    if pick > 0 and polish_mesh(ctx, sol, i, prep, batch):
        scores[i] = solution_orientation(prep, ctx.template, v2[i])
    return bool(flip)


def pick_oriented(crf: list, ori: list, s: HandednessSettings) -> int:
    """Index of the candidate to keep; candidate 0 is the first solution.

    Candidates whose CRF log-score falls more than ``orientation_margin`` (relative) under the
    first's are never taken (a clearly less probable solution is a wrong one). Of the rest, the
    most probable one scoring at least ``orientation_min`` wins; if there is none, the most
    probable one at least as probable as the first and better oriented (not mirrored); else the
    first stays.

    ``ori[0]`` may be None (not computed yet): then the pick is returned where it does not depend
    on it (a candidate scoring at least ``orientation_min`` and strictly more probable than the
    first wins whatever the first's score), else -1 (compute ``ori[0]`` and ask again).
    """
    floor = crf[0] - s.orientation_margin * abs(crf[0])
    if ori[0] is None:
        good = [j for j in range(1, len(crf)) if crf[j] >= floor and ori[j] >= s.orientation_min]
        best = max(good, key=lambda j: crf[j]) if good else None
        return best if best is not None and crf[best] > crf[0] else -1
    good = [j for j in range(len(crf)) if crf[j] >= floor and ori[j] >= s.orientation_min]
    if not good:  # nothing clearly oriented: no probability is traded for a little orientation
        good = [j for j in range(1, len(crf)) if crf[j] >= crf[0] and ori[j] >= s.mirrored and ori[j] > ori[0]]
    return max(good, key=lambda j: crf[j]) if good else 0


def anchor_picks(ctx: Context, prep, batch: CRFBatch):
    """The anchor marker of ``prep`` (largest geodesic signature: an extremity) and its ``starts``
    most likely model samples (by the unary; ``batch``: that mesh's CRF) at least
    ``anchor_separation`` apart. On a bilaterally symmetric shape the two modes put the anchor on
    different extremities, so one of the starts lands in the orientation-preserving mode."""
    S, s = ctx.template.samples, ctx.settings
    anchor = int(np.argmax(prep.gz))
    un = batch.unary(S[None], markers=slice(anchor, anchor + 1))[0]
    picks: list[int] = []
    for st in torch.argsort(un, descending=True).tolist():
        if all(float(ctx.template.sample_geodesics[st, c]) >= s.anchor_separation for c in picks):
            picks.append(st)
            if len(picks) == s.starts:
                break
    while len(picks) < s.starts:  # tiny templates: repeat the best start
        picks.append(picks[0])
    return anchor, picks


def anchored_starts(ctx: Context, batch: CRFBatch, rows: list[int], picks: list):
    """Both rounds with one marker held, for each mesh ``rows[j]`` of ``batch`` and each sample of
    its ``picks[j] = (anchor, samples)``: ``(v1, v2, conf)``, each ``(len(rows), starts, K)``."""
    K, L, n = batch.num_markers, ctx.template.num_samples, ctx.settings.starts
    masks, index = [], []
    for i, (anchor, starts) in zip(rows, picks):
        for st in starts:
            masks.append(held_state_mask(K, L, anchor, st))
            index.append(i)
    x = ctx.rounds.solve(batch.take(torch.tensor(index)), state_mask=torch.stack(masks))
    R = len(rows)
    return x.v1.reshape(R, n, K), x.v2.reshape(R, n, K), x.conf.reshape(R, n, K)


def held_state_mask(K: int, L: int, marker: int, state: int) -> torch.Tensor:
    """``(K, L)`` round-1 state mask that holds ``marker`` at sample ``state`` and leaves the others free."""
    mask = torch.ones(K, L, dtype=torch.bool)
    mask[marker] = False
    mask[marker, state] = True
    return mask
