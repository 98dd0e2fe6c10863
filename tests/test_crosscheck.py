"""The geodesics' unit (``geodesic_units``) and the units' second opinion (:mod:`pgse_torch.crosscheck`)."""

import dataclasses

import numpy as np
import pytest
import torch
import trimesh

from pgse_torch import PGSEMatcher, UnitsCheck
from pgse_torch.geodesics import GeodesicSolver
from pgse_torch.hub import HUB_FLAG, working_ids
from pgse_torch.markers import DataPrep
from pgse_torch.mesh import Mesh, face_areas, prepare_mesh
from pgse_torch.metrics import geodesic_errors
from pgse_torch.result import is_flagged
from pgse_torch.template_cache import label_key

MEAN_BOUND = 0.05  # test_matcher's bound on the hand pair's marker error (model diameters)


@pytest.fixture(scope="module")
def area_matcher(hand_matcher):
    return PGSEMatcher.from_state_dict(hand_matcher.state_dict(), geodesic_units="area")


def test_the_diameter_unit_leaves_the_preparation_as_made(hand_pair, hand_matcher):
    _, data, _ = hand_pair
    prep = hand_matcher.prepare(data)
    assert hand_matcher.in_units(prep) is prep
    assert prep.unit > 0 and prep.own is None
    assert prep.area == pytest.approx(face_areas(prep.prepared.vertices, prep.prepared.faces).sum())  # no hole closed
    assert prep.unit == pytest.approx(float(prep.dz.max()) * prep.unit / float(prep.fields.max()))


def test_in_units_scales_from_its_own_and_back(hand_pair, hand_matcher):
    prep = hand_matcher.prepare(hand_pair[1])
    half = prep.in_units(2 * prep.unit)
    assert half.own is prep and half.unit == 2 * prep.unit
    assert np.array_equal(half.fields, prep.fields * np.float32(0.5)) and np.array_equal(half.dz, prep.dz / 2)
    assert np.array_equal(half.gz, prep.gz / 2) and half.markers is prep.markers
    assert half.in_units(prep.unit) is prep  # back to its own: the preparation itself
    again = half.in_units(2 * prep.unit)  # scaled from its own again, not from the copy
    assert again.own is prep and np.array_equal(again.fields, half.fields)


def test_the_template_reads_its_unit_off_its_edges(hand_pair, hand_matcher):
    model = hand_pair[0]
    p = prepare_mesh(model)
    raw = GeodesicSolver(p.vertices, p.faces).all_pairs(workers=1)
    area = face_areas(p.vertices, p.faces).sum()
    assert hand_matcher.template.unit_ratio() == pytest.approx(raw.max() / np.sqrt(area), rel=1e-5)


def test_area_units_scale_the_data_to_the_template(hand_pair, hand_matcher, area_matcher):
    _, data, truth = hand_pair
    prep = hand_matcher.prepare(data)
    q = area_matcher.in_units(prep)
    unit = np.sqrt(prep.area) * hand_matcher.template.unit_ratio()
    assert q.own is prep and q.unit == pytest.approx(unit)
    assert np.allclose(q.dz, prep.dz * prep.unit / unit)
    assert area_matcher.in_units(q) is q or np.array_equal(area_matcher.in_units(q).fields, q.fields)
    assert hand_matcher.in_units(q) is prep  # another matcher takes it back to its own unit
    # the pair matches as well in either unit, and the data's own scale does not matter
    model = hand_pair[0]
    solver = GeodesicSolver(model.vertices, model.faces)
    for scale in (1.0, 3.0):
        res = area_matcher(Mesh(data.vertices * scale, data.faces, "scaled"))
        err = geodesic_errors(solver, res.model_vertices, truth[res.markers])
        assert err.mean() < MEAN_BOUND, (scale, err.mean())
    bare = dataclasses.replace(prep, area=float("nan"))
    with pytest.raises(ValueError, match="needs the area"):
        area_matcher.in_units(bare)
    assert isinstance(bare, DataPrep)


def test_the_unit_is_a_setting(hand_matcher, area_matcher):
    with pytest.raises(ValueError, match="geodesic_units must be one of"):
        PGSEMatcher.from_state_dict(hand_matcher.state_dict(), geodesic_units="inches")
    assert area_matcher.settings()["geodesic_units"] == "area"
    assert hand_matcher.settings()["geodesic_units"] == "diameter"
    # the default keys labels as before the setting; "area" keys them apart
    plain = label_key(hand_matcher)
    assert label_key(area_matcher) != plain
    assert plain == label_key(PGSEMatcher.from_state_dict(hand_matcher.state_dict()))


def test_the_units_check_agrees_on_a_clean_pair(hand_pair, hand_matcher):
    _, data, _ = hand_pair
    check = UnitsCheck(hand_matcher)
    assert check.units == "area" and check.other.config.geodesic_units == "area"
    assert check.other.geodesics.data_ptr() == hand_matcher.geodesics.data_ptr()  # the tensors shared
    result, opinion = check.match(data)
    plain = hand_matcher(data)
    assert np.array_equal(result.dense, plain.dense)  # the answer is the matcher's
    assert opinion.labels.shape == (data.vertices.shape[0],) and opinion.labels.dtype == np.int64
    assert 0 <= opinion.disagreement <= HUB_FLAG and not opinion.flagged
    out = opinion.outputs(result)
    assert set(out) == {"flagged", "units_disagreement", "units_labels"} and not out["flagged"]
    back = UnitsCheck(check.other)  # from the area unit, the other is the diameter
    assert back.units == "diameter"
    assert np.array_equal(back.other(data).dense, plain.dense)


def test_the_units_check_flags_an_answer_it_disagrees_with(hand_pair, hand_matcher):
    """An answer sending every vertex to the template vertex farthest from the matcher's image is flagged."""
    _, data, _ = hand_pair
    check = UnitsCheck(hand_matcher)
    prep = hand_matcher.prepare(data)
    result = hand_matcher(prep)
    w = working_ids(hand_matcher.model_index.numpy(), result.dense)
    far = hand_matcher.geodesics[torch.from_numpy(w)].argmax(dim=1).numpy()
    wrong = dataclasses.replace(result, dense=hand_matcher.model_index.numpy()[far])
    opinion = check(prep, wrong)
    assert opinion.flagged and opinion.disagreement > HUB_FLAG
    assert opinion.outputs(wrong)["flagged"]


def test_the_units_check_setting_flags_inside_the_match(hand_pair, hand_matcher, tmp_path):
    """``units_check=True``: the same labels, the other unit's disagreement in the info, the file and the flag."""
    from pgse_torch.labels import label_arrays, label_dataset, load_labels

    _, data, _ = hand_pair
    checked = PGSEMatcher.from_state_dict(hand_matcher.state_dict(), units_check=True)
    r, plain = checked(data), hand_matcher(data)
    assert np.array_equal(r.dense, plain.dense) and "units_disagreement" not in plain.info
    assert r.info["units"] == "area" and 0 <= r.info["units_disagreement"] <= HUB_FLAG and not r.info["units_flagged"]
    assert "units_check" in r.timings and not r.flagged
    assert label_key(checked) != label_key(hand_matcher)
    assert float(r.to_npz_dict()["units_disagreement"]) == pytest.approx(r.info["units_disagreement"])
    assert float(label_arrays(r)["units_disagreement"]) == pytest.approx(r.info["units_disagreement"])
    flagged = dataclasses.replace(r, info={**r.info, "units_flagged": True})
    assert flagged.flagged and not is_flagged(flagged.orientation)
    # a labelling run with it: the disagreement in every file and the manifest
    src = tmp_path / "in"
    src.mkdir()
    trimesh.Trimesh(data.vertices, data.faces, process=False).export(src / "a.ply")
    summary = label_dataset(checked, src, tmp_path / "out", progress=False)
    assert summary["done"] == 1 and not summary["flagged"]
    arrays = load_labels(tmp_path / "out" / "a.npz")
    assert "units_disagreement" in arrays
    line = (tmp_path / "out" / "manifest.jsonl").read_text().splitlines()[-1]
    assert "units_disagreement" in line


def test_pgse_match_with_the_units_check(tmp_path, capsys):
    from pgse_torch.cli import main
    from pgse_torch.synthetic import bend, hand

    model, _ = hand(0.2)
    d0, rz = hand(0.18, jitter=0.2, seed=2)
    mp, dp = str(tmp_path / "model.ply"), str(tmp_path / "data.ply")
    trimesh.Trimesh(model.vertices, model.faces, process=False).export(mp)
    d = bend(d0, rz)
    trimesh.Trimesh(d.vertices, d.faces, process=False).export(dp)
    out = tmp_path / "r.npz"
    assert main(["match", mp, dp, "-o", str(out), "-k", "10", "-l", "20", "--units-check", "--no-cache"]) == 0
    r = np.load(out)
    assert bool(r["flagged"]) == (float(r["units_disagreement"]) > HUB_FLAG or float(r["orientation"]) < 0.5)
    assert "area units: disagreement" in capsys.readouterr().out
    assert main(["match", mp, dp, "-o", str(out), "-k", "10", "-l", "20", "--geodesic-units", "area",
                 "--no-cache"]) == 0
    assert "units_disagreement" not in np.load(out)


def test_hubs_answer_without_the_units_check(hand_matcher):
    """A hub built with ``units_check`` (as ``pgse label --hub ... --units-check`` builds it) answers once per mesh."""
    from pgse_torch.hub import HubCheck
    from pgse_torch.synthetic import hand

    hub_mesh, _ = hand(0.12, jitter=0.25, seed=3, name="hub")
    hub = PGSEMatcher.from_mesh(hub_mesh, num_model_samples=60, num_markers=40, workers=1, units_check=True)
    check = HubCheck(PGSEMatcher.from_state_dict(hand_matcher.state_dict(), units_check=True), hub)
    assert check.matcher.config.units_check and not check.hub.config.units_check
    assert check.hub.geodesics.data_ptr() == hub.geodesics.data_ptr()
