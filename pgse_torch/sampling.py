"""Geodesic farthest point sampling (the paper's sampling, after Eldar et al.), seeded."""

from __future__ import annotations

from typing import Callable

import numpy as np

from .errors import ShapeError

__all__ = ["farthest_point_sampling", "farthest_point_samples", "farthest_point_sampling_naive"]


def farthest_point_sampling(distance_fn: Callable[[int], np.ndarray], num_vertices: int, k: int, seed: int | None = 0):
    """Pick ``k`` vertices, each the farthest (geodesically) from those already picked.

    Starts with a double sweep: a start vertex drawn from ``seed`` (vertex 0 when
    ``seed`` is None), then the first sample is the vertex farthest from it; so
    the first two samples approximate a diameter. Ties go to the lowest index.

    Args:
        distance_fn: ``i -> (N,) float64`` distances from vertex ``i``.
        num_vertices: ``N``.
        k: number of samples, ``1 <= k <= N``.
        seed: start vertex seed.

    Returns:
        ``samples (k,) int64``, ``fields (k, N) float64`` (row i: distances from
        samples[i]), ``start_field (N,) float64`` (distances from the start vertex).
    """
    if not 1 <= k <= num_vertices:
        raise ShapeError(f"cannot sample {k} points from a mesh of {num_vertices} vertices")
    start = 0 if seed is None else int(np.random.default_rng(seed).integers(num_vertices))
    start_field = distance_fn(start)
    samples = np.empty(k, np.int64)
    fields = np.empty((k, num_vertices))
    samples[0] = int(np.argmax(start_field))
    fields[0] = distance_fn(samples[0])
    nearest = fields[0].copy()
    for i in range(1, k):
        samples[i] = int(np.argmax(nearest))
        fields[i] = distance_fn(samples[i])
        np.minimum(nearest, fields[i], out=nearest)
    return samples, fields, start_field


def farthest_point_samples(distance_fn: Callable[[int], np.ndarray], lower_fn: Callable[[int, np.ndarray], None],
                           num_vertices: int, k: int, seed: int | None = 0, chosen: Callable | None = None):
    """The samples of :func:`farthest_point_sampling` (the same ones, in the same order) without
    the later samples' full fields: ``lower_fn(i, nearest)`` lowers the nearest-sample distances
    ``nearest`` in place to the distances from vertex ``i`` where those are smaller
    (:meth:`~pgse_torch.geodesics.GeodesicSolver.lower_nearest`, a fraction of a full field).
    ``chosen(i, vertex)`` is called as each sample is chosen (its full field can start then).

    Returns ``samples (k,) int64``, ``first_field (N,)`` (distances from ``samples[0]``),
    ``start_field (N,)``.
    """
    if not 1 <= k <= num_vertices:
        raise ShapeError(f"cannot sample {k} points from a mesh of {num_vertices} vertices")
    start = 0 if seed is None else int(np.random.default_rng(seed).integers(num_vertices))
    start_field = distance_fn(start)
    samples = np.empty(k, np.int64)
    samples[0] = int(np.argmax(start_field))
    if chosen:
        chosen(0, int(samples[0]))
    first_field = distance_fn(samples[0])
    nearest = first_field.copy()
    for i in range(1, k):
        samples[i] = int(np.argmax(nearest))
        if chosen:
            chosen(i, int(samples[i]))
        lower_fn(samples[i], nearest)
    return samples, first_field, start_field


def farthest_point_sampling_naive(dist: np.ndarray, k: int, first: int) -> np.ndarray:
    """Reference FPS on a full distance matrix ``(N, N)``, starting at ``first`` (for tests)."""
    chosen = [int(first)]
    while len(chosen) < k:
        best, best_d = -1, -1.0
        for j in range(dist.shape[0]):
            d = min(dist[c, j] for c in chosen)
            if d > best_d:
                best, best_d = j, d
        chosen.append(best)
    return np.asarray(chosen, np.int64)
