"""The hub's second opinion (:mod:`pgse_torch.hub`): the data carried to the target through a third
template, and the flag where the two routes disagree."""

import dataclasses

import numpy as np
import pytest
import torch

from pgse_torch import PGSEMatcher
from pgse_torch.geodesics import GeodesicSolver
from pgse_torch.hub import HUB_FLAG, HubCheck, nearest_preimage, working_ids
from pgse_torch.metrics import geodesic_errors
from pgse_torch.synthetic import hand

# two legs of about one model edge each (0.042 in these units, test_matcher's MEAN_BOUND): the
# carried map stays within two edges on average
CARRIED_BOUND = 0.1


@pytest.fixture(scope="module")
def hub_check(hand_pair, hand_matcher):
    """A hub: another flat hand, triangulated otherwise (jittered, spacing 0.09)."""
    hub_mesh, _ = hand(0.09, jitter=0.25, seed=3, name="hub")
    hub = PGSEMatcher.from_mesh(hub_mesh, num_model_samples=80, num_markers=40, workers=1)
    return HubCheck(hand_matcher, hub)


def test_working_ids_and_the_nearest_preimage():
    assert working_ids(np.array([5, 2, 9]), np.array([9, 5, 5, 2])).tolist() == [2, 0, 0, 1]
    with pytest.raises(ValueError, match="not working vertices"):
        working_ids(np.array([5, 2, 9]), np.array([3]))
    # a path of 4 hub vertices; the target's 3 working vertices land on hub vertices 0, 3, 3
    x = torch.arange(4.0)
    G = (x[:, None] - x[None]).abs()
    assert nearest_preimage(G, np.array([0, 3, 3])).tolist() == [0, 0, 1, 1]  # ties: the first; then the first of 3's


def test_the_hub_carries_the_data_to_the_target_and_agrees(hand_pair, hand_matcher, hub_check):
    model, data, truth = hand_pair
    assert hub_check.shares_preparation
    result, opinion = hub_check.match(data)
    plain = hand_matcher(data)
    assert np.array_equal(result.dense, plain.dense) and np.array_equal(result.markers, plain.markers)
    assert opinion.labels.shape == (data.vertices.shape[0],) and opinion.labels.dtype == np.int64
    m = result.markers
    err = geodesic_errors(GeodesicSolver(model.vertices, model.faces), opinion.labels[m], truth[m])
    assert err.mean() < CARRIED_BOUND, err
    assert 0 <= opinion.disagreement <= HUB_FLAG and not opinion.flagged
    again = hub_check(data, result)  # from the mesh, prepared again by the hub: the same opinion
    assert np.array_equal(again.labels, opinion.labels) and again.disagreement == pytest.approx(opinion.disagreement)
    given = HubCheck(hand_matcher, hub_check.hub, maps=hub_check.maps())  # the template's map given, not computed
    assert np.array_equal(given(data, result).labels, opinion.labels)
    with pytest.raises(ValueError, match="1 maps of the template onto its hubs for 2 hubs"):
        HubCheck(hand_matcher, hub_check.hub, hub_check.hub, maps=hub_check.maps())
    with pytest.raises(ValueError, match="a hub is the template itself"):
        HubCheck(hand_matcher, PGSEMatcher.from_state_dict(hand_matcher.state_dict(), num_markers=30))


def test_the_hub_flags_an_answer_it_disagrees_with(hand_pair, hand_matcher, hub_check):
    """An answer that sends every vertex to the template vertex farthest from the direct image
    (a wrong answer the hub does not share) is flagged."""
    _, data, _ = hand_pair
    result, _ = hub_check.match(data)
    G = hand_matcher.geodesics
    w = working_ids(hand_matcher.model_index.numpy(), result.dense)
    far = G[torch.from_numpy(w)].argmax(dim=1).numpy()
    wrong = dataclasses.replace(result, dense=hand_matcher.model_index.numpy()[far])
    opinion = hub_check(data, wrong)
    assert opinion.flagged and opinion.disagreement > HUB_FLAG


def test_a_hub_that_prepares_otherwise_needs_the_mesh(hand_pair, hand_matcher, hub_check):
    _, data, _ = hand_pair
    other = HubCheck(hand_matcher, PGSEMatcher.from_state_dict(hub_check.hub.state_dict(), num_markers=30))
    assert not other.shares_preparation
    prep = hand_matcher.prepare(data)
    result = hand_matcher(prep)
    with pytest.raises(ValueError, match="pass the mesh"):
        other(prep, result)
    assert other(data, result).labels.shape == result.dense.shape


@pytest.fixture(scope="module")
def two_hubs(hand_matcher, hub_check):
    """A second hub: another flat hand (spacing 0.1, jittered otherwise)."""
    second, _ = hand(0.1, jitter=0.25, seed=4, name="second hub")
    return HubCheck(hand_matcher, hub_check.hub, PGSEMatcher.from_mesh(second, num_model_samples=80, num_markers=40,
                                                                      workers=1))


def _far(matcher, labels: np.ndarray) -> np.ndarray:
    """Every label sent to the template vertex farthest from it (a wrong answer no hub shares)."""
    w = working_ids(matcher.model_index.numpy(), labels)
    return matcher.model_index.numpy()[matcher.geodesics[torch.from_numpy(w)].argmax(dim=1).numpy()]


def test_two_hubs_outvote_a_wrong_answer(hand_pair, hand_matcher, two_hubs):
    """Where both hubs agree against the direct answer, the answer is theirs (refined), not flagged,
    and near the truth; the direct labels are kept beside it."""
    model, data, truth = hand_pair
    prep = hand_matcher.prepare(data)
    result = hand_matcher(prep)
    wrong = dataclasses.replace(result, dense=_far(hand_matcher, result.dense))
    opinion = two_hubs(prep, wrong)
    assert opinion.verdict == "corrected" and opinion.corrected and not opinion.flagged
    assert opinion.disagreements["direct/0"] > HUB_FLAG and opinion.disagreements["0/1"] <= HUB_FLAG
    m = result.markers
    err = geodesic_errors(GeodesicSolver(model.vertices, model.faces), opinion.answer[m], truth[m])
    assert err.mean() < CARRIED_BOUND, err
    out = opinion.outputs(wrong)
    assert np.array_equal(out["labels"], opinion.answer) and np.array_equal(out["direct_labels"], wrong.dense)
    assert not out["flagged"] and str(out["hub_verdict"]) == "corrected"
    assert np.array_equal(out["confidence"], opinion.answer_confidence)


def test_a_right_answer_is_not_asked_again_and_a_split_vote_is_flagged(hand_pair, hand_matcher, two_hubs):
    """The second hub is asked only where the first disagrees: an answer both hubs' routes would
    confirm is given as it is; where the first hub's route is broken, the second keeps the direct
    answer (still flagged), and two more confirm it (flagged: the first hub is against); where both
    are broken otherwise, the vote is split (flagged, direct)."""
    _, data, _ = hand_pair
    prep = hand_matcher.prepare(data)
    result = hand_matcher(prep)
    opinion = two_hubs(prep, result)
    assert opinion.verdict == "agrees" and set(opinion.disagreements) == {"direct/0"}
    assert np.array_equal(opinion.answer, result.dense) and opinion.answer_confidence is None
    broken = HubCheck(hand_matcher, two_hubs.routes[0].hub, two_hubs.routes[1].hub)
    for k, route in enumerate(two_hubs.routes):
        broken.routes[k]._preimage = route.preimage.copy()
    n = len(hand_matcher.model_index)
    far_ids = working_ids(hand_matcher.model_index.numpy(), _far(hand_matcher, hand_matcher.model_index.numpy()))
    broken.routes[0]._preimage = far_ids[broken.routes[0]._preimage]  # the first route sent far away
    kept = broken(prep, result)
    assert kept.verdict == "kept" and kept.flagged and np.array_equal(kept.answer, result.dense)
    assert kept.outputs(result)["flagged"] and "direct_labels" not in kept.outputs(result)
    third = HubCheck(hand_matcher, *(r.hub for r in two_hubs.routes), two_hubs.routes[1].hub)
    for k, pre in enumerate((broken.routes[0]._preimage, two_hubs.routes[1].preimage, two_hubs.routes[1].preimage)):
        third.routes[k]._preimage = pre.copy()
    confirmed = third(prep, result)  # two later hubs for the direct answer, the first against
    assert confirmed.verdict == "confirmed" and confirmed.flagged and np.array_equal(confirmed.answer, result.dense)
    assert set(confirmed.disagreements) == {"direct/0", "direct/1", "direct/2"}
    # four hubs: the first broken, the second for the direct answer, the last two broken alike: they
    # outvote it, flagged (the second disagreed with them), their pair keyed by their own indices
    four = HubCheck(hand_matcher, *(two_hubs.routes[min(k, 1)].hub for k in range(4)))
    rolled = np.roll(np.arange(n), n // 3)[two_hubs.routes[1].preimage]
    for k, pre in enumerate((broken.routes[0]._preimage, two_hubs.routes[1].preimage, rolled, rolled)):
        four.routes[k]._preimage = pre.copy()
    voted = four(prep, result)
    assert voted.disagreements["0/2"] > HUB_FLAG and voted.disagreements["direct/2"] > HUB_FLAG
    assert voted.verdict == "corrected" and voted.flagged and voted.disagreements["2/3"] <= HUB_FLAG
    shift = np.roll(np.arange(n), n // 2)  # the second route sent elsewhere: no two routes agree
    broken.routes[1]._preimage = shift[broken.routes[1]._preimage]
    split = broken(prep, result)
    if split.disagreements["0/1"] > HUB_FLAG:
        assert split.verdict == "split" and split.flagged and np.array_equal(split.answer, result.dense)
    else:  # the two broken routes happen to agree: they outvote the direct answer
        assert split.verdict == "corrected"


def test_asking_every_hub_flags_what_the_first_hub_gets_wrong_alike(hand_pair, hand_matcher, two_hubs):
    """``ask="all"``: every hub matched on every mesh, the vote's labels unchanged, flagged unless
    every hub agrees with them. Where the first hub agrees with the direct answer and the second
    does not, the answer is the same, but flagged; a correction by both hubs is not flagged."""
    _, data, _ = hand_pair
    prep = hand_matcher.prepare(data)
    result = hand_matcher(prep)
    n = len(hand_matcher.model_index)
    shift = np.roll(np.arange(n), n // 2)
    hubs = [r.hub for r in two_hubs.routes]
    pres = (two_hubs.routes[0].preimage, shift[two_hubs.routes[1].preimage])  # the second route sent elsewhere
    needed, every = HubCheck(hand_matcher, *hubs, maps=pres), HubCheck(hand_matcher, *hubs, maps=pres, ask="all")
    asked, all_asked = needed(prep, result), every(prep, result)
    assert asked.verdict == all_asked.verdict == "agrees" and not asked.flagged
    assert np.array_equal(asked.answer, all_asked.answer) and np.array_equal(asked.labels, all_asked.labels)
    assert asked.route_labels[1] is None and all_asked.route_labels[1].shape == result.dense.shape
    assert np.array_equal(all_asked.route_labels[0], asked.labels)
    assert set(all_asked.disagreements) == {"direct/0", "direct/1", "0/1"}
    assert all_asked.disagreements["direct/1"] > HUB_FLAG and all_asked.flagged
    wrong = dataclasses.replace(result, dense=_far(hand_matcher, result.dense))
    corrected = HubCheck(hand_matcher, *hubs, maps=two_hubs.maps(), ask="all")(prep, wrong)
    assert corrected.verdict == "corrected" and not corrected.flagged
    assert max(corrected.disagreements["answer/0"], corrected.disagreements["answer/1"]) <= HUB_FLAG
    assert np.array_equal(corrected.answer, two_hubs(prep, wrong).answer)
    with pytest.raises(ValueError, match="ask=.some.: one of .needed., .majority., .all."):
        HubCheck(hand_matcher, *hubs, ask="some")


def test_most_hubs_must_agree_with_a_majority_flag(hand_pair, hand_matcher, two_hubs):
    """``ask="majority"``: hubs asked in turn until most of them agree with the answer (or cannot);
    flagged unless they do, and where the vote flagged it. The labels are the vote's."""
    _, data, _ = hand_pair
    prep = hand_matcher.prepare(data)
    result = hand_matcher(prep)
    n = len(hand_matcher.model_index)
    good = two_hubs.routes[0].preimage
    bad = np.roll(np.arange(n), n // 2)[good]  # a route sent elsewhere
    hubs = [two_hubs.routes[0].hub] * 3

    def opinion(*pres, ask="majority"):
        return HubCheck(hand_matcher, *hubs, maps=list(pres), ask=ask)(prep, result)

    two_agree = opinion(good, good, bad)  # decided after two: the third is not asked
    assert not two_agree.flagged and two_agree.route_labels[2] is None and two_agree.verdict == "agrees"
    late = opinion(good, bad, good)  # the first and the third agree: not flagged, but not by every hub
    assert not late.flagged and all(lab is not None for lab in late.route_labels)
    assert opinion(good, bad, good, ask="all").flagged
    alone = opinion(good, bad, bad)  # only the first agrees: flagged (as "needed" does not)
    assert alone.flagged and alone.verdict == "agrees" and np.array_equal(alone.answer, result.dense)
    assert not opinion(good, bad, bad, ask="needed").flagged
    doubted = opinion(bad, good, good)  # most agree, but the vote's own first hub did not: still flagged
    assert doubted.verdict == "confirmed" and doubted.flagged
