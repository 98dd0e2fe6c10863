"""Would the isometry decision choose the same twin from ZoomOuts on subsampled meshes? (A probe for
a cheaper handedness stage; nothing in the matcher uses it.)

    python scripts/probe_subsampled_judgment.py tosca michael0 michael1,...,michael8 results/probe_subsampled_michael.json
    python scripts/probe_subsampled_judgment.py scape mesh000 mesh001,mesh005,... results/probe_subsampled_scape.json

Each pair is matched with default settings (data at 3,000 vertices, the template cached in
results/cache). At every call of the decision's candidate refinement, each candidate is also
refined by ZoomOut on ``--samples`` data and model vertices only (a fixed random subset, the
markers included; the functional map from the subset with its masses rescaled; the same schedule),
and judged as the decision judges: the orientation score at the markers, the residual at the last
size over the subset. Recorded per call: both judgments' orientations, residuals, the twin each
picks (:func:`~pgse_torch.handedness.isometry.pick_isometric`) and the margin the hybrid reads.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from benchmarks import DATA

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from pgse_torch import PGSEMatcher, load_mesh  # noqa: E402
from pgse_torch.dense import solution_labels  # noqa: E402
from pgse_torch.handedness import isometry as I  # noqa: E402
from pgse_torch.handedness.hybrid import isometry_margin  # noqa: E402
from pgse_torch.handedness.score import solution_orientation  # noqa: E402
from pgse_torch.nearest import nearest_distances, nearest_in_groups  # noqa: E402


def subsampled_judgment(ctx, prep, vs, schedule, samples: int, seed: int = 0):
    """Orientation scores and residuals of the candidates ``vs`` from ZoomOut on subsets."""
    data, model = prep.spectrum, ctx.template.spectrum()
    nz, nx = data.vectors.shape[0], model.vectors.shape[0]
    rng = np.random.default_rng(seed)
    markers = prep.markers
    sz = np.unique(np.concatenate([markers, rng.choice(nz, min(samples, nz), replace=False)]))
    sx = np.sort(rng.choice(nx, min(samples, nx), replace=False))
    at_marker = np.searchsorted(sz, markers)
    fields = torch.from_numpy(prep.fields)
    maps = [solution_labels(fields, ctx.template.geodesics, v, ctx.dense_tau)[0][torch.from_numpy(sz)] for v in vs]
    phi_z = torch.from_numpy(data.vectors[sz])
    mass = torch.from_numpy(data.mass[sz]) * float(data.mass.sum() / data.mass[sz].sum())
    phi_x_all = torch.from_numpy(model.vectors)
    phi_x = phi_x_all[torch.from_numpy(sx)]
    start, stop, step = schedule
    k = start
    for k in range(start, stop + 1, step):
        pz = phi_z[:, :k]
        emb = torch.cat([(phi_x[:, :k] @ (pz.T @ (mass[:, None] * phi_x_all[T, :k])).T).float() for T in maps])
        best = nearest_in_groups(pz.float(), emb, len(maps))
        maps = [torch.from_numpy(sx)[best[:, j]] for j in range(len(maps))]
    ori, res = [], []
    for T in maps:
        ori.append(solution_orientation(prep, ctx.template, T[torch.from_numpy(at_marker)]))
        pz = phi_z[:, :k]
        emb = (phi_x[:, :k] @ (pz.T @ (mass[:, None] * phi_x_all[T, :k])).T).float()
        res.append(float(nearest_distances(pz.float(), emb).mean()) / k ** 0.5)
    return ori, res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("template")
    ap.add_argument("data")
    ap.add_argument("out")
    ap.add_argument("--samples", default="500,1000")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    sizes = [int(x) for x in args.samples.split(",")]
    orig = I.refined_candidates
    calls: list = []

    def spy(ctx, prep, vs, schedule, residual=True, stop_mirrored=False):
        res = orig(ctx, prep, vs, schedule, residual, stop_mirrored=False)  # full judgment, nothing stopped
        if residual:
            s = ctx.settings
            full_ori, full_res = [c.orientation for c in res], [c.residual for c in res]
            j = I.pick_isometric(full_ori, full_res, s.mirrored)
            row = {"full": {"orientation": full_ori, "residual": full_res, "pick": j}}
            if j >= 0:
                row["full"]["margin"] = isometry_margin({"handedness_choice": j, "handedness_orientations": full_ori,
                                                         "handedness_residuals": full_res})
            for m in sizes:
                t = time.process_time()
                o, r = subsampled_judgment(ctx, prep, vs, schedule, m)
                jm = I.pick_isometric(o, r, s.mirrored)
                row[str(m)] = {"orientation": o, "residual": r, "pick": jm, "cpu_s": time.process_time() - t}
                if jm >= 0:
                    row[str(m)]["margin"] = isometry_margin({"handedness_choice": jm, "handedness_orientations": o,
                                                             "handedness_residuals": r})
            calls.append(row)
        return res

    I.refined_candidates = spy
    matcher = PGSEMatcher.from_mesh(load_mesh(f"{DATA}/{args.dataset}/{args.template}.off"),
                                    cache_dir=str(Path(__file__).resolve().parents[1] / "results" / "cache"))
    rows = []
    for d in args.data.split(","):
        calls.clear()
        r = matcher(load_mesh(f"{DATA}/{args.dataset}/{d}.off"))
        rows.append({"pair": f"{d}->{args.template}", "orientation": r.orientation, "calls": list(calls)})
        Path(args.out).write_text(json.dumps(rows, indent=1, default=float))
        agree = {m: all(c["full"]["pick"] == c[str(m)]["pick"] for c in calls) for m in sizes}
        print(d, "picks agree:", agree, flush=True)


if __name__ == "__main__":
    main()
