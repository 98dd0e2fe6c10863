import os
import signal

import numpy as np
import pytest
import trimesh

from pgse_torch import MeshError, PGSEError
from pgse_torch.geodesics import GeodesicSolver
from pgse_torch.sampling import farthest_point_samples, farthest_point_sampling, farthest_point_sampling_naive


def grid(n=9):
    xs = np.linspace(0, 1, n)
    gx, gy = np.meshgrid(xs, xs, indexing="ij")
    v = np.stack([gx.ravel(), gy.ravel(), np.zeros(n * n)], 1)
    idx = np.arange(n * n).reshape(n, n)
    f = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = idx[i, j], idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]
            f += [(a, b, c), (a, c, d)]
    return v, np.array(f)


def test_exact_geodesics_on_a_flat_grid_are_euclidean():
    v, f = grid()
    d = GeodesicSolver(v, f).distances(0)
    assert np.allclose(d, np.linalg.norm(v - v[0], axis=1), atol=1e-9)


def test_dijkstra_overestimates_but_is_close():
    v, f = grid()
    exact = GeodesicSolver(v, f).all_pairs(workers=1)
    dij = GeodesicSolver(v, f, "dijkstra").all_pairs()
    assert np.all(dij >= exact - 1e-9)
    # edge paths on this grid are at worst the two legs of a right triangle: at most sqrt(2) too long
    assert np.all(dij <= np.sqrt(2) * exact + 1e-9)
    assert np.max(dij - exact) > 0.1  # and it really is an approximation here


def test_all_pairs_properties():
    s = trimesh.creation.icosphere(2)
    d = GeodesicSolver(np.asarray(s.vertices), np.asarray(s.faces)).all_pairs(workers=1)
    assert np.allclose(d, d.T) and np.all(np.diag(d) == 0)
    i, j, k = np.random.default_rng(0).integers(0, len(d), (3, 500))
    assert np.all(d[i, k] <= d[i, j] + d[j, k] + 1e-9)


def test_parallel_all_pairs_equals_serial():
    s = trimesh.creation.icosphere(3)
    solver = GeodesicSolver(np.asarray(s.vertices), np.asarray(s.faces))
    assert np.array_equal(solver.all_pairs(workers=2), solver.all_pairs(workers=1))


def test_native_code_is_protected():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])  # an edge in three faces: pygeodesic would abort
    with pytest.raises(MeshError, match="fin: .*non-manifold edge"):
        GeodesicSolver(v, f, name="fin")
    v2, f2 = grid(3)
    with pytest.raises(MeshError, match="zero-area"):
        GeodesicSolver(np.concatenate([v2, v2[:1]]), np.concatenate([f2, [[0, 1, 9]]]), name="deg")


def test_disconnected_is_an_error():
    v, f = grid(3)
    v2 = np.concatenate([v, v + 5])
    f2 = np.concatenate([f, f + len(v)])
    with pytest.raises(PGSEError, match="unreachable"):
        GeodesicSolver(v2, f2, name="two").distances(0)


def test_fps_matches_naive_and_is_seeded():
    rng = np.random.default_rng(0)
    pts = rng.random((60, 3))
    dist = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    samples, fields, start = farthest_point_sampling(lambda i: dist[i], 60, 12, seed=3)
    assert len(np.unique(samples)) == 12
    assert samples[0] == np.argmax(start)
    assert np.array_equal(samples, farthest_point_sampling_naive(dist, 12, samples[0]))
    assert np.array_equal(fields, dist[samples])
    again, _, _ = farthest_point_sampling(lambda i: dist[i], 60, 12, seed=3)
    assert np.array_equal(samples, again)
    with pytest.raises(ValueError, match="cannot sample 61"):
        farthest_point_sampling(lambda i: dist[i], 60, 61)


def _reference_fields(solver, k, seed):
    """farthest_point_fields' answer the plain way: the sampling on the full fields, then each
    sample's full field."""
    samples, _, start = farthest_point_sampling(solver.distances, solver.n, k, seed=seed)
    return samples, np.stack([solver.distances(i) for i in samples]), start


def _bumpy_sphere():
    """A curved surface whose geodesics are not Euclidean, so partial fields are really partial."""
    s = trimesh.creation.icosphere(3)
    v = np.asarray(s.vertices) * (1.0 + 0.3 * np.sin(3 * np.asarray(s.vertices)[:, :1]))
    return v, np.asarray(s.faces)


@pytest.mark.parametrize("backend", ["exact", "dijkstra"])
def test_partial_fields_give_the_same_samples(backend):
    v, f = _bumpy_sphere()
    solver = GeodesicSolver(v, f, backend, native=False)  # pygeodesic's fields, of which the bounded runs are prefixes
    samples, fields, start = farthest_point_sampling(solver.distances, len(v), 40, seed=5)
    fast, first, start2 = farthest_point_samples(solver.distances, solver.lower_nearest, len(v), 40, seed=5)
    assert np.array_equal(samples, fast)
    assert np.array_equal(first, fields[0]) and np.array_equal(start, start2)
    nearest = fields[:20].min(axis=0)
    lowered = fields[:19].min(axis=0)
    solver.lower_nearest(samples[19], lowered)
    assert np.array_equal(lowered, nearest)  # bit for bit, not just close


@pytest.mark.skipif(not GeodesicSolver(*grid(3)).parallel(2), reason="forked geodesic workers need Linux")
def test_forked_fields_equal_serial_whatever_the_child_does(monkeypatch):
    v, f = _bumpy_sphere()
    solver = GeodesicSolver(v, f, name="bumpy", native=False)  # pygeodesic's fields: the forked path
    sources = np.arange(0, len(v), 37)
    serial = solver.from_sources(sources)
    assert np.array_equal(solver.from_sources(sources, workers=2), serial)
    samples, fields, start = _reference_fields(solver, 30, seed=2)
    got = solver.farthest_point_fields(30, seed=2)
    assert np.array_equal(got[0], solver.farthest_point_fields(30, seed=2, workers=1)[0])
    assert np.array_equal(got[0], samples) and np.array_equal(got[1], fields) and np.array_equal(got[2], start)
    with pytest.raises(PGSEError, match=f"bumpy: geodesic source {len(v) + 5} out of range"):
        solver.from_sources([0, 1, len(v) + 5], workers=2)  # the child fails: the parent raises the error
    parent = os.getpid()
    distances = solver.distances

    def dies_in_child(src):
        if os.getpid() != parent:
            os.kill(os.getpid(), signal.SIGKILL)
        return distances(src)

    monkeypatch.setattr(solver, "distances", dies_in_child)  # a child that dies leaves the rows to the parent
    assert np.array_equal(solver.from_sources(sources, workers=2), serial)


def test_no_process_to_fork_falls_back_to_this_one(monkeypatch):
    v, f = _bumpy_sphere()
    solver = GeodesicSolver(v, f, native=False)  # pygeodesic's fields: the forked path
    sources = np.arange(0, len(v), 37)
    serial = solver.from_sources(sources)
    samples, fields, _ = _reference_fields(solver, 20, seed=1)

    def no_fork():
        raise OSError("fork: resource temporarily unavailable")

    monkeypatch.setattr(os, "fork", no_fork)
    assert np.array_equal(solver.from_sources(sources, workers=2), serial)
    got = solver.farthest_point_fields(20, seed=1)
    assert np.array_equal(got[0], samples) and np.array_equal(got[1], fields)


def test_prepare_data_with_workers_changes_nothing():
    from pgse_torch.markers import prepare_data
    from pgse_torch.mesh import Mesh

    v, f = _bumpy_sphere()
    one = prepare_data(Mesh(v, f, "bumpy"), 30, None, descriptor="none", workers=1)
    two = prepare_data(Mesh(v, f, "bumpy"), 30, None, descriptor="none", workers=2)
    assert np.array_equal(one.markers, two.markers) and np.array_equal(one.fields, two.fields)
    assert np.array_equal(one.dz, two.dz) and np.array_equal(one.gz, two.gz)


def test_the_native_solver_samples_on_its_own_fields():
    """With the native solver the sampling reads its full fields (in this process, whatever the
    workers); they agree with pygeodesic's to rounding, and so do the samples on this surface."""
    v, f = _bumpy_sphere()
    native, mmp = GeodesicSolver(v, f), GeodesicSolver(v, f, native=False)
    if native._native is None:
        pytest.skip("the native geodesic solver was not built")
    ref = _reference_fields(native, 30, seed=4)
    for workers in (1, 2):
        a = native.farthest_point_fields(30, seed=4, workers=workers)
        assert all(np.array_equal(x, y) for x, y in zip(a, ref))
    b = mmp.farthest_point_fields(30, seed=4, workers=2)
    assert np.array_equal(ref[0], b[0])
    assert np.allclose(ref[1], b[1], rtol=0, atol=1e-12) and np.allclose(ref[2], b[2], rtol=0, atol=1e-12)


def test_ties_go_to_the_lowest_index():
    from pgse_torch.sampling import farthest

    d = np.array([1.0, 3.0 - 1e-13, 3.0, 2.0])
    assert farthest(d) == 2  # the plain argmax: the largest value
    assert farthest(d, 1e-9) == 1  # within 1e-9 of it: a tie, to the lowest index
    assert farthest(np.array([1.0, 3.0 - 1e-6, 3.0]), 1e-9) == 2  # a real difference is no tie


def test_the_markers_do_not_depend_on_the_exact_solver_on_a_symmetric_mesh():
    """A mirror-symmetric surface (x -> -x): mirror vertices are equally far from the start, and
    the two exact solvers' rounding differs; with DATA_TIE the markers are the same."""
    from pgse_torch.sampling import DATA_TIE

    s = trimesh.creation.icosphere(3)
    v = np.asarray(s.vertices)
    v = v * (1.0 + 0.3 * np.cos(3 * v[:, :1]))  # even in x: the bumps are symmetric too
    native, mmp = GeodesicSolver(v, np.asarray(s.faces)), GeodesicSolver(v, np.asarray(s.faces), native=False)
    if native._native is None:
        pytest.skip("the native geodesic solver was not built")
    a = native.farthest_point_fields(40, seed=3, workers=1, tie=DATA_TIE)
    b = mmp.farthest_point_fields(40, seed=3, workers=2, tie=DATA_TIE)
    assert np.array_equal(a[0], b[0])
    assert np.allclose(a[1], b[1], rtol=0, atol=1e-12)


def test_sampling_on_threads_is_the_serial_sampling():
    """Fields started on guesses at the next sample: the same samples and fields, bit for bit,
    whether the guesses are good (the real positions) or all wrong (every vertex at one point)."""
    from pgse_torch.sampling import DATA_TIE, farthest_point_sampling_threads

    v, f = _bumpy_sphere()
    solver = GeodesicSolver(v, f)
    calls = []

    def counted(i):
        calls.append(int(i))
        return solver.distances(i)

    serial = farthest_point_sampling(solver.distances, len(v), 40, seed=2, tie=DATA_TIE)
    for positions in (v, np.zeros_like(v)):
        calls.clear()
        got = farthest_point_sampling_threads(counted, positions, 40, seed=2, tie=DATA_TIE)
        assert all(np.array_equal(x, y) for x, y in zip(got, serial))
        assert len(calls) > 41  # guesses were computed besides the 40 fields and the start
    assert solver.farthest_point_fields(40, seed=2, workers=2, tie=DATA_TIE)[0].tolist() == serial[0].tolist()
    with pytest.raises(ValueError, match="cannot sample"):
        farthest_point_sampling_threads(solver.distances, v, len(v) + 1)
