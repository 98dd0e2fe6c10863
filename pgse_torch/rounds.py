"""The paper's two coarse-to-fine LBP rounds (section 2.3).

Round 1: every marker chooses among the model's L farthest-point samples, all markers sharing
one ``(L, L)`` distance matrix. Round 2: each marker chooses among the model vertices within a
radius of its round-1 vertex (at most ``max_domain`` of them, nearest first: the round-2 domain
size M), with the full model geodesics between the domains.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch

from .lbp import LBPResult, max_product_lbp
from .potentials import CRFBatch

if TYPE_CHECKING:
    from .template import Template

__all__ = ["Rounds", "Solution"]


@dataclass
class Solution:
    """Both rounds' answer for a batch of ``B`` meshes (changed in place by the handedness stage).

    Attributes:
        v1: ``(B, K) int64`` round-1 model working vertices.
        v2: ``(B, K) int64`` round-2 (final) model working vertices.
        conf: ``(B, K)`` round-1 max-marginal probability of each marker's sample.
        r1, r2: the rounds' LBP results (``r2`` None without round 2).
        domains: ``(B, K, M)`` round-2 domains, or None.
    """

    v1: torch.Tensor
    v2: torch.Tensor
    conf: torch.Tensor
    r1: LBPResult
    r2: LBPResult | None = None
    domains: torch.Tensor | None = None


@dataclass(frozen=True)
class Rounds:
    """Solves CRF batches against one template with the given LBP schedule and round-2 settings."""

    template: Template
    lbp: dict
    refine: bool = True
    radius_factor: float = 0.5
    max_domain: int = 32

    def solve(self, batch: CRFBatch, state_mask: torch.Tensor | None = None, radius_scale: float = 1.0) -> Solution:
        """Both rounds; ``state_mask (B, K, L) bool`` restricts round 1's states (held or excluded samples)."""
        B, K = batch.gz.shape
        S = self.template.samples
        L = len(S)
        unary1 = batch.unary(S.expand(B, K, L))
        r1 = max_product_lbp(unary1, batch.a, batch.b, self.template.sample_geodesics, state_mask=state_mask, **self.lbp)
        best1 = r1.labels  # (B, K)
        conf = torch.softmax(r1.beliefs, dim=2).gather(2, best1[..., None])[..., 0]
        v1 = S[best1]
        if not self.refine:
            return Solution(v1, v1.clone(), conf, r1)
        v2, r2, dom = self.round2(batch, v1, radius_scale)
        return Solution(v1, v2, conf, r1, r2, dom)

    def round2(self, batch: CRFBatch, v1: torch.Tensor, radius_scale: float = 1.0):
        """Round 2 from round-1 vertices ``v1 (B, K)``: ``(v2 (B, K), LBP result, domains)``
        (``v1`` itself, None, None without round 2)."""
        if not self.refine:
            return v1.clone(), None, None
        dom, mask = self.domains(v1, radius_scale)
        unary2 = batch.unary(dom)
        r2 = max_product_lbp(unary2, batch.a, batch.b, self.template.geodesics, domains=dom, state_mask=mask, **self.lbp)
        v2 = dom.gather(2, r2.labels[..., None])[..., 0]
        return v2, r2, dom

    def domains(self, v1: torch.Tensor, radius_scale: float = 1.0):
        """``(B, K, M)`` model vertices within the round-2 radius of each round-1 vertex, and their mask."""
        sg = self.template.sample_geodesics.clone()
        sg.fill_diagonal_(float("inf"))
        radius = radius_scale * self.radius_factor * float(sg.min(dim=1).values.mean())
        rows = self.template.geodesics[v1.reshape(-1)]  # (B*K, N_X)
        inside = rows <= radius
        counts = inside.sum(1)
        m = int(min(max(int(counts.max()), 1), self.max_domain))
        # nearest first (ties by index): sort by distance, outside vertices pushed to the end
        keyed = torch.where(inside, rows, torch.full_like(rows, float("inf")))
        order = torch.sort(keyed, dim=1, stable=True).indices[:, :m]
        mask = torch.gather(inside, 1, order)
        B, K = v1.shape
        return order.reshape(B, K, m), mask.reshape(B, K, m)
