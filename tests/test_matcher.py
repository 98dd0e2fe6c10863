import pickle

import numpy as np
import pytest
import torch

from pgse_torch import MeshError, PGSEMatcher, match
from pgse_torch.geodesics import GeodesicSolver
from pgse_torch.handedness.modes import MODES_VERSION
from pgse_torch.metrics import geodesic_errors
from pgse_torch.synthetic import SYMMETRIC_HAND_RECTS, bend, ground_truth, hand, mirror


def marker_errors(model, result, truth):
    """Geodesic error at the markers on the model, divided by sqrt(model area) (the benchmark's unit)."""
    return geodesic_errors(GeodesicSolver(model.vertices, model.faces), result.model_vertices, truth[result.markers])


# Bound: the model grid step is 0.1 and sqrt(area) is 2.37, so one model edge is 0.042 in these
# units. Round 2 searches vertex by vertex, so a correct marker lands within about one edge of
# the truth; the mean must stay under 0.05 and 90% of the markers under 0.1 (over two edges).
MEAN_BOUND = 0.05
P90_BOUND = 0.10


def test_bent_hand_different_resolution(hand_pair, hand_matcher):
    model, data, truth = hand_pair
    res = hand_matcher(data)
    err = marker_errors(model, res, truth)
    assert res.markers.shape == res.model_vertices.shape == res.confidence.shape == (40,)
    assert res.markers.dtype == np.int64 and res.confidence.dtype == np.float32
    assert len(np.unique(res.markers)) == 40
    assert err.mean() < MEAN_BOUND, err
    assert np.quantile(err, 0.9) < P90_BOUND, err
    assert np.all((res.confidence >= 0) & (res.confidence <= 1))


def test_bent_hand_same_resolution():
    model, rx = hand(0.1)
    data = bend(model, rx)
    m = PGSEMatcher.from_mesh(model, num_model_samples=80, num_markers=40, workers=1)
    res = m(data)
    err = marker_errors(model, res, np.arange(model.num_vertices))
    assert err.mean() < MEAN_BOUND and np.quantile(err, 0.9) < P90_BOUND, err


def test_simplified_data_reported_on_original_vertices(hand_matcher):
    model, rx = hand(0.1)
    fine, rz = hand(0.04, jitter=0.2, seed=3)
    data = bend(fine, rz)
    m = PGSEMatcher.from_state_dict(hand_matcher.state_dict(), target_vertices=900)
    res = m(data)
    assert res.info["data_working_vertices"] == 900 and res.info["data_vertices"] == fine.num_vertices
    assert res.markers.max() < fine.num_vertices
    err = marker_errors(model, res, ground_truth(rz, rx))
    assert err.mean() < MEAN_BOUND and np.quantile(err, 0.9) < P90_BOUND, err


def test_batch_equals_single(hand_pair, hand_matcher):
    model, data, _ = hand_pair
    other = bend(*hand(0.09, jitter=0.2, seed=7), finger_radius=1.0)
    batch = hand_matcher([data, other])
    for mesh, got in zip([data, other], batch):
        one = hand_matcher(mesh)
        assert np.array_equal(one.markers, got.markers)
        assert np.array_equal(one.model_vertices, got.model_vertices)
        assert np.array_equal(one.confidence, got.confidence)


def test_batch_keeps_good_results_when_one_mesh_is_bad(hand_pair, hand_matcher):
    _, data, _ = hand_pair
    tiny = hand(0.5, name="tiny")[0]  # fewer vertices than markers
    out = hand_matcher([data, tiny, data], errors="return")
    assert isinstance(out[1], MeshError) and "tiny" in str(out[1])
    assert np.array_equal(out[0].model_vertices, out[2].model_vertices)
    with pytest.raises(MeshError, match="tiny: .*fewer than the 40 markers"):
        hand_matcher([data, tiny])


def test_deterministic(hand_pair, hand_matcher):
    _, data, _ = hand_pair
    a, b = hand_matcher(data), hand_matcher(data)
    assert np.array_equal(a.model_vertices, b.model_vertices) and np.array_equal(a.confidence, b.confidence)


def test_state_dict_round_trip(tmp_path, hand_pair, hand_matcher):
    _, data, _ = hand_pair
    ref = hand_matcher(data)
    sd = hand_matcher.state_dict()
    assert {"geodesics", "samples", "model_index", "model_vertices", "model_faces"} <= set(sd)
    assert "signature" not in sd  # derived, rebuilt
    rebuilt = PGSEMatcher.from_state_dict(sd)
    assert rebuilt.settings() == hand_matcher.settings()
    assert np.array_equal(rebuilt(data).model_vertices, ref.model_vertices)
    # load_state_dict into a matcher of the same template, other settings: settings come back too
    other = PGSEMatcher.from_state_dict(sd, num_markers=20)
    other.load_state_dict(sd)
    assert other.num_markers == 40
    assert np.array_equal(other(data).model_vertices, ref.model_vertices)
    path = tmp_path / "template.pt"
    hand_matcher.save(path)
    assert np.array_equal(PGSEMatcher.load(path)(data).model_vertices, ref.model_vertices)
    clone = pickle.loads(pickle.dumps(hand_matcher))
    assert torch.equal(clone.geodesics, hand_matcher.geodesics)
    assert np.array_equal(clone(data).model_vertices, ref.model_vertices)


def test_template_buffers(hand_matcher):
    g = hand_matcher.geodesics
    assert torch.allclose(g, g.T) and torch.all(g.diagonal() == 0) and float(g.max()) == pytest.approx(1.0)
    assert len(torch.unique(hand_matcher.samples)) == hand_matcher.num_model_samples
    assert "L=80" in repr(hand_matcher)


def test_one_off_match_agrees(hand_pair, hand_matcher):
    model, data, _ = hand_pair
    res = match(model, data, num_model_samples=80, num_markers=40, workers=1)
    assert np.array_equal(res.model_vertices, hand_matcher(data).model_vertices)


def test_template_cache(tmp_path, hand_pair):
    model, data, _ = hand_pair
    a = PGSEMatcher.from_mesh(model, num_model_samples=30, num_markers=10, cache_dir=tmp_path, workers=1)
    files = list(tmp_path.glob("template-*.pt"))
    assert len(files) == 1
    b = PGSEMatcher.from_mesh(model, num_model_samples=30, num_markers=12, cache_dir=tmp_path, workers=1)
    assert b.num_markers == 12 and torch.equal(a.geodesics, b.geodesics)
    d = PGSEMatcher.from_mesh(model, num_model_samples=30, cache_dir=tmp_path, workers=1)
    assert d.num_markers == 100  # settings are the caller's (defaults), not those of whoever wrote the cache
    c = PGSEMatcher.from_mesh(model, num_model_samples=31, cache_dir=tmp_path, workers=1)
    assert len(list(tmp_path.glob("template-*.pt"))) == 2 and c.num_model_samples == 31


def test_settings_validated(hand_matcher):
    sd = hand_matcher.state_dict()
    with pytest.raises(ValueError, match="geodesic_backend"):
        PGSEMatcher.from_state_dict(sd, geodesic_backend="magic")
    with pytest.raises(ValueError, match="max_memory"):
        PGSEMatcher.from_state_dict(sd, max_memory="lots")


def test_orientation_kept_on_an_asymmetric_shape(hand_pair, hand_matcher):
    _, data, _ = hand_pair
    res = hand_matcher(data)
    assert res.orientation > 0.9
    assert not res.info["orientation_searched"]


def test_the_orientation_score_is_the_refined_maps(hand_pair, hand_matcher):
    """result.orientation (the flag's score) is the refined map's where stage 5 refines, the
    answer's own otherwise; the answer's own is always in info["orientation_markers"]."""
    _, data, _ = hand_pair
    res = hand_matcher(data)
    assert res.info["refinement"] == "zoomout" and res.orientation == res.info["refined_orientation"]
    assert res.orientation != res.info["orientation_markers"]  # the two scores differ on this pair
    off = PGSEMatcher.from_state_dict(hand_matcher.state_dict(), zoomout=())(data)
    assert "refined_orientation" not in off.info and off.orientation == off.info["orientation_markers"]


def test_mirrored_solution_is_detected():
    from pgse_torch.handedness.score import orientation_score, vertex_normals

    model, rx = hand(0.1)
    data = bend(model, rx)
    n = vertex_normals(data.vertices, data.faces)
    nm = vertex_normals(model.vertices, model.faces)
    ids = np.arange(0, model.num_vertices, 13)
    dz = np.linalg.norm(rx[ids][:, None] - rx[ids][None], axis=2)
    assert orientation_score(data.vertices[ids], n[ids], model.vertices[ids], nm[ids], dz) > 0.95
    # the same correspondence into the model's mirror image (an oriented surface: reflected
    # coordinates, reversed winding, so its normals are the reflected normals): every triple reverses
    mirror = model.vertices * np.array([-1.0, 1.0, 1.0])
    nmir = vertex_normals(mirror, model.faces[:, ::-1])
    assert orientation_score(data.vertices[ids], n[ids], mirror[ids], nmir[ids], dz) < 0.05


@pytest.fixture(scope="module")
def symmetric_matcher():
    model, rx = hand(0.1, rects=SYMMETRIC_HAND_RECTS)
    return model, rx, PGSEMatcher.from_mesh(model, num_model_samples=80, num_markers=40, workers=1)


def test_template_symmetry_found_on_a_symmetric_shape(symmetric_matcher, hand_matcher):
    model, rx, m = symmetric_matcher
    assert m.symmetry.shape == (model.num_vertices,)
    assert any(torch.equal(m.symmetry, g) for g in m.modes)  # the symmetry is one of the template's modes
    mi = m.model_index.numpy()
    truth = ground_truth(np.c_[3.0 - rx[:, 0], rx[:, 1]], rx)  # the mirror partner of each vertex
    err = geodesic_errors(GeodesicSolver(model.vertices, model.faces), mi[m.symmetry.numpy()], truth[mi])
    assert err.mean() < 0.03 and np.quantile(err, 0.9) < 0.05, err
    assert hand_matcher.symmetry.numel() == 0  # the asymmetric hand has none
    # nor any other mode: settled answers pass only as isometric as a symmetry (two spurious
    # orientation-reversing answers settle at distortion 0.036-0.038 on it)
    assert hand_matcher.ensure_modes().shape[0] == 0


def test_a_mode_bent_by_its_search_is_settled_and_kept(symmetric_matcher):
    from pgse_torch.handedness import modes

    _, _, m = symmetric_matcher
    ctx = m.handedness_context()
    tpl, s = ctx.template, ctx.settings
    G = tpl.geodesics
    A, _, one = modes._self_crf(ctx, m.unary_terms(), m.config.sigma_ratio, m.config.sigma_floor,
                                len(modes.mode_markers(tpl, s)))
    d = G[m.symmetry[A]][:, tpl.samples]
    bent = (d > 0.05) & (d < 0.15)  # every marker kept off its mirror image, near it (as a search's constraints do)
    bent[(~bent).all(1)] = True
    raw = ctx.rounds.solve(one, state_mask=bent[None]).v2[0]
    reversing = lambda ori: ori < s.mirrored  # noqa: E731
    assert modes._as_mode(ctx, A, raw, reversing) is None  # bent: not an involution
    found = []
    modes._collect(ctx, one, A, [bent], found, [reversing])
    assert len(found) == 1 and float(G[found[0][0], m.symmetry].mean()) < s.same_basin  # settled: the mirror


def _symmetric_hand_data(rx, mirrored: bool):
    """The symmetric hand bent and remeshed, or its mirror image, with the truth on the model
    vertices ``rx`` (the mirror partner of each vertex where mirrored)."""
    fine, rz = hand(0.08, jitter=0.2, seed=3, rects=SYMMETRIC_HAND_RECTS)
    data = bend(fine, rz, thumb_radius=None)
    if mirrored:
        return mirror(data), ground_truth(np.c_[3.0 - rz[:, 0], rz[:, 1]], rx)
    return data, ground_truth(rz, rx)


@pytest.mark.parametrize("orientation", ["modes", "symmetry", "isometry"])
@pytest.mark.parametrize("mirrored", [False, True])
def test_handedness_on_a_symmetric_shape(symmetric_matcher, mirrored, orientation):
    """On a mirror-symmetric shape the CRF cannot choose; the orientation must.

    The data is a bent, remeshed copy, or its mirror image: there the right answer is the
    mirror partner, and the identity (which LBP alone finds) is the mirrored solution.
    """
    model, rx, m = symmetric_matcher
    m = PGSEMatcher.from_state_dict(m.state_dict(), orientation=orientation)
    data, truth = _symmetric_hand_data(rx, mirrored)
    res = m(data)
    err = marker_errors(model, res, truth)
    assert res.orientation > 0.8
    assert err.mean() < MEAN_BOUND and np.quantile(err, 0.9) < P90_BOUND, err


@pytest.mark.parametrize("mirrored", [False, True])
def test_the_isometry_decision_can_pick_its_twin_by_curvature(symmetric_matcher, mirrored):
    """``twin_judge="curvature"``: of the candidates whose refined maps keep the orientation, the
    one whose dense map carries the data's curvature best is taken (the others get no curvature),
    and on the symmetric hand and its mirror image that is the right twin."""
    model, rx, m = symmetric_matcher
    sd = PGSEMatcher.from_state_dict(m.state_dict(), orientation="isometry").state_dict()  # modes searched
    cm = PGSEMatcher.from_state_dict(sd, orientation="isometry", twin_judge="curvature")
    data, truth = _symmetric_hand_data(rx, mirrored)
    res = cm(data)
    info = res.info
    ori, curv, j = info["handedness_orientations"], info["handedness_curvatures"], info["handedness_choice"]
    assert len(curv) == info["handedness_candidates"] > 1 and j >= 0
    eligible = [t for t, c in enumerate(curv) if not np.isnan(c)]
    assert all(ori[t] >= 0.5 for t in eligible) and all(np.isnan(curv[t]) for t in range(len(ori)) if ori[t] < 0.5)
    assert j == min(eligible, key=lambda t: (curv[t], t))
    err = marker_errors(model, res, truth)
    assert res.orientation > 0.8 and err.mean() < MEAN_BOUND, err
    with pytest.raises(ValueError, match="twin_judge"):
        PGSEMatcher.from_state_dict(sd, twin_judge="crf")


@pytest.mark.parametrize("judge, mirrored", [("trimmed", False), ("trimmed", True), ("median", False)])
def test_the_isometry_decision_can_read_the_residuals_robustly(symmetric_matcher, judge, mirrored):
    """``twin_judge="trimmed"`` / ``"median"``: the same candidates and refined maps, each judged by
    its residual without the vertices farthest off (never above the plain residual) / by its median
    (the flat hand has a boundary, its outline: so the median, not the mean), the smallest of those
    that keep the orientation taken: the right twin on the symmetric hand and its mirror image."""
    model, rx, m = symmetric_matcher
    sd = PGSEMatcher.from_state_dict(m.state_dict(), orientation="isometry").state_dict()  # modes searched
    data, truth = _symmetric_hand_data(rx, mirrored)
    plain = PGSEMatcher.from_state_dict(sd, orientation="isometry")(data).info
    res = PGSEMatcher.from_state_dict(sd, orientation="isometry", twin_judge=judge)(data)
    info = res.info
    ori, read, j = info["handedness_orientations"], info["handedness_residuals"], info["handedness_choice"]
    assert ori == plain["handedness_orientations"] and info["handedness_candidates"] > 1
    pairs = [(t, p) for t, p in zip(read, plain["handedness_residuals"]) if not np.isnan(p)]
    assert pairs and all((t <= p) if judge == "trimmed" else (t != p) for t, p in pairs)
    eligible = [t for t, o in enumerate(ori) if o >= 0.5 and not np.isnan(read[t])]
    assert j == min(eligible, key=lambda t: (read[t], t))
    err = marker_errors(model, res, truth)
    assert res.orientation > 0.8 and err.mean() < MEAN_BOUND, err


def test_the_isometry_decision_can_judge_rigidity(symmetric_matcher):
    """``twin_judge="rigid"``: the same candidates and refined maps, the orientation-keeping one whose
    map is nearest to a proper rotation patch by patch taken (its misfits in the info)."""
    model, rx, m = symmetric_matcher
    sd = PGSEMatcher.from_state_dict(m.state_dict(), orientation="isometry").state_dict()  # modes searched
    data, truth = _symmetric_hand_data(rx, True)
    plain = PGSEMatcher.from_state_dict(sd, orientation="isometry")(data).info
    res = PGSEMatcher.from_state_dict(sd, orientation="isometry", twin_judge="rigid")(data)
    info = res.info
    ori, rig, j = info["handedness_orientations"], info["handedness_rigidity"], info["handedness_choice"]
    assert ori == plain["handedness_orientations"] and len(rig) == info["handedness_candidates"] > 1
    eligible = [t for t, r in enumerate(rig) if not np.isnan(r)]
    assert eligible and all(ori[t] >= 0.5 for t in eligible)
    assert j == min(eligible, key=lambda t: (rig[t], t))
    err = marker_errors(model, res, truth)
    assert res.orientation > 0.8 and err.mean() < MEAN_BOUND, err


def test_patch_misfit_reads_chirality():
    """A rotated, scaled copy fits with a proper rotation (misfit ~0); a mirrored copy of a chiral
    shape fits only with reflections allowed."""
    from pgse_torch.handedness.rigidity import patch_misfit

    rng = np.random.default_rng(0)
    v = rng.normal(size=(200, 3)) * [3.0, 2.0, 1.0]  # no symmetry
    c, s_ = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]])
    fields = np.linalg.norm(v[:5, None] - v[None], axis=2)
    fields /= fields.max()
    ident = np.arange(len(v))
    assert patch_misfit(v, 2.5 * v @ R.T, fields, ident, 0.5) < 1e-9
    mirrored = v * [1, 1, -1]
    assert patch_misfit(v, mirrored, fields, ident, 0.5, proper=False) < 1e-9
    assert patch_misfit(v, mirrored, fields, ident, 0.5) > 0.1
    assert np.isnan(patch_misfit(v, v, fields, ident, 0.0))


def test_the_median_reads_only_meshes_with_a_boundary():
    """``twin_judge="median"`` reads a closed data mesh by the plain mean, as by default."""
    from types import SimpleNamespace

    from pgse_torch.handedness import HandednessSettings
    from pgse_torch.handedness.isometry import residual_reading
    from pgse_torch.settings import MatcherSettings

    s = HandednessSettings.from_matcher(MatcherSettings(twin_judge="median"))
    assert residual_reading(s, SimpleNamespace(open=True)) == {"median": True}
    assert residual_reading(s, SimpleNamespace(open=False)) == {}
    assert residual_reading(HandednessSettings(), SimpleNamespace(open=True)) == {}
    trimmed = HandednessSettings(twin_judge="trimmed")
    assert residual_reading(trimmed, SimpleNamespace(open=False)) == {"trim": trimmed.residual_trim}


def test_a_twin_taken_can_be_polished(symmetric_matcher):
    """``polish_twin``: where the isometry decision takes a mode image over the first answer (the
    mirror image of the symmetric hand), that twin is polished and refined again; the answer keeps
    the orientation and the error bound, and the other candidates and the choice are the same."""
    model, rx, m = symmetric_matcher
    sd = PGSEMatcher.from_state_dict(m.state_dict(), orientation="isometry").state_dict()  # modes searched
    data, truth = _symmetric_hand_data(rx, True)
    plain = PGSEMatcher.from_state_dict(sd, orientation="isometry")(data)
    res = PGSEMatcher.from_state_dict(sd, orientation="isometry", polish_twin=True)(data)
    assert plain.info["handedness_switched"] and "handedness_twin_polish_moves" not in plain.info
    info = res.info
    assert info["handedness_choice"] == plain.info["handedness_choice"] > 0
    assert info["handedness_orientations"] == plain.info["handedness_orientations"]
    assert info["handedness_twin_polish_moves"] >= 0
    if info["handedness_twin_polish_moves"] == 0:
        assert torch.equal(res.model_vertices, plain.model_vertices)
    err = marker_errors(model, res, truth)
    assert res.orientation > 0.8 and err.mean() < MEAN_BOUND, err


@pytest.mark.parametrize("orientation", ["isometry", "hybrid"])
@pytest.mark.parametrize("mirrored", [False, True])
def test_the_isometry_decision_judged_on_subsets(symmetric_matcher, mirrored, orientation):
    """With ``judge_vertices`` under both meshes' sizes the candidates are judged on ZoomOuts of
    random subsets and only the pick is refined on the whole meshes: the right twin on the
    symmetric hand and on its mirror image, the answer's score is the pick's refined map's, and the
    same labels twice (the subsets are seeded)."""
    model, rx, m = symmetric_matcher
    sd = PGSEMatcher.from_state_dict(m.state_dict(), orientation="isometry").state_dict()  # modes searched
    sub = PGSEMatcher.from_state_dict(sd, orientation=orientation, judge_vertices=300)
    data, truth = _symmetric_hand_data(rx, mirrored)
    res = sub(data)
    info = res.info
    n = info["handedness_candidates"]
    assert n == 1 + sub.modes.shape[0] > 1 and "handedness_refined_to" not in info
    num_data = len(np.unique(res.markers)) + 300
    assert 300 < info["handedness_judged_on"][0] <= num_data and info["handedness_judged_on"][1] == 300
    assert len(info["handedness_orientations"]) == len(info["handedness_residuals"]) == n
    assert info["handedness_choice"] >= 0 and not info["orientation_searched"]
    if orientation == "isometry":
        assert res.orientation == info["handedness_refined_orientation"] or \
            res.orientation == pytest.approx(info["handedness_refined_orientation"], abs=1e-4)
    assert res.orientation > 0.8
    err = marker_errors(model, res, truth)
    assert err.mean() < MEAN_BOUND and np.quantile(err, 0.9) < P90_BOUND, err
    again = sub(data)
    assert np.array_equal(res.dense, again.dense) and res.orientation == again.orientation
    whole = PGSEMatcher.from_state_dict(sd, orientation=orientation, judge_vertices=0)(data)
    assert "handedness_judged_on" not in whole.info and len(whole.info["handedness_refined_to"]) == n


def test_judgment_subsets_hold_the_markers_and_are_seeded(hand_pair, hand_matcher):
    from pgse_torch.handedness.isometry import judgment_subsets

    _, data, _ = hand_pair
    prep = hand_matcher.prepare(data)
    template = hand_matcher.template
    nz, nx = prep.prepared.num_vertices, hand_matcher.num_model_vertices
    sz, sx = judgment_subsets(prep, template, 200)
    assert np.all(np.diff(sz) > 0) and np.all(np.diff(sx) > 0) and len(sx) == 200
    assert np.isin(prep.markers, sz).all() and 200 <= len(sz) <= 200 + len(prep.markers) and sz[-1] < nz
    assert sx[-1] < nx
    again = judgment_subsets(prep, template, 200)
    assert np.array_equal(again[0], sz) and np.array_equal(again[1], sx)
    assert not np.array_equal(judgment_subsets(prep, template, 200, seed=1)[1], sx)
    assert judgment_subsets(prep, template, 0) is None
    assert judgment_subsets(prep, template, min(nz, nx)) is None  # a mesh not larger: the whole meshes


def test_modes_are_searched_once_when_needed_and_kept_in_the_state(symmetric_matcher, hand_matcher):
    _, _, m = symmetric_matcher
    # orientation="search" does not use them: a template is built without their search
    fresh = PGSEMatcher.from_state_dict({k: v for k, v in m.state_dict().items() if k not in ("modes", "modes_version")},
                                        orientation="search")
    assert int(fresh.modes_version) == -1 and fresh.modes.shape == (0, m.num_model_vertices)
    assert fresh(hand(0.08, jitter=0.2, seed=3, rects=SYMMETRIC_HAND_RECTS)[0]).info["template_modes"] is None
    modes = m.ensure_modes()
    sd = m.state_dict()
    assert modes.shape[0] > 0 and int(sd["modes_version"]) == MODES_VERSION
    assert torch.equal(fresh.ensure_modes(), modes)  # searched when asked, the same as any other search
    # written before the modes existed (with the symmetry buffer of older versions), or by another
    # version of their search: searched again where a setting needs them
    old = {k: v for k, v in sd.items() if k not in ("modes", "modes_version")}
    old["symmetry"] = m.symmetry
    old["_extra_state"] = {**sd["_extra_state"], "orientation": "search"}  # a setting that needs no modes
    again = PGSEMatcher.from_state_dict(old, orientation="modes")
    assert torch.equal(again.modes, modes) and torch.equal(again.symmetry, m.symmetry)
    other = {**sd, "modes": sd["modes"][:0], "modes_version": torch.tensor(MODES_VERSION - 1)}
    assert torch.equal(PGSEMatcher.from_state_dict(other, orientation="modes").modes, modes)
    loaded = PGSEMatcher.from_state_dict(sd, orientation="search")
    assert torch.equal(loaded.modes, modes)  # stored modes of this version are used as they are
    loaded.load_state_dict(old, strict=True)  # no unexpected "symmetry", no missing "modes"
    assert int(loaded.modes_version) == -1 and torch.equal(loaded.ensure_modes(), modes)
    empty = PGSEMatcher.from_state_dict({**sd, "modes": sd["modes"][:0]})  # "none found" is (0, N_X)
    assert empty.modes.shape == (0, m.num_model_vertices) and empty.symmetry.numel() == 0
    empty.load_state_dict(sd)  # shapes differ (their number varies): loads all the same
    assert torch.equal(empty.modes, modes)
    with pytest.raises(ValueError, match="modes"):
        PGSEMatcher.from_state_dict({**sd, "modes": sd["modes"][:, :5]})
    assert hand_matcher.symmetry.numel() == 0


def _polish(m, prep, v1, v2, conf):
    """The polish stage on solutions ``(n, K)`` of one data mesh (in place); returns the moves."""
    from pgse_torch.handedness.polish import polish

    return polish(m.handedness_context(), m.crf_batch([prep]), prep, v1, v2, conf)


def test_polish_repairs_a_half_mirrored_solution(symmetric_matcher):
    """LBP can return the palm matched right and the fingers mirrored (a seam across the shape):
    the polish step re-solves halves and thirds given the rest and must bring the consistent map back."""
    from pgse_torch.handedness.score import solution_orientation

    model, rx, m = symmetric_matcher
    fine, rz = hand(0.08, jitter=0.2, seed=3, rects=SYMMETRIC_HAND_RECTS)
    data = bend(fine, rz, thumb_radius=None)
    prep = m.prepare(data)
    batch = m.crf_batch([prep])
    to_work = {int(o): w for w, o in enumerate(m.model_index.tolist())}
    truth = ground_truth(rz, rx)[prep.prepared.index[prep.markers]]
    partner = ground_truth(np.c_[3.0 - rz[:, 0], rz[:, 1]], rx)[prep.prepared.index[prep.markers]]
    fingers = rz[prep.prepared.index[prep.markers], 1] > 1.4
    mixed = torch.tensor([to_work[int(p if f else t)] for t, p, f in zip(truth, partner, fingers)])
    assert fingers.sum() >= 5
    v1, v2 = mixed[None].clone(), mixed[None].clone()
    conf = torch.zeros(1, m.num_markers)
    before = batch.score(mixed)
    moves = _polish(m, prep, v1, v2, conf)[0]
    assert moves > 0
    assert batch.score(v2[0]) > before
    mi = m.model_index.numpy()
    solver = GeodesicSolver(model.vertices, model.faces)
    assert geodesic_errors(solver, mi[mixed.numpy()], truth).mean() > 3 * MEAN_BOUND  # the start is far off
    err = geodesic_errors(solver, mi[v2[0].numpy()], truth)
    assert err.mean() < MEAN_BOUND and np.quantile(err, 0.9) < P90_BOUND, err
    assert solution_orientation(prep, m.template, v2[0]) > 0.8
    # off: nothing moves
    off = PGSEMatcher.from_state_dict(m.state_dict(), polish=())
    v2b = mixed[None].clone()
    assert _polish(off, prep, mixed[None].clone(), v2b, conf) == [0]
    assert torch.equal(v2b[0], mixed)
    with pytest.raises(ValueError, match="polish"):
        PGSEMatcher.from_state_dict(m.state_dict(), polish=(1,))


def _bent_symmetric_hand(m, rx):
    """The bent symmetric hand prepared for ``m``: ``(prep, working id of each model vertex,
    each marker's true model vertex, its mirror partner, whether it is on a finger)``."""
    fine, rz = hand(0.08, jitter=0.2, seed=3, rects=SYMMETRIC_HAND_RECTS)
    prep = m.prepare(bend(fine, rz, thumb_radius=None))
    to_work = {int(o): w for w, o in enumerate(m.model_index.tolist())}
    at = prep.prepared.index[prep.markers]
    truth = ground_truth(rz, rx)[at]
    partner = ground_truth(np.c_[3.0 - rz[:, 0], rz[:, 1]], rx)[at]
    return prep, to_work, truth, partner, rz[at, 1] > 1.4


def test_polish_of_a_batch_equals_each_alone(symmetric_matcher):
    """The turn search polishes several solutions of one mesh as one LBP batch: each must end
    exactly as it would polished alone (LBP's meshes of a batch are independent)."""
    model, rx, m = symmetric_matcher
    prep, to_work, truth, partner, fingers = _bent_symmetric_hand(m, rx)
    starts = torch.stack([torch.tensor([to_work[int(p if f else t)] for t, p, f in zip(truth, partner, fingers)]),
                          torch.tensor([to_work[int(t if f else p)] for t, p, f in zip(truth, partner, fingers)]),
                          torch.tensor([to_work[int(p)] for p in partner])])
    v1, v2, conf = starts.clone(), starts.clone(), torch.zeros(len(starts), m.num_markers)
    moves = _polish(m, prep, v1, v2, conf)
    assert sum(moves) > 0
    for r in range(len(starts)):
        u1, u2, uc = starts[r:r + 1].clone(), starts[r:r + 1].clone(), torch.zeros(1, m.num_markers)
        assert _polish(m, prep, u1, u2, uc) == [moves[r]]
        assert torch.equal(u1[0], v1[r]) and torch.equal(u2[0], v2[r]) and torch.equal(uc[0], conf[r])


def test_polish_takes_its_earlier_result_for_the_same_solution(symmetric_matcher, monkeypatch):
    """Within one match a solution polished before (the turn search's restarts come back to
    earlier basins) is not solved again: the same vertices, moves and confidences (the new
    input's where no region moved) as a fresh polish would give."""
    import pgse_torch.handedness.polish as polish_module

    model, rx, m = symmetric_matcher
    prep, to_work, truth, partner, fingers = _bent_symmetric_hand(m, rx)
    start = torch.tensor([to_work[int(p if f else t)] for t, p, f in zip(truth, partner, fingers)])[None]
    ctx, batch = m.handedness_context(), m.crf_batch([prep])
    first = (start.clone(), start.clone(), torch.zeros(1, m.num_markers))
    moves = polish_module.polish(ctx, batch, prep, *first)
    assert moves[0] > 0
    calls = []
    monkeypatch.setattr(polish_module, "max_product_lbp", lambda *a, **k: calls.append(1))
    again = (start.clone(), start.clone(), torch.rand(1, m.num_markers))
    assert polish_module.polish(ctx, batch, prep, *again) == moves and not calls
    monkeypatch.undo()
    fresh = (start.clone(), start.clone(), again[2].clone())  # what the second call would have computed
    assert _polish(m, prep, *fresh) == moves
    for got, want in zip(again, fresh):
        assert torch.equal(got, want)


def test_the_isometry_fallback_decides_a_mirrored_answer_again(symmetric_matcher):
    """Where the default decision's answer has a refined map that scores mirrored, the stage
    decides again from the first answer by the isometry decision, and takes exactly the answer
    that orientation="isometry" gives; a right answer is left alone."""
    from pgse_torch.handedness.fallback import isometry_fallback
    from pgse_torch.handedness.score import solution_orientation
    from pgse_torch.rounds import Solution

    model, rx, m = symmetric_matcher
    m = PGSEMatcher.from_state_dict(m.state_dict(), orientation="search", isometry_fallback=True)
    fine, rz = hand(0.08, jitter=0.2, seed=3, rects=SYMMETRIC_HAND_RECTS)
    data = bend(fine, rz, thumb_radius=None)
    prep = m.prepare(data)
    batch, ctx = m.crf_batch([prep]), m.handedness_context()
    sol = ctx.rounds.solve(batch)
    _polish(m, prep, sol.v1, sol.v2, sol.conf)
    first = Solution(sol.v1.clone(), sol.v2.clone(), sol.conf.clone(), sol.r1, sol.r2)
    assert solution_orientation(prep, m.template, first.v2[0]) > 0.8
    # a right answer: nothing changes
    scores, infos, decided = np.array([0.9]), [{}], [None]
    kept = sol.v2.clone()
    isometry_fallback(ctx, sol, first, batch, [prep], scores, infos, decided, m.ensure_modes)
    assert infos[0]["fallback"] is False and torch.equal(sol.v2, kept) and decided[0].orientation >= 0.5
    # the default decision ended mirrored: the mirror partner of each marker's vertex
    to_work = {int(o): w for w, o in enumerate(m.model_index.tolist())}
    partner = ground_truth(np.c_[3.0 - rz[:, 0], rz[:, 1]], rx)[prep.prepared.index[prep.markers]]
    sol.v2[0] = torch.tensor([to_work[int(p)] for p in partner])
    scores, infos, decided = np.array([0.1]), [{}], [None]
    isometry_fallback(ctx, sol, first, batch, [prep], scores, infos, decided, m.ensure_modes)
    assert infos[0]["fallback"] is True and infos[0]["fallback_from_orientation"] < 0.5
    assert decided[0].orientation >= 0.5 and scores[0] == decided[0].orientation
    iso = PGSEMatcher.from_state_dict(m.state_dict(), orientation="isometry")(data)
    assert np.array_equal(m.model_index.numpy()[sol.v2[0].numpy()], iso.model_vertices)
    off = PGSEMatcher.from_state_dict(m.state_dict(), orientation="search", isometry_fallback=False)(data)
    on = m(data)
    assert not on.info["fallback"] and "fallback" not in off.info
    assert np.array_equal(on.dense, off.dense) and np.array_equal(on.model_vertices, off.model_vertices)


def _right_and_mirrored(symmetric_matcher):
    """The symmetric hand's bent copy prepared, the handedness context, LBP's answer (right: the
    data is not mirrored) and its mirror image (each marker at its mirror partner)."""
    model, rx, m = symmetric_matcher
    prep, to_work, _, partner, _ = _bent_symmetric_hand(m, rx)
    ctx = m.handedness_context()
    right = ctx.rounds.solve(m.crf_batch([prep])).v2[0]
    return m, prep, ctx, right, torch.tensor([to_work[int(p)] for p in partner])


def test_the_isometry_decision_stops_refining_a_mirrored_candidate_and_can_finish_it(symmetric_matcher):
    """A candidate whose map scores mirrored on the way is refined no further (it could not be
    taken); the others are refined exactly as without stopping, and the stopped one, finished,
    is the map, score and residual of never stopping."""
    from pgse_torch.handedness.isometry import finish_candidate, refined_candidates

    m, prep, ctx, right, mirrored = _right_and_mirrored(symmetric_matcher)
    schedule = ctx.refinement
    plain = refined_candidates(ctx, prep, [right, mirrored], schedule)
    stopped = refined_candidates(ctx, prep, [right, mirrored], schedule, stop_mirrored=True)
    assert plain[0].orientation >= 0.5 > plain[1].orientation
    assert not stopped[0].stopped and torch.equal(stopped[0].labels, plain[0].labels)
    assert (stopped[0].orientation, stopped[0].residual) == (plain[0].orientation, plain[0].residual)
    assert stopped[1].stopped and stopped[1].size < schedule[1] and np.isnan(stopped[1].residual)
    assert stopped[1].orientation < ctx.settings.refine_stop
    done = finish_candidate(ctx, prep, stopped[1], schedule)
    assert not done.stopped and torch.equal(done.labels, plain[1].labels)
    assert (done.orientation, done.residual) == (plain[1].orientation, plain[1].residual)


def test_stage_5_keeps_the_trilaterated_map_where_its_guard_refuses_the_decisions_map(symmetric_matcher):
    """A refined map handed over by the handedness decision that scores mirrored while the answer
    does not is refused: the dense labels are then the answer's trilaterated map, as computed
    without a handed-over map."""
    from pgse_torch.dense import solution_labels
    from pgse_torch.result import labels_on_original

    m, prep, ctx, right, mirrored = _right_and_mirrored(symmetric_matcher)
    fields = torch.from_numpy(prep.fields)
    mirrored_map = solution_labels(fields, m.geodesics, mirrored, m.dense_tau)[0]
    (labels, conf), info, _ = m.dense_map(prep, right, 0.9, refined=mirrored_map)
    assert info["refinement"] == "kept: refined map scores mirrored" and info["refined_orientation"] < 0.5
    want = labels_on_original(prep, m.model_index.numpy(), *solution_labels(fields, m.geodesics, right, m.dense_tau))
    assert np.array_equal(labels, want[0]) and np.array_equal(conf, want[1])


def test_the_hybrid_takes_a_clear_isometry_answer_and_searches_otherwise(symmetric_matcher, monkeypatch):
    """orientation="hybrid" on the symmetric hand (a template with modes): where the isometry
    decision's answer counts as clear it is the answer (orientation="isometry"'s labels); where it
    does not, the search decides from the same first answer and its answer is taken (the default's
    labels with the fallback off, as the search's answer keeps the orientation here)."""
    from pgse_torch.handedness import hybrid

    model, rx, m = symmetric_matcher
    fine, rz = hand(0.08, jitter=0.2, seed=3, rects=SYMMETRIC_HAND_RECTS)
    data = bend(fine, rz, thumb_radius=None)
    hm = PGSEMatcher.from_state_dict(m.state_dict(), orientation="hybrid")  # searches the modes
    sd = hm.state_dict()
    assert hm.modes.shape[0] > 0
    monkeypatch.setattr(hybrid, "is_clear", lambda *args: True)  # every answer is clear
    res = PGSEMatcher.from_state_dict(sd, orientation="hybrid")(data)
    iso = PGSEMatcher.from_state_dict(sd, orientation="isometry")(data)
    assert res.info["hybrid_decision"] == "isometry" and not any(k.startswith("search_") for k in res.info)
    assert np.array_equal(res.dense, iso.dense) and res.orientation == iso.orientation
    monkeypatch.setattr(hybrid, "is_clear", lambda *args: False)  # none is
    res = PGSEMatcher.from_state_dict(sd, orientation="hybrid")(data)
    search = PGSEMatcher.from_state_dict(sd, orientation="search", isometry_fallback=False)(data)
    assert res.info["hybrid_decision"] == "search" and res.info["search_turn_searched"]
    assert res.info["search_refined_orientation"] >= 0.5 and res.orientation > 0.8
    assert np.array_equal(res.dense, search.dense) and np.array_equal(res.model_vertices, search.model_vertices)
    truth = ground_truth(rz, rx)
    err = marker_errors(model, res, truth)
    assert err.mean() < MEAN_BOUND, err


def test_a_mesh_gets_the_same_labels_whatever_the_process_matched_before(hand_pair, hand_matcher):
    """Labels depend on the inputs and the settings only: a mesh matched again after another one in
    the same process (a labelling worker's life) gets the same bits."""
    _, data, _ = hand_pair
    first = hand_matcher(data)
    hand_matcher(hand(0.09, jitter=0.2, seed=5, name="other")[0])
    again = hand_matcher(data)
    assert np.array_equal(first.model_vertices, again.model_vertices) and np.array_equal(first.dense, again.dense)
    assert first.orientation == again.orientation


def test_the_template_spectrum_is_kept_with_the_template(hand_pair, hand_matcher, tmp_path):
    """The eigenpairs (the WKS's and the refinement's basis) are stored with the template, so a
    process that loads it does not solve the eigenproblem again, and the labels are the same bits;
    a state written before they were kept loads and computes them."""
    from pgse_torch.descriptors import unit_area_spectrum
    from pgse_torch.matcher import SPECTRUM_KEYS

    model, data, _ = hand_pair
    m = PGSEMatcher.from_mesh(model, num_model_samples=80, num_markers=40, workers=1, cache_dir=tmp_path)
    sd = m.state_dict()
    assert sd["spectrum_vectors"].shape == (m.num_model_vertices, sd["spectrum_values"].shape[0]) > (0, 0)
    fresh = unit_area_spectrum(m.template.vertices, m.template.faces, name="template")
    assert np.array_equal(sd["spectrum_vectors"].numpy(), fresh.vectors)
    cached = PGSEMatcher.from_mesh(model, num_model_samples=80, num_markers=40, workers=1, cache_dir=tmp_path)
    assert cached.template.spectrum().vectors is not None and torch.equal(cached.spectrum_vectors, sd["spectrum_vectors"])
    old = {k: v for k, v in sd.items() if k not in SPECTRUM_KEYS}
    again = PGSEMatcher.from_state_dict(old)
    assert again.spectrum_values.numel() == 0
    a, b = cached(data), again(data)
    assert np.array_equal(a.dense, b.dense) and np.array_equal(a.model_vertices, b.model_vertices)
    loaded = PGSEMatcher.from_state_dict(sd)
    loaded.load_state_dict(old)  # no missing keys: computed when needed
    assert loaded.spectrum_values.numel() == 0 and np.array_equal(loaded.ensure_spectrum().vectors, fresh.vectors)
