"""Stage 5, the spectral refinement (:mod:`pgse_torch.refine`): ZoomOut sharpens a coarse map of a
bent shape, keeps a map's handedness, and the guard refuses a refined map that turned mirrored."""

import numpy as np
import pytest
import torch
import trimesh
from scipy.spatial import cKDTree

from pgse_torch import PGSEMatcher
from pgse_torch.descriptors import unit_area_spectrum, wave_kernel_signature
from pgse_torch.markers import prepare_data
from pgse_torch.refine import refine_dense, spectral_residual, zoomout, zoomout_many, zoomout_progress
from pgse_torch.synthetic import bend, hand, mirror
from pgse_torch.template import Template


def _coarse(points: np.ndarray, truth: np.ndarray, neighbours: int, seed: int) -> torch.Tensor:
    """``truth`` with every vertex sent to a random one of its ``neighbours`` nearest model vertices."""
    near = cKDTree(points).query(points[truth], k=neighbours)[1]
    pick = np.random.default_rng(seed).integers(neighbours, size=len(truth))
    return torch.from_numpy(near[np.arange(len(truth)), pick].astype(np.int64))


def _error(points, labels, truth):
    return float(np.linalg.norm(points[labels] - points[truth], axis=1).mean())


def test_zoomout_sharpens_a_coarse_map_of_a_bent_shape():
    model, rx = hand(0.1)
    data = bend(model, rx)  # same vertices moved: vertex i corresponds to vertex i
    truth = np.arange(len(model.vertices))
    coarse = _coarse(rx, truth, 12, seed=0)
    sz = unit_area_spectrum(data.vertices, data.faces)
    sx = unit_area_spectrum(model.vertices, model.faces)
    refined = zoomout(sz, sx, coarse, 20, 60, 4)
    assert refined.shape == coarse.shape and refined.dtype == torch.int64
    before, after = _error(rx, coarse.numpy(), truth), _error(rx, refined.numpy(), truth)
    assert after < 0.5 * before, (before, after)


def test_a_zoomout_stopped_early_and_finished_is_the_same_map():
    """The isometry decision stops refining candidates that score mirrored and finishes one where
    it is needed after all: ZoomOut's step depends on the map alone, so stopping at size k and
    going on from k + step gives the map of never stopping, and the maps not stopped are those
    of refining each alone."""
    model, rx = hand(0.1)
    data = bend(model, rx)
    truth = np.arange(len(model.vertices))
    sz = unit_area_spectrum(data.vertices, data.faces)
    sx = unit_area_spectrum(model.vertices, model.faces)
    maps = [_coarse(rx, truth, 12, seed=s) for s in range(3)]
    whole = zoomout_many(sz, sx, maps, 20, 60, 4)
    assert all(torch.equal(w, zoomout(sz, sx, m, 20, 60, 4)) for w, m in zip(whole, maps))
    asked = []

    def stop_early(k, j, T):
        asked.append((k, j))
        return j == 1 and k == 32  # map 1 stops after the size 32
    progress = zoomout_progress(sz, sx, maps, 20, 60, 4, stop_early=stop_early)
    assert [k for _, k in progress] == [60, 32, 60]
    assert torch.equal(progress[0][0], whole[0]) and torch.equal(progress[2][0], whole[2])
    assert not torch.equal(progress[1][0], whole[1])  # stopped: not yet the refined map
    assert torch.equal(zoomout(sz, sx, progress[1][0], 36, 60, 4), whole[1])
    assert (36, 1) not in asked and (36, 0) in asked


def test_wks_from_a_given_spectrum_is_the_same_descriptor():
    model, _ = hand(0.1)
    spec = unit_area_spectrum(model.vertices, model.faces)
    np.testing.assert_array_equal(wave_kernel_signature(model.vertices, model.faces),
                                  wave_kernel_signature(model.vertices, model.faces, spectrum=spec))
    np.testing.assert_allclose(spec.mass.sum(), 1.0)


def test_the_guard_keeps_a_map_whose_refinement_turns_mirrored(hand_matcher):
    """The identity from a mirrored copy of the template is orientation-reversing: refined, it stays
    mirrored, so it is refused for an answer that scored oriented and taken for one that did not."""
    template: Template = hand_matcher.template
    mesh = hand_matcher.model_vertices.double().numpy(), hand_matcher.model_faces.numpy()
    from pgse_torch.mesh import Mesh

    flipped = mirror(Mesh(mesh[0], mesh[1], "template"))
    prep = prepare_data(flipped, 30, None, spectrum=True, descriptor="none")
    labels = torch.from_numpy(prep.prepared.index.astype(np.int64))  # working data vertex -> the same template vertex
    kept = refine_dense(prep, template, labels, (20, 60, 4), orientation=0.9)
    assert not kept.taken and kept.orientation < 0.2 and torch.equal(kept.labels, labels)
    taken = refine_dense(prep, template, labels, (20, 60, 4), orientation=0.1)
    assert taken.taken


def test_refinement_lowers_the_dense_error_and_can_be_switched_off(hand_pair, hand_matcher):
    _, data, truth = hand_pair
    m = PGSEMatcher.from_state_dict(hand_matcher.state_dict())
    prep = m.prepare(data)
    refined = m(prep)
    m.zoomout = ()
    plain = m(prep)
    assert refined.info["refinement"] == "zoomout" and plain.info["refinement"] == "off"
    np.testing.assert_array_equal(refined.model_vertices, plain.model_vertices)  # the markers are LBP's
    rx = m.model_vertices.double().numpy()
    to_working = {int(o): w for w, o in enumerate(m.model_index.tolist())}
    # error on the template's own (working) positions, truth taken as its nearest working vertex
    tw = cKDTree(rx).query(hand_pair[0].vertices[truth])[1]
    w_ref = np.array([to_working[int(o)] for o in refined.dense])
    w_plain = np.array([to_working[int(o)] for o in plain.dense])
    e_ref, e_plain = _error(rx, w_ref, tw), _error(rx, w_plain, tw)
    assert e_ref < e_plain, (e_ref, e_plain)
    assert refined.dense_confidence.shape == refined.dense.shape
    assert np.all((refined.dense_confidence >= 0) & (refined.dense_confidence <= 1))


@pytest.mark.parametrize("bad", [(0, 10, 1), (20, 101, 4), (30, 20, 2), (20, 60, 0), (20, 60)])
def test_bad_zoomout_settings_are_refused(bad):
    from pgse_torch.settings import MatcherSettings

    with pytest.raises(ValueError, match="zoomout"):
        MatcherSettings(zoomout=bad)


def _bumped_ellipsoid(height=0.35, width=0.35):
    """An ellipsoid with a bump on its +z side only: mirroring y keeps it (an isometry), the
    180-degree turn about the x axis moves the bump onto the flat side (not an isometry)."""
    s = trimesh.creation.icosphere(subdivisions=3)
    v, f = np.asarray(s.vertices, np.float64), np.asarray(s.faces, np.int64)
    base = v * np.array([2.0, 1.0, 1.0])
    d2 = ((v - np.array([0.0, 0.0, 1.0])) ** 2).sum(1)
    return base + height * np.exp(-d2 / (2 * width**2))[:, None] * v, f, base


def test_spectral_residual_tells_an_isometry_from_the_turn():
    v, f, base = _bumped_ellipsoid()
    spec = unit_area_spectrum(v, f)
    tree = cKDTree(base)
    ident = torch.arange(len(v))
    flip = torch.from_numpy(tree.query(base * np.array([1.0, -1.0, 1.0]))[1])  # keeps the bump
    turn = torch.from_numpy(tree.query(base * np.array([1.0, -1.0, -1.0]))[1])  # bump onto the flat side
    r = {name: spectral_residual(spec, spec, t, 40) for name, t in (("identity", ident), ("mirror", flip),
                                                                    ("turn", turn))}
    assert r["identity"] < 0.02 and r["mirror"] < 2 * r["identity"] + 0.02, r
    assert r["turn"] > 1.3 * r["mirror"], r
    # k at or under ZoomOut's start: the map's own residual, no iteration
    assert spectral_residual(spec, spec, ident, 20) < 0.02


def test_a_trimmed_residual_leaves_out_the_vertices_farthest_off():
    """``map_residual(trim=)``: the mean over the ``1 - trim`` share of vertices nearest to their
    carried vertex (``trim=0``: the plain mean), so that a patch mapped far away (as a hole's rim
    is) moves it less than the mean."""
    from pgse_torch.refine import embedding_distances, map_residual

    v, f, base = _bumped_ellipsoid()
    spec = unit_area_spectrum(v, f)
    ident = torch.arange(len(v))
    patch = np.argsort(((base - base[0]) ** 2).sum(1))[: len(v) // 20]  # 5% of the vertices, one patch
    bad = ident.clone()
    bad[torch.from_numpy(patch)] = int(np.argmax(((base - base[0]) ** 2).sum(1)))  # mapped to the far end
    d = embedding_distances(spec, spec, bad, 40)
    assert map_residual(spec, spec, bad, 40) == float(d.mean()) / 40 ** 0.5
    kept = torch.sort(d).values[: int(0.9 * len(d))]
    assert map_residual(spec, spec, bad, 40, trim=0.1) == pytest.approx(float(kept.mean()) / 40 ** 0.5, rel=1e-6)
    plain = map_residual(spec, spec, bad, 40) - map_residual(spec, spec, ident, 40)
    trimmed = map_residual(spec, spec, bad, 40, trim=0.1) - map_residual(spec, spec, ident, 40, trim=0.1)
    assert plain > 0 and trimmed < 0.8 * plain, (plain, trimmed)  # the patch also bends C: not all of it goes
    # the median: robust to the patch with no share to choose
    assert map_residual(spec, spec, bad, 40, median=True) == float(torch.median(d)) / 40 ** 0.5
    median = map_residual(spec, spec, bad, 40, median=True) - map_residual(spec, spec, ident, 40, median=True)
    assert median < 0.8 * plain, (plain, median)


def test_zoomout_on_whole_subsets_is_zoomout(hand_pair, hand_matcher):
    """:func:`zoomout_on_subsets` with every vertex in both subsets is :func:`zoomout_many` (the
    same maps) with :func:`map_residual`'s residuals; on real subsets its maps land in the model
    subset."""
    from pgse_torch.dense import solution_labels
    from pgse_torch.refine import map_residual, zoomout_many, zoomout_on_subsets

    _, data, _ = hand_pair
    m = hand_matcher
    prep = m.prepare(data)
    sol = m.handedness_context().rounds.solve(m.crf_batch([prep]))
    fields = torch.from_numpy(prep.fields)
    dense = solution_labels(fields, m.template.geodesics, sol.v2[0], 0.15)[0]
    other = torch.roll(dense, 7)
    spec_z, spec_x = prep.spectrum, m.template.spectrum()
    nz, nx = len(dense), m.num_model_vertices
    maps, res = zoomout_on_subsets(spec_z, spec_x, [dense, other], np.arange(nz), np.arange(nx), 20, 40, 4)
    ref = zoomout_many(spec_z, spec_x, [dense, other], 20, 40, 4)
    assert all(torch.equal(a, b) for a, b in zip(maps, ref))
    assert res == pytest.approx([map_residual(spec_z, spec_x, T, 40) for T in ref], rel=1e-6)
    sz = np.arange(0, nz, 3)
    sx = np.arange(1, nx, 2)
    maps, res = zoomout_on_subsets(spec_z, spec_x, [dense[sz]], sz, sx, 20, 40, 4)
    assert maps[0].shape == (len(sz),) and np.isin(maps[0].numpy(), sx).all() and res[0] > 0


def test_dense_labels_are_the_plain_expression_bit_for_bit():
    """dense_labels computes its costs in reused buffers: the same labels and confidences as the
    plain expression, chunk by chunk (a last chunk shorter than the others included)."""
    from pgse_torch.dense import dense_labels

    g = torch.Generator().manual_seed(3)
    F, G = torch.rand(40, 700, generator=g), torch.rand(40, 500, generator=g)
    tau, scale, chunk = 0.15, 0.02, 256
    Fd, Gd = F.double(), G.double()
    labels, conf = [], []
    for s in range(0, F.shape[1], chunk):
        f = Fd[:, s:s + chunk].T
        w = torch.exp(-(f * f) / (2 * tau * tau))
        w = w / w.sum(1, keepdim=True)
        best = (w @ (Gd * Gd) - 2 * (w * f) @ Gd + (w * f * f).sum(1, keepdim=True)).min(dim=1)
        labels.append(best.indices)
        conf.append(torch.exp(-best.values.clamp(min=0) / (2 * scale**2)).float())
    got = dense_labels(F, G, tau=tau, confidence_scale=scale, chunk=chunk)
    assert torch.equal(got[0], torch.cat(labels)) and torch.equal(got[1], torch.cat(conf))
