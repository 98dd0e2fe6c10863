"""Labelling throughput (issue 4): meshes per hour against a cached template, 1 and 2 workers.

    python scripts/bench_labelling.py --meshes 12 --out results/bench_labelling.json
    python scripts/bench_labelling.py --dataset michael --input-vertices 0 --out results/bench_labelling_michael.json

(a baseline: the same command with ``PYTHONPATH=<a worktree of it>``; the record names the
checkout whose package ran).

Input: SCAPE meshes from ../shared simplified to ~3,000 vertices and written to a temporary
folder (never into the repository; ``--input-vertices 0``: copied as they are, so each job reads and
simplifies the full scan; ``--dataset michael``: TOSCA michael1.. onto michael0, 53k-vertex scans), or synthetic hands of ~2,900 vertices where ../shared is
absent. The template (SCAPE mesh000 or a hand, 3,000 vertices) is built and cached first, so
the timed runs are what a labelling job costs once its template exists. Each worker count
labels the same meshes into a fresh output folder with ``label_dataset`` (the code behind
``pgse label``). Run on a quiet machine: it records wall time. With ``--hub`` (repeatable), each
worker count also labels with those hubs (``label_dataset(hub=[...])``), after the same run without
them, and records the hubs' verdicts and flags (``--hub-ask needed,majority``: once for each way
of asking the hubs, ``label_dataset(hub_ask=...)``; ``--units-check``: also with the units' second
opinion, ``units_check=True``). On shared meshes every run also records the labels'
feature-point errors (the protocol's, each feature point read at its nearest vertex of the
simplified input), so a run with hubs shows what their corrections did.

    python scripts/bench_labelling.py --meshes 24 --hub ../shared/data/tosca/michael0.off \
        --hub ../shared/data/scape/mesh001.off --hub ../shared/data/scape/mesh002.off \
        [--hub-ask needed,majority] --out results/x.json
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from benchmarks import SHARED, FeatureTruth, corrs, machine
from scipy.spatial import cKDTree

from pgse_torch import PGSEMatcher, load_mesh
from pgse_torch.labels import label_dataset
from pgse_torch.mesh import prepare_mesh
from pgse_torch.synthetic import bend, hand

ROOT = Path(__file__).resolve().parents[1]



def write_off(path: Path, v, f):
    with open(path, "w") as fh:
        fh.write(f"OFF\n{len(v)} {len(f)} 0\n")
        fh.writelines(f"{a:.6f} {b:.6f} {c:.6f}\n" for a, b, c in v)
        fh.writelines(f"3 {a} {b} {c}\n" for a, b, c in f)


def accuracy(out: Path, inputs: Path, dataset: str, template: str) -> dict:
    """The feature-point errors (the protocol's) of every labelled shared mesh of ``out``: each
    feature point read at its nearest vertex of the simplified input; ``direct`` where the hubs
    corrected the labels."""
    dset = "scape" if dataset == "scape" else "tosca"
    truth = FeatureTruth(dset, template)
    _, pid_t, _ = corrs(dset, template)
    rows = {}
    for npz in sorted(out.glob("*.npz")):
        orig = load_mesh(SHARED / "data" / dset / f"{npz.stem}.off")
        _, pid_s, sym = corrs(dset, npz.stem)
        near = cKDTree(load_mesh(inputs / f"{npz.stem}.off").vertices).query(orig.vertices[pid_s])[1]
        with np.load(npz) as z:
            row = {}
            for key, name in (("labels", "labels"), ("direct_labels", "direct")):
                if key in z.files:
                    lab = np.zeros(len(orig.vertices), np.int64)
                    lab[pid_s] = z[key][near]
                    row[name] = truth.errors(lab, pid_s, pid_t, sym, np.ones(len(pid_s), bool))
            rows[npz.stem] = row
    wrong = [k for k, r in rows.items() if r["labels"]["flipped"] or r["labels"]["no_flip"] > 0.15]
    return {"no_flip": float(np.mean([r["labels"]["no_flip"] for r in rows.values()])), "wrong": wrong,
            "mirrored": [k for k, r in rows.items() if r["labels"]["flipped"]], "meshes": rows}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", type=int, default=12)
    ap.add_argument("--vertices", type=int, default=3000)
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--geodesics", choices=["exact", "dijkstra"], default="exact", help="data-mesh geodesic backend")
    ap.add_argument("--data-vertices", type=int, default=None, help="simplify data meshes to this many vertices (default: --vertices)")
    ap.add_argument("--turn-search", action=argparse.BooleanOptionalAction, default=True,
                    help="the matcher's turn search (default on, as in the matcher)")
    ap.add_argument("--orientation", default="hybrid", help="the handedness design (MatcherSettings.orientation)")
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    ap.add_argument("--out", default=str(ROOT / "results" / "bench_labelling.json"))
    ap.add_argument("--dataset", choices=["scape", "michael"], default="scape",
                    help="scape: SCAPE meshes onto mesh000; michael: TOSCA michael1.. onto michael0 (53k-vertex scans)")
    ap.add_argument("--input-vertices", type=int, default=None,
                    help="simplify the input files to this many vertices beforehand (default: --vertices; 0: the "
                         "files as they are in ../shared, so each labelling job reads and simplifies full scans)")
    ap.add_argument("--hub", action="append", default=None,
                    help="a hub's mesh (repeat for more: label_dataset(hub=[...]), built like the template); with "
                         "--no-hub-baseline unset, every worker count also runs without hubs first, in the same run")
    ap.add_argument("--no-hub-baseline", action="store_true", help="with --hub: skip the runs without hubs")
    ap.add_argument("--hub-ask", default="needed",
                    help="with --hub: label_dataset(hub_ask=...) for each of these, comma-separated (needed,majority: "
                         "both, one after the other, in the same run)")
    ap.add_argument("--units-check", action="store_true",
                    help="every worker count also labels with units_check=True (the match again in the other geodesic "
                         "unit, pgse label --units-check), after the run without it")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="pgse-bench-labelling-"))
    inputs = tmp / "in"
    inputs.mkdir()
    folder = SHARED / "data" / ("scape" if args.dataset == "scape" else "tosca")
    pre = args.vertices if args.input_vertices is None else args.input_vertices
    source_set = None
    if folder.is_dir():
        source_set = folder.name
        first, pattern = ("mesh000", "mesh*.off") if args.dataset == "scape" else ("michael0", "michael*.off")
        name = "SCAPE meshes" if args.dataset == "scape" else "TOSCA michael meshes"
        source = f"{name} simplified to ~{pre} vertices" if pre else f"{name} as they are (full resolution)"
        template = load_mesh(folder / f"{first}.off")
        files = sorted((f for f in folder.glob(pattern) if f.stem != first), key=lambda f: int(re.sub(r"\D", "", f.stem)))
        for f in files[:args.meshes]:
            if pre:
                p = prepare_mesh(load_mesh(f), pre)
                write_off(inputs / f.name, p.vertices, p.faces)
            else:
                (inputs / f.name).write_bytes(f.read_bytes())
    else:
        source = "synthetic bent hands (~2,900 vertices)"
        template = hand(0.045)[0]
        for i in range(args.meshes):
            m, r = hand(0.045, jitter=0.2, seed=i)
            b = bend(m, r, finger_radius=0.6 + 0.05 * i)
            write_off(inputs / f"hand{i:03d}.off", b.vertices, b.faces)
    t0 = time.perf_counter()
    kw = dict(cache_dir=args.cache_dir, model_target_vertices=args.vertices, target_vertices=args.data_vertices or args.vertices,
              geodesic_backend=args.geodesics, turn_search=args.turn_search, orientation=args.orientation)
    matcher = PGSEMatcher.from_mesh(template, **kw)
    t_template = time.perf_counter() - t0
    hubs = [PGSEMatcher.from_mesh(load_mesh(h), **kw) for h in args.hub or []]
    package = Path(sys.modules["pgse_torch"].__file__).resolve().parents[1]  # the checkout under test (PYTHONPATH)
    record = {"machine": machine(package), "input": source, "meshes": args.meshes, "template_vertices": matcher.num_model_vertices,
              "data_working_vertices": args.data_vertices or args.vertices, "geodesics": args.geodesics,
              "template_build_or_cache_s": t_template, "settings": matcher.settings(), "hubs": args.hub or [], "runs": []}
    asks = args.hub_ask.split(",")
    variants = ([([], "needed", False)] if not hubs or not args.no_hub_baseline else []) + [(hubs, a, False) for a in asks
                                                                                              if hubs]
    if args.units_check:
        variants.append(([], "needed", True))
        checked = PGSEMatcher.from_state_dict(matcher.state_dict(), units_check=True)
    for w in [int(x) for x in args.workers.split(",")]:
        for with_hubs, ask, units in variants:
            out = tmp / f"out{w}{'_hubs_' + ask if with_hubs else ''}{'_units' if units else ''}"
            t0 = time.perf_counter()
            s = label_dataset(checked if units else matcher, inputs, out, workers=w, progress=False,
                              hub=with_hubs or None, hub_ask=ask)
            wall = time.perf_counter() - t0
            per = [json.loads(x) for x in (out / "manifest.jsonl").read_text().splitlines()]
            run = {"workers": w, "hubs": len(with_hubs), **({"hub_ask": ask} if with_hubs else {}),
                   **({"units_check": True, "flagged": len(s["flagged"])} if units else {}),
                   "done": s["done"], "failed": s["failed"], "wall_s": wall,
                   "meshes_per_hour": 3600 * s["done"] / wall,
                   "mean_time_per_mesh_s": sum(r.get("time_s", 0) for r in per) / max(len(per), 1)}
            if source_set is not None:
                run["accuracy"] = accuracy(out, inputs, args.dataset, first)
            if with_hubs:
                run["verdicts"] = {v: sum(r.get("hub_verdict") == v for r in per) for v in
                                   ("agrees", "disagrees", "corrected", "confirmed", "kept", "split")}
                run["flagged"] = len(s["flagged"])
            record["runs"].append(run)
            print(f"{w} worker(s), {len(with_hubs)} hub(s){' asked ' + ask if with_hubs else ''}"
                  f"{', units check' if units else ''}: {s['done']} meshes in {wall:.1f}s -> "
                  f"{run['meshes_per_hour']:.0f} meshes/hour (mean {run['mean_time_per_mesh_s']:.1f}s per mesh in a worker)"
                  + (f", verdicts {run['verdicts']}" if with_hubs else "")
                  + (f"; feature points no flip {run['accuracy']['no_flip']:.4f}, wrong {run['accuracy']['wrong']}"
                     if "accuracy" in run else ""), flush=True)
    Path(args.out).write_text(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
