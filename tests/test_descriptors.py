import numpy as np
import pytest
import torch
import trimesh

from pgse_torch import MeshError, PGSEMatcher
from pgse_torch.descriptors import cotangent_laplacian, descriptor_distance, laplacian_eigenpairs, wave_kernel_signature
from pgse_torch.potentials import descriptor_log_potential
from pgse_torch.synthetic import bend, hand


def _sphere():
    s = trimesh.creation.icosphere(subdivisions=3)
    return np.asarray(s.vertices, float), np.asarray(s.faces)


def test_cotangent_laplacian_is_symmetric_psd_with_constants_in_its_kernel():
    v, f = _sphere()
    W, M = cotangent_laplacian(v, f)
    assert abs(W - W.T).max() < 1e-12
    assert np.abs(W @ np.ones(len(v))).max() < 1e-10
    x = np.random.default_rng(0).normal(size=len(v))
    assert x @ (W @ x) > 0
    assert np.isclose(M.diagonal().sum(), trimesh.Trimesh(v, f).area)


def test_sphere_spectrum_has_the_spherical_harmonics_multiplicities():
    """On the unit sphere the eigenvalues are l(l+1): 0, then 2 (three times), then 6 (five times)."""
    v, f = _sphere()
    lam, phi = laplacian_eigenpairs(v, f, num_eigen=9)
    assert abs(lam[0]) < 1e-8
    np.testing.assert_allclose(lam[1:4], 2.0, rtol=0.02)
    np.testing.assert_allclose(lam[4:9], 6.0, rtol=0.03)
    _, M = cotangent_laplacian(v, f)
    np.testing.assert_allclose(phi.T @ (M @ phi), np.eye(9), atol=1e-8)  # M-orthonormal


def test_wks_is_invariant_to_rigid_motion_and_scale():
    model, _ = hand(0.1)
    w = wave_kernel_signature(model.vertices, model.faces)
    rot = trimesh.transformations.rotation_matrix(0.7, [1, 2, 3])[:3, :3]
    w2 = wave_kernel_signature(3.5 * model.vertices @ rot.T + 10.0, model.faces)
    assert w.shape == (len(model.vertices), 32) and w.dtype == np.float32
    assert np.abs(w - w2).max() < 1e-3


def test_wks_matches_at_corresponding_points_of_a_bent_shape():
    """Bending is (nearly) isometric: the WKS of corresponding points agrees far better than chance."""
    model, rx = hand(0.1)
    data = bend(model, rx)  # same vertices, moved: vertex i corresponds to vertex i
    truth = np.arange(len(model.vertices))
    wx = wave_kernel_signature(model.vertices, model.faces)
    wz = wave_kernel_signature(data.vertices, data.faces)
    same = descriptor_distance(wz, wx[truth])
    other = descriptor_distance(wz, wx[np.random.default_rng(0).permutation(len(wx))[: len(wz)]])
    assert np.median(same) < 0.25 * np.median(other), (np.median(same), np.median(other))


def test_wks_refuses_a_degenerate_mesh():
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0]])
    with pytest.raises(MeshError):
        wave_kernel_signature(v, np.array([[0, 1, 2]]))


def test_descriptor_log_potential_shapes_and_value():
    wx = torch.zeros(2, 3, 5, 4)
    wz = torch.ones(2, 3, 4)
    out = descriptor_log_potential(wx, wz, sigma_d=0.5, cap=None)
    assert out.shape == (2, 3, 5)
    assert torch.allclose(out, torch.full_like(out, -2.0))  # -1 / (2 * 0.25)


def test_descriptor_log_potential_is_truncated_at_the_cap():
    """Differences beyond the cap cost the same (a marker with no counterpart falls back on the geodesic terms);
    under it the term is the plain quadratic."""
    wx = torch.zeros(4, 1, 4)  # (K, L, E): one candidate per marker
    wz = torch.tensor([0.1, 0.3, 1.5, 0.0])[:, None].expand(4, 4)  # (K, E): RMS differences 0.1, 0.3, 1.5, 0
    out = descriptor_log_potential(wx, wz, sigma_d=0.05, cap=0.2)[:, 0]
    plain = descriptor_log_potential(wx, wz, sigma_d=0.05, cap=None)[:, 0]
    assert torch.allclose(out[0], plain[0]) and out[3] == 0  # under the cap: unchanged
    assert torch.allclose(plain[0], torch.tensor(-(0.1 ** 2) / (2 * 0.05 ** 2)))
    floor = -(0.2 ** 2) / (2 * 0.05 ** 2)
    assert torch.allclose(out[1:3], torch.full((2,), floor))
    assert plain[2] < 50 * floor  # without the cap a fingertip-like outlier outvotes everything


def test_descriptor_none_is_the_papers_unary(hand_pair, hand_matcher):
    """descriptor='none' drops the WKS term (the default, 'wks', keeps it): DataPrep carries none, and the unary
    is eq. (2) alone."""
    _, data, _ = hand_pair
    assert hand_matcher.descriptor == "wks"
    m = PGSEMatcher.from_state_dict(hand_matcher.state_dict(), descriptor="none")
    wks = hand_matcher
    prep = m.prepare(data)
    assert prep.wz is None and m.unary_terms().descriptor is None
    idx = m.samples[None].expand(len(prep.gz), -1)
    gz = torch.from_numpy(prep.gz).float()
    from pgse_torch.potentials import unary_log_potential
    assert torch.equal(m.unary_terms()(idx, gz, None), unary_log_potential(m.signature[idx], gz, m.sigma_k))
    with pytest.raises(ValueError, match="descriptor"):
        wks.match_prepared([prep])  # a WKS matcher needs the descriptors
    pw = wks.prepare(data)
    assert pw.wz.shape == (len(pw.markers), 32) and wks.unary_terms().descriptor.shape == (wks.num_model_vertices, 32)
    res = wks(pw)
    assert res.model_vertices.shape == (len(pw.markers),)
    with pytest.raises(ValueError, match="descriptor"):
        PGSEMatcher.from_state_dict(hand_matcher.state_dict(), descriptor="hks")
    with pytest.raises(ValueError, match="descriptor_cap"):
        PGSEMatcher.from_state_dict(hand_matcher.state_dict(), descriptor_cap=0.0)
    plain = PGSEMatcher.from_state_dict(hand_matcher.state_dict(), descriptor_cap=None)
    assert plain.settings()["descriptor_cap"] is None and wks.settings()["descriptor_cap"] == 0.2
    assert PGSEMatcher.from_state_dict(plain.state_dict()).descriptor_cap is None  # saved with the settings


def test_pick_oriented(hand_matcher):
    from pgse_torch.handedness import HandednessSettings
    from pgse_torch.handedness.search import pick_oriented

    s = HandednessSettings.from_matcher(hand_matcher.config)  # margin 0.02, orientation_min 0.7 (defaults)

    def pick(crf, ori):
        return pick_oriented(crf, ori, s)
    assert pick([100.0, 101.0, 99.5], [0.9, 0.95, 0.9]) == 1  # most probable oriented candidate
    assert pick([100.0, 101.0, 99.5], [0.2, 0.1, 0.9]) == 2  # a mirrored one never wins over an oriented one
    assert pick([100.0, 50.0], [0.2, 0.9]) == 0  # far less probable: not taken
    assert pick([100.0, 100.5, 99.8], [0.2, 0.6, 0.55]) == 1  # no oriented one: better oriented and as probable
    assert pick([100.0, 99.9], [0.2, 0.6]) == 0  # ... but not a less probable one
    assert pick([100.0, 99.9], [0.2, 0.1]) == 0


def test_pick_oriented_without_the_first_score(hand_matcher):
    """With the first solution's score not computed (None), the pick is either the one every score
    of the first would give, or -1 (the choice depends on it), never another."""
    from pgse_torch.handedness import HandednessSettings
    from pgse_torch.handedness.search import pick_oriented

    s = HandednessSettings.from_matcher(hand_matcher.config)
    rng = np.random.default_rng(0)
    decided = 0
    for _ in range(400):
        n = int(rng.integers(2, 6))
        crf = list(100.0 + rng.choice([-3.0, -0.5, 0.0, 0.5, 2.0], n))
        ori = [None] + list(rng.choice([0.1, 0.45, 0.5, 0.6, 0.7, 0.9], n - 1))
        lazy = pick_oriented(crf, ori, s)
        picks = {pick_oriented(crf, [o] + ori[1:], s) for o in np.linspace(0.0, 1.0, 41)}
        if lazy >= 0:
            decided += 1
            assert picks == {lazy}, (crf, ori, lazy, picks)
        else:
            assert len(picks) >= 1
    assert 50 < decided < 400  # both cases occur
    assert pick_oriented([100.0, 100.0], [None, 0.9], s) == -1  # a tie in probability: the first could win


def test_spectrum_does_not_depend_on_what_the_process_computed_before():
    """ARPACK's own start vector comes from a generator whose state lives in the process: the same
    mesh's eigenvectors then differ in their last bits and signs from one call to the next, and so
    could its labels. The eigenproblem starts from a fixed vector instead."""
    fine, _ = hand(0.08, jitter=0.2, seed=3)
    first = laplacian_eigenpairs(fine.vertices, fine.faces, 30)
    laplacian_eigenpairs(*_sphere(), 20)  # another mesh in between
    again = laplacian_eigenpairs(fine.vertices, fine.faces, 30)
    assert np.array_equal(first[0], again[0]) and np.array_equal(first[1], again[1])
