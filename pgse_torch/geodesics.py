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

Sampling and fields in parallel (exact backend, ``workers > 1``, Linux): farthest point sampling
needs each new sample's field only where it is nearer than the current nearest-sample distance,
so :meth:`GeodesicSolver.lower_nearest` stops the propagation once those vertices are settled
(about a tenth of the work per sample at 100 samples; bit-identical, see there). The samples'
full fields are then computed by ``workers`` processes forked from this one (pygeodesic holds
the GIL, so threads would not run in parallel). Same samples, same fields, bit for bit.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import warnings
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

    def lower_nearest(self, source: int, nearest: np.ndarray) -> None:
        """``nearest = minimum(nearest, distances(source))`` in place, bit-identical, at a fraction
        of a full field's cost: only vertices nearer to ``source`` than ``nearest`` change, and
        those lie within Euclidean distance ``nearest`` of it (a geodesic is never shorter), so
        the exact propagation runs only until those vertices are settled and past the largest
        ``nearest`` among them (farther windows cannot lower a value below that; the exact
        algorithm processes its windows in order of distance, so the values it has settled are
        the full field's). The graph backend runs Dijkstra with that limit."""
        source = int(source)
        if not 0 <= source < self.n:
            raise PGSEError(f"{self.name}: geodesic source {source} out of range [0, {self.n})")
        near = np.linalg.norm(self.vertices - self.vertices[source], axis=1) < 1.001 * nearest
        targets = np.nonzero(near)[0].astype(np.int32)
        if len(targets) == 0:
            return
        bound = 1.001 * float(nearest[targets].max())
        if self.backend == "exact":
            d, _ = self._alg.geodesicDistances(np.array([source], np.int32), targets, bound)
            if d is None:
                raise PGSEError(f"{self.name}: pygeodesic failed for source vertex {source}")
        else:
            d = csgraph.dijkstra(self._graph, directed=False, indices=source, limit=bound)[targets]
        nearest[targets] = np.minimum(nearest[targets], d)

    def parallel(self, workers: int) -> bool:
        """Whether :meth:`from_sources` with ``workers`` runs in forked processes here."""
        return self.backend == "exact" and workers > 1 and _CAN_FORK

    def from_sources(self, sources, progress: bool = False, desc: str = "geodesics", workers: int = 1) -> np.ndarray:
        """``(S, N) float64`` distances from each of ``sources`` (exact backend: ``workers``
        processes forked from this one share them where :meth:`parallel`; same values)."""
        sources = np.asarray(sources, dtype=np.int64).reshape(-1)
        if self.parallel(workers) and len(sources) > 1 and not progress:
            return self._from_sources_forked(sources, min(int(workers), len(sources)))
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

    def _from_sources_forked(self, sources: np.ndarray, workers: int) -> np.ndarray:
        """:meth:`from_sources` split over this process and ``workers - 1`` forked children, each
        computing a contiguous share and sending it back through a pipe. A child that fails
        reports its error; one that dies (a signal) is an error naming the mesh."""
        shares = np.array_split(sources, workers)
        children = []
        try:
            for share in shares[1:]:
                children.append(_fork_rows(self, share))
            out = [self.from_sources(shares[0])]
            for (pid, fd), share in zip(children, shares[1:]):
                out.append(_read_rows(fd, pid, len(share), self.n, self.name))
        finally:
            for pid, fd in children:
                _reap(pid, fd)
        return np.concatenate(out, axis=0)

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


# fork is what makes the children cheap (they share the solver's mesh); elsewhere (macOS's
# system libraries are not fork-safe, Windows has no fork) the fields are computed in process
_CAN_FORK = sys.platform.startswith("linux") and hasattr(os, "fork")


def _fork_rows(solver: GeodesicSolver, sources: np.ndarray):
    """Fork a child that computes ``solver.from_sources(sources)`` and writes it to a pipe:
    a status byte (0: the rows follow; 1: an error message follows), then the payload.
    Returns ``(pid, read_fd)``."""
    r, w = os.pipe()
    with warnings.catch_warnings():  # Python >= 3.12 warns on fork in a threaded process: the
        warnings.simplefilter("ignore", DeprecationWarning)  # child runs no thread-pool code
        pid = os.fork()
    if pid == 0:  # the child: compute, write, and leave without running the parent's cleanup
        code = 0
        try:
            os.close(r)
            signal.signal(signal.SIGINT, signal.SIG_DFL)
            try:
                payload = b"\0" + np.ascontiguousarray(solver.from_sources(sources), np.float64).tobytes()
            except Exception as exc:  # noqa: BLE001 - sent to the parent, which raises it
                payload = b"\1" + str(exc).encode("utf-8", "replace")
            view = memoryview(payload)
            while view:
                view = view[os.write(w, view):]
        except BaseException:  # noqa: BLE001 - the parent reports a child that died
            code = 1
        finally:
            os._exit(code)
    os.close(w)
    return pid, r


def _read_rows(fd: int, pid: int, rows: int, n: int, name: str) -> np.ndarray:
    """The rows a child of :func:`_fork_rows` sends, or a PGSEError."""
    chunks, size = [], 0
    while True:
        b = os.read(fd, 1 << 20)
        if not b:
            break
        chunks.append(b)
        size += len(b)
    data = b"".join(chunks)
    if data[:1] == b"\1":
        raise PGSEError(data[1:].decode("utf-8", "replace"))
    if data[:1] != b"\0" or len(data) != 1 + rows * n * 8:
        _, status = os.waitpid(pid, 0)
        raise PGSEError(f"{name}: a geodesic worker process died ({_describe(status)})")
    return np.frombuffer(data, dtype=np.float64, offset=1).reshape(rows, n).copy()


def _reap(pid: int, fd: int) -> None:
    """Close the pipe and wait for the child (killed first if it is still running)."""
    try:
        os.close(fd)
    except OSError:
        pass
    try:
        done, _ = os.waitpid(pid, os.WNOHANG)
        if done == 0:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
    except ChildProcessError:
        pass


def _describe(status: int) -> str:
    if os.WIFSIGNALED(status):
        return f"signal {os.WTERMSIG(status)}"
    return f"exit status {os.waitstatus_to_exitcode(status)}"


_WORKER: GeodesicSolver | None = None


def _init_worker(vertices, faces, name):
    global _WORKER
    _WORKER = GeodesicSolver(vertices, faces, "exact", name)


def _worker_rows(block):
    return _WORKER.from_sources(block)
