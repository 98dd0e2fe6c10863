"""The benchmark scripts' shared helpers (scripts/benchmarks): what the protocol's figures rest on."""

import numpy as np
import pytest
import torch
from benchmarks import SHARED, cut_holes, e1_pairs, machine, protocol_pairs, random_lbp_problem, shared_available, truth_markers

from pgse_torch import PGSEMatcher
from pgse_torch.mesh import face_areas
from pgse_torch.synthetic import bend, hand

needs_shared = pytest.mark.skipif(not shared_available(), reason=f"{SHARED}/data is absent (benchmark data)")


def test_cut_holes_removes_the_asked_area_and_keeps_ids():
    mesh, _ = hand(0.05)
    cut, kept = cut_holes(mesh, 0.05, holes=3, seed=1)
    assert cut.num_vertices == mesh.num_vertices  # ids still correspond
    lost = 1 - face_areas(cut.vertices, cut.faces).sum() / face_areas(mesh.vertices, mesh.faces).sum()
    assert 0.04 < lost < 0.09, lost
    assert kept.dtype == bool and not kept.all() and kept.sum() > 0.85 * len(kept)
    assert np.array_equal(np.unique(cut.faces), np.nonzero(kept)[0])


def test_truth_markers_are_each_markers_own_vertex():
    model, rx = hand(0.1)
    m = PGSEMatcher.from_mesh(model, num_model_samples=30, num_markers=10, workers=1)
    prep = m.prepare(bend(model, rx))  # same vertex ids as the model
    truth = truth_markers(m, model, prep)
    assert np.array_equal(m.model_index[truth].numpy(), prep.prepared.index[prep.markers])


def test_machine_and_problem():
    rec = machine()
    assert {"cores", "torch", "commit", "dirty"} <= set(rec)
    unary, a, b, D = random_lbp_problem(6, 9, seed=2)
    assert unary.shape == (1, 6, 9) and torch.equal(a, a.transpose(1, 2)) and torch.equal(D, D.T)


@needs_shared
def test_protocol_pairs_exist():
    for ds, n in (("tosca", 50), ("scape", 60), ("e4", 20), ("e6", 70)):
        pairs, src, tgt = protocol_pairs(ds)
        assert len(pairs) >= n and all((SHARED / "data" / src / f"{p['source']}.off").exists() for p in pairs)
    assert all(p["source"] != p["target"] for p in e1_pairs())
