import numpy as np
import pytest
import trimesh

from pgse_torch import MeshError, PGSEError
from pgse_torch.geodesics import GeodesicSolver
from pgse_torch.sampling import farthest_point_sampling, farthest_point_sampling_naive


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
