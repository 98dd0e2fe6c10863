import subprocess
import sys

import numpy as np
import trimesh

from pgse_torch.cli import main
from pgse_torch.synthetic import bend, hand


def write(mesh, path):
    trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).export(path)
    return str(path)


def test_match_writes_npz(tmp_path, capsys):
    model, rx = hand(0.1)
    d0, rz = hand(0.09, jitter=0.2, seed=2)
    mp = write(model, tmp_path / "model.ply")
    dp = write(bend(d0, rz), tmp_path / "data.obj")
    out = tmp_path / "r.npz"
    code = main(["match", mp, dp, "-o", str(out), "-k", "30", "-l", "60", "--max-memory", "256MB"])
    assert code == 0
    r = np.load(out)
    assert r["markers"].dtype == np.int64 and r["model_vertices"].dtype == np.int64
    assert r["confidence"].dtype == np.float32 and r["markers"].shape == (30,)
    assert r["model_vertices"].max() < model.num_vertices
    text = capsys.readouterr().out
    assert "LBP" in text and "orientation score" in text and "peak RSS" in text
    # the picture of that result, and the coloured meshes
    png = tmp_path / "r.png"
    assert main(["render", mp, dp, str(out), "-o", str(png), "--ply", str(tmp_path / "ply"), "--size", "64"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(list((tmp_path / "ply").glob("*.ply"))) == 2
    # a result that belongs to other meshes is refused with a clear message
    capsys.readouterr()
    assert main(["render", dp, mp, str(out), "-o", str(png)]) == 2
    assert "do not fit" in capsys.readouterr().err


def test_match_with_a_hub(tmp_path, capsys):
    """``pgse match --hub``: the hub's second opinion printed and written beside the labels."""
    model, _ = hand(0.2)
    d0, rz = hand(0.18, jitter=0.2, seed=2)
    mp = write(model, tmp_path / "model.ply")
    dp = write(bend(d0, rz), tmp_path / "data.ply")
    hp = write(hand(0.19, jitter=0.2, seed=4)[0], tmp_path / "hub.ply")
    out = tmp_path / "r.npz"
    assert main(["match", mp, dp, "-o", str(out), "-k", "10", "-l", "20", "--hub", hp, "--no-cache"]) == 0
    r = np.load(out)
    assert r["hub_labels"].shape == r["dense"].shape and r["hub_labels"].max() < model.num_vertices
    assert bool(r["flagged"]) == (float(r["hub_disagreement"]) > 0.1 or float(r["orientation"]) < 0.5)
    assert "hub " in capsys.readouterr().out
    # every hub asked (the same hub twice: its two routes agree with each other)
    assert main(["match", mp, dp, "-o", str(out), "-k", "10", "-l", "20", "--hub", hp, "--hub", hp,
                 "--hub-ask", "all", "--no-cache"]) == 0
    again = np.load(out)
    assert str(again["hub_verdict"]) in ("agrees", "corrected")  # two routes that agree: never split or kept
    assert np.array_equal(again["hub_labels"], r["hub_labels"])


def test_match_caches_the_template_by_default(tmp_path, monkeypatch, caplog):
    import logging

    from pgse_torch.template_cache import default_cache_dir

    cache = tmp_path / "cache"
    monkeypatch.setenv("PGSE_CACHE_DIR", str(cache))
    assert default_cache_dir() == cache
    model, rx = hand(0.12)
    d0, rz = hand(0.1, jitter=0.2, seed=3)
    mp, dp = write(model, tmp_path / "model.ply"), write(bend(d0, rz), tmp_path / "data.ply")
    args = ["match", mp, dp, "-k", "20", "-l", "40"]
    assert main(args + ["-o", str(tmp_path / "a.npz")]) == 0
    entries = list(cache.glob("template-*.pt"))
    assert len(entries) == 1
    stamp = entries[0].stat().st_mtime_ns
    with caplog.at_level(logging.INFO, logger="pgse_torch.template_cache"):
        assert main(args + ["-o", str(tmp_path / "b.npz")]) == 0
    assert "template cache hit" in caplog.text  # the second call did not rebuild it
    assert entries[0].stat().st_mtime_ns == stamp
    a, b = np.load(tmp_path / "a.npz"), np.load(tmp_path / "b.npz")
    assert np.array_equal(a["model_vertices"], b["model_vertices"]) and np.array_equal(a["dense"], b["dense"])
    # --no-cache neither reads nor writes; --cache-dir overrides the default folder
    other = tmp_path / "other"
    assert main(args + ["-o", str(tmp_path / "c.npz"), "--no-cache", "--cache-dir", str(other)]) == 0
    assert not other.exists() and len(list(cache.glob("template-*.pt"))) == 1
    assert main(args + ["-o", str(tmp_path / "d.npz"), "--cache-dir", str(other)]) == 0
    assert len(list(other.glob("template-*.pt"))) == 1
    # the fast mode changes the data side only: the same cached template serves it
    assert main(args + ["-o", str(tmp_path / "e.npz"), "--fast"]) == 0
    assert len(list(cache.glob("template-*.pt"))) == 1 and (tmp_path / "e.npz").exists()


def test_fast_mode_options():
    from pgse_torch import FAST
    from pgse_torch.cli import _matcher_kwargs, build_parser

    kw = _matcher_kwargs(build_parser().parse_args(["match", "m.ply", "d.ply", "-o", "r.npz", "--fast"]))
    assert {k: kw[k] for k in FAST} == FAST == {"geodesic_backend": "dijkstra", "judge_vertices": 1000,
                                                 "polish": (2,), "zoomout": (20, 100, 8)}
    assert kw["template_backend"] == "exact" and kw["fill_holes"] is True
    bare = _matcher_kwargs(build_parser().parse_args(["match", "m.ply", "d.ply", "-o", "r.npz", "--fast", "--no-refine",
                                                      "--no-fill-holes"]))
    assert bare["zoomout"] == () and bare["polish"] == (2,) and bare["fill_holes"] is False
    plain = _matcher_kwargs(build_parser().parse_args(["match", "m.ply", "d.ply", "-o", "r.npz"]))
    assert plain["geodesic_backend"] == "exact" and plain["judge_vertices"] == 0


def test_bad_input_exit_2(tmp_path, capsys):
    model, _ = hand(0.1)
    mp = write(model, tmp_path / "model.ply")
    bad = tmp_path / "broken.off"
    bad.write_text("OFF\n3 1 0\n0 0 0\n1 0\n")  # truncated
    code = main(["match", mp, str(bad), "-o", str(tmp_path / "x.npz"), "-k", "10", "-l", "20"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "broken.off" in err[0]
    assert not (tmp_path / "x.npz").exists()


def test_subprocess_demo(tmp_path):
    pic = tmp_path / "demo.png"
    out = subprocess.run([sys.executable, "-m", "pgse_torch.cli", "demo", "-k", "30", "-l", "60",
                          "--picture", str(pic)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "geodesic error at the 30 markers" in out.stdout
    assert pic.read_bytes()[:4] == b"\x89PNG"
