"""Pictures of one TOSCA and one SCAPE correspondence (corresponding regions share a colour).

    python scripts/render_examples.py --out docs/

Needs ../shared; templates come from the benchmark's cache when present.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pgse_torch import PGSEMatcher, load_mesh  # noqa: E402
from pgse_torch.viz import render_pair  # noqa: E402

SHARED = ROOT.parent / "shared" / "data"
PAIRS = [("tosca", "cat2", "cat6"), ("scape", "mesh000", "mesh037")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs"))
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    ap.add_argument("--target-vertices", type=int, default=2000)
    args = ap.parse_args(argv)
    if not SHARED.is_dir():
        sys.exit(f"../shared/data not found at {SHARED}")
    Path(args.out).mkdir(parents=True, exist_ok=True)
    for ds, src, tgt in PAIRS:
        X, Z = load_mesh(SHARED / ds / f"{tgt}.off"), load_mesh(SHARED / ds / f"{src}.off")
        m = PGSEMatcher.from_mesh(X, cache_dir=args.cache_dir, model_target_vertices=args.target_vertices,
                                  target_vertices=args.target_vertices)
        r = m(Z)
        path = Path(args.out) / f"{ds}_{src}_to_{tgt}.png"
        render_pair(path, X.vertices, X.faces, Z.vertices, Z.faces, r.dense, model_markers=r.model_vertices,
                    data_markers=r.markers, views=(0.0, 90.0, 180.0), size=260)
        print(f"wrote {path} (orientation score {r.orientation:.2f})")


if __name__ == "__main__":
    main()
