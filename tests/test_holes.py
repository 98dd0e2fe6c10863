"""Holes closed for the geodesics and spectrum (``fill_holes``, on by default), never for the labels."""

import numpy as np
import pytest
import torch
import trimesh

from pgse_torch import Mesh, PGSEMatcher
from pgse_torch.markers import prepare_data
from pgse_torch.mesh import boundary_loops, fill_holes, prepare_mesh
from pgse_torch.template_cache import label_key


def sphere_with_holes(centres=(0, 100), sub=3):
    """An icosphere with the faces around each vertex of ``centres`` removed (its centre vertex
    left unused): one hole of 5 or 6 boundary vertices per centre."""
    s = trimesh.creation.icosphere(sub)
    f = np.asarray(s.faces)
    keep = ~np.isin(f, centres).any(axis=1)
    return Mesh(np.asarray(s.vertices), f[keep], "holed sphere")


def directed_edges(faces):
    return np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])


def test_boundary_loops_and_fill():
    closed = trimesh.creation.icosphere(2)
    assert boundary_loops(np.asarray(closed.faces)) == []
    m = sphere_with_holes()
    loops = boundary_loops(m.faces)
    assert len(loops) == 2 and all(len(x) in (5, 6) for x in loops)
    v, f, filled = fill_holes(m.vertices, m.faces)
    assert filled == 2 and len(v) == len(m.vertices) + 2
    assert np.array_equal(v[:len(m.vertices)], m.vertices) and np.array_equal(f[:len(m.faces)], m.faces)
    assert boundary_loops(f) == []
    # closed and consistently oriented: every directed edge once, with its reverse
    e = directed_edges(f)
    assert len(np.unique(e, axis=0)) == len(e)
    assert {tuple(x) for x in e} == {tuple(x) for x in e[:, ::-1]}
    # each fill vertex is its loop's centroid
    for loop, c in zip(loops, v[len(m.vertices):]):
        assert np.allclose(c, m.vertices[loop].mean(axis=0))


def cap_removed(sub=4, height=0.95):
    """A unit icosphere without the faces whose centroid lies above ``height``: one round hole."""
    s = trimesh.creation.icosphere(sub)
    v, f = np.asarray(s.vertices), np.asarray(s.faces)
    f = f[v[f].mean(axis=1)[:, 2] < height]
    used = np.unique(f)
    remap = np.full(len(v), -1)
    remap[used] = np.arange(len(used))
    return v[used], remap[f]


def test_the_faired_fill_restores_the_surface():
    """The faired patch closes the hole with vertices at about the mesh's spacing that lie on the
    sphere the hole was cut from (the fan's single vertex sits on the flat rim's centroid)."""
    v, f = cap_removed()
    fan_v, _, fan_n = fill_holes(v, f, method="fan")
    v2, f2, filled = fill_holes(v, f, method="faired")
    assert fan_n == 1 and filled > 10
    assert np.array_equal(v2[:len(v)], v) and np.array_equal(f2[:len(f)], f)
    assert boundary_loops(f2) == []
    e = directed_edges(f2)  # closed and consistently oriented
    assert len(np.unique(e, axis=0)) == len(e)
    assert {tuple(x) for x in e} == {tuple(x) for x in e[:, ::-1]}
    r = np.linalg.norm(v2[len(v):], axis=1)
    assert np.all(np.abs(r - 1) < 0.02)  # on the sphere
    assert abs(np.linalg.norm(fan_v[-1]) - 1) > 0.04  # the fan's is not
    # the patch's edges are about as long as the mesh's
    edges = lambda faces, verts: np.linalg.norm(verts[faces[:, 0]] - verts[faces[:, 1]], axis=1)  # noqa: E731
    assert edges(f2[len(f):], v2).max() < 2.5 * edges(f, v).mean()
    with pytest.raises(ValueError, match="fill method"):
        fill_holes(v, f, method="nope")


def test_a_degenerate_faired_patch_falls_back_to_fans(monkeypatch):
    """A faired patch with degenerate faces (here every new vertex collapsed onto one point) would
    break the geodesics: the holes are closed by fans instead."""
    import pgse_torch.mesh.holes as H

    v, f = cap_removed()

    def collapsed(vertices, faces, n):
        out = vertices.copy()
        out[n:] = vertices[n:].mean(axis=0)
        return out
    monkeypatch.setattr(H, "_faired", collapsed)
    fan = fill_holes(v, f, method="fan")
    got = fill_holes(v, f, method="faired")
    assert got[2] == fan[2] == 1
    assert np.array_equal(got[0], fan[0]) and np.array_equal(got[1], fan[1])


def test_a_long_border_stays_open(hand_pair):
    """The flat hand's outline is a border, not a hole: longer than sqrt(area)."""
    model = hand_pair[0]
    assert len(boundary_loops(model.faces)) == 1
    v, f, filled = fill_holes(model.vertices, model.faces)
    assert filled == 0 and len(v) == model.num_vertices and np.array_equal(f, model.faces)
    v, f, filled = fill_holes(model.vertices, model.faces, max_perimeter=1e9)  # unless told otherwise
    assert filled == 1 and boundary_loops(f) == []


def test_prepare_data_with_filled_holes():
    m = sphere_with_holes()
    n = prepare_mesh(m).num_vertices
    plain = prepare_data(m, 30, None, spectrum=True)
    filled = prepare_data(m, 30, None, spectrum=True, fill_holes=True)
    assert filled.fields.shape == plain.fields.shape == (30, n)
    assert filled.markers.max() < n and filled.spectrum.vectors.shape == plain.spectrum.vectors.shape
    assert filled.spectrum.mass.shape == (n,)
    assert any("2 hole(s) filled" in r for r in filled.prepared.repairs)
    assert not np.array_equal(filled.fields, plain.fields)  # geodesics now cross the holes
    # a closed mesh: exactly what it gets without the option
    s = trimesh.creation.icosphere(3)
    closed = Mesh(np.asarray(s.vertices), np.asarray(s.faces), "sphere")
    a = prepare_data(closed, 30, None, spectrum=True)
    b = prepare_data(closed, 30, None, spectrum=True, fill_holes=True)
    assert np.array_equal(a.markers, b.markers) and np.array_equal(a.fields, b.fields)
    assert np.array_equal(a.wz, b.wz) and np.array_equal(a.spectrum.vectors, b.spectrum.vectors)


def test_match_with_filled_holes(hand_pair, hand_matcher):
    """A data hand with a hole in its palm: matched with the option, labels on its own vertices,
    and the label cache tells the two settings apart."""
    _, data, _ = hand_pair
    centre = int(np.argmin(np.linalg.norm(data.vertices - data.vertices.mean(axis=0), axis=1)))
    f = data.faces[~np.isin(data.faces, [centre]).any(axis=1)]
    holed = Mesh(data.vertices, f, "holed hand")
    m = PGSEMatcher.from_state_dict(hand_matcher.state_dict(), fill_holes=True)
    off = PGSEMatcher.from_state_dict(hand_matcher.state_dict(), fill_holes=False)
    assert hand_matcher.settings()["fill_holes"] is True and off.settings()["fill_holes"] is False
    r = m(holed)
    assert r.dense.shape == (data.num_vertices,) and r.markers.max() < data.num_vertices
    assert any("hole(s) filled" in x for x in r.info["repairs"])
    assert label_key(m) == label_key(hand_matcher) != label_key(off)
    assert not any("hole(s) filled" in x for x in off(holed).info["repairs"])


def test_template_with_filled_holes(tmp_path):
    """``from_mesh(fill_holes=True)`` closes the template's holes for its geodesics and spectrum:
    the tensors stay on its own vertices, the spectrum is the filled mesh's (WKS from it), the
    count survives the cache, and a closed template is built exactly as without the option."""
    m = sphere_with_holes()
    n = prepare_mesh(m).num_vertices
    kw = dict(num_model_samples=40, model_target_vertices=None, num_markers=20, workers=1)
    plain = PGSEMatcher.from_mesh(m, fill_holes=False, **kw)
    filled = PGSEMatcher.from_mesh(m, cache_dir=tmp_path, **kw)  # the default
    assert filled.fill_holes and not plain.fill_holes
    assert filled.geodesics.shape == plain.geodesics.shape == (n, n)
    assert int(filled.model_holes_filled) == 2 and int(plain.model_holes_filled) == 0
    assert filled.spectrum_vectors.shape[0] == n + 2 and filled.template.spectrum().vectors.shape[0] == n
    assert filled.template.wks().shape == plain.template.wks().shape
    assert float(filled.geodesics.max()) == 1.0
    assert not torch.equal(filled.geodesics, plain.geodesics)
    # the cache keeps the count and the filled spectrum (another key than the open template's)
    again = PGSEMatcher.from_mesh(m, fill_holes=True, cache_dir=tmp_path, **kw)
    assert int(again.model_holes_filled) == 2 and torch.equal(again.geodesics, filled.geodesics)
    assert torch.equal(again.spectrum_vectors, filled.spectrum_vectors)
    assert len(list(tmp_path.glob("template-*.pt"))) == 1
    opened = PGSEMatcher.from_mesh(m, fill_holes=False, cache_dir=tmp_path, **kw)
    assert int(opened.model_holes_filled) == 0 and len(list(tmp_path.glob("template-*.pt"))) == 2
    # the spectrum computed on first use (not stored) is the stored one
    state = filled.state_dict()
    for k in ("spectrum_values", "spectrum_vectors", "spectrum_mass"):
        state.pop(k)
    lazy = PGSEMatcher.from_state_dict(state)
    assert np.array_equal(lazy.template.full_spectrum().vectors, filled.spectrum_vectors.numpy())
    assert torch.equal(lazy.template.wks(), filled.template.wks())
    r = filled(m)
    assert r.dense.shape == (m.num_vertices,)
    # a closed template: the same tensors with the option
    s = trimesh.creation.icosphere(3)
    closed = Mesh(np.asarray(s.vertices), np.asarray(s.faces), "sphere")
    a = PGSEMatcher.from_mesh(closed, fill_holes=False, **kw)
    b = PGSEMatcher.from_mesh(closed, **kw)
    assert torch.equal(a.geodesics, b.geodesics) and torch.equal(a.samples, b.samples)
    assert torch.equal(a.spectrum_vectors, b.spectrum_vectors) and int(b.model_holes_filled) == 0


def test_the_faired_fill_in_the_matcher(tmp_path, hand_pair, hand_matcher):
    """``hole_fill="faired"``: a template's filled spectrum is rebuilt the same way from its
    tensors (the fill's vertex count kept), its cache entry and the label key differ from the fan's,
    and a holed data mesh is matched with its labels on its own vertices."""
    v, f = cap_removed(sub=3, height=0.95)
    m = Mesh(v, f, "capless sphere")
    kw = dict(num_model_samples=40, model_target_vertices=None, num_markers=20, workers=1, cache_dir=tmp_path)
    fan = PGSEMatcher.from_mesh(m, **kw)
    faired = PGSEMatcher.from_mesh(m, hole_fill="faired", **kw)
    assert int(fan.model_holes_filled) == 1 and int(faired.model_holes_filled) > 1
    assert len(list(tmp_path.glob("template-*.pt"))) == 2
    assert not torch.equal(fan.geodesics, faired.geodesics)
    state = faired.state_dict()
    for k in ("spectrum_values", "spectrum_vectors", "spectrum_mass"):
        state.pop(k)
    lazy = PGSEMatcher.from_state_dict(state, hole_fill="faired")
    assert np.array_equal(lazy.template.full_spectrum().vectors, faired.spectrum_vectors.numpy())
    again = PGSEMatcher.from_mesh(m, hole_fill="faired", **kw)
    assert torch.equal(again.geodesics, faired.geodesics) and len(list(tmp_path.glob("template-*.pt"))) == 2
    _, data, _ = hand_pair
    centre = int(np.argmin(np.linalg.norm(data.vertices - data.vertices.mean(axis=0), axis=1)))
    holed = Mesh(data.vertices, data.faces[~np.isin(data.faces, [centre]).any(axis=1)], "holed hand")
    hm = PGSEMatcher.from_state_dict(hand_matcher.state_dict(), hole_fill="faired")
    assert label_key(hm) != label_key(hand_matcher)
    r = hm(holed)
    assert r.dense.shape == (data.num_vertices,)
    assert any("hole(s) filled (faired" in x for x in r.info["repairs"])
