"""Correspondences through a neutral hub: both meshes of a pair matched onto one template in a neutral
pose, and the source's map composed with the inverse of the target's (a probe for issue 21).

    python scripts/probe_hub.py results/probe_hub/scape.json --experiment scape [--hub mesh000] [--shard 0/2]

The protocol's wrong answers come with some templates in unusual poses (BENCHMARKS.md, "Probe: do
the wrong answers follow the template's pose?"), while every SCAPE mesh matched onto mesh000 comes
out unmirrored (E8). So for a pair source -> target, both are matched onto the hub (default
settings, 2,000 working vertices, the hub's template cached in results/cache), and each source
feature point p goes to the target vertex x whose image on the hub is nearest (hub working
geodesics) to p's image: x = argmin_x G_hub(T(x), S(p)). The error is the protocol's at the
feature points (flip allowed and not, on the full-resolution target); the E5 rows cut their holes
as the protocol runs do. A pair with the hub as one of its meshes takes that leg as the identity.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from benchmarks import SHARED, corrs, cut_holes, protocol_pairs
from benchmarks.protocol import protocol_template

from pgse_torch import load_mesh, prepare_mesh
from pgse_torch.geodesics import GeodesicSolver
from pgse_torch.mesh import face_areas
from pgse_torch.metrics import feature_point_errors

ROOT = Path(__file__).resolve().parents[1]
HOLES = (0.01, 0.03, 0.05)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--experiment", choices=["scape", "e5"], default="scape")
    ap.add_argument("--hub", default="mesh000")
    ap.add_argument("--shard", default="0/1", help="i/n: every n-th row from the i-th (run n processes)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    pairs, src_set, tgt_set = protocol_pairs(args.experiment)
    if args.experiment == "e5":
        todo = [(p["source"], p["target"], h, n * len(HOLES) + k) for n, p in enumerate(pairs) for k, h in enumerate(HOLES)]
    else:
        todo = [(p["source"], p["target"], 0.0, 0) for p in pairs]
    shard, shards = (int(x) for x in args.shard.split("/"))
    todo = todo[shard::shards]
    scape = SHARED / "data" / "scape"
    hub, hub_nearest = protocol_template("scape", args.hub, str(ROOT / "results" / "cache"))
    G = hub.geodesics
    n_hub = len(hub_nearest)
    onto: dict = {}  # whole meshes' maps onto the hub (working ids of the hub), by name

    def to_hub(name: str, mesh=None) -> np.ndarray:
        """``(N,)`` hub working vertex of each vertex of mesh ``name`` (the identity for the hub)."""
        if name == args.hub and mesh is None:
            return np.asarray(hub_nearest, np.int64)
        if mesh is None and name in onto:
            return onto[name]
        res = hub(mesh if mesh is not None else load_mesh(scape / f"{name}.off"))
        out = np.asarray(hub_nearest, np.int64)[res.dense]
        if mesh is None:
            onto[name] = out
        return out

    rows: list = []
    state: dict = {}
    _, pid, sym = corrs("scape", "mesh000")
    for src, tgt, holes, hole_seed in todo:
        t0 = time.perf_counter()
        if state.get("target") != tgt:
            Xp = prepare_mesh(load_mesh(scape / f"{tgt}.off"))
            state = {"target": tgt, "Xp": Xp, "solver": GeodesicSolver(Xp.vertices, Xp.faces, name=tgt),
                     "area": float(face_areas(Xp.vertices, Xp.faces).sum()), "fields": {}}
        Z = load_mesh(scape / f"{src}.off")
        kept = np.ones(len(Z.vertices), bool)
        if holes:
            Z, kept = cut_holes(Z, holes, seed=hole_seed)
            zs = to_hub(src, Z) if src != args.hub else None
        else:
            zs = to_hub(src)
        if zs is None:  # the holed hub itself: its own vertices are the hub's
            zs = np.asarray(hub_nearest, np.int64)
        xs = to_hub(tgt)
        a = torch.from_numpy(zs[pid])
        d = G[a][:, torch.from_numpy(xs)]  # (P, N_target): hub distance from each feature point's image to each target vertex's
        pred = d.argmin(dim=1).numpy()
        tw = state["Xp"].to_working
        fe = feature_point_errors(state["solver"], tw[pred], tw[pid], sym, state["area"], state["fields"])
        keep = kept[pid]
        rows.append({"source": src, "target": tgt, "holes": holes, "no_flip": float(fe.direct[keep].mean()),
                     "flip_allowed": float(fe.errors[keep].mean()), "flipped": fe.flipped,
                     "time_s": time.perf_counter() - t0, "hub_vertices": n_hub})
        Path(args.out).write_text(json.dumps(rows, indent=1))
        print(src, tgt, holes, f"no flip {fe.direct[keep].mean():.3f} flip allowed {fe.errors[keep].mean():.3f}",
              "mirrored" if fe.flipped else "", flush=True)


if __name__ == "__main__":
    main()
