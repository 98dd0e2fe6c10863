"""The template's own left/right symmetry, found with PGSE itself.

Geodesics cannot tell a shape from its mirror image, so on a bilaterally symmetric template the
CRF has a mirrored solution next to the true one. Knowing the template's orientation-reversing
self-map ``s`` turns that mirrored solution into the true one: ``s[v]`` (``orientation="symmetry"``).
"""

from __future__ import annotations

import logging

import torch

from ..dense import solution_labels
from ..potentials import CRFBatch, UnaryTerms, pairwise_coefficients
from .context import Context
from .score import orientation_score
from .search import held_state_mask

logger = logging.getLogger(__name__)

__all__ = ["find_symmetry"]


def find_symmetry(ctx: Context, unary_terms: UnaryTerms, sigma_ratio: float, sigma_floor: float) -> torch.Tensor:
    """The template's intrinsic left/right symmetry, as a map of its working vertices.

    The template's first ``symmetry_markers`` samples are matched to the template with one
    anchor sample held at a candidate mirror partner (a sample at least
    ``symmetry_min_separation`` away whose sorted distances to all samples look most like the
    anchor's; ``symmetry_partners`` tried for each of ``symmetry_anchors`` anchors), so LBP
    returns the best near-isometry that moves the anchor there. The first solution that is
    orientation-reversing and nearly isometric gives ``s`` at the samples, extended to every
    vertex by geodesic trilateration, and is kept if it is nearly an involution.

    Returns:
        ``(N_X,) int64`` (empty if the template has no such symmetry).
    """
    s, tpl = ctx.settings, ctx.template
    G, S, L = tpl.geodesics, tpl.samples, tpl.num_samples
    k_s = min(s.symmetry_markers, L // 2)
    if k_s < s.symmetry_min_markers:
        return torch.empty(0, dtype=torch.int64)
    A = S[:k_s]
    dz = G[A][:, A].to(torch.float32)
    a, b = pairwise_coefficients(dz[None], sigma_ratio, sigma_floor)
    wx = unary_terms.descriptor
    batch = CRFBatch(a.to(G.dtype), b.to(G.dtype), tpl.signature[A][None].to(G.dtype),
                     None if wx is None else wx[A][None], unary_terms, G)
    a_np = A.numpy()
    sg = tpl.sample_geodesics
    profile = torch.sort(sg, dim=1).values  # isometry-invariant: a mirror partner has the same
    tried = 0
    for anchor in range(min(s.symmetry_anchors, k_s)):
        diff = (profile - profile[anchor]).abs().mean(1)
        diff[sg[anchor] < s.symmetry_min_separation] = float("inf")
        for partner in torch.argsort(diff)[:s.symmetry_partners].tolist():
            if not torch.isfinite(diff[partner]):
                break
            tried += 1
            v = ctx.rounds.solve(batch, state_mask=held_state_mask(k_s, L, anchor, partner)[None]).v2[0]
            score = orientation_score(tpl.vertices[a_np], tpl.normals()[a_np], tpl.vertices[v.numpy()],
                                      tpl.normals()[v.numpy()], dz.numpy())
            distortion = float((G[v][:, v] - G[A][:, A]).abs().mean())
            if score < s.symmetry_reversing and distortion < s.symmetry_max_distortion:
                sym, _ = solution_labels(G[A], G, v)
                involution = float(G[sym[sym], torch.arange(len(sym))].mean())
                logger.info("template symmetry: anchor %d -> %d, orientation %.2f, distortion %.4f, involution %.4f",
                            anchor, partner, score, distortion, involution)
                if involution < s.symmetry_max_involution:
                    return sym
    logger.info("template has no left/right symmetry (%d anchor/partner pairs tried)", tried)
    return torch.empty(0, dtype=torch.int64)
