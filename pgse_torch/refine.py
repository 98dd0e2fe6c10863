"""Stage 5: spectral refinement of the dense labels (ZoomOut; Melzi et al., SIGGRAPH Asia 2019).

The rounds put each marker on one of the model's L samples and then on a working vertex near it,
and the dense labels trilaterate every data vertex from those K markers: the map is in the right
basin but coarse (a marker is off by a fraction of the sample spacing, and its error spreads to
the vertices around it). ZoomOut sharpens such a map without leaving its basin: the point map
``T`` (data vertex -> model vertex) gives a functional map ``C = Phi_Z^T M_Z Phi_X[T]`` in the
first ``k`` Laplace-Beltrami eigenfunctions of both meshes, and ``C`` a new point map, each data
vertex going to the model vertex whose spectral embedding ``Phi_X[x] C^T`` is nearest to its own
``Phi_Z[z]``; ``k`` grows from ``start`` to ``stop`` by ``step``. Starting at ``start = 20``
keeps the PGSE map's large-scale layout (its handedness included): a smaller start re-decides the
coarse layout from the spectrum and flipped a limb on one SCAPE pair in the probe
(``scripts/probe_refine.py``). The eigenpairs are the WKS descriptor's (computed once per mesh).

:func:`refine_dense` adds the one guard the stage needs: a refined map whose orientation score
(at the markers) falls under the mirrored line while the PGSE answer's did not is not taken.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch

from .descriptors import Spectrum
from .handedness.score import solution_orientation
from .nearest import nearest_distances, nearest_in_groups
from .result import MIRRORED_FLAG

__all__ = ["zoomout", "zoomout_many", "zoomout_progress", "zoomout_on_subsets",
           "embedding_distances", "map_residual", "spectral_residual", "refine_dense", "Refined"]


def zoomout(data: Spectrum, model: Spectrum, labels: torch.Tensor, start: int, stop: int, step: int,
            chunk: int = 256) -> torch.Tensor:
    """ZoomOut from the point map ``labels (N_Z,) int64`` (data working vertex -> model working vertex).

    Returns the refined ``(N_Z,) int64`` map after the last size ``k <= stop``.
    """
    return zoomout_many(data, model, [labels], start, stop, step, chunk)[0]


def zoomout_many(data: Spectrum, model: Spectrum, labels: list, start: int, stop: int, step: int,
                 chunk: int = 256, stop_early: Callable[[int, int, torch.Tensor], bool] | None = None) -> list[torch.Tensor]:
    """:func:`zoomout` of several point maps of one pair (``labels``: a list of ``(N_Z,) int64``), in
    one pass: each step's nearest-neighbour search of all maps is one distance computation per
    chunk of data vertices (the same bits as one map at a time: each distance is the same dot
    product), its argmin found by :func:`~pgse_torch.nearest.nearest_in_groups` (torch.cdist's
    argmin, bit for bit, without the roots and the second pass over memory).

    ``stop_early(k, j, map)``: asked after each step (``k`` the size just used) of each map still
    refined (``j`` its index in ``labels``); where it says True, that map is refined no further
    and returned as it stands. Use :func:`zoomout_progress` to know where each map stopped (and
    :func:`zoomout` from the next size on finishes it: ZoomOut's step depends on the map alone, so
    the result is the same as never stopping)."""
    return [T for T, _ in zoomout_progress(data, model, labels, start, stop, step, chunk, stop_early)]


def zoomout_progress(data: Spectrum, model: Spectrum, labels: list, start: int, stop: int, step: int,
                     chunk: int = 256, stop_early: Callable[[int, int, torch.Tensor], bool] | None = None) -> list[tuple]:
    """:func:`zoomout_many`, each map with the size it was refined to: ``[(map, k), ...]`` (``k``
    the schedule's last size where it ran to the end; ``start - step`` where it never ran)."""
    phi_z = torch.from_numpy(data.vectors)
    mass_z = torch.from_numpy(data.mass)
    phi_x = torch.from_numpy(model.vectors)
    maps = list(labels)
    reached = [start - step] * len(maps)
    active = list(range(len(maps)))
    for k in range(start, stop + 1, step):
        if not active:
            break
        pz, px = phi_z[:, :k], phi_x[:, :k]
        emb = torch.cat([_carried(pz, mass_z, px, maps[j]) for j in active])
        best = nearest_in_groups(pz.to(torch.float32), emb, len(active), chunk)
        for col, j in enumerate(active):
            maps[j], reached[j] = best[:, col].contiguous(), k
        if stop_early is not None:
            active = [j for j in active if not stop_early(k, j, maps[j])]
    return list(zip(maps, reached))


def zoomout_on_subsets(data: Spectrum, model: Spectrum, labels: list, data_subset: np.ndarray,
                       model_subset: np.ndarray, start: int, stop: int, step: int,
                       chunk: int = 256) -> tuple[list[torch.Tensor], list[float]]:
    """:func:`zoomout_many` restricted to subsets of both meshes' vertices: a cheap judgment of
    several candidate maps, not a refinement.

    ``data_subset (S_Z,)`` and ``model_subset (S_X,)``: sorted vertex ids (int64 arrays);
    ``labels``: point maps ``(S_Z,) int64`` from the data subset to model vertices (any). The first
    functional map is theirs, with the subset's lumped masses rescaled to the whole area; every step
    sends each data subset vertex to the nearest carried model subset vertex. Returns each map on
    the data subset (model vertex ids, in ``model_subset``) after the last size ``k <= stop``, and
    its residual there (:func:`map_residual`'s measure over the subsets). About ``(S_Z S_X) /
    (N_Z N_X)`` of the full ZoomOut's cost."""
    sz, sx = np.asarray(data_subset), np.asarray(model_subset)
    phi_z = torch.from_numpy(data.vectors[sz])
    mass = torch.from_numpy(data.mass[sz]) * float(data.mass.sum() / data.mass[sz].sum())
    ids_x = torch.from_numpy(sx)
    phi_x_all = torch.from_numpy(model.vectors)
    phi_x = phi_x_all[ids_x]
    maps = list(labels)
    k = start
    for k in range(start, stop + 1, step):
        pz = phi_z[:, :k]
        emb = torch.cat([_carried(pz, mass, phi_x[:, :k], T, phi_x_all[:, :k]) for T in maps])
        best = nearest_in_groups(pz.to(torch.float32), emb, len(maps), chunk)
        maps = [ids_x[best[:, j]] for j in range(len(maps))]
    pz = phi_z[:, :k]
    residual = [float(nearest_distances(pz.to(torch.float32), _carried(pz, mass, phi_x[:, :k], T, phi_x_all[:, :k]),
                                        chunk).mean()) / k ** 0.5 for T in maps]
    return maps, residual


def _carried(pz: torch.Tensor, mass_z: torch.Tensor, px: torch.Tensor, labels: torch.Tensor,
             px_labelled: torch.Tensor | None = None) -> torch.Tensor:
    """``(N_X, k) float32``: each model vertex's delta carried to Z by the functional map of
    ``labels`` in the first ``k`` eigenfunctions (``pz (N_Z, k)``, ``px (N_X, k)``):
    ``Phi_X C^T`` with ``C = Phi_Z^T M_Z Phi_X[T]`` (functions on X -> functions on Z).
    ``px_labelled``: the rows ``labels`` index where they are not ``px``'s (on subsets: ``px`` the
    model subset's, ``px_labelled`` every model vertex's)."""
    rows = px if px_labelled is None else px_labelled
    return (px @ (pz.T @ (mass_z[:, None] * rows[labels])).T).to(torch.float32)


def embedding_distances(data: Spectrum, model: Spectrum, labels: torch.Tensor, k: int, chunk: int = 256) -> torch.Tensor:
    """``(N_Z,)``: each data vertex's distance from its spectral embedding ``Phi_Z[z]`` to the nearest
    model vertex carried by the functional map of ``labels`` at ``k`` eigenfunctions (see
    :func:`map_residual`, their mean over ``sqrt(k)``)."""
    phi_z = torch.from_numpy(data.vectors[:, :k])
    emb = _carried(phi_z, torch.from_numpy(data.mass), torch.from_numpy(model.vectors[:, :k]), labels)
    return nearest_distances(phi_z.to(torch.float32), emb, chunk)


def map_residual(data: Spectrum, model: Spectrum, labels: torch.Tensor, k: int, chunk: int = 256,
                 trim: float = 0.0, median: bool = False) -> float:
    """How far the point map ``labels`` (data working vertex -> model working vertex) is from an
    isometry at the scale of ``k`` eigenfunctions: its functional map ``C`` there, then the mean
    distance from each data vertex's spectral embedding ``Phi_Z[z]`` to the nearest carried model
    vertex ``Phi_X[x] C^T``, over ``sqrt(k)`` (ZoomOut's own residual at its fixed point). A near
    isometry (the truth, and on a symmetric shape its mirror) leaves a small residual; a map far
    from one at that scale (a body turned front to back: toes onto heels) a larger one. Compared
    between candidate maps of one pair, never against a fixed level.

    ``trim`` (0: the plain mean): the mean over the ``1 - trim`` share of data vertices nearest to
    their carried model vertex, so that the rims of a scan's holes, where every map is far from an
    isometry, do not drown the difference between candidates. ``median``: the median instead of
    the mean (robust to up to half the vertices far off, with no share to choose)."""
    d = embedding_distances(data, model, labels, k, chunk)
    if median:
        return float(torch.median(d)) / k ** 0.5
    if trim > 0:
        d = torch.sort(d).values[:max(1, int((1 - trim) * len(d)))]
    return float(d.mean()) / k ** 0.5


def spectral_residual(data: Spectrum, model: Spectrum, labels: torch.Tensor, k: int) -> float:
    """:func:`map_residual` at ``k`` of the map ZoomOut makes of ``labels`` up to ``k`` (start 20,
    step 4, as the refinement; at ``k <= 20`` the map itself)."""
    start = min(20, k)
    return map_residual(data, model, zoomout(data, model, labels, start, k, 4) if k > start else labels, k)


@dataclass
class Refined:
    """The refinement of one dense map.

    Attributes:
        labels: ``(N_Z,) int64`` model working vertex per data working vertex (the refined map, or
            the input where the guard kept it).
        taken: whether the refined map was taken.
        orientation: the refined map's orientation score at the markers.
    """

    labels: torch.Tensor
    taken: bool
    orientation: float


def refine_dense(prep, template, labels: torch.Tensor | None, schedule: tuple, orientation: float,
                 refined: torch.Tensor | None = None) -> Refined:
    """ZoomOut (``schedule = (start, stop, step)``) from the dense map ``labels`` of data mesh ``prep``
    (a :class:`~pgse_torch.markers.DataPrep` with its spectrum) onto ``template``; the PGSE answer's
    orientation score ``orientation`` decides the guard (see the module docstring). ``refined``:
    that ZoomOut's result where it was already made (the handedness decision's), not made again;
    ``labels`` may then be None (the result's ``labels`` is None where the guard refuses it)."""
    start, stop, step = schedule
    if refined is None:
        refined = zoomout(prep.spectrum, template.spectrum(), labels, start, stop, step)
    score = solution_orientation(prep, template, refined[torch.from_numpy(prep.markers)])
    mirrored = not score >= MIRRORED_FLAG
    if mirrored and orientation >= MIRRORED_FLAG:
        return Refined(labels, False, score)
    return Refined(refined, True, score)
