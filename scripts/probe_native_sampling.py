"""Does farthest point sampling on the native solver's fields change any marker of the protocol?

    python scripts/probe_native_sampling.py --out results/probe_native_sampling.json

Every data mesh of the whole protocol (E1-E7 as ``scripts/run_protocol.sh`` runs them: the same
pairs, resolutions and seeded holes, prepared as the matcher prepares them at 2,000 working
vertices) is sampled three ways:

* ``old``: as the package sampled before (pygeodesic's MMP fields, the plain argmax; the markers'
  full fields by the native solver);
* ``new``: as it samples now (``GeodesicSolver.farthest_point_fields`` with ``DATA_TIE``: the native
  solver's full fields, ties within 1e-9 to the lowest index);
* ``mmp_tie``: MMP's fields with the same tie rule (what an install without the native solver
  samples).

Where ``new`` has the same markers and normalisation (the largest field value) as ``old``, the
data's geodesic input to the CRF is the same to the bit, and so is the match. Records, per mesh,
which agree, and where not, the first differing sample. Needs ../shared and the native solver.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from benchmarks import SHARED, cut_holes, e1_pairs, machine, protocol_pairs

from pgse_torch import load_mesh
from pgse_torch.geodesics import GeodesicSolver
from pgse_torch.mesh import prepare_mesh
from pgse_torch.sampling import DATA_TIE, farthest_point_samples

# (dataset, variants, every, offset) as scripts/run_protocol.sh runs them
EXPERIMENTS = [("tosca", [(None, None)], 1, 0), ("scape", [(None, None)], 1, 0),
               ("e3", [("data_vertices", v) for v in (4000, 2000, 1000)], 23, 0),
               ("e3", [("data_vertices", v) for v in (4000, 2000, 1000)], 23, 11),
               ("e4", [(None, None)], 1, 0), ("e5", [("holes", h) for h in (0.01, 0.03, 0.05)], 1, 0),
               ("e6", [(None, None)], 1, 0),
               ("e7", [("data_vertices", v) for v in (1000, 2000, 4000)] + [("holes", 0.03)], 1, 0),
               ("e1", [(None, None)], 1, 0)]


def data_meshes(target_vertices: int):
    """Each distinct (data mesh, working resolution, holes) of the protocol, once."""
    seen = set()
    for dataset, variants, every, offset in EXPERIMENTS:
        if dataset == "e1":
            pairs, src_set = e1_pairs(), "tosca"
        else:
            pairs, src_set, _ = protocol_pairs(dataset)
        position = {(p["source"], p["target"]): n for n, p in enumerate(pairs)}
        for p in pairs[offset::every]:
            for vkind, vval in variants:
                seed = position[(p["source"], p["target"])] * len(variants) + variants.index((vkind, vval))
                holes = vval if vkind == "holes" else 0.0
                n = vval if vkind == "data_vertices" else target_vertices
                key = (src_set, p["source"], n, holes, seed if holes else 0)
                if key not in seen:
                    seen.add(key)
                    yield dataset, key


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target-vertices", type=int, default=2000)
    ap.add_argument("--markers", type=int, default=100)
    ap.add_argument("--limit", type=int, default=0, help="only the first n meshes")
    ap.add_argument("--out", default="")
    args = ap.parse_args(argv)
    if not (SHARED / "data").is_dir():
        print("../shared/data absent: nothing to probe")
        return 0
    record = {"machine": machine(), "markers": args.markers, "target_vertices": args.target_vertices, "meshes": []}
    t_all = time.perf_counter()
    for i, (dataset, (src_set, name, n, holes, seed)) in enumerate(data_meshes(args.target_vertices)):
        if args.limit and i >= args.limit:
            break
        Z = load_mesh(SHARED / "data" / src_set / f"{name}.off")
        if holes:
            Z, _ = cut_holes(Z, holes, seed=seed)
        p = prepare_mesh(Z, n)
        solver = GeodesicSolver(p.vertices, p.faces, "exact", Z.name)
        mmp = GeodesicSolver(p.vertices, p.faces, "exact", Z.name, native=False)
        t0 = time.perf_counter()
        s_old, _, start_old = farthest_point_samples(mmp.distances, mmp.lower_nearest, mmp.n, args.markers, seed=0)
        t1 = time.perf_counter()
        s_new, f_new, start_new = solver.farthest_point_fields(args.markers, seed=0, workers=1, tie=DATA_TIE)
        t2 = time.perf_counter()
        s_tie, _, _ = farthest_point_samples(mmp.distances, mmp.lower_nearest, mmp.n, args.markers, seed=0, tie=DATA_TIE)
        same = bool(np.array_equal(s_old, s_new))
        f_old = f_new if same else solver.from_sources(s_old)
        norm_old = max(float(f_old.max()), float(start_old.max()))
        norm_new = max(float(f_new.max()), float(start_new.max()))
        row = {"experiment": dataset, "set": src_set, "mesh": name, "vertices": int(solver.n), "holes": holes,
               "same_markers": same, "same_norm": norm_old == norm_new,
               "mmp_tie_same_markers": bool(np.array_equal(s_tie, s_new)),
               "old_sampling_s": round(t1 - t0, 3), "new_s": round(t2 - t1, 3)}
        if not same:
            j = int(np.nonzero(s_old != s_new)[0][0])
            row["first_difference"] = {"index": j, "old": int(s_old[j]), "new": int(s_new[j])}
        record["meshes"].append(row)
        print(json.dumps(row), flush=True)
        if args.out:
            Path(args.out).write_text(json.dumps(record, indent=1))
    rows = record["meshes"]
    record["summary"] = {"meshes": len(rows), "same_markers": sum(r["same_markers"] for r in rows),
                         "same_norm": sum(r["same_norm"] for r in rows),
                         "same_markers_and_norm": sum(r["same_markers"] and r["same_norm"] for r in rows),
                         "mmp_tie_same_markers": sum(r["mmp_tie_same_markers"] for r in rows),
                         "total_s": time.perf_counter() - t_all}
    print(record["summary"])
    if args.out:
        Path(args.out).write_text(json.dumps(record, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
