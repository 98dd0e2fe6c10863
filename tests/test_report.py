"""scripts/report.py pools results JSONs: ``+`` joins disjoint parts, ``~`` replaces rerun pairs."""
import importlib.util
import json
from pathlib import Path

import pytest

spec = importlib.util.spec_from_file_location("report", Path(__file__).resolve().parents[1] / "scripts" / "report.py")
report = importlib.util.module_from_spec(spec)
spec.loader.exec_module(report)


def _run(path, pairs, commit, err):
    rows = [{"source": s, "target": t, "feature_flip_allowed": {"mean": err}} for s, t in pairs]
    path.write_text(json.dumps({"experiment": "E2", "dataset": "scape", "settings": {"k": 1}, "when": commit,
                                "machine": {"commit": commit, "cores": 2}, "total_s": 60.0, "pairs": rows}))
    return str(path)


def test_pooling_joins_and_replaces(tmp_path):
    a = _run(tmp_path / "a.json", [("m1", "m2"), ("m3", "m4")], "c1", 0.1)
    b = _run(tmp_path / "b.json", [("m5", "m6")], "c2", 0.2)
    fix = _run(tmp_path / "fix.json", [("m3", "m4"), ("m7", "m8")], "c3", 0.3)
    d, label, stem = report.load_run(f"{a}+{b}~{fix}")
    got = {(r["source"], r["target"]): r["feature_flip_allowed"]["mean"] for r in d["pairs"]}
    assert got == {("m1", "m2"): 0.1, ("m3", "m4"): 0.3, ("m5", "m6"): 0.2, ("m7", "m8"): 0.3}
    assert d["machine"]["commit"] == "c1 / c2 / c3" and d["total_s"] == 180.0
    assert " ~ " in label and stem == "a_pooled"
    with pytest.raises(SystemExit, match="more than one part"):
        report.load_run(f"{a}+{fix}")
    other = tmp_path / "other.json"
    other.write_text(Path(b).read_text().replace('"k": 1', '"k": 2'))
    with pytest.raises(SystemExit, match="other settings"):
        report.load_run(f"{a}~{other}")


def _full(path, pairs, commit, dataset="scape", experiment="E2"):
    """A run whose rows carry what the tables read: per-pair means, point errors, flips, published."""
    rows = [{"source": s, "target": t, "feature_flip_allowed": {"mean": fa}, "feature_no_flip": {"mean": nf},
             "errors_flip_allowed": [fa, fa], "flipped": nf > fa, "published": {"BlendedMap": 0.05, "BronsteinGMDS": 0.1}}
            for s, t, fa, nf in pairs]
    path.write_text(json.dumps({"experiment": experiment, "dataset": dataset, "settings": {"k": 1}, "when": commit,
                                "machine": {"commit": commit, "cores": 2}, "total_s": 1.0, "pairs": rows}))
    return str(path)


def test_ablation_compares_on_the_variants_pairs(tmp_path):
    ref = _full(tmp_path / "ref.json", [("a", "b", 0.02, 0.02), ("c", "d", 0.04, 0.04), ("e", "f", 0.5, 0.5)], "r1")
    var = _full(tmp_path / "var.json", [("a", "b", 0.03, 0.03), ("c", "d", 0.05, 0.45)], "v1")
    lines = report.ablation_table([f"turn search off={var}|{ref}"])
    row = [x for x in lines if x.startswith("| turn search off")][0]
    # the reference restricted to the variant's two pairs: (0.02 + 0.04) / 2, not the 3-pair mean
    assert "| 2 | 0.0400 / 0.2400 / 1 | 0.0300 / 0.0300 / 0 |" in row and "(v1)" in row and "(r1)" in row
    short = _full(tmp_path / "short.json", [("a", "b", 0.02, 0.02)], "r2")
    with pytest.raises(SystemExit, match="1 of the variant's 2 pairs"):
        report.ablation_table([f"x={var}|{short}"])


def test_summary_row_per_experiment(tmp_path):
    e2 = _full(tmp_path / "e2.json", [("a", "b", 0.02, 0.02), ("c", "d", 0.04, 0.08)], "c1")
    e4 = _full(tmp_path / "e4.json", [("m", "s", 0.03, 0.03)], "c1", dataset="e4", experiment="E4")
    lines = report.summary_table([report.load_run(e2), report.load_run(e4)])
    assert lines[2] == "| E2 SCAPE | 2 | 0.0300 | 0.0500 | 1 | 100.0% | 0.0500 | 0.1000 |"
    assert lines[3].startswith("| E4 (SCAPE template, TOSCA michael) | 1 | 0.0300 | 0.0300 | 0 |")


def test_flag_table_counts_mirrored_and_correct_answers():
    pairs = [{"source": f"s{i}", "target": "t", "flipped": i < 2, "orientation": o}
             for i, o in enumerate([0.2, 0.75, 0.9, 0.8, 0.65, 0.95])]
    lines = report.flag_table([({"experiment": "E6", "pairs": pairs}, "x", "x")], thresholds=(0.5, 0.7, 0.8))
    rows = {ln.split()[1]: ln for ln in lines if ln.startswith("| 0.")}
    assert "1 of 2" in rows["0.5"] and "0.0%" in rows["0.5"]  # only the low-scoring mirrored answer
    assert "result.flagged" in rows["0.5"] and "result.flagged" not in rows["0.7"]
    assert "1 of 2" in rows["0.7"] and "25.0%" in rows["0.7"]  # one correct answer (0.65) flagged too
    assert "2 of 2" in rows["0.8"] and "25.0%" in rows["0.8"]
    assert "E6 s1->t 0.750" in lines[2]
    # the refined map's score is result.orientation; the answer's own is in info (or, in older
    # rows, where result.orientation was the answer's own, the row's orientation)
    for p in pairs:
        p["info"] = {"refined_orientation": 1.0 - p["orientation"], "orientation_markers": p["orientation"]}
    res = report.flag_table([({"experiment": "E6", "pairs": pairs}, "x", "x")], thresholds=(0.5,))
    assert "E6 s1->t 0.250" in res[2] and "refined map" in res[0]
    own = report.flag_table([({"experiment": "E6", "pairs": pairs}, "x", "x")], thresholds=(0.5,), which="markers")
    assert "E6 s1->t 0.750" in own[2] and "orientation_markers" in own[0]


def test_prepare_table_from_bench_prepare(tmp_path):
    """The reading and preparation table has one row per mesh, both versions' medians, and says
    whether the prepared meshes were the same."""
    med = [{"mesh": "a", "vertices": 1000, "load_s": 0.1, "prepare_s": 0.5},
           {"mesh": "b", "vertices": 210160, "load_s": 0.3, "prepare_s": 5.0}]
    d = {"machine": {"commit": "abc1234", "cores": 2}, "when": "now", "target_vertices": 3000,
         "current": {"runs": [[], [], []], "median": med},
         "baseline 253c4ad": {"runs": [[], [], []], "median": [dict(m, load_s=1.0, prepare_s=2.0) for m in med]},
         "same_prepared": [True, False]}
    path = tmp_path / "bench_prepare.json"
    path.write_text(json.dumps(d))
    lines = report.prepare_table(path)
    assert any("1 of 2" in x for x in lines)
    rows = [x for x in lines if x.startswith("| b ")]
    assert rows == ["| b | 210,160 | 0.30 s | 5.00 s | 1.00 s | 2.00 s |"]
    assert report.prepare_table(tmp_path / "absent.json") == []
