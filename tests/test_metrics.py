import numpy as np
import pytest

from pgse_torch.geodesics import GeodesicSolver
from pgse_torch.mesh import face_areas
from pgse_torch.metrics import (
    cumulative_curve,
    feature_point_errors,
    geodesic_errors,
    read_sym_info,
    summarize,
    symmetry_permutation,
    voronoi_error,
)
from pgse_torch.synthetic import hand


@pytest.fixture(scope="module")
def flat():
    m, _ = hand(0.2)
    return m, GeodesicSolver(m.vertices, m.faces), float(face_areas(m.vertices, m.faces).sum())


def test_identity_is_zero(flat):
    m, s, area = flat
    ids = np.arange(0, m.num_vertices, 7)
    assert np.all(geodesic_errors(s, ids, ids, area) == 0)


def test_map_to_one_vertex(flat):
    m, s, area = flat
    ids = np.arange(0, m.num_vertices, 5)
    err = geodesic_errors(s, np.full_like(ids, 3), ids, area)
    assert np.allclose(err, s.distances(3)[ids] / np.sqrt(area))


def test_swap_rescued_by_flip_and_only_by_it(flat):
    m, s, area = flat
    truth = np.array([10, 20, 30, 40, 50])
    sym = symmetry_permutation(5, [(0, 1), (2, 3)])  # 4 is self-symmetric
    swapped_map = truth[sym]
    fe = feature_point_errors(s, swapped_map, truth, sym, area)
    assert fe.flipped and np.all(fe.errors == 0) and fe.direct.mean() > 0
    fe2 = feature_point_errors(s, truth, truth, sym, area)
    assert not fe2.flipped and np.all(fe2.errors == 0)
    wrong = np.array([50, 40, 30, 20, 10])  # not a left/right swap: the flip cannot rescue it
    assert feature_point_errors(s, wrong, truth, sym, area).errors.mean() > 0


def test_curve_and_summary():
    e = np.array([0.0, 0.04, 0.06, 0.2, 0.3])
    c = cumulative_curve(e, np.array([0.0, 0.05, 0.25]))
    assert np.allclose(c, [0.2, 0.4, 0.8])
    s = summarize(e)
    assert s["lt_0.05"] == 0.4 and s["lt_0.10"] == 0.6 and s["mean"] == pytest.approx(0.12)


def test_sym_info(tmp_path):
    p = tmp_path / "x.sym.info"
    p.write_text("2 3\n4 10\n\n0\n1\n")
    pairs, selfs = read_sym_info(p)
    assert pairs == [(2, 3), (4, 10)] and selfs == [0, 1]


def test_voronoi_error(flat):
    m, s, _ = flat
    markers = np.array([0, 30, 60, 90])
    same = voronoi_error(s, markers, s, markers)
    assert same["T_e"] == 0 and same["collapsed"] == 0
    col = voronoi_error(s, markers, s, np.array([0, 0, 60, 90]))
    assert col["collapsed"] == 1 and col["per_marker"][1] == 1.0
