import numpy as np
import pytest

from pgse_torch import PGSEMatcher
from pgse_torch.baselines import GMDSMatcher, gmds_embed
from pgse_torch.baselines.gmds import _quad, _solve_points, triangle_neighbours
from pgse_torch.geodesics import GeodesicSolver
from pgse_torch.metrics import geodesic_errors
from pgse_torch.synthetic import bend, ground_truth, hand


def test_triangle_neighbours_of_a_square():
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    nb = triangle_neighbours(faces)
    # face 0's edge opposite corner 1 (vertices 2, 0) is shared with face 1 (opposite its corner 2)
    assert nb.tolist() == [[-1, 1, -1], [-1, -1, 0]]


def test_point_qp_matches_a_dense_search():
    rng = np.random.default_rng(0)
    K = 50
    R = rng.normal(size=(K, 3, 3))
    M = R @ R.transpose(0, 2, 1)
    r = rng.normal(size=(K, 3))
    u, _ = _solve_points(M, r)
    assert np.allclose(u.sum(1), 1) and (u >= -1e-12).all()
    # every point of a fine barycentric grid is at least as bad
    g = np.linspace(0, 1, 101)
    a, b = np.meshgrid(g, g)
    ok = a + b <= 1
    grid = np.stack([a[ok], b[ok], 1 - a[ok] - b[ok]], 1)
    for k in range(K):
        vals = _quad(M[k][None], r[k][None], grid)
        assert _quad(M[k], r[k], u[k]) <= vals.min() + 1e-9


@pytest.fixture(scope="module")
def pair():
    model, rx = hand(0.1)
    fine, rz = hand(0.08, jitter=0.2, seed=3)
    m = PGSEMatcher.from_mesh(model, num_model_samples=80, num_markers=40, workers=1)
    return model, bend(fine, rz), ground_truth(rz, rx), m


def test_gmds_matches_an_isometric_pair(pair):
    model, data, truth, m = pair
    res = GMDSMatcher(m, starts=6)(data)
    err = geodesic_errors(GeodesicSolver(model.vertices, model.faces), res.model_vertices, truth[res.markers])
    # an exact isometry: GMDS's own home ground (same bound as PGSE's tests)
    assert err.mean() < 0.05 and np.quantile(err, 0.9) < 0.10, err
    g = res.info["gmds"]
    assert g["stress"] == min(g["start_stress"]) and res.dense.shape == (data.num_vertices,)


def test_gmds_refinement_lowers_the_stress_of_its_start(pair):
    _, data, _, m = pair
    prep = m.prepare(data)
    gm = GMDSMatcher(m)
    init = gm.greedy_init(prep.dz, prep.gz, 0)
    G = m.geodesics.double()
    s0 = float(((G[init][:, init].numpy() - prep.dz) ** 2)[np.triu_indices(len(init), 1)].sum())
    t, u, s, sweeps = gmds_embed(m.geodesics, m.model_faces.numpy(), prep.dz, init)
    assert s < s0 and sweeps >= 1
    assert np.allclose(u.sum(1), 1) and (u >= 0).all()
    assert t.min() >= 0 and t.max() < len(m.model_faces)
