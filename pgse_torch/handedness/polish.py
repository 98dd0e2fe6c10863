"""Polish: a large-neighbourhood search that moves a half-mirrored region back.

LBP on these graphs can settle on a mixture of two near-symmetric modes: on a human scan, the
legs matched the right way round and the upper body mirrored, with the seam at the waist; no
single marker can move out of it. Here the markers are split into ``n`` regions (geodesic
Voronoi cells of ``n`` farthest-point markers, from the most extreme one) for each ``n`` in the
``polish`` setting; each region is solved again by round-1 LBP conditioned on the other markers'
current vertices (their pairwise terms become unaries), then round 2 runs for all markers, and
the move is kept if the CRF log-score rises. The score can only go up.
"""

from __future__ import annotations

import numpy as np
import torch

from ..lbp import max_product_lbp
from ..potentials import CRFBatch
from ..rounds import Solution
from .context import Context

__all__ = ["polish", "polish_mesh"]


def polish_mesh(ctx: Context, sol: Solution, i: int, prep, batch: CRFBatch) -> int:
    """Polish mesh ``i``'s solution in ``sol`` (in place); returns the moves taken."""
    sl = slice(i, i + 1)
    return polish(ctx, batch.row(i), prep, sol.v1[sl], sol.v2[sl], sol.conf[sl])[0]


def polish(ctx: Context, batch: CRFBatch, prep, v1: torch.Tensor, v2: torch.Tensor, conf: torch.Tensor) -> list[int]:
    """Polish ``m`` solutions ``v1, v2, conf (m, K)`` of one data mesh (in place; ``batch``: that
    mesh's CRF, a batch of one). The regions depend on the data mesh only, so the solutions'
    problems of a region are one LBP batch, and each solution ends as it would alone. The moves
    depend on ``v1`` and ``v2`` only (``conf`` is overwritten where a region moves), so a solution
    polished before in this match (``ctx.polished``, by its data mesh, ``v1`` and ``v2``; a restart
    that comes back to an earlier basin) takes its earlier result. Returns the moves taken per
    solution."""
    m = len(v2)
    if not ctx.settings.polish or m == 0:
        return [0] * m
    keys = [(id(prep), v1[r].numpy().tobytes(), v2[r].numpy().tobytes()) for r in range(m)]
    todo = [r for r in range(m) if keys[r] not in ctx.polished]
    if todo:
        t = torch.tensor(todo)
        n1, n2, nc = v1[t].clone(), v2[t].clone(), conf[t].clone()
        written = torch.zeros(n2.shape, dtype=torch.bool)
        moved = _polish(ctx, batch, prep, n1, n2, nc, written)
        for u, r in enumerate(todo):
            ctx.polished[keys[r]] = (n1[u].clone(), n2[u].clone(), nc[u].clone(), written[u].clone(), moved[u])
    moves = []
    for r in range(m):  # the moves depend on v1 and v2 only; a move overwrites its region's confidences
        p1, p2, pc, written, moved = ctx.polished[keys[r]]
        v1[r], v2[r] = p1, p2
        conf[r] = torch.where(written, pc, conf[r])
        moves.append(moved)
    return moves


def _polish(ctx: Context, batch: CRFBatch, prep, v1: torch.Tensor, v2: torch.Tensor, conf: torch.Tensor,
            written: torch.Tensor) -> list[int]:
    """:func:`polish` without the memo; marks in ``written (m, K)`` the confidences it overwrote."""
    m = len(v2)
    dz = torch.from_numpy(prep.dz).to(ctx.template.geodesics.dtype)
    many = batch.expand(m)
    best = v2.clone()
    score = [batch.score(best[r]) for r in range(m)]
    moves = [0] * m
    for n in ctx.settings.polish:
        region = _regions(dz, prep.gz, int(n))
        for c in range(int(n)):
            C = torch.nonzero(region == c)[:, 0]
            O = torch.nonzero(region != c)[:, 0]
            if len(C) < 2 or len(O) == 0:
                continue
            res, c1, c2 = _resolve_region(ctx, batch, many, v1, best, C, O)
            for r in range(m):
                s2 = batch.score(c2[r])
                if s2 > score[r]:
                    score[r], best[r] = s2, c2[r]
                    v1[r, C] = c1[r, C]
                    conf[r, C] = torch.softmax(res.beliefs[r], dim=1).gather(1, res.labels[r][:, None])[:, 0].to(conf.dtype)
                    written[r, C] = True
                    moves[r] += 1
    v2.copy_(best)
    return moves


def _regions(dz: torch.Tensor, gz: np.ndarray, n: int) -> torch.Tensor:
    """``(K,)`` region of each marker: the geodesic Voronoi cells of ``n`` farthest-point markers,
    starting from the one with the largest signature (an extremity)."""
    centres = [int(np.argmax(gz))]
    d = dz[centres[0]].clone()
    for _ in range(n - 1):
        centres.append(int(d.argmax()))
        d = torch.minimum(d, dz[centres[-1]])
    return dz[centres].argmin(dim=0)


def _resolve_region(ctx: Context, batch: CRFBatch, many: CRFBatch, v1, best, C, O):
    """Round 1 for the markers ``C`` given the others' vertices in ``best (m, K)``, then round 2 for
    all: ``(round-1 LBP result, candidate v1, candidate v2)``, each candidate ``(m, K)``."""
    S, G = ctx.template.samples, ctx.template.geodesics
    L, m = len(S), len(best)
    ai, bi = batch.a[0], batch.b[0]
    ac, bc = ai[C][:, O], bi[C][:, O]
    base = batch.unary(S.expand(len(C), L), markers=C)
    un = []
    for r in range(m):
        dx = G[S[:, None], best[r, O][None, :]]  # (L, |O|) sample -> fixed markers' vertices
        cond = ((ac[:, None, :] * dx[None] + bc[:, None, :]) * dx[None]).sum(-1)  # (|C|, L)
        un.append(base + cond)
    aC, bC = ai[C][:, C], bi[C][:, C]
    res = max_product_lbp(torch.stack(un), aC.expand(m, *aC.shape), bC.expand(m, *bC.shape),
                          ctx.template.sample_geodesics, **ctx.rounds.lbp)
    c1 = v1.clone()
    c1[:, O] = best[:, O]
    c1[:, C] = S[res.labels]
    c2, _, _ = ctx.rounds.round2(many, c1)
    return res, c1, c2
