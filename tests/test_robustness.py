"""The bad-mesh corpus: every case is repaired (with a warning) or refused with an error naming the file.

Each mesh is written to a file and given to the Python API and to the CLI; nothing may crash the process.
"""

import logging

import numpy as np
import pytest
import trimesh

from pgse_torch import PGSEError, PGSEMatcher
from pgse_torch import markers as markers_mod
from pgse_torch import template as template_mod
from pgse_torch.cli import main
from pgse_torch.synthetic import bend, hand

K = 12


@pytest.fixture(scope="module")
def matcher():
    return PGSEMatcher.from_mesh(hand(0.2)[0], num_model_samples=24, num_markers=K, workers=1)


@pytest.fixture(scope="module")
def template_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("tpl") / "template.ply"
    m = hand(0.2)[0]
    trimesh.Trimesh(m.vertices, m.faces, process=False).export(p)
    return str(p)


def good():
    m, r = hand(0.15, jitter=0.2, seed=1)
    return bend(m, r)


def off_text(v, f):
    lines = ["OFF", f"{len(v)} {len(f)} 0"] + [" ".join(repr(float(x)) for x in p) for p in v]
    lines += ["3 " + " ".join(str(int(i)) for i in t) for t in f]
    return "\n".join(lines) + "\n"


def case_files():
    g = good()
    v, f = g.vertices, g.faces
    cases = {}
    cases["empty"] = ("", "refuse", "empty")
    cases["not_a_mesh"] = ("hello, I am a text file\n", "refuse", "")
    full = off_text(v, f)
    cases["truncated"] = (full[: len(full) // 2], "refuse", "")
    vn = v.copy()
    vn[3] = np.nan
    cases["nan"] = (off_text(vn, f), "refuse", "NaN")
    vi = v.copy()
    vi[5, 1] = np.inf
    cases["inf"] = (off_text(vi, f), "refuse", "infinite")
    cases["zero_area"] = (off_text(np.concatenate([v, v[:1] * 1.0]), np.concatenate([f, [[0, 1, len(v)]]])), "repair", "")
    cases["duplicate_faces"] = (off_text(v, np.concatenate([f, f[:10]])), "repair", "duplicate face")
    from pgse_torch.mesh import unique_edges as _edges

    edges, _, counts = _edges(f, len(v))
    e = edges[counts == 2][0]  # an interior edge: a third face on it makes a fin
    fin = np.concatenate([v, [v[e].mean(0) + [0, 0, 0.3]]])
    cases["edge_in_three_faces"] = (off_text(fin, np.concatenate([f, [[e[0], e[1], len(v)]]])), "refuse", "non-manifold edge")
    # bow-tie: a second small fan glued to vertex 0 only
    extra = v[0] + np.array([[0.0, -0.1, 0.1], [0.1, -0.1, 0.1], [0.05, -0.2, 0.2]])
    n = len(v)
    bow_f = np.concatenate([f, [[0, n, n + 1], [0, n + 1, n + 2], [0, n + 2, n]]])
    cases["bowtie"] = (off_text(np.concatenate([v, extra]), bow_f), "repair", "bow-tie")
    two_v = np.concatenate([v, v * 0.2 + 10])
    cases["two_components"] = (off_text(two_v, np.concatenate([f, f + len(v)])), "repair", "components")
    cases["single_triangle"] = (off_text(np.eye(3), [[0, 1, 2]]), "refuse", "usable vertices")
    octa_v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    octa_f = [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]]
    cases["fewer_vertices_than_markers"] = (off_text(octa_v, octa_f), "refuse", f"fewer than the {K} markers")
    fo = f.copy()
    fo[::4] = fo[::4, ::-1]
    cases["inconsistent_orientation"] = (off_text(v, fo), "repair", "re-oriented")
    cases["huge_coordinates"] = (off_text(v * 1e12, f), "ok", "")
    cases["tiny_coordinates"] = (off_text(v * 1e-12, f), "ok", "")
    flat, _ = hand(0.15)
    cases["planar"] = (off_text(flat.vertices, flat.faces), "ok", "")
    line = np.stack([np.linspace(0, 1, 6), np.zeros(6), np.zeros(6)], 1)
    cases["on_a_line"] = (off_text(line, [[0, 1, 2], [2, 3, 4], [3, 4, 5]]), "refuse", "positive area")
    # holes take most of the area: keep one face in five
    rng = np.random.default_rng(0)
    cases["mostly_holes"] = (off_text(v, f[rng.random(len(f)) < 0.2]), "refuse", "pieces")
    # one big hole: the lower palm and the thumb cut away (half the area), the rest still connected
    keep = v[f].mean(1)[:, 1] > 1.0
    cases["big_hole"] = (off_text(v, f[keep]), "ok", "")
    return cases


CASES = case_files()


@pytest.mark.parametrize("name", sorted(CASES))
def test_api(name, tmp_path, matcher, caplog):
    text, expect, words = CASES[name]
    path = tmp_path / f"{name}.off"
    path.write_text(text)
    caplog.set_level(logging.WARNING)
    try:
        res = matcher(str(path))
    except PGSEError as exc:
        assert expect in ("refuse", "any"), f"{name}: refused but should be {expect}: {exc}"
        assert f"{name}.off" in str(exc)
        assert words in str(exc)
        return
    assert expect in ("repair", "ok", "any"), f"{name}: accepted but should be refused"
    assert res.markers.shape == (K,)
    if expect == "repair":
        assert any(words in r for r in res.info["repairs"]), res.info["repairs"]
        assert f"{name}.off" in caplog.text  # the warning names the file


@pytest.mark.parametrize("name", sorted(CASES))
def test_cli(name, tmp_path, template_file, capsys):
    text, expect, words = CASES[name]
    path = tmp_path / f"{name}.off"
    path.write_text(text)
    out = tmp_path / "r.npz"
    code = main(["match", template_file, str(path), "-o", str(out), "-k", str(K), "-l", "24", "--kernel", "eager"])
    err = capsys.readouterr().err.strip().splitlines()
    if expect == "refuse":
        assert code == 2 and not out.exists()
        assert len(err) == 1 and f"{name}.off" in err[0] and words in err[0]
    elif expect in ("ok", "repair"):
        assert code == 0 and out.exists()
    else:
        assert code in (0, 2)


def test_too_large_is_refused_before_geodesics(monkeypatch, matcher):
    monkeypatch.setattr(markers_mod, "MAX_EXACT_DATA_VERTICES", 100)
    m = PGSEMatcher.from_state_dict(matcher.state_dict(), target_vertices=None)
    with pytest.raises(PGSEError, match="too many for exact geodesics.*target_vertices"):
        m(good())
    monkeypatch.setattr(template_mod, "MAX_TEMPLATE_VERTICES", 100)
    with pytest.raises(PGSEError, match="model_target_vertices"):
        PGSEMatcher.from_mesh(good(), model_target_vertices=None, workers=1)
