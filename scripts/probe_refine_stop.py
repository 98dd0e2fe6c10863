"""Where the isometry decision's candidates' orientation scores go during their ZoomOut (the
evidence for ``HandednessSettings.refine_stop``).

    python scripts/probe_refine_stop.py tosca michael0 michael1,...,michael8 results/probe_refine_stop_michael.json
    python scripts/probe_refine_stop.py scape mesh000 mesh001,mesh005,... results/probe_refine_stop_scape.json
    python scripts/probe_refine_stop.py --summary results/probe_refine_stop_*.json

Each pair is matched with default settings (data at 3,000 vertices, the template cached in
results/cache); every call of the decision's candidate refinement is repeated step by step,
recording each candidate's score at the markers after every ZoomOut size (the first entry: the
dense map before ZoomOut), and checked to end at the same maps. ``--summary``: for the rule
"stop after two successive sizes under 0.3", the candidates it stops and the highest score any of
them reaches after its stop, and the lowest score of those it keeps.
"""
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import numpy as np
import torch
from benchmarks import DATA

import pgse_torch.handedness.isometry as I
from pgse_torch import PGSEMatcher, load_mesh
from pgse_torch.handedness.score import solution_orientation
from pgse_torch.nearest import nearest_in_groups
from pgse_torch.refine import _carried


def summary(paths, line=0.3):
    stopped, kept = [], []
    for f in paths:
        for r in json.load(open(f)):
            for c in r["calls"]:
                for t in c["traj"]:
                    steps = t[1:]
                    at = next((i for i in range(1, len(steps)) if steps[i] < line and steps[i - 1] < line), None)
                    (kept if at is None else stopped).append((max(steps[at:]), r["pair"]) if at is not None else (min(steps), steps[-1], r["pair"]))
    print(f"{len(stopped)} candidates stopped, highest score after the stop {max(stopped)[0]:.3f} ({max(stopped)[1]})")
    print(f"{len(kept)} kept, lowest score on the way {min(kept)[0]:.3f} (ending at {min(kept)[1]:.3f}, {min(kept)[2]})")


if sys.argv[1] == "--summary":
    summary(sys.argv[2:])
    sys.exit(0)
ds, tmpl, datas, out = sys.argv[1], sys.argv[2], sys.argv[3].split(","), sys.argv[4]
rows = []
orig = I.refined_candidates
cur = {}
def spy(ctx, prep, vs, schedule, residual=True, **kw):
    res = orig(ctx, prep, vs, schedule, residual, **kw)
    fields = torch.from_numpy(prep.fields)
    from pgse_torch.dense import solution_labels
    maps = [solution_labels(fields, ctx.template.geodesics, v, ctx.dense_tau)[0] for v in vs]
    data, model = prep.spectrum, ctx.template.spectrum()
    phi_z, mz = torch.from_numpy(data.vectors), torch.from_numpy(data.mass)
    phi_x = torch.from_numpy(model.vectors)
    mk = torch.from_numpy(prep.markers)
    traj = [[solution_orientation(prep, ctx.template, T[mk]) for T in maps]]
    start, stop, step = schedule
    for k in range(start, stop + 1, step):
        pz, px = phi_z[:, :k], phi_x[:, :k]
        emb = torch.cat([_carried(pz, mz, px, T) for T in maps])
        best = nearest_in_groups(pz.float(), emb, len(maps))
        maps = [best[:, j].contiguous() for j in range(len(maps))]
        traj.append([solution_orientation(prep, ctx.template, T[mk]) for T in maps])
    assert all(torch.equal(a, b.labels) for a, b in zip(maps, res) if not b.stopped)
    cur.setdefault("calls", []).append({"traj": np.round(np.array(traj).T, 4).tolist(), "residual": [c.residual for c in res]})
    return res
I.refined_candidates = spy
M = PGSEMatcher.from_mesh(load_mesh(f"{DATA}/{ds}/{tmpl}.off"), cache_dir=str(Path(__file__).resolve().parents[1] / "results" / "cache"))
for d in datas:
    cur.clear()
    r = M(load_mesh(f"{DATA}/{ds}/{d}.off"))
    rows.append({"pair": f"{d}->{tmpl}", "orientation": r.orientation, "info_choice": r.info.get("handedness_choice"),
                 "decision": r.info.get("hybrid_decision"), **cur})
    json.dump(rows, open(out, "w"))
    print(d, r.orientation, r.info.get("hybrid_decision"), flush=True)
