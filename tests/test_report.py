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
