"""Would the isometry decision choose the same twin from ZoomOuts on subsampled meshes? (A probe for
a cheaper handedness stage; nothing in the matcher uses it.)

    python scripts/probe_subsampled_judgment.py tosca michael0 michael1,...,michael8 results/probe_subsampled_michael.json
    python scripts/probe_subsampled_judgment.py scape mesh000 mesh001,mesh005,... results/probe_subsampled_scape.json
    python scripts/probe_subsampled_judgment.py --protocol e4 --done results/protocol_X/e4.json results/probe_subsampled_e4.json

``--protocol DATASET``: the protocol's pairs of that dataset at its 2,000 working vertices (the
templates as the protocol caches them; ``--done``: only the pairs already in that results JSON,
whose templates are cached).

Each pair is matched with default settings (data at 3,000 vertices, the template cached in
results/cache) and the candidates judged on the whole meshes (``judge_vertices`` = 0). At every
call of the decision's candidate refinement, each candidate is also refined by ZoomOut on
``--samples`` data and model vertices only (the matcher's ``judge_vertices`` judgment:
:func:`~pgse_torch.handedness.isometry.judgment_subsets`, the markers included, masses rescaled,
the same schedule), and judged as the decision judges: the orientation score at the markers, the residual at the last
size over the subset. Recorded per call: both judgments' orientations, residuals, the twin each
picks (:func:`~pgse_torch.handedness.isometry.pick_isometric`) and the margin the hybrid reads.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch
from benchmarks import DATA

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from pgse_torch import PGSEMatcher, load_mesh  # noqa: E402
from pgse_torch.handedness import isometry as I  # noqa: E402
from pgse_torch.handedness.hybrid import isometry_margin  # noqa: E402

full_subsets = I.judgment_subsets


def subsampled_judgment(ctx, prep, vs, schedule, samples: int, seed: int = 0):
    """Orientation scores and residuals of the candidates ``vs`` from ZoomOut on subsets (the
    matcher's own judgment, :func:`~pgse_torch.handedness.isometry.judge_on_subsets`)."""
    subsets = full_subsets(prep, ctx.template, samples, seed)
    return I.judge_on_subsets(ctx, prep, vs, schedule, subsets)


def summary(paths: list, accept: float = 0.85, lines=(0.005, 0.01, 0.02)) -> None:
    """Per file: how often the subsampled judgment picks the full one's twin, and how often the
    hybrid would call the first decision clear (refined score >= ``accept``, margin > line) with
    the full judgment at its 2% and with the subsampled one at each of ``lines`` (the pick's score
    from its full refinement)."""
    for f in paths:
        rows = json.loads(Path(f).read_text())
        sizes = [k for k in rows[0]["calls"][0] if k != "full"] if rows and rows[0]["calls"] else []
        n = sum(len(r["calls"]) for r in rows)

        def clear(j: dict, line: float, full: dict | None = None) -> bool:
            """(with ``full``: the pick's score from its full refinement, which stage 5 makes anyway)"""
            score = (full or j)["orientation"][j["pick"]] if j["pick"] >= 0 else 0.0
            return j["pick"] >= 0 and score >= accept and j.get("margin", 0) > line
        firsts = [r["calls"][0] for r in rows if r["calls"]]
        for m in sizes:
            agree = sum(c["full"]["pick"] == c[m]["pick"] for r in rows for c in r["calls"])
            full_clear = [clear(c["full"], 0.02) for c in firsts]
            text = [f"{f}: {m} vertices: picks agree on {agree} of {n} calls; first decisions clear: full {sum(full_clear)} of {len(firsts)}"]
            for line in lines:
                sub = [clear(c[m], line, c["full"]) for c in firsts]
                same = sum(a == b and (not a or c["full"]["pick"] == c[m]["pick"]) for a, b, c in zip(full_clear, sub, firsts))
                text.append(f"sub at {line:.1%}: {sum(sub)} clear, same route and answer as full on {same}")
            print("; ".join(text))


def main() -> None:
    if sys.argv[1:2] == ["--summary"]:
        summary(sys.argv[2:])
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("args", nargs="+", help="DATASET TEMPLATE DATA,DATA,... OUT, or OUT with --protocol")
    ap.add_argument("--protocol", help="the protocol's pairs of this dataset (tosca, scape, e4), at 2,000 vertices")
    ap.add_argument("--done", help="with --protocol: only the pairs in this results JSON")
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
    I.judgment_subsets = lambda *a, **k: None  # the matcher judges on the whole meshes; the spy on subsets
    cache = str(Path(__file__).resolve().parents[1] / "results" / "cache")
    if args.protocol:
        from benchmarks import protocol_pairs

        (out,) = args.args
        pairs, src_set, tgt_set = protocol_pairs(args.protocol)
        jobs = [(src_set, p["source"], tgt_set, p["target"]) for p in pairs]
        if args.done:
            done = {(r["source"], r["target"]) for r in json.loads(Path(args.done).read_text())["pairs"]}
            jobs = [j for j in jobs if (j[1], j[3]) in done]
        settings = dict(num_model_samples=150, model_target_vertices=2000, target_vertices=2000, num_markers=100)
    else:
        ds, template, data, out = args.args
        jobs = [(ds, d, ds, template) for d in data.split(",")]
        settings = {}
    rows, matchers = [], {}
    for src_set, d, tgt_set, template in jobs:
        calls.clear()
        if (tgt_set, template) not in matchers:
            matchers = {(tgt_set, template): PGSEMatcher.from_mesh(load_mesh(f"{DATA}/{tgt_set}/{template}.off"),
                                                                   cache_dir=cache, **settings)}
        r = matchers[(tgt_set, template)](load_mesh(f"{DATA}/{src_set}/{d}.off"))
        rows.append({"pair": f"{d}->{template}", "orientation": r.orientation, "calls": list(calls)})
        Path(out).write_text(json.dumps(rows, indent=1, default=float))
        agree = {m: all(c["full"]["pick"] == c[str(m)]["pick"] for c in calls) for m in sizes}
        print(d, "picks agree:", agree, flush=True)


if __name__ == "__main__":
    main()
