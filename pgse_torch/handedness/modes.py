"""The template's own modes: its near-isometric self-maps, found once when it is built.

Geodesics and the WKS are intrinsic, so every solution ``v`` of the CRF has twins of nearly the
same probability: its images ``g(v)`` under the template's near-isometries ``g``. On a human
body these are the left/right mirror S, the turn T (front/back and left/right swapped: it keeps
the orientation) and, rarely taken, the front/back mirror. They are properties of the template,
not of a pair, so they are found here once (:func:`find_modes`, stored with the template) by
PGSE itself: the template's first samples matched to the template with one sample held at a
distant look-alike (a mirror partner, or an extremity of another limb), and

* every other marker free: the mirror S of a symmetric shape (the old symmetry search; only a
  clearly reversing answer is kept, the others are half-mirrored mixtures);
* every other marker made to move at least ``mode_move``: no near-identity is left, and LBP
  returns a map that moves the whole body: the turn T;
* around T, every marker kept in the annulus ``turn_annulus`` of its image under T (a body's
  thickness): T's front/back flip, which is S on a body whose mirror the first search missed.

An answer is kept if it is nearly isometric (mean change of the geodesics under
``mode_max_distortion``) and, extended to every template vertex by geodesic trilateration, an
involution (a mirror and a turn undo themselves; the mixtures LBP also returns mostly do not),
and if it is distinct from those kept before. An answer that moves the template but fails those
tests is first solved again in its own basin, every marker free (the search's constraints bend
the mode it finds), and tested again, as strictly as a symmetry. The mirror composed with the turn, the front/back
mirror, is added: a first answer can be front/back mirrored (it then lies only a body's
thickness from the truth, and its mirror image is the turn). A pair then pays one LBP solve per
mode, held near the mode's image of its answer (:func:`mode_images`), instead of the restarts
that would find the same modes again.
"""

from __future__ import annotations

import logging

import torch

from ..dense import solution_labels
from ..potentials import CRFBatch, UnaryTerms, pairwise_coefficients
from ..rounds import Solution
from .context import Context
from .score import orientation_score
from .search import held_state_mask
from .turn import flip_restart_mask

logger = logging.getLogger(__name__)

#: raised when :func:`find_modes` changes: a template stored with modes of another version gets
#: new ones (its geodesics are kept)
MODES_VERSION = 5  # 5: answers that fail the tests are settled in their own basin and tested again (strictly)

__all__ = ["MODES_VERSION", "find_modes", "mode_images", "mode_markers", "mode_stats", "mode_orientations",
           "guided_masks", "involution_error", "symmetry_of", "no_modes"]


def no_modes(num_vertices: int) -> torch.Tensor:
    """The empty ``(0, N_X) int64`` mode set."""
    return torch.empty(0, num_vertices, dtype=torch.int64)


def mode_markers(template, settings) -> torch.Tensor:
    """The template samples that stand for the template in the modes' search and their statistics."""
    return template.samples[:min(settings.mode_markers, template.num_samples // 2)]


def involution_error(geodesics: torch.Tensor, g: torch.Tensor) -> float:
    """Mean geodesic distance from ``g(g(x))`` to ``x`` over the template's vertices (0: an involution)."""
    return float(geodesics[g[g], torch.arange(len(g))].mean())


def _best_turn(found: list):
    """Of ``found`` ``(map, orientation, distortion)``, all orientation-preserving, the map that
    scores highest for its distortion: the turn."""
    return max(found, key=lambda m: m[1] - 10 * m[2])[0]


def _self_crf(ctx: Context, unary_terms: UnaryTerms, sigma_ratio: float, sigma_floor: float, k: int):
    """The template's first ``k`` samples as the markers of a data mesh that is the template itself:
    ``(markers (k,), their geodesics (k, k), the CRF batch of one)``."""
    tpl = ctx.template
    G = tpl.geodesics
    A = tpl.samples[:k]
    dz = G[A][:, A].to(torch.float32)
    a, b = pairwise_coefficients(dz[None], sigma_ratio, sigma_floor)
    wx = unary_terms.descriptor
    one = CRFBatch(a.to(G.dtype), b.to(G.dtype), tpl.signature[A][None].to(G.dtype),
                   None if wx is None else wx[A][None], unary_terms, G)
    return A, dz, one


def mode_stats(template, markers: torch.Tensor, image: torch.Tensor) -> tuple[float, float]:
    """``(orientation score, distortion)`` of the self-map taking ``markers (k,)`` to ``image (k,)``
    (template working vertices): distortion is the mean change of their geodesics."""
    G = template.geodesics
    a, v = markers.numpy(), image.numpy()
    n = template.normals()
    dz = G[markers][:, markers]
    ori = orientation_score(template.vertices[a], n[a], template.vertices[v], n[v], dz.double().numpy())
    return ori, float((G[image][:, image] - dz).abs().mean())


def find_modes(ctx: Context, unary_terms: UnaryTerms, sigma_ratio: float, sigma_floor: float) -> torch.Tensor:
    """The template's near-isometric self-maps other than the identity, ``(n, N_X) int64`` (n may be 0).

    Three LBP batches on the template against itself (module docstring); every threshold is in
    :class:`~.settings.HandednessSettings` (``mode_*``, ``turn_annulus``).
    """
    s, tpl = ctx.settings, ctx.template
    G, S, L = tpl.geodesics, tpl.samples, tpl.num_samples
    k = len(mode_markers(tpl, s))
    if k < s.mode_min_markers:
        return no_modes(tpl.num_vertices)
    A, dz, one = _self_crf(ctx, unary_terms, sigma_ratio, sigma_floor, k)
    sg = tpl.sample_geodesics
    profile = torch.sort(sg, dim=1).values  # isometry-invariant: a mirror partner has the same
    far = G[A][:, S] >= s.mode_move  # (k, L): the states that move each marker away from itself
    free, moved = [], []
    for anchor in range(min(s.mode_anchors, k)):
        diff = (profile - profile[anchor]).abs().mean(1)
        diff[sg[anchor] < s.mode_min_separation] = float("inf")
        for partner in torch.argsort(diff)[:s.mode_partners].tolist():
            if not torch.isfinite(diff[partner]):
                break
            held = held_state_mask(k, L, anchor, partner)
            free.append(held)
            mk = far.clone()
            mk[anchor] = True
            moved.append(held & mk)
    found: list[tuple[torch.Tensor, float, float]] = []  # (map, orientation, distortion)
    if free:  # the free search gives only a mirror (LBP's other answers there are half-mirrored mixtures)
        _collect(ctx, one, A, free + moved, found,
                 [lambda ori: ori < s.symmetry_reversing] * len(free) + [lambda ori: True] * len(moved))
    preserving = [m for m in found if m[1] >= s.mirrored]
    if preserving:  # around the turn: its front/back flip
        T = _best_turn(preserving)
        d = G[T[A]][:, S]
        flips = [flip_restart_mask(d, anchor, int(d[anchor].argmin()), *s.turn_annulus)
                 for anchor in range(min(s.mode_flip_anchors, k))]
        _collect(ctx, one, A, flips, found, [lambda ori: ori < s.mode_reversing] * len(flips))
    _compose(tpl, A, found, s)
    for g, ori, dist in found:
        logger.info("template mode: orientation %.2f, distortion %.4f, displacement %.3f", ori, dist,
                    float(G[g[A], A].mean()))
    if not found:
        logger.info("template has no near-isometric self-map (%d searches)", 2 * len(free))
        return no_modes(tpl.num_vertices)
    return torch.stack([g for g, _, _ in found])


def _collect(ctx: Context, one: CRFBatch, A: torch.Tensor, masks: list, found: list, accept: list) -> None:
    """Solve the template against itself under each of ``masks`` (one LBP batch) and add to ``found``
    the distinct answers whose orientation score passes their ``accept`` test that are nearly
    isometric and involutions (a body's mirror and turn undo themselves), extended to every vertex.

    An answer that moves the template (beyond ``same_basin``) but fails those tests is solved again
    in its own basin, every marker free within ``mode_basin`` of its round-1 image (one more LBP
    batch), and tested again: the search's constraints (a marker held at its partner, every marker
    made to move) bend the mode they find, most where a marker sits on the symmetry plane and cannot
    stay there; settled, a cat's mirror passes (involution error 0.064 -> 0.036 at 3,000 vertices).
    A settled answer must also be as isometric as a symmetry (``symmetry_max_distortion``): with
    ``mode_max_distortion`` alone, the asymmetric synthetic hand gains two orientation-reversing
    answers at distortion 0.036-0.038 (the cat's mirror settles at 0.021;
    ``scripts/probe_settled_modes.py --hand``)."""
    s, tpl = ctx.settings, ctx.template
    G = tpl.geodesics
    sol = ctx.rounds.solve(one.expand(len(masks)), state_mask=torch.stack(masks))
    kept = [_as_mode(ctx, A, sol.v2[j], accept[j]) for j in range(len(masks))]
    unsettled = [j for j in range(len(masks)) if kept[j] is None and float(G[sol.v2[j], A].mean()) >= s.same_basin]
    if unsettled:
        rows = torch.tensor(unsettled)
        again = ctx.rounds.solve(one.expand(len(unsettled)), state_mask=guided_masks(tpl, sol.v1[rows], s.mode_basin))
        for r, j in enumerate(unsettled):
            kept[j] = _as_mode(ctx, A, again.v2[r], accept[j], s.symmetry_max_distortion)
    for mode in kept:
        if mode is not None and all(float(G[mode[0], h].mean()) > s.same_basin for h, _, _ in found):
            found.append(mode)


def _as_mode(ctx: Context, A: torch.Tensor, v: torch.Tensor, accept, max_distortion: float | None = None) -> tuple | None:
    """``(map, orientation, distortion)`` of the self-map taking ``A`` to ``v`` if it moves the template,
    passes ``accept``, is nearly isometric (distortion under ``max_distortion``, by default
    ``mode_max_distortion``) and, extended to every vertex, an involution; else None."""
    s, tpl = ctx.settings, ctx.template
    G = tpl.geodesics
    ori, dist = mode_stats(tpl, A, v)
    if dist >= (s.mode_max_distortion if max_distortion is None else max_distortion) or float(G[v, A].mean()) < s.same_basin or not accept(ori):
        return None
    g, _ = solution_labels(G[A], G, v)
    if involution_error(G, g) >= s.symmetry_max_involution:
        return None
    return g, ori, dist


def _compose(tpl, A: torch.Tensor, found: list, s) -> None:
    """Add the front/back mirror, the mirror composed with the turn, to ``found`` if it is new and
    nearly isometric: with it, an answer in any of a body's four modes has the truth among its
    images (a front/back-mirrored answer lies only about a body's thickness from the truth)."""
    G = tpl.geodesics
    rev = [m for m in found if m[1] < s.mirrored]
    pre = [m for m in found if m[1] >= s.mirrored]
    if not rev or not pre:
        return
    S = min(rev, key=lambda m: m[1] + 10 * m[2])[0]
    T = _best_turn(pre)
    F = S[T]
    ori, dist = mode_stats(tpl, A, F[A])
    if (dist < s.mode_max_distortion and ori < s.mirrored and float(G[F[A], A].mean()) >= s.same_basin
            and all(float(G[F, h].mean()) > s.same_basin for h, _, _ in found)):
        found.append((F, ori, dist))


def mode_orientations(template, modes: torch.Tensor, settings) -> list[tuple[float, float]]:
    """Each mode's ``(orientation score, displacement)`` on the template: under ``mirrored`` it swaps
    left and right; the displacement is how far it moves the template's samples on average (a
    mirror moves a limb to its partner, a front/back mirror only across the body)."""
    A = mode_markers(template, settings)
    return [(mode_stats(template, A, g[A])[0], float(template.geodesics[g[A], A].mean())) for g in modes]


def guided_masks(template, images: torch.Tensor, radius: float) -> torch.Tensor:
    """``(..., K, L) bool`` round-1 states within ``radius`` of each marker's image vertex
    (``images (..., K)``); a marker with no sample that near keeps its nearest one."""
    d = template.geodesics[images][..., template.samples]  # (..., K, L)
    mask = d <= radius
    nearest = d.argmin(dim=-1, keepdim=True)
    return mask.scatter(-1, nearest, True)


def mode_images(ctx: Context, sol: Solution, batch, modes: torch.Tensor) -> Solution:
    """Each mesh's solution carried by each mode and solved again in that mode's basin: both
    rounds with every marker's round-1 states within ``mode_basin`` of its image (the mode is
    nearly, not exactly, isometric, and LBP settles the image). One LBP batch for all meshes and
    modes; the answer's rows are mesh-major, ``B * n`` of them."""
    B, K = sol.v1.shape
    n = len(modes)
    images = modes[:, sol.v1].permute(1, 0, 2).reshape(B * n, K)  # (B*n, K)
    many = batch.take(torch.arange(B).repeat_interleave(n))
    return ctx.rounds.solve(many, state_mask=guided_masks(ctx.template, images, ctx.settings.mode_basin))


def symmetry_of(template, modes: torch.Tensor, settings) -> torch.Tensor:
    """The template's left/right symmetry among its ``modes``: the first orientation-reversing,
    nearly isometric involution (``symmetry_*`` settings), ``(N_X,) int64``, or empty."""
    A = mode_markers(template, settings)
    for g in modes:
        ori, dist = mode_stats(template, A, g[A])
        if (ori < settings.symmetry_reversing and dist < settings.symmetry_max_distortion
                and involution_error(template.geodesics, g) < settings.symmetry_max_involution):
            return g.clone()
    return torch.empty(0, dtype=torch.int64)
