"""Geodesic distances: the only module that calls native geodesic code.

Backends:

* ``"exact"`` (default, the paper's choice of exact geodesics), one source at a time: full fields
  by the native triangle-oriented propagation of :mod:`pgse_torch.exact` where it is built (about
  three times faster than pygeodesic, the same distances to ~1e-15 of the mesh's size), else by
  pygeodesic's MMP; pygeodesic's MMP also computes the templates' all-pairs distances.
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

Sampling and fields (:meth:`GeodesicSolver.farthest_point_fields`): with the native solver, the
sampling reads each sample's full field, which the markers need anyway. Without it, farthest point
sampling needs each new sample's field only where it is nearer than the current nearest-sample
distance, so :meth:`GeodesicSolver.lower_nearest` stops pygeodesic's propagation once those
vertices are settled (about a tenth of the work per sample at 100 samples; bit-identical, see
there), and with ``workers > 1`` (Linux) each sample's full field is computed by a child process
forked from this one as soon as the sample is chosen (pygeodesic holds the GIL, so threads would
not run in parallel), this process joining in from the last sample back once sampling is done.
Same samples, same fields, bit for bit, on one process or two.
"""

from __future__ import annotations

import logging
import mmap
import os
import signal
import struct
import sys
import warnings
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from . import exact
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
        native: exact backend: full fields by the native solver (:mod:`pgse_torch.exact`; None:
            where it is built, else pygeodesic; False: pygeodesic; True: native or an error).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, backend: str = "exact", name: str = "<mesh>",
                 native: bool | None = None):
        if backend not in BACKENDS:
            raise ValueError(f"geodesic backend must be one of {BACKENDS}, got {backend!r}")
        self.name = name
        self.backend = backend
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        self.n = len(self.vertices)
        check_manifold(self.vertices, self.faces, name)  # before any native call
        self._mmp = None
        self._native = None
        if backend == "exact":
            if self.n >= 2**31 - 1:
                raise MeshError(name, "too many vertices for pygeodesic (int32 indices)")
            if native is not False and exact.AVAILABLE:
                self._native = exact.ExactGeodesics(self.vertices, self.faces)
            elif native:
                raise RuntimeError("the native geodesic extension is not built")
        else:
            e = self.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
            w = np.linalg.norm(self.vertices[e[:, 0]] - self.vertices[e[:, 1]], axis=1)
            g = sparse.coo_matrix((w, (e[:, 0], e[:, 1])), shape=(self.n, self.n)).tocsr()
            self._graph = g.maximum(g.T).tocsr()

    @property
    def mmp(self):
        """pygeodesic's exact algorithm on this mesh (made on first use): the full fields and the
        bounded runs of :meth:`lower_nearest` where the native solver is not built."""
        if self._mmp is None:
            import pygeodesic.geodesic as geodesic

            self._mmp = geodesic.PyGeodesicAlgorithmExact(self.vertices, self.faces.astype(np.int32))
        return self._mmp

    @property
    def edge_graph(self):
        """``(N, N)`` CSR matrix of edge lengths (the "dijkstra" backend's graph)."""
        return self._graph

    def distances(self, source: int) -> np.ndarray:
        """``(N,) float64`` geodesic distance from vertex ``source`` to every vertex."""
        return self._field(source, native=self._native is not None)

    def _field(self, source: int, native: bool) -> np.ndarray:
        """The field of ``source``: the native solver's (``native``), else pygeodesic's (exact
        backend) or Dijkstra's; a source out of range or an unreachable vertex is an error."""
        source = int(source)
        if not 0 <= source < self.n:
            raise PGSEError(f"{self.name}: geodesic source {source} out of range [0, {self.n})")
        if native:
            d = self._native.distances(source)
        elif self.backend == "exact":
            d, _ = self.mmp.geodesicDistances(np.array([source], np.int32), None)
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
        """``nearest = minimum(nearest, d)`` in place for pygeodesic's field ``d`` of ``source``
        (the exact backend's fields where the native solver is not built; Dijkstra's for the graph
        backend), bit-identical, at a fraction of a full field's cost: only vertices nearer to
        ``source`` than ``nearest`` change, and those lie within Euclidean distance ``nearest`` of
        it (a geodesic is never shorter), so the exact propagation runs only until those vertices
        are settled and past the largest ``nearest`` among them (farther windows cannot lower a
        value below that; the exact algorithm processes its windows in order of distance, so the
        values it has settled are the full field's). The graph backend runs Dijkstra with that
        limit."""
        source = int(source)
        if not 0 <= source < self.n:
            raise PGSEError(f"{self.name}: geodesic source {source} out of range [0, {self.n})")
        near = np.linalg.norm(self.vertices - self.vertices[source], axis=1) < 1.001 * nearest
        targets = np.nonzero(near)[0].astype(np.int32)
        if len(targets) == 0:
            return
        bound = 1.001 * float(nearest[targets].max())
        if self.backend == "exact":
            d, _ = self.mmp.geodesicDistances(np.array([source], np.int32), targets, bound)
            if d is None:
                raise PGSEError(f"{self.name}: pygeodesic failed for source vertex {source}")
        else:
            d = csgraph.dijkstra(self._graph, directed=False, indices=source, limit=bound)[targets]
        nearest[targets] = np.minimum(nearest[targets], d)

    def parallel(self, workers: int) -> bool:
        """Whether :meth:`from_sources` with ``workers`` runs in that many processes here (this one
        and forked children), and :meth:`farthest_point_fields` in two (without the native solver)."""
        return self.backend == "exact" and workers > 1 and _CAN_FORK

    def from_sources(self, sources, progress: bool = False, desc: str = "geodesics", workers: int = 1) -> np.ndarray:
        """``(S, N) float64`` distances from each of ``sources`` (exact backend, ``workers`` > 1:
        shared with a forked child where :meth:`parallel`; the same values)."""
        sources = np.asarray(sources, dtype=np.int64).reshape(-1)
        if self.parallel(workers) and len(sources) > 1:
            return self._from_sources_forked(sources, min(int(workers), len(sources)), progress, desc)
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

    def _from_sources_forked(self, sources: np.ndarray, workers: int, progress: bool = False,
                             desc: str = "geodesics") -> np.ndarray:
        """:meth:`from_sources` in ``workers`` contiguous shares: this process computes the first,
        forked children the others, into an anonymous shared mapping (no copies, no pickling, no
        interpreter to start). A child that fails or dies leaves its share to this process, which
        then computes it (and raises the error, if it is the mesh's)."""
        k, n = len(sources), self.n
        shared = mmap.mmap(-1, k * n * 8)
        out = np.frombuffer(shared, dtype=np.float64).reshape(k, n)
        shares = np.array_split(np.arange(k), workers)
        children = []
        try:
            for share in shares[1:]:
                try:
                    with warnings.catch_warnings():  # Python >= 3.12 warns on fork in a threaded process:
                        warnings.simplefilter("ignore", DeprecationWarning)  # the child runs no thread-pool code
                        pid = os.fork()
                except OSError:  # no process to be had: this one computes the share below
                    children.append((None, share))
                    continue
                if pid == 0:
                    code = 0
                    try:
                        signal.signal(signal.SIGINT, signal.SIG_DFL)
                        for i in share:
                            out[i] = self.distances(sources[i])
                    except BaseException:  # noqa: BLE001 - the parent computes the share again
                        code = 1
                    finally:
                        os._exit(code)
                children.append((pid, share))
            bar = None
            if progress:
                from tqdm.auto import tqdm

                bar = tqdm(total=k, desc=desc, unit="src", leave=False)
            for i in shares[0]:
                out[i] = self.distances(sources[i])
                if bar is not None:
                    bar.update(workers)  # the children keep about the same pace
            while children:
                pid, share = children.pop(0)
                try:
                    status = os.waitpid(pid, 0)[1] if pid is not None else -1
                except ChildProcessError:  # reaped by someone else (SIGCHLD ignored): its status is unknown
                    status = -1
                if status != 0:
                    for i in share:
                        out[i] = self.distances(sources[i])
            if bar is not None:
                bar.close()
            return out.copy()
        finally:
            for pid, _ in children:  # interrupted: stop the children left
                if pid is None:
                    continue
                try:
                    os.kill(pid, signal.SIGKILL)
                    os.waitpid(pid, 0)
                except (ProcessLookupError, ChildProcessError):
                    pass
            del out
            shared.close()

    def farthest_point_fields(self, k: int, seed: int | None = 0, workers: int = 2, tie: float = 0.0,
                              samples_below: int | None = None):
        """``k`` farthest point samples and their full fields: ``samples, fields, start_field`` as
        :func:`~pgse_torch.sampling.farthest_point_sampling` returns them (``tie``: see
        :func:`~pgse_torch.sampling.farthest`; the data's markers use ``DATA_TIE``).
        ``samples_below``: only vertices below this index can be samples (the fill vertices of
        :func:`~pgse_torch.mesh.fill_holes`): the others read as 0 to the sampling, and their
        entries of the returned fields are 0.

        * The native solver: the sampling reads the samples' full fields, which are needed anyway
          (about 10 ms each at 3,000 vertices); ``workers`` > 1: on two threads, each field started
          on a guess at its sample (:func:`~pgse_torch.sampling.farthest_point_sampling_threads`).
        * The graph backend: the same on its fields, in this thread.
        * pygeodesic's MMP (no native solver), where :meth:`parallel` (``workers`` > 1): the
          sampling reads its partial fields (:meth:`lower_nearest`, a tenth of a full field each)
          while a forked child computes each sample's full field as soon as the sample is chosen,
          and this process helps from the last sample back once sampling is done.

        The same samples and fields, bit for bit, whatever ``workers``."""
        from .sampling import farthest_point_samples, farthest_point_sampling, farthest_point_sampling_threads

        distances = self.distances
        masked = samples_below is not None and samples_below < self.n
        if masked:
            def distances(v: int, n: int = samples_below) -> np.ndarray:
                d = np.array(self.distances(v), dtype=np.float64, copy=True)
                d[n:] = 0.0
                return d
        if self._native is not None and workers > 1:  # the native solver releases the GIL: threads
            return farthest_point_sampling_threads(distances, self.vertices, k, seed=seed, tie=tie, threads=2)
        work = None
        if self._native is None and self.parallel(workers) and not masked:  # its partial fields are unmasked
            try:
                work = _ForkedFields(self, k)
            except OSError:  # no process (or pipe, or mapping) to be had: in this process
                work = None
        if work is None:
            return farthest_point_sampling(distances, self.n, k, seed=seed, tie=tie)

        def chosen(i: int, vertex: int) -> None:
            if i > 0:  # the sampling computes the first field itself
                work.submit(i, vertex)

        with work:
            samples, first, start = farthest_point_samples(self.distances, self.lower_nearest, self.n, k, seed=seed,
                                                           chosen=chosen, tie=tie)
            work.fields[0] = first
            return samples, work.finish(), start

    def all_pairs(self, progress: bool = False, workers: int | None = None) -> np.ndarray:
        """``(N, N) float64`` all-pairs distances, symmetrized (exact MMP is symmetric up to rounding).

        ``workers`` processes share the sources (default: the CPU count; 1: in process): forked
        children where there is fork (Linux), else a pool of spawned processes. The same values.
        """
        workers = (os.cpu_count() or 1) if workers is None else int(workers)
        if self.backend == "exact" and workers > 1 and self.n >= 500 and not _CAN_FORK:
            d = self._all_pairs_parallel(workers, progress)  # spawned processes where there is no fork
        else:
            d = self.from_sources(np.arange(self.n), progress=progress, desc="template geodesics", workers=workers)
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


class _ForkedFields:
    """Full fields of ``k`` sources, computed by this process and one forked child.

    The child shares the solver (fork) and the output (an anonymous shared mapping). Sources are
    submitted one by one through a pipe as they become known; the child computes them in that
    order and reports each finished row through a second pipe. :meth:`finish` then computes the
    rows from the last one down until it meets the child, and waits for the child's last row.
    A child that fails (its error) or dies only leaves rows for this process to compute, so the
    result and its errors are the serial computation's.
    """

    def __init__(self, solver: GeodesicSolver, k: int):
        self.solver, self.k = solver, k
        self._map = mmap.mmap(-1, max(k * solver.n * 8, 1))
        self.fields = np.frombuffer(self._map, dtype=np.float64, count=k * solver.n).reshape(k, solver.n)
        self.submitted: dict[int, int] = {}
        self.done: set[int] = set()
        self._last_child = -1
        self._partial = b""
        jobs_r, self._jobs = os.pipe()
        self._reports, reports_w = os.pipe()
        try:
            with warnings.catch_warnings():  # Python >= 3.12 warns on fork in a threaded process: the
                warnings.simplefilter("ignore", DeprecationWarning)  # child runs no thread-pool code
                self.pid = os.fork()
        except OSError:
            for fd in (jobs_r, self._jobs, self._reports, reports_w):
                os.close(fd)
            self.fields = None
            self._map.close()
            raise
        if self.pid == 0:
            os.close(self._jobs)
            os.close(self._reports)
            self._child(jobs_r, reports_w)  # never returns
        os.close(jobs_r)
        os.close(reports_w)
        os.set_blocking(self._reports, False)

    def _child(self, jobs: int, reports: int) -> None:
        code = 0
        try:
            signal.signal(signal.SIGINT, signal.SIG_DFL)
            while True:
                job = _read_exact(jobs, 16)
                if job is None:
                    break
                i, src = struct.unpack("<qq", job)
                try:
                    self.fields[i] = self.solver.distances(src)
                except Exception:  # noqa: BLE001 - the parent computes the row again and raises
                    os.write(reports, struct.pack("<q", -1 - i))
                    break
                os.write(reports, struct.pack("<q", i))
        except BaseException:  # noqa: BLE001 - whatever it is, the parent computes the rows left
            code = 1
        finally:
            os._exit(code)

    def submit(self, i: int, source: int) -> None:
        """Row ``i`` is the field of vertex ``source``: queued for the child."""
        self.submitted[i] = source
        try:
            os.write(self._jobs, struct.pack("<qq", i, source))
        except OSError:  # the child is gone: this process computes the row in finish()
            pass

    def _drain(self, block: bool) -> bool:
        """Read the child's reports; returns False once the child has stopped."""
        os.set_blocking(self._reports, block)
        try:
            data = os.read(self._reports, 8 * 1024)
        except BlockingIOError:
            return True
        if not data:
            return False
        data, cut = self._partial + data, (len(self._partial) + len(data)) // 8 * 8
        data, self._partial = data[:cut], data[cut:]
        for (i,) in struct.iter_unpack("<q", data):
            if i < 0:
                return False
            self.done.add(i)
            self._last_child = max(self._last_child, i)
        return True

    def finish(self) -> np.ndarray:
        """Every submitted row (rows never submitted, such as a first field set by the caller, are
        left as they are); returns a copy of the fields."""
        os.close(self._jobs)
        self._jobs = -1
        alive = True
        for i in sorted(self.submitted, reverse=True):
            if alive:
                alive = self._drain(False)
            while alive and i not in self.done and i == self._last_child + 1:
                alive = self._drain(True)  # the child is computing it: wait
            if i not in self.done:
                self.fields[i] = self.solver.distances(self.submitted[i])
                self.done.add(i)
        return self.fields.copy()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        for fd in (self._jobs, self._reports):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        try:
            if os.waitpid(self.pid, os.WNOHANG)[0] == 0:
                os.kill(self.pid, signal.SIGKILL)
                os.waitpid(self.pid, 0)
        except ChildProcessError:
            pass
        self.fields = None
        try:
            self._map.close()
        except BufferError:  # a view is still held somewhere: the mapping goes with it
            pass
        return False


def _read_exact(fd: int, size: int) -> bytes | None:
    """``size`` bytes from ``fd``, or None at its end."""
    out = b""
    while len(out) < size:
        b = os.read(fd, size - len(out))
        if not b:
            return None
        out += b
    return out


_WORKER: GeodesicSolver | None = None


def _init_worker(vertices, faces, name):
    global _WORKER
    _WORKER = GeodesicSolver(vertices, faces, "exact", name)


def _worker_rows(block):
    return _WORKER.from_sources(block)
