import json
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from pgse_torch import PGSEMatcher, SettingsError
from pgse_torch.labels import CorrespondenceLabeller, label_dataset, load_labels, read_vts, write_vts
from pgse_torch.synthetic import bend, hand

SMALL = dict(num_model_samples=20, num_markers=10, workers=1)


@pytest.fixture(scope="module")
def small_matcher():
    return PGSEMatcher.from_mesh(hand(0.2)[0], **SMALL)


def make_folder(root: Path, n: int, bad: bool = True, spacing: float = 0.2):
    root.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        m, r = hand(spacing - 0.005 * (i % 4), jitter=0.2, seed=i)
        b = bend(m, r, finger_radius=0.6 + 0.1 * i)
        sub = root / ("a" if i % 2 else "b")
        sub.mkdir(exist_ok=True)
        trimesh.Trimesh(b.vertices, b.faces, process=False).export(sub / f"m{i:02d}.ply")
    if bad:
        (root / "broken.off").write_text("OFF\n3 1 0\n0 0 0\n")
    return root


def test_labeller_dense_and_cache(tmp_path, small_matcher):
    m, r = hand(0.15, jitter=0.2, seed=5)
    data = bend(m, r)
    lab = CorrespondenceLabeller(small_matcher, cache_dir=tmp_path / "cache", threshold=0.3)
    out = lab(data)
    assert out["labels"].shape == (m.num_vertices,) and out["labels"].dtype == torch.int64
    assert out["confidence"].dtype == torch.float32 and out["valid"].dtype == torch.bool
    assert int(out["labels"].max()) < small_matcher.model_num_original
    files = list((tmp_path / "cache").rglob("*.npz"))
    assert len(files) == 1
    again = lab(data)  # read from the cache
    assert torch.equal(again["labels"], out["labels"]) and torch.equal(again["valid"], out["valid"])
    clone = pickle.loads(pickle.dumps(lab))  # what a DataLoader worker gets
    assert torch.equal(clone(data)["labels"], out["labels"])


class MeshDS(torch.utils.data.Dataset):
    """What a user writes: (vertices, faces, labels, confidence) per mesh."""

    def __init__(self, meshes, labeller):
        self.meshes, self.labeller = meshes, labeller

    def __len__(self):
        return len(self.meshes)

    def __getitem__(self, i):
        m = self.meshes[i]
        lab = self.labeller(m)
        return {"vertices": torch.from_numpy(m.vertices), "faces": torch.from_numpy(m.faces),
                "labels": lab["labels"], "confidence": lab["confidence"], "valid": lab["valid"]}


def test_cache_key_follows_the_algorithm_version(small_matcher, monkeypatch):
    import pgse_torch.template_cache as M
    from pgse_torch.labels import template_key

    key = template_key(small_matcher)
    assert template_key(small_matcher) == key
    monkeypatch.setattr(M, "ALGORITHM_VERSION", M.ALGORITHM_VERSION + 1)
    assert template_key(small_matcher) != key  # labels cached by an older algorithm are not reused


def test_labeller_in_dataloader_workers(tmp_path, small_matcher):
    meshes = []
    for i in range(4):
        m, r = hand(0.2, jitter=0.2, seed=i)
        meshes.append(bend(m, r))
    lab = CorrespondenceLabeller(small_matcher)
    # spawn: the dataset (and the labeller in it) is pickled into each worker
    dl = torch.utils.data.DataLoader(MeshDS(meshes, lab), batch_size=None, num_workers=2, multiprocessing_context="spawn")
    got = [b["labels"] for b in dl]
    want = [lab(m)["labels"] for m in meshes]
    assert all(torch.equal(g, w) for g, w in zip(got, want))


def test_vts_round_trip(tmp_path):
    labels = np.array([0, 5, 2, 7])
    write_vts(tmp_path / "x.vts", labels)
    assert (tmp_path / "x.vts").read_text().split() == ["1", "6", "3", "8"]
    assert np.array_equal(read_vts(tmp_path / "x.vts"), labels)


def test_label_dataset_resumable_with_failures(tmp_path, small_matcher):
    src = make_folder(tmp_path / "in", 4)
    out = tmp_path / "out"
    s1 = label_dataset(small_matcher, src, out, progress=False, vts=True)
    assert s1["done"] == 4 and s1["failed"] == 1 and s1["skipped"] == 0
    assert "broken.off" in s1["failures"][0][0]
    assert (out / "a" / "m01.npz").exists() and (out / "a" / "m01.vts").exists()
    lab = load_labels(out / "a" / "m01.npz")
    assert lab["labels"].dtype == np.int64 and lab["valid"].dtype == bool
    s2 = label_dataset(small_matcher, src, out, progress=False)
    assert s2["done"] == 0 and s2["skipped"] == 4 and s2["failed"] == 1
    lines = [json.loads(x) for x in (out / "manifest.jsonl").read_text().splitlines()]
    assert {x["status"] for x in lines} == {"done", "failed", "skipped"}
    assert not list(out.rglob(".*tmp*"))


def test_two_workers_equal_one(tmp_path, small_matcher):
    src = make_folder(tmp_path / "in", 4, bad=False)
    label_dataset(small_matcher, src, tmp_path / "o1", progress=False, workers=1)
    label_dataset(small_matcher, src, tmp_path / "o2", progress=False, workers=2)
    for f in sorted((tmp_path / "o1").rglob("m*.npz")):
        a, b = load_labels(f), load_labels(tmp_path / "o2" / f.relative_to(tmp_path / "o1"))
        assert np.array_equal(a["labels"], b["labels"]) and np.array_equal(a["confidence"], b["confidence"])


def test_ray_backend_same_outputs_as_local(tmp_path, small_matcher):
    """The Ray backend against a local Ray instance: same labels, same bytes, same failures."""
    ray = pytest.importorskip("ray", reason="Ray not installed (pip install 'pgse_torch[ray]')")
    src = make_folder(tmp_path / "in", 4)
    local = label_dataset(small_matcher, src, tmp_path / "local", progress=False, vts=True)
    remote = label_dataset(small_matcher, src, tmp_path / "ray", progress=False, vts=True, backend="ray", workers=2)
    assert not ray.is_initialized()  # the local instance it started is shut down
    assert (remote["done"], remote["failed"], remote["skipped"]) == (local["done"], local["failed"], local["skipped"]) == (4, 1, 0)
    assert "broken.off" in remote["failures"][0][0]
    outs = sorted(p.relative_to(tmp_path / "local") for p in (tmp_path / "local").rglob("m*.*") if p.suffix in (".npz", ".vts"))
    assert len(outs) == 8  # npz + vts per good mesh
    for rel in outs:
        assert (tmp_path / "local" / rel).read_bytes() == (tmp_path / "ray" / rel).read_bytes(), rel
    again = label_dataset(small_matcher, src, tmp_path / "ray", progress=False, backend="ray", workers=2)
    assert again["skipped"] == 4 and again["done"] == 0
    with pytest.raises(ValueError, match="backend"):
        label_dataset(small_matcher, src, tmp_path / "x", progress=False, backend="spark")


KILL_RUN = r"""
import sys
import time
from pgse_torch.labels import label_dataset
label_dataset(sys.argv[1], sys.argv[2], sys.argv[3], progress=False)
"""


@pytest.mark.slow
def test_sigkill_and_restart_loses_nothing(tmp_path, small_matcher):
    src = make_folder(tmp_path / "in", 12, bad=False, spacing=0.14)
    tpl = tmp_path / "template.pt"
    small_matcher.save(tpl)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    cmd = [sys.executable, "-c", KILL_RUN, str(tpl), str(src)]
    ref = tmp_path / "ref"
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd + [str(ref)], env=env)  # an uninterrupted run
    start = None
    while p.poll() is None:  # start-up and the first mesh: until its labels appear
        if start is None and any(ref.rglob("m*.npz")):
            start = time.perf_counter() - t0
        time.sleep(0.02)
    assert p.returncode == 0
    duration = time.perf_counter() - t0
    start = duration if start is None else start
    out = tmp_path / "out"
    rng = np.random.default_rng(0)
    kills = 0
    for attempt in range(40):
        p = subprocess.Popen(cmd + [str(out)], env=env)
        try:  # each run cut after its start-up and a fifth to a third of the work: at least two cuts
            p.wait(timeout=start + float(rng.uniform(0.2, 0.35)) * (duration - start))
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGKILL)
            p.wait()
            kills += 1
        if p.returncode == 0:
            break
    else:
        subprocess.run(cmd + [str(out)], env=env, check=True)
    assert kills >= 2, f"only {kills} kill(s) in {attempt + 1} runs of {duration:.1f}s"
    want = sorted(f.relative_to(ref) for f in ref.rglob("m*.npz"))
    got = sorted(f.relative_to(out) for f in out.rglob("m*.npz"))
    assert got == want
    for f in want:
        assert (ref / f).read_bytes() == (out / f).read_bytes()
    assert not [f for f in out.rglob("*") if "tmp" in f.name]


def test_flag_of_a_possibly_mirrored_answer(tmp_path, small_matcher, monkeypatch):
    from pgse_torch.result import MIRRORED_FLAG, MatchResult

    r = MatchResult(np.zeros(3, np.int64), np.zeros(3, np.int64), np.ones(3, np.float32), np.zeros(3, np.int64))
    for score, flagged in ((MIRRORED_FLAG - 0.2, True), (MIRRORED_FLAG + 0.2, False), (float("nan"), True)):
        r.orientation = score
        assert r.flagged is flagged
        z = r.to_npz_dict()
        assert bool(z["flagged"]) is flagged and (np.isnan(z["orientation"]) or abs(z["orientation"] - score) < 1e-6)
    # labelling: the flag goes into each label file and the manifest, and the summary lists the flagged meshes
    src = make_folder(tmp_path / "in", 2, bad=False)
    clean = label_dataset(small_matcher, src, tmp_path / "o1", progress=False)
    files = sorted((tmp_path / "o1").rglob("*.npz"))
    assert len(files) == 2
    for f in files:
        z = load_labels(f)
        assert bool(z["flagged"]) == (not float(z["orientation"]) >= MIRRORED_FLAG)
    monkeypatch.setattr(MatchResult, "flagged", property(lambda self: True))
    s = label_dataset(small_matcher, src, tmp_path / "o2", progress=False)
    assert s["done"] == 2 and sorted(s["flagged"]) == sorted(str(p) for p in src.rglob("*.ply"))
    assert all(bool(load_labels(f)["flagged"]) for f in (tmp_path / "o2").rglob("*.npz"))
    lines = [json.loads(x) for x in (tmp_path / "o2" / "manifest.jsonl").read_text().splitlines()]
    assert all(x["flagged"] for x in lines if x["status"] == "done")
    assert len(clean["flagged"]) == sum(bool(load_labels(f)["flagged"]) for f in files)
    # label files written before the flag existed: derived from the score
    old = {k: v for k, v in np.load(files[0]).items() if k != "flagged"}
    np.savez(tmp_path / "old.npz", **old)
    assert bool(load_labels(tmp_path / "old.npz")["flagged"]) == (not float(old["orientation"]) >= MIRRORED_FLAG)


def test_labelling_with_a_hub(tmp_path, small_matcher):
    """``hub=``: every mesh also gets the hub's second opinion, in its labels, the manifest and the
    flag; one worker and two give the same files; the labeller carries its hub into workers."""
    hub = PGSEMatcher.from_mesh(hand(0.18, jitter=0.2, seed=7, name="hub")[0], **SMALL)
    src = make_folder(tmp_path / "in", 2, bad=True)
    s1 = label_dataset(small_matcher, src, tmp_path / "o1", progress=False, hub=hub)
    assert s1["done"] == 2 and s1["failed"] == 1 and (tmp_path / "o1" / "hub.pt").exists()
    lines = [json.loads(x) for x in (tmp_path / "o1" / "manifest.jsonl").read_text().splitlines()]
    done = [x for x in lines if x["status"] == "done"]
    assert all("hub_disagreement" in x and x["flagged"] == (x["hub_flagged"] or x["orientation"] < 0.5) for x in done)
    assert sorted(s1["flagged"]) == sorted(x["input"] for x in done if x["flagged"])
    lab = load_labels(tmp_path / "o1" / "a" / "m01.npz")
    assert lab["hub_labels"].shape == lab["labels"].shape and lab["hub_labels"].max() < int(small_matcher.model_num_original)
    assert float(lab["hub_disagreement"]) >= 0
    s2 = label_dataset(small_matcher, src, tmp_path / "o2", progress=False, hub=hub, workers=2)
    assert s2["done"] == 2
    for name in ("a/m01.npz", "b/m00.npz"):
        a, b = load_labels(tmp_path / "o1" / name), load_labels(tmp_path / "o2" / name)
        assert all(np.array_equal(a[k], b[k]) for k in ("labels", "hub_labels", "hub_disagreement", "flagged"))
    lab = CorrespondenceLabeller(small_matcher, hub=hub)
    again = pickle.loads(pickle.dumps(lab))
    m, r = hand(0.15, jitter=0.2, seed=5)
    out = again(bend(m, r))
    assert "hub_disagreement" in out and out["labels"].shape == (m.num_vertices,)
    assert lab._key != CorrespondenceLabeller(small_matcher)._key  # labels cached with a hub are not reused without


def test_labelling_with_two_hubs(tmp_path, small_matcher):
    """``hub=[a, b]``: both hubs saved for the workers, every mesh's verdict in its labels and the
    manifest, the labels those of the verdict's answer; the labeller pickles its hubs."""
    hubs = [PGSEMatcher.from_mesh(hand(s, jitter=0.2, seed=k, name=f"hub{k}")[0], **SMALL)
            for s, k in ((0.18, 7), (0.17, 8))]
    src = make_folder(tmp_path / "in", 2, bad=False)
    s = label_dataset(small_matcher, src, tmp_path / "o", progress=False, hub=hubs)
    assert s["done"] == 2 and (tmp_path / "o" / "hub.pt").exists() and (tmp_path / "o" / "hub_1.pt").exists()
    assert (tmp_path / "o" / "hub_maps.pt").exists()  # the template's maps onto the hubs, once for every worker
    s2 = label_dataset(small_matcher, src, tmp_path / "o2", progress=False, hub=hubs, workers=2)
    assert s2["done"] == 2
    for name in ("a/m01.npz", "b/m00.npz"):
        a, b = load_labels(tmp_path / "o" / name), load_labels(tmp_path / "o2" / name)
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    lines = [json.loads(x) for x in (tmp_path / "o" / "manifest.jsonl").read_text().splitlines()]
    verdicts = ("agrees", "corrected", "confirmed", "kept", "split")
    assert all(x["hub_verdict"] in verdicts for x in lines)
    assert sorted(s["corrected"]) == sorted(x["input"] for x in lines if x["hub_verdict"] == "corrected")
    lab = load_labels(tmp_path / "o" / "a" / "m01.npz")
    assert str(lab["hub_verdict"]) in verdicts
    assert ("direct_labels" in lab) == (str(lab["hub_verdict"]) == "corrected")
    labeller = pickle.loads(pickle.dumps(CorrespondenceLabeller(small_matcher, hub=hubs)))
    assert all(r._preimage is not None for r in labeller.check.routes)  # the maps came along
    assert len(labeller.hubs) == 2 and labeller._key != CorrespondenceLabeller(small_matcher, hub=hubs[0])._key
    m, r = hand(0.15, jitter=0.2, seed=5)
    assert labeller(bend(m, r))["hub_verdict"] in verdicts
    # hub_ask="majority": the same labels, flagged unless both hubs agree with them (most of two: both)
    s3 = label_dataset(small_matcher, src, tmp_path / "o3", progress=False, hub=hubs, hub_ask="majority", workers=2)
    assert s3["done"] == 2
    for name in ("a/m01.npz", "b/m00.npz"):
        a, c = load_labels(tmp_path / "o" / name), load_labels(tmp_path / "o3" / name)
        assert np.array_equal(a["labels"], c["labels"]) and str(a["hub_verdict"]) == str(c["hub_verdict"])
        assert bool(c["flagged"]) >= bool(a["flagged"])  # asking more hubs can only add flags
    majority = CorrespondenceLabeller(small_matcher, hub=hubs, hub_ask="majority")
    assert majority._key != labeller._key and pickle.loads(pickle.dumps(majority)).check.ask == "majority"
    with pytest.raises(SettingsError, match="hub_ask='most'"):
        label_dataset(small_matcher, src, tmp_path / "o4", progress=False, hub=hubs, hub_ask="most")
    assert not (tmp_path / "o4").exists()  # refused before any work


def test_ray_backend_with_hubs_same_outputs_as_local(tmp_path, small_matcher):
    """Hubs on the Ray backend (their matchers and the template's maps onto them in the object
    store): the same label files as the local backend."""
    pytest.importorskip("ray", reason="Ray not installed (pip install 'pgse_torch[ray]')")
    hubs = [PGSEMatcher.from_mesh(hand(s, jitter=0.2, seed=k, name=f"hub{k}")[0], **SMALL)
            for s, k in ((0.18, 7), (0.17, 8))]
    src = make_folder(tmp_path / "in", 2, bad=False)
    label_dataset(small_matcher, src, tmp_path / "local", progress=False, hub=hubs)
    remote = label_dataset(small_matcher, src, tmp_path / "ray", progress=False, hub=hubs, backend="ray", workers=2)
    assert remote["done"] == 2
    for rel in ("a/m01.npz", "b/m00.npz"):
        assert (tmp_path / "local" / rel).read_bytes() == (tmp_path / "ray" / rel).read_bytes(), rel


def test_pgse_label_with_a_hub(tmp_path, capsys):
    """``pgse label --hub``: the command line labels a folder with the hub's second opinion and
    says how many meshes are flagged; with ``--hub`` twice, how many the hubs corrected."""
    from pgse_torch.cli import main

    src = make_folder(tmp_path / "in", 2, bad=False)
    for name, spacing, seed in (("template.ply", 0.2, 0), ("hub.ply", 0.18, 7)):
        m = hand(spacing, jitter=0.2 if seed else 0.0, seed=seed)[0]
        trimesh.Trimesh(m.vertices, m.faces, process=False).export(tmp_path / name)
    out = tmp_path / "out"
    argv = ["label", "--template", str(tmp_path / "template.ply"), "--input", str(src), "--output", str(out),
            "--hub", str(tmp_path / "hub.ply"), "--samples", "20", "--markers", "10", "--no-progress", "--no-cache"]
    assert main(argv) == 0
    said = capsys.readouterr().out
    assert "done 2, skipped 0, failed 0, flagged" in said
    lines = [json.loads(x) for x in (out / "manifest.jsonl").read_text().splitlines()]
    assert len(lines) == 2 and all("hub_disagreement" in x for x in lines) and (out / "hub.pt").exists()
    m = hand(0.17, jitter=0.2, seed=8)[0]  # a second hub: --hub repeated, the summary counts the corrected
    trimesh.Trimesh(m.vertices, m.faces, process=False).export(tmp_path / "hub2.ply")
    argv[argv.index(str(out))] = str(tmp_path / "out2")
    assert main(argv + ["--hub", str(tmp_path / "hub2.ply")]) == 0
    said = capsys.readouterr().out
    assert "done 2, skipped 0, failed 0, flagged" in said and ", corrected " in said
    assert (tmp_path / "out2" / "hub_1.pt").exists()
    argv[argv.index(str(tmp_path / "out2"))] = str(tmp_path / "out3")
    assert main(argv + ["--hub", str(tmp_path / "hub2.ply"), "--hub-ask", "majority"]) == 0
    said = capsys.readouterr().out
    assert "done 2, skipped 0, failed 0, flagged" in said
    assert all("or most hubs, agree with the labels" in ln for ln in said.splitlines() if ln.startswith("flagged ("))
    argv[argv.index(str(tmp_path / "hub.ply"))] = str(tmp_path / "template.ply")  # the template as its own hub
    assert main(argv) == 2
    assert "a hub is the template itself" in capsys.readouterr().err
