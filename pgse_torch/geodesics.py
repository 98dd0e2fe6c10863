"""Geodesic distances: the only module that calls native geodesic code.

Backends:

* ``"exact"`` (default, the paper's choice of exact geodesics): the MMP exact
  algorithm of pygeodesic, one source at a time.
* ``"dijkstra"``: shortest paths along mesh edges (scipy). Much faster;
  overestimates distances because paths zig-zag along edges. Its error against
  exact, measured by ``scripts/bench_geodesics.py``, is in the README.

pygeodesic does not raise: it prints and returns ``(None, None)``, returns
``inf`` for unreachable vertices, and aborts the process on non-manifold
input. :class:`GeodesicSolver` checks the mesh first
(:func:`pgse_torch.mesh.check_manifold`) and turns the rest into
:class:`~pgse_torch.errors.PGSEError`.

Normalization (the paper's ``h``): distances are divided by the maximum
geodesic distance over the mesh. For the template (all pairs known) that is the
exact maximum. For a data mesh only the marker fields are computed; the maximum
over them is used. Farthest point sampling starts with a double sweep (the
first marker is the vertex farthest from a seeded start vertex, the second the
vertex farthest from the first), which finds the diameter on the shapes of this
field; the value can only be an underestimate, bounded below by half the diameter.
"""

from __future__ import annotations

import logging
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from .errors import MeshError, PGSEError
from .mesh import check_manifold

logger = logging.getLogger(__name__)

__all__ = ["GeodesicSolver", "BACKENDS"]

BACKENDS = ("exact", "dijkstra")


class GeodesicSolver:
    """Single-source geodesic distances on one mesh.

    Args:
        vertices: ``(N, 3) float64``.
        faces: ``(F, 3) int64``, manifold (checked).
        backend: ``"exact"`` or ``"dijkstra"``.
        name: used in error messages.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, backend: str = "exact", name: str = "<mesh>"):
        if backend not in BACKENDS:
            raise ValueError(f"geodesic backend must be one of {BACKENDS}, got {backend!r}")
        self.name = name
        self.backend = backend
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        self.n = len(self.vertices)
        check_manifold(self.vertices, self.faces, name)  # before any native call
        if backend == "exact":
            import pygeodesic.geodesic as geodesic

            if self.n >= 2**31 - 1:
                raise MeshError(name, "too many vertices for pygeodesic (int32 indices)")
            self._alg = geodesic.PyGeodesicAlgorithmExact(self.vertices, self.faces.astype(np.int32))
        else:
            e = self.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
            w = np.linalg.norm(self.vertices[e[:, 0]] - self.vertices[e[:, 1]], axis=1)
            g = sparse.coo_matrix((w, (e[:, 0], e[:, 1])), shape=(self.n, self.n)).tocsr()
            self._graph = g.maximum(g.T).tocsr()

    @property
    def edge_graph(self):
        """``(N, N)`` CSR matrix of edge lengths (the "dijkstra" backend's graph)."""
        return self._graph

    def distances(self, source: int) -> np.ndarray:
        """``(N,) float64`` geodesic distance from vertex ``source`` to every vertex."""
        source = int(source)
        if not 0 <= source < self.n:
            raise PGSEError(f"{self.name}: geodesic source {source} out of range [0, {self.n})")
        if self.backend == "exact":
            d, _ = self._alg.geodesicDistances(np.array([source], np.int32), None)
            if d is None:
                raise PGSEError(f"{self.name}: pygeodesic failed for source vertex {source}")
            d = np.asarray(d, dtype=np.float64)
        else:
            d = csgraph.dijkstra(self._graph, directed=False, indices=source)
        bad = ~np.isfinite(d)
        if bad.any():
            raise PGSEError(f"{self.name}: {int(bad.sum())} vertices unreachable from vertex {source} (disconnected surface?)")
        return d

    def from_sources(self, sources, progress: bool = False, desc: str = "geodesics") -> np.ndarray:
        """``(S, N) float64`` distances from each of ``sources``."""
        sources = np.asarray(sources, dtype=np.int64).reshape(-1)
        if self.backend == "dijkstra":
            d = csgraph.dijkstra(self._graph, directed=False, indices=sources)
            if not np.all(np.isfinite(d)):
                raise PGSEError(f"{self.name}: some vertices are unreachable (disconnected surface?)")
            return np.atleast_2d(d)
        out = np.empty((len(sources), self.n))
        it = sources
        if progress:
            from tqdm.auto import tqdm

            it = tqdm(sources, desc=desc, unit="src", leave=False)
        for i, s in enumerate(it):
            out[i] = self.distances(s)
        return out

    def all_pairs(self, progress: bool = False, workers: int | None = None) -> np.ndarray:
        """``(N, N) float64`` all-pairs distances, symmetrized (exact MMP is symmetric up to rounding).

        ``workers`` processes share the sources (default: the CPU count; 1: in process).
        """
        workers = (os.cpu_count() or 1) if workers is None else int(workers)
        if self.backend == "exact" and workers > 1 and self.n >= 500:
            d = self._all_pairs_parallel(workers, progress)
        else:
            d = self.from_sources(np.arange(self.n), progress=progress, desc="template geodesics")
        d = 0.5 * (d + d.T)
        np.fill_diagonal(d, 0.0)
        return d

    def _all_pairs_parallel(self, workers: int, progress: bool) -> np.ndarray:
        blocks = np.array_split(np.arange(self.n), max(workers * 8, 1))
        out = np.empty((self.n, self.n))
        import multiprocessing as mp

        ctx = mp.get_context("spawn")  # no fork of a process holding torch threads
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                                 initargs=(self.vertices, self.faces, self.name)) as pool:
            it = pool.map(_worker_rows, blocks)
            if progress:
                from tqdm.auto import tqdm

                it = tqdm(it, total=len(blocks), desc="template geodesics", unit="block", leave=False)
            for block, rows in zip(blocks, it):
                out[block] = rows
        return out


_WORKER: GeodesicSolver | None = None


def _init_worker(vertices, faces, name):
    global _WORKER
    _WORKER = GeodesicSolver(vertices, faces, "exact", name)


def _worker_rows(block):
    return _WORKER.from_sources(block)
