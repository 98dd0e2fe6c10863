"""The orientation at the template's extremities (:mod:`pgse_torch.handedness.chirality`)."""

import numpy as np
import pytest
import trimesh

from pgse_torch import PGSEMatcher
from pgse_torch.handedness import isometry
from pgse_torch.handedness.chirality import (
    CHIRALITY_FLAG,
    CHIRALITY_GAP,
    CHIRALITY_TIE,
    best_chirality,
    chirality_flagged,
    extremities,
    is_outread,
    is_turned,
    local_orientation,
    map_chirality,
)
from pgse_torch.handedness.score import vertex_normals
from pgse_torch.handedness.settings import HandednessSettings
from pgse_torch.hub import working_ids
from pgse_torch.labels import label_arrays
from pgse_torch.result import MatchResult
from pgse_torch.synthetic import mirror
from pgse_torch.template_cache import label_key


def _rotation(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def sphere():
    m = trimesh.creation.icosphere(subdivisions=3)
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def test_a_rotation_keeps_the_local_orientation_and_a_reflection_reverses_it(sphere):
    v, f = sphere
    n = vertex_normals(v, f)
    ids = np.arange(len(v))
    turned = v @ _rotation(np.pi).T  # a turn is a rotation: it keeps the sense everywhere
    c = local_orientation(v, n, turned, vertex_normals(turned, f), ids, radius=0.3)
    assert np.isfinite(c).all() and c.min() > 0.99
    mv, mf = v * np.array([-1.0, 1.0, 1.0]), f[:, ::-1]  # the mirror image, normals still outward
    c = local_orientation(v, n, mv, vertex_normals(mv, mf), ids, radius=0.3)
    assert np.isfinite(c).all() and c.max() < -0.99
    # a map that collapses everything onto one vertex has no local orientation
    c = local_orientation(v, n, v, n, np.zeros(len(v), np.int64), radius=0.3, at=np.arange(5))
    assert np.isnan(c).all()


def test_too_few_neighbours_leave_the_orientation_unmeasured(sphere):
    v, f = sphere
    c = local_orientation(v, vertex_normals(v, f), v, vertex_normals(v, f), np.arange(len(v)), radius=1e-6)
    assert np.isnan(c).all()


def test_the_extremities_are_the_ends_of_an_elongated_shape():
    m = trimesh.creation.capsule(height=4.0, radius=0.5, count=[16, 16])
    v = np.asarray(m.vertices, float)
    d = np.linalg.norm(v[:, None] - v[None], axis=-1)  # any distance matrix: here Euclidean
    ends = extremities(d)
    z = np.abs(v[:, 2] - v[:, 2].mean())
    assert ends[z > 2.4].all() and not ends[z < 1.0].any()
    assert not extremities(np.zeros((4, 4))).any()  # no spread: no extremity


def test_a_mirrored_map_of_the_hand_reads_reversed_at_the_fingers(hand_pair, hand_matcher):
    model, data, truth = hand_pair
    idx = hand_matcher.model_index.numpy()
    prep = hand_matcher.prepare(data)
    right = working_ids(idx, truth[prep.prepared.index])
    kept = map_chirality(prep, hand_matcher.template, right)
    assert kept > 0.5 and not is_turned(kept)
    flipped = hand_matcher.prepare(mirror(data))  # the same map, on the mirror image of the data
    reversed_ = map_chirality(flipped, hand_matcher.template, working_ids(idx, truth[flipped.prepared.index]))
    assert reversed_ < -0.5 and is_turned(reversed_)


def test_every_match_reports_it_and_the_flag_reads_it(hand_pair, hand_matcher):
    result = hand_matcher(hand_pair[1])
    assert result.info["chirality"] > CHIRALITY_FLAG and not result.flagged
    assert np.float32(result.info["chirality"]) == result.to_npz_dict()["chirality"]
    assert label_arrays(result)["chirality"] == np.float32(result.info["chirality"])
    base = dict(markers=result.markers, model_vertices=result.model_vertices, confidence=result.confidence,
                round1_model_vertices=result.round1_model_vertices, orientation=0.9)
    assert MatchResult(**base, info={"chirality": CHIRALITY_FLAG - 0.1}).flagged  # whole-body score fine, turned
    assert result.info["chirality_best"] == best_chirality(result.info) >= result.info["chirality"]
    assert np.float32(result.info["chirality_best"]) == result.to_npz_dict()["chirality_best"]
    # a candidate the decision refined reads far better at the extremities: the answer may be turned
    assert MatchResult(**base, info={"chirality": 0.0, "chirality_best": CHIRALITY_GAP + 0.05}).flagged
    assert not MatchResult(**base, info={"chirality": 0.0, "chirality_best": CHIRALITY_GAP - 0.05}).flagged
    assert not MatchResult(**base, info={"chirality": float("nan")}).flagged  # not measurable: no flag
    assert not MatchResult(**base, info={}).flagged


def test_turn_check_is_the_default_and_can_be_turned_off(hand_pair, hand_matcher):
    on = PGSEMatcher.from_state_dict(hand_matcher.state_dict(), turn_check=True)
    off = PGSEMatcher.from_state_dict(hand_matcher.state_dict(), turn_check=False)
    assert hand_matcher.config.turn_check and label_key(on) == label_key(hand_matcher) != label_key(off)
    result = on(hand_pair[1])
    chir = result.info["handedness_chirality"]  # every candidate that could be taken, measured
    assert len(chir) == result.info["handedness_candidates"] and not is_turned(chir[result.info["handedness_choice"]])
    plain = off(hand_pair[1])
    assert "handedness_chirality" not in plain.info
    assert np.array_equal(result.dense, plain.dense)  # the hand's answer is not turned: the same labels


def test_the_best_reading_and_the_flag_from_the_info():
    assert best_chirality({"chirality": 0.1, "handedness_chirality": [float("nan"), 0.5, -0.3]}) == 0.5
    assert best_chirality({"chirality": 0.1}) == 0.1
    assert np.isnan(best_chirality({"chirality": float("nan"), "handedness_chirality": [float("nan")]}))
    assert is_outread(0.0, CHIRALITY_GAP + 0.01) and not is_outread(0.0, CHIRALITY_GAP - 0.01)
    assert not is_outread(float("nan"), 1.0) and not is_outread(0.0, float("nan"))
    assert chirality_flagged({"chirality": CHIRALITY_FLAG - 0.01})
    assert not chirality_flagged({"chirality": 0.3, "chirality_best": 0.45})
    assert chirality_flagged({"chirality": 0.1, "chirality_best": 0.45})


class _Candidate:
    def __init__(self, reading: float):
        self.labels = reading  # turned_out hands the labels to map_chirality, patched to read them back


@pytest.mark.parametrize("keys, chir, expected", [
    # residuals tie: the candidate out-read at the extremities is turned, the other is taken
    ([1.0, 1.0 + CHIRALITY_TIE / 2], [0.05, 0.05 + CHIRALITY_GAP + 0.05], [-1.0, 0.8]),
    # the rival's residual is far larger: the isometry tells them apart, the reading does not decide
    ([1.0, 1.0 + 2 * CHIRALITY_TIE], [0.05, 0.05 + CHIRALITY_GAP + 0.05], [0.9, 0.8]),
    # a small difference in the reading decides nothing
    ([1.0, 1.01], [0.05, 0.05 + CHIRALITY_GAP - 0.05], [0.9, 0.8]),
    # reversed at the extremities: turned whatever the residuals
    ([1.0, 3.0], [CHIRALITY_FLAG - 0.1, 0.3], [-1.0, 0.8]),
    # every candidate turned: none is set aside (the pick reads the orientation as it is)
    ([1.0, 1.01], [CHIRALITY_FLAG - 0.3, CHIRALITY_FLAG - 0.1], [0.9, 0.8]),
])
def test_between_candidates_the_isometry_cannot_tell_apart_the_extremities_decide(monkeypatch, keys, chir, expected):
    monkeypatch.setattr(isometry, "map_chirality", lambda prep, template, labels: labels)
    ctx = type("Ctx", (), {"settings": HandednessSettings(), "template": None})()
    info: dict = {}
    out = isometry.turned_out(ctx, None, [_Candidate(c) for c in chir], [0.9, 0.8], keys, info)
    assert out == expected and info["handedness_chirality"] == [round(c, 4) for c in chir]
