"""Do the wrong answers follow the template's pose? Every 5th SCAPE mesh matched onto each of a few
SCAPE templates (a probe for issue 21; nothing in the matcher uses it).

    python scripts/probe_template_pose.py results/probe_template_pose/a.json --templates mesh000,mesh070,mesh052

The protocol's wrong answers on SCAPE (E2, E5) belong to about ten pose pairs, and their targets,
the templates, are in poses far from a neutral stance (kneeling, squatting, arms over the head).
Here the data are fixed (mesh001, mesh006, ..., mesh066: every 5th that exists) and the template
varies, with the default settings of the protocol runs (2,000 working vertices, templates cached
in results/cache). SCAPE meshes share vertex ids, so the truth at the 36 feature points is the
points themselves; the error is the protocol's (geodesic on the full-resolution template, over
sqrt(area)), with and without the left/right flip. One row per pair, written as it goes.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch
from benchmarks import SHARED, FeatureTruth, corrs, protocol_template

from pgse_torch import load_mesh

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--templates", default="mesh000,mesh070,mesh052,mesh064,mesh046,mesh047")
    ap.add_argument("--every", type=int, default=5, help="the data: every n-th SCAPE mesh from mesh001")
    args = ap.parse_args()
    torch.set_num_threads(1)
    scape = SHARED / "data" / "scape"
    data = [f"mesh{i:03d}" for i in range(1, 71, args.every) if (scape / f"mesh{i:03d}.off").exists()]
    _, pid, sym = corrs("scape", "mesh000")
    rows = []
    for t in args.templates.split(","):
        matcher, _ = protocol_template("scape", t, str(ROOT / "results" / "cache"))
        truth = FeatureTruth("scape", t)
        for d in data:
            if d == t:
                continue
            t0 = time.perf_counter()
            res = matcher(load_mesh(scape / f"{d}.off"))
            dt = time.perf_counter() - t0
            e = truth.errors(res.dense, pid, pid, sym, slice(None))
            rows.append({"template": t, "data": d, **e, "orientation": float(res.orientation),
                         "decision": res.info.get("hybrid_decision"), "time_s": dt})
            print(t, d, f"no flip {e['no_flip']:.3f} flip allowed {e['flip_allowed']:.3f}",
                  "mirrored" if e["flipped"] else "", res.info.get("hybrid_decision"), flush=True)
            Path(args.out).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
