"""Front/back: the signed mean curvature, the curvature discrepancy of a dense map, the
decision among the template modes' images (the default) and the older turn search
(``orientation="search"``)."""

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from pgse_torch import PGSEMatcher
from pgse_torch.geodesics import GeodesicSolver
from pgse_torch.handedness.curvature import curvature_discrepancy, curvature_range, mean_curvature
from pgse_torch.mesh import vertex_areas
from pgse_torch.metrics import geodesic_errors

MEAN_BOUND = 0.05  # as in test_matcher: about one model edge


def _sphere(subdivisions=3, radius=1.0):
    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(s.vertices, np.float64), np.asarray(s.faces, np.int64)


def test_mean_curvature_of_a_sphere_is_constant_positive_and_scale_free():
    v, f = _sphere()
    h = mean_curvature(v, f, time=0.0)
    # unit area: radius 1 / sqrt(4 pi), H = 1 / radius; the lumped mass is off at the 12
    # valence-5 vertices (+14%), which the heat smoothing spreads out
    ref = np.sqrt(4 * np.pi)
    assert abs(np.median(h) / ref - 1) < 0.01 and np.allclose(h, ref, rtol=0.15), (h.min(), h.max())
    assert np.allclose(mean_curvature(v, f), ref, rtol=0.03)
    assert np.allclose(mean_curvature(5.0 * v + 2.0, f), mean_curvature(v, f), atol=1e-6)
    assert np.allclose(mean_curvature(v, f[:, ::-1]), -mean_curvature(v, f), atol=1e-9)  # inward: sign flips


def _bump_and_dent(height=0.35, width=0.35):
    """An ellipsoid with a bump on its +z side and a dent of the same profile on its -z side.

    The 180-degree turn about the long (x) axis maps the bump onto the dent: a bump and a dent of
    one profile have (nearly) the same intrinsic geometry, so geodesics and the WKS barely see the
    turn; the sign of the mean curvature does."""
    v, f = _sphere(4)
    base = v * np.array([2.0, 1.0, 1.0])
    out = base.copy()
    for pole, sign in ((np.array([0.0, 0.0, 1.0]), 1.0), (np.array([0.0, 0.0, -1.0]), -1.0)):
        d2 = ((v - pole) ** 2).sum(1)
        out += sign * height * np.exp(-d2 / (2 * width**2))[:, None] * v
    return out, f, base


def test_curvature_discrepancy_sees_the_turn_that_geodesics_do_not():
    v, f, base = _bump_and_dent()
    h = mean_curvature(v, f)
    a = vertex_areas(v, f)
    ident = np.arange(len(v))
    turned = cKDTree(base).query(base * np.array([1.0, -1.0, -1.0]))[1]  # (x, y, z) -> (x, -y, -z)
    assert curvature_discrepancy(h, h, ident, a) == 0.0
    # the turn is a symmetry of the ellipsoid: without the bump and the dent it costs ~nothing
    hb = mean_curvature(base, f)
    assert curvature_discrepancy(hb, hb, turned, vertex_areas(base, f)) < 0.02
    assert curvature_discrepancy(h, h, turned, a) > 25 * curvature_discrepancy(hb, hb, turned, vertex_areas(base, f))
    raw = mean_curvature(v, f, time=0.0)
    top, bottom = np.argmax(base[:, 2]), np.argmin(base[:, 2])
    assert raw[top] > 0 > raw[bottom] and h[top] > h[bottom]  # the bump bulges out, the dent hollows in


def test_tolerant_discrepancy_forgives_a_small_shift_not_the_turn():
    v, f, base = _bump_and_dent()
    h = mean_curvature(v, f)
    a = vertex_areas(v, f)
    g = GeodesicSolver(v, f, backend="dijkstra").all_pairs()
    g = g / g.max()
    lo, hi = curvature_range(h, g, 0.03, chunk=97)  # a chunk that does not divide N
    assert np.all(lo <= h) and np.all(h <= hi) and np.all(lo < hi)
    # the range is the min / max over the geodesic disc (checked on a few rows against a direct loop)
    for i in (0, 5, 300):
        near = g[i] <= 0.03
        assert lo[i] == h[near].min() and hi[i] == h[near].max()
    assert curvature_range(h, g, 0.0)[0].tolist() == h.tolist()  # radius 0: the curvature itself
    # a map off by about one edge: the plain discrepancy counts it, the tolerant one barely
    nb = np.array([np.argsort(np.where(g[i] > 0, g[i], np.inf))[0] for i in range(len(v))])
    plain, tolerant = (curvature_discrepancy(h, h, nb, a, model_range=r) for r in (None, (lo, hi)))
    assert tolerant < 0.2 * plain
    turned = cKDTree(base).query(base * np.array([1.0, -1.0, -1.0]))[1]
    assert curvature_discrepancy(h, h, turned, a, model_range=(lo, hi)) > 10 * max(plain, 1e-3)
    assert curvature_discrepancy(h, h, np.arange(len(v)), a, model_range=(lo, hi)) == 0.0


def test_the_rigid_judge_sees_the_turn_and_forgives_a_rotation():
    """``turn_judge="rigid"``'s misfit (:func:`patch_misfit`): the plain ellipsoid's turn is a proper
    rotation, which fits every patch; with a bump on one side and a dent on the other the turned
    map lays the bump's patches on the dent's, which no proper rotation fits."""
    from pgse_torch.handedness.rigidity import patch_misfit

    v, f, base = _bump_and_dent()
    turned = cKDTree(base).query(base * np.array([1.0, -1.0, -1.0]))[1]
    markers = [int(np.argmax(base[:, 2])), int(np.argmin(base[:, 2])), int(np.argmax(base[:, 0]))]
    fields = np.stack([GeodesicSolver(v, f, backend="dijkstra").distances(m) for m in markers])
    fields /= fields.max()
    ident = np.arange(len(v))
    assert patch_misfit(v, v, fields, ident, 0.15) < 1e-9
    plain = patch_misfit(base, base, fields, turned, 0.15)
    assert plain < 1e-3
    assert patch_misfit(v, v, fields, turned, 0.15) > 0.03  # 0.069 (0.022 with reflections allowed)


def test_the_turn_search_can_judge_rigidity(hand_pair, hand_matcher):
    """``turn_judge="rigid"``: the same candidates as the curvature judge's, judged by their patches'
    misfit to a proper rotation (at most 2); the answer keeps the error bound."""
    model, data, truth = hand_pair
    base = PGSEMatcher.from_state_dict(hand_matcher.state_dict(), orientation="search")(data).info
    m = PGSEMatcher.from_state_dict(hand_matcher.state_dict(), orientation="search", turn_judge="rigid")
    assert m.settings()["turn_judge"] == "rigid"
    from pgse_torch.template_cache import label_key
    assert label_key(m) != label_key(hand_matcher)  # labels cached under one judge are not the other's
    res = m(data)
    info = res.info
    assert info["turn_orientations"] == base["turn_orientations"]
    judged = [d for d in info["turn_discrepancies"] if not np.isnan(d)]
    assert 0 <= info["curvature_discrepancy"] <= 2 and all(0 <= d <= 2 for d in judged)
    err = geodesic_errors(GeodesicSolver(model.vertices, model.faces), res.model_vertices, truth[res.markers])
    assert err.mean() < MEAN_BOUND, err
    with pytest.raises(ValueError, match="turn_judge"):
        PGSEMatcher.from_state_dict(hand_matcher.state_dict(), turn_judge="nope")


def test_the_modes_decision_keeps_a_right_answer_and_reports(hand_pair, hand_matcher):
    model, data, truth = hand_pair
    m = PGSEMatcher.from_state_dict(hand_matcher.state_dict(), orientation="modes")
    assert m.settings()["turn_search"] is True  # the default
    res = m(data)
    n = res.info["handedness_candidates"]
    assert n == 1 + m.modes.shape[0] == res.info["template_modes"] + 1
    assert len(res.info["handedness_orientations"]) == len(res.info["handedness_discrepancies"]) == n
    assert res.info["handedness_reversing"][0] is False and len(res.info["handedness_reversing"]) == n
    assert res.info["handedness_choice"] == 0 and not res.info["handedness_switched"]
    assert res.info["orientation_first"] == pytest.approx(res.info["orientation_markers"])
    assert res.info["curvature_discrepancy"] == pytest.approx(res.info["handedness_discrepancies"][0], abs=1e-5)
    err = geodesic_errors(GeodesicSolver(model.vertices, model.faces), res.model_vertices, truth[res.markers])
    assert err.mean() < MEAN_BOUND, err
    off = PGSEMatcher.from_state_dict(hand_matcher.state_dict(), orientation="modes", turn_search=False)(data)
    assert all(np.isnan(f) for f in off.info["handedness_discrepancies"])  # no curvature judge
    assert np.array_equal(off.model_vertices, res.model_vertices)


def test_pick_candidate_takes_the_side_then_the_best_fit():
    from pgse_torch.handedness.decision import pick_candidate
    nan = float("nan")
    rev = [False, False, True]  # the first answer, a turn's image, a mirror's image
    # the first answer keeps the orientation: its side; of it, the best curvature fit
    assert pick_candidate([0.8, 0.75, 0.3], [2.0, 1.0, nan], rev, 0.5) == 1
    assert pick_candidate([0.8, 0.75, 0.3], [1.0, 2.0, nan], rev, 0.5) == 0
    # a mirror's image scoring 0.57 does not beat a first answer scoring 0.81, however it fits
    assert pick_candidate([0.81, 0.4, 0.57], [1.5, nan, 1.2], rev, 0.5) == 0
    # a half-mirrored answer (near 0.5) keeps its side: its images are mixtures too
    assert pick_candidate([0.51, 0.42, 0.54, 0.57], [1.0, nan, 0.5, 0.4], [False, False, True, True], 0.5) == 0
    # a mirrored first answer: the mirror's side wins, fit or not
    assert pick_candidate([0.3, 0.35, 0.7], [nan, nan, 9.0], rev, 0.5) == 2
    assert pick_candidate([0.3, 0.35, 0.7], [nan, nan, nan], rev, 0.5) == 2
    # a turn image that scores mirrored is never judged in; nothing oriented: the first answer stays
    assert pick_candidate([0.8, 0.45, 0.2], [1.0, 0.1, nan], rev, 0.5) == 0
    assert pick_candidate([0.3, 0.2, 0.4], [nan, nan, nan], rev, 0.5) == 0
    assert pick_candidate([0.9], [1.0], [False], 0.5) == 0  # a template without modes
    # ties go to the earlier candidate (the first answer)
    assert pick_candidate([0.8, 0.8, 0.1], [1.0, 1.0, nan], rev, 0.5) == 0
    # with a margin, each side's own candidate (the first answer; the mirror's image) stays unless
    # another fits clearly better: a turn, or the front/back mirror (3) of a front/back-mirrored answer
    rev4 = [False, False, True, True]
    assert pick_candidate([0.8, 0.75, 0.3, 0.2], [1.0, 0.96, nan, nan], rev4, 0.5, [0, 2], 0.06) == 0
    assert pick_candidate([0.8, 0.75, 0.3, 0.2], [1.0, 0.9, nan, nan], rev4, 0.5, [0, 2], 0.06) == 1
    assert pick_candidate([0.3, 0.3, 0.71, 0.72], [nan, nan, 9.1, 8.8], rev4, 0.5, [0, 2], 0.06) == 2
    assert pick_candidate([0.2, 0.3, 0.79, 0.71], [nan, nan, 1.65, 1.33], rev4, 0.5, [0, 2], 0.06) == 3
    # the side's own candidate scoring mirrored is not judged: the best fit of the rest
    assert pick_candidate([0.2, 0.3, 0.45, 0.71], [nan, nan, nan, 2.0], rev4, 0.5, [0, 2], 0.06) == 3


def test_a_turn_needs_the_curvature_and_the_crf_or_a_clear_curvature_verdict():
    from pgse_torch.handedness.decision import turn_confirmed
    assert turn_confirmed(0.93, -10.0, 1.0, -10.0, 0.05)  # 7% better, as probable
    assert not turn_confirmed(0.93, -10.1, 1.0, -10.0, 0.05)  # 7% better, less probable
    assert turn_confirmed(0.85, -10.1, 1.0, -10.0, 0.05)  # 15% better: the curvature decides
    assert not turn_confirmed(0.97, -9.0, 1.0, -10.0, 0.05)  # 3% better: not enough, however probable


def test_turn_search_keeps_a_right_answer_and_reports(hand_pair, hand_matcher):
    model, data, truth = hand_pair
    m = PGSEMatcher.from_state_dict(hand_matcher.state_dict(), orientation="search")
    assert m.settings()["turn_search"] is True  # the default
    res = m(data)
    assert res.info["turn_searched"] and res.info["turn_candidates"] >= 0
    assert set(res.info) >= {"turn_switched", "turn_ratio", "curvature_discrepancy", "orientation_before_turn",
                             "curvature_discrepancy_before_turn", "turn_choice", "turn_orientations", "turn_discrepancies"}
    n = res.info["turn_candidates"]
    assert len(res.info["turn_orientations"]) == len(res.info["turn_discrepancies"]) == n
    assert (res.info["turn_choice"] >= 0) == res.info["turn_switched"] and res.info["turn_choice"] < n
    assert res.info["orientation_before_turn"] == pytest.approx(res.info["orientation_markers"]) or res.info["turn_switched"]
    assert np.isnan(res.info["turn_ratio"]) or res.info["turn_ratio"] > 0
    err = geodesic_errors(GeodesicSolver(model.vertices, model.faces), res.model_vertices, truth[res.markers])
    assert err.mean() < MEAN_BOUND, err
    off = PGSEMatcher.from_state_dict(hand_matcher.state_dict(), orientation="search", turn_search=False)
    assert "turn_searched" not in off(data).info


def test_turn_margin_validated(hand_matcher):
    with pytest.raises(ValueError, match="turn_margin"):
        PGSEMatcher.from_state_dict(hand_matcher.state_dict(), turn_margin=1.5)


def test_turn_choice_needs_a_clearly_better_fit():
    from pgse_torch.handedness.turn import turn_choice as _turn_choice
    # the answer stays unless a candidate fits the curvature clearly better
    assert _turn_choice(1.0, {}, 0.05) is None
    assert _turn_choice(1.0, {3: 0.97}, 0.05) is None
    assert _turn_choice(1.0, {3: 0.97, 5: 0.9}, 0.05) == 5
    # a tie, or a worse fit, never replaces it (an answer that scores mirrored stays flagged)
    assert _turn_choice(1.0, {2: 1.0}, 0.05) is None
    assert _turn_choice(1.0, {2: 1.03}, 0.05) is None
    assert _turn_choice(1.0, {2: 1.2, 4: 0.5}, 0.0) == 4
    assert _turn_choice(1.0, {2: 1.0}, 0.0) is None


def test_mirror_exit_needs_a_rival_it_beats():
    from pgse_torch.handedness.turn import mirror_exit as _mirror_exit
    basin = {1: "T", 2: "T", 3: "turn", 4: "turn"}

    def apart(s, t):
        return basin[s] != basin[t]
    assert _mirror_exit({}, apart, 0.05) is None
    # the best fit beats a candidate of the other basin clearly: taken (michael0 -> michael2)
    assert _mirror_exit({1: 0.93, 3: 5.4, 4: 6.0}, apart, 0.05) == 1
    # only its own basin to compare with, or a rival it does not clearly beat: the answer stays
    assert _mirror_exit({3: 1.05}, apart, 0.05) is None
    assert _mirror_exit({1: 0.93, 2: 2.0}, apart, 0.05) is None
    assert _mirror_exit({1: 1.0, 3: 1.03}, apart, 0.05) is None
    assert _mirror_exit({1: 1.0, 3: 1.03}, apart, 0.0) == 1


def test_flip_restart_mask_keeps_markers_in_the_annulus():
    import torch

    from pgse_torch.handedness.turn import flip_restart_mask as _flip_restart_mask
    d = torch.tensor([[0.00, 0.03, 0.10, 0.30],   # the anchor: held at state 3, whatever d says
                      [0.01, 0.06, 0.20, 0.50],   # keeps 0.06 and 0.20 (inside 0.05..0.22)
                      [0.30, 0.40, 0.02, 0.50],   # nothing in the annulus: only the nearest goes
                      [0.07, 0.08, 0.09, 0.30]])  # the nearest (0.07) goes though it is in the annulus
    m = _flip_restart_mask(d, anchor=0, state=3, inner=0.05, outer=0.22)
    assert m.tolist() == [[False, False, False, True],
                          [False, True, True, False],
                          [True, True, False, True],
                          [False, True, True, False]]


def test_the_isometry_decision_keeps_a_right_answer_and_reports(hand_pair, hand_matcher):
    model, data, truth = hand_pair
    m = PGSEMatcher.from_state_dict(hand_matcher.state_dict(), orientation="isometry")
    res = m(data)
    n = res.info["handedness_candidates"]
    assert n == 1 + m.modes.shape[0] == res.info["template_modes"] + 1
    assert len(res.info["handedness_orientations"]) == len(res.info["handedness_residuals"]) == n
    assert len(res.info["handedness_markers_orientations"]) == n
    assert res.info["handedness_choice"] == 0 and not res.info["handedness_switched"]
    assert not res.info["orientation_searched"] and "turn_searched" not in res.info  # no turn search
    # the answer's score is its refined map's, and the refinement is the decision's own map
    assert res.orientation == pytest.approx(res.info["handedness_orientations"][0], abs=1e-4)
    assert res.orientation == pytest.approx(res.info["refined_orientation"]) and res.info["refinement"] == "zoomout"
    err = geodesic_errors(GeodesicSolver(model.vertices, model.faces), res.model_vertices, truth[res.markers])
    assert err.mean() < MEAN_BOUND, err


def test_the_isometry_decision_searches_where_no_candidate_keeps_the_orientation(hand_pair, hand_matcher):
    """A data mesh that is the model's mirror image (faces reversed, so it stays outward): every
    near-right map reverses the orientation, no candidate passes, so the orientation search runs
    (it used to be skipped under orientation="isometry") and the decision is made again."""
    from pgse_torch.synthetic import mirror

    model, _, _ = hand_pair
    mirrored = mirror(model, name="mirror")
    m = PGSEMatcher.from_state_dict(hand_matcher.state_dict(), orientation="isometry")
    res = m(mirrored)
    assert res.info["orientation_searched"]
    assert "handedness_first_orientations" in res.info  # decided twice: first answers, then the search's
    assert max(res.info["handedness_first_orientations"]) < 0.5


def test_pick_isometric_takes_the_oriented_candidate_nearest_an_isometry():
    from pgse_torch.handedness.isometry import pick_isometric
    nan = float("nan")
    # the mirror's image is out (orientation), of the rest the smaller residual wins: a turned answer
    assert pick_isometric([0.8, 0.75, 0.3], [0.27, 0.25, nan], 0.5) == 1
    assert pick_isometric([0.8, 0.75, 0.3], [0.25, 0.27, nan], 0.5) == 0
    # a mirrored first answer: its mirror image and that image's turn; the nearer isometry wins
    assert pick_isometric([0.3, 0.35, 0.7, 0.69], [nan, nan, 0.27, 0.30], 0.5) == 2
    # ties go to the earlier candidate; nothing keeps the orientation: -1 (the search's turn)
    assert pick_isometric([0.8, 0.8], [0.2, 0.2], 0.5) == 0
    assert pick_isometric([0.3, 0.2, 0.4], [nan, nan, nan], 0.5) == -1
    assert pick_isometric([0.9], [0.3], 0.5) == 0  # a template without modes


def test_the_isometry_margin_reads_the_decisions_candidates():
    from pgse_torch.handedness.hybrid import is_clear, isometry_margin

    info = {"handedness_choice": 1, "handedness_orientations": [0.9, 0.95, 0.2, 0.8],
            "handedness_residuals": [0.30, 0.25, 0.10, 0.26]}
    assert isometry_margin(info) == pytest.approx(0.04)  # 0.26 vs 0.25; the mirrored 0.10 is not a rival
    assert is_clear(info, 0.95, 3, 0.85, 0.02) and not is_clear(info, 0.95, 3, 0.85, 0.05)
    assert not is_clear(info, 0.8, 3, 0.85, 0.02) and not is_clear(info, 0.95, 0, 0.85, 0.02)
    assert isometry_margin({**info, "handedness_orientations": [0.1, 0.95, 0.2, 0.3]}) == float("inf")
    assert np.isnan(isometry_margin({**info, "handedness_choice": -1}))
