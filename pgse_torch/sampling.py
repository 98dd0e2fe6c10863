"""Geodesic farthest point sampling (the paper's sampling, after Eldar et al.), seeded."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Callable

import numpy as np

from .errors import ShapeError

__all__ = ["farthest_point_sampling", "farthest_point_sampling_threads", "farthest_point_samples",
           "farthest_point_sampling_naive", "farthest", "DATA_TIE"]

# Data meshes: a vertex within this fraction of the farthest distance ties with it, and ties go to
# the lowest index. Two exact solvers (the native one, pygeodesic's) agree to ~1e-15 of the
# distances, so their rounding decides no sample; it would on exactly symmetric meshes (TOSCA's
# are), where mirror vertices are equally far.
DATA_TIE = 1e-9


def farthest(d: np.ndarray, tie: float = 0.0) -> int:
    """The index of the largest value of ``d``: the first one (``tie = 0``), or the lowest index
    among those within ``tie`` of the largest, relatively."""
    if tie <= 0:
        return int(np.argmax(d))
    return int(np.flatnonzero(d >= d.max() * (1.0 - tie))[0])


def _start_vertex(num_vertices: int, k: int, seed: int | None) -> int:
    """The sampling's seeded start vertex (vertex 0 for ``seed=None``), once ``k`` is checked."""
    if not 1 <= k <= num_vertices:
        raise ShapeError(f"cannot sample {k} points from a mesh of {num_vertices} vertices")
    return 0 if seed is None else int(np.random.default_rng(seed).integers(num_vertices))


def farthest_point_sampling(distance_fn: Callable[[int], np.ndarray], num_vertices: int, k: int, seed: int | None = 0,
                            tie: float = 0.0):
    """Pick ``k`` vertices, each the farthest (geodesically) from those already picked.

    Starts with a double sweep: a start vertex drawn from ``seed`` (vertex 0 when
    ``seed`` is None), then the first sample is the vertex farthest from it; so
    the first two samples approximate a diameter. Ties go to the lowest index (values within
    ``tie`` of the largest, relatively, tie: :func:`farthest`).

    Args:
        distance_fn: ``i -> (N,) float64`` distances from vertex ``i``.
        num_vertices: ``N``.
        k: number of samples, ``1 <= k <= N``.
        seed: start vertex seed.
        tie: see :func:`farthest` (the data's sampling: :data:`DATA_TIE`).

    Returns:
        ``samples (k,) int64``, ``fields (k, N) float64`` (row i: distances from
        samples[i]), ``start_field (N,) float64`` (distances from the start vertex).
    """
    start = _start_vertex(num_vertices, k, seed)
    start_field = distance_fn(start)
    samples = np.empty(k, np.int64)
    fields = np.empty((k, num_vertices))
    samples[0] = farthest(start_field, tie)
    fields[0] = distance_fn(samples[0])
    nearest = fields[0].copy()
    for i in range(1, k):
        samples[i] = farthest(nearest, tie)
        fields[i] = distance_fn(samples[i])
        np.minimum(nearest, fields[i], out=nearest)
    return samples, fields, start_field


def farthest_point_sampling_threads(distance_fn: Callable[[int], np.ndarray], positions: np.ndarray, k: int,
                                    seed: int | None = 0, tie: float = 0.0, threads: int = 2):
    """:func:`farthest_point_sampling` on ``threads`` threads, the same samples and fields bit for
    bit, for a ``distance_fn`` that releases the GIL (the native exact solver).

    Each sample needs the previous one's field, so the next sample's field is started on a guess:
    while sample i's field is computed, the farthest vertex among those that sample i cannot take
    (nearer to the samples so far than to sample i's position in a straight line, which no
    geodesic beats; a 0.1% margin for rounding) is most often the next sample, and its field is
    computed on another thread (about 9 of 10 guesses are right on TOSCA and SCAPE meshes). A
    wrong guess costs a thread that long, nothing else: every sample is chosen from the full
    fields as in the serial sampling. ``positions``: ``(N, 3)`` the vertices (N the vertex count).
    """
    n = len(positions)
    start = _start_vertex(n, k, seed)
    samples = np.empty(k, np.int64)
    fields = np.empty((k, n))
    futures: dict = {}
    with ThreadPoolExecutor(max(1, threads)) as pool:

        def field(vertex: int):
            if vertex not in futures:
                futures[vertex] = pool.submit(distance_fn, vertex)
            return futures[vertex]

        start_field = distance_fn(start)
        samples[0] = farthest(start_field, tie)
        nearest = None
        for i in range(k):
            v = int(samples[i])
            job = field(v)
            if nearest is not None and i + 1 < k:  # the guess at sample i + 1, started now
                free = np.linalg.norm(positions - positions[v], axis=1) > 1.001 * nearest
                field(farthest(np.where(free, nearest, -np.inf), tie))
            fields[i] = job.result()
            nearest = fields[i].copy() if nearest is None else np.minimum(nearest, fields[i])
            if i + 1 < k:
                samples[i + 1] = farthest(nearest, tie)
            for u in [u for u in futures if u != samples[min(i + 1, k - 1)]]:  # wrong guesses: dropped
                futures.pop(u).cancel()
    return samples, fields, start_field


def farthest_point_samples(distance_fn: Callable[[int], np.ndarray], lower_fn: Callable[[int, np.ndarray], None],
                           num_vertices: int, k: int, seed: int | None = 0, chosen: Callable | None = None,
                           tie: float = 0.0):
    """The samples of :func:`farthest_point_sampling` (the same ones, in the same order) without
    the later samples' full fields: ``lower_fn(i, nearest)`` lowers the nearest-sample distances
    ``nearest`` in place to the distances from vertex ``i`` where those are smaller
    (:meth:`~pgse_torch.geodesics.GeodesicSolver.lower_nearest`, a fraction of a full field).
    ``chosen(i, vertex)`` is called as each sample is chosen (its full field can start then).

    Returns ``samples (k,) int64``, ``first_field (N,)`` (distances from ``samples[0]``),
    ``start_field (N,)``.
    """
    start = _start_vertex(num_vertices, k, seed)
    start_field = distance_fn(start)
    samples = np.empty(k, np.int64)
    samples[0] = farthest(start_field, tie)
    if chosen:
        chosen(0, int(samples[0]))
    first_field = distance_fn(samples[0])
    nearest = first_field.copy()
    for i in range(1, k):
        samples[i] = farthest(nearest, tie)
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
