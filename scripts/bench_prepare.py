"""Cost of reading and preparing data meshes, in one run: this checkout against a baseline commit.

    python scripts/bench_prepare.py --baseline 253c4ad --out results/bench_prepare.json

Run by hand on a quiet machine (never a test): it records wall times.

What a labelling run pays per file before the matcher starts: ``load_mesh`` (reading the file) and
``prepare_mesh`` (checks, repairs, orientation, simplification to ``--target-vertices``), each
version in its own fresh process, ``--repeats`` runs interleaved (A B A B ...), the median per
mesh. Meshes: TOSCA michael2 (53k vertices), cat1 (28k) and SCAPE mesh010 (12.5k) from
``../shared``, and a 210k-vertex scan made here (michael2 subdivided once, written as an OFF file
to a temporary folder); without ``../shared``, the built-in hand subdivided three times. The
prepared meshes of the two versions are compared (``same_prepared``: their vertices, faces and
maps hashed).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks import DATA, machine
from benchmarks.baseline import baseline_checkout

ROOT = Path(__file__).resolve().parents[1]

# run in a fresh process with the code under test first on sys.path
WORKER = r"""
import hashlib, json, logging, sys, time
args = json.loads(sys.argv[1])
sys.path.insert(0, args["root"])
logging.disable(logging.WARNING)
import numpy as np
from pgse_torch import load_mesh, prepare_mesh
out = []
for path in args["paths"]:
    t0 = time.perf_counter()
    mesh = load_mesh(path)
    t1 = time.perf_counter()
    p = prepare_mesh(mesh, args["target"])
    t2 = time.perf_counter()
    h = hashlib.sha1()
    for a in (p.vertices, p.faces, p.index, p.to_working):
        h.update(np.ascontiguousarray(a).tobytes())
    out.append({"path": path, "vertices": mesh.num_vertices, "load_s": t1 - t0, "prepare_s": t2 - t1,
                "hash": h.hexdigest()})
print("RESULT " + json.dumps(out))
"""


def meshes(folder: Path) -> list[tuple[str, str]]:
    """``(label, path)`` of the meshes timed (the large one written into ``folder``)."""
    import numpy as np
    import trimesh

    from pgse_torch import load_mesh

    if (DATA / "tosca" / "michael2.off").exists():
        out = [(f"{ds} {name}", str(DATA / ds / f"{name}.off")) for ds, name in
               (("tosca", "michael2"), ("tosca", "cat1"), ("scape", "mesh010"))]
        base = load_mesh(DATA / "tosca" / "michael2.off")
        tm = trimesh.Trimesh(base.vertices, base.faces, process=False).subdivide()
    else:
        from pgse_torch.synthetic import hand

        out = []
        m, _ = hand()
        tm = trimesh.Trimesh(m.vertices, m.faces, process=False).subdivide().subdivide().subdivide()
    big = folder / "large_scan.off"
    v, f = np.asarray(tm.vertices), np.asarray(tm.faces)
    with open(big, "w") as fh:
        fh.write(f"OFF\n{len(v)} {len(f)} 0\n")
        np.savetxt(fh, v, fmt="%.9g")
        np.savetxt(fh, np.c_[np.full(len(f), 3), f], fmt="%d")
    return out + [(f"subdivided scan ({len(v)} vertices)", str(big))]


def run_worker(root: Path, paths: list, target: int) -> list:
    arg = json.dumps({"root": str(root), "paths": paths, "target": target})
    p = subprocess.run([sys.executable, "-c", WORKER, arg], capture_output=True, text=True, cwd=str(root),
                       env=dict(os.environ, PYTHONPATH=str(root)))
    if p.returncode != 0:
        raise RuntimeError(f"worker in {root} failed:\n{p.stderr[-3000:]}")
    line = [x for x in p.stdout.splitlines() if x.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=None, help="git revision to time beside this checkout")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--target-vertices", type=int, default=3000)
    ap.add_argument("--out", default=str(ROOT / "results" / "bench_prepare.json"))
    args = ap.parse_args(argv)
    rec = {"machine": machine(), "when": time.strftime("%Y-%m-%d %H:%M:%S"), "target_vertices": args.target_vertices}
    with tempfile.TemporaryDirectory(prefix="pgse-prepare-") as folder, contextlib.ExitStack() as stack:
        items = meshes(Path(folder))
        rec["meshes"] = [label for label, _ in items]
        paths = [p for _, p in items]
        versions = [("current", ROOT)]
        if args.baseline:
            versions.append((f"baseline {args.baseline}", stack.enter_context(baseline_checkout(ROOT, args.baseline))))
        runs: dict = {label: [] for label, _ in versions}
        for rep in range(args.repeats):
            for label, root in versions:
                got = run_worker(root, paths, args.target_vertices)
                runs[label].append(got)
                for (name, _), r in zip(items, got):
                    print(f"{label} (run {rep + 1}): {name}: load {r['load_s']:.2f} s, prepare {r['prepare_s']:.2f} s",
                          flush=True)
    for label, _ in versions:
        rec[label] = {"runs": runs[label], "median": [
            {"mesh": name, "vertices": runs[label][0][j]["vertices"],
             "load_s": statistics.median(x[j]["load_s"] for x in runs[label]),
             "prepare_s": statistics.median(x[j]["prepare_s"] for x in runs[label])}
            for j, (name, _) in enumerate(items)]}
    if args.baseline:
        base = versions[1][0]
        rec["same_prepared"] = [c["hash"] == b["hash"] for c, b in zip(runs["current"][0], runs[base][0])]
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(rec, indent=1))
    for label, _ in versions:
        for m in rec[label]["median"]:
            print(f"{label}: {m['mesh']}: load {m['load_s']:.2f} s, prepare {m['prepare_s']:.2f} s (median)")
    if args.baseline:
        print(f"same prepared meshes: {rec['same_prepared']}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
