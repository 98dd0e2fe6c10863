"""Pictures of one TOSCA and one SCAPE correspondence (corresponding regions share a colour).

    python scripts/render_examples.py --out docs/

Needs ../shared; templates come from the benchmark's cache when present.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from benchmarks import DATA

from pgse_torch import PGSEMatcher, load_mesh
from pgse_torch.baselines import GMDSMatcher
from pgse_torch.viz import render_pair, write_png

ROOT = Path(__file__).resolve().parents[1]

PAIRS = [("tosca", "cat2", "cat6"), ("scape", "mesh000", "mesh037")]
#: the paper's Figure 1: the same pair matched by PGSE (left) and GMDS (right)
SIDE_BY_SIDE = ("tosca", "michael1", "michael0")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs"))
    ap.add_argument("--cache-dir", default=str(ROOT / "results" / "cache"))
    ap.add_argument("--target-vertices", type=int, default=2000)
    ap.add_argument("--side-by-side-only", action="store_true", help="only the PGSE vs GMDS picture")
    args = ap.parse_args(argv)
    if not DATA.is_dir():
        sys.exit(f"../shared/data not found at {DATA}")
    Path(args.out).mkdir(parents=True, exist_ok=True)
    for ds, src, tgt in [] if args.side_by_side_only else PAIRS:
        X, Z = load_mesh(DATA / ds / f"{tgt}.off"), load_mesh(DATA / ds / f"{src}.off")
        m = PGSEMatcher.from_mesh(X, cache_dir=args.cache_dir, model_target_vertices=args.target_vertices,
                                  target_vertices=args.target_vertices)
        r = m(Z)
        path = Path(args.out) / f"{ds}_{src}_to_{tgt}.png"
        render_pair(path, X.vertices, X.faces, Z.vertices, Z.faces, r.dense, model_markers=r.model_vertices,
                    data_markers=r.markers, views=(0.0, 90.0, 180.0), size=260)
        print(f"wrote {path} (orientation score {r.orientation:.2f})")
    ds, src, tgt = SIDE_BY_SIDE
    X, Z = load_mesh(DATA / ds / f"{tgt}.off"), load_mesh(DATA / ds / f"{src}.off")
    m = PGSEMatcher.from_mesh(X, cache_dir=args.cache_dir, model_target_vertices=args.target_vertices,
                              target_vertices=args.target_vertices)
    prep = m.prepare(Z)
    imgs = []
    for label, r in (("PGSE", m(prep)), ("GMDS", GMDSMatcher(m)(prep))):
        imgs.append(render_pair(Path(args.out) / f".{label}.png", X.vertices, X.faces, Z.vertices, Z.faces, r.dense,
                                model_markers=r.model_vertices, data_markers=r.markers, views=(90.0, 270.0), size=220))
        (Path(args.out) / f".{label}.png").unlink()
        print(f"{label}: orientation score {r.orientation:.2f}")
    gap = 255 * np.ones((imgs[0].shape[0], 12, 3), np.uint8)
    path = Path(args.out) / f"{ds}_{src}_to_{tgt}_pgse_vs_gmds.png"
    write_png(path, np.concatenate([imgs[0], gap, imgs[1]], axis=1))
    print(f"wrote {path} (left PGSE, right GMDS)")


if __name__ == "__main__":
    main()
