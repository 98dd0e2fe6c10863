"""Whether two protocol runs gave the same answers on the rows both have (a change meant to keep
the labels, checked on the whole protocol): per row, the feature-point errors (no flip and flip
allowed), the mirrored status, the dense error and the orientation score, compared exactly.

    python scripts/same_rows.py results/protocol_a081cc0 results/protocol_54b8903

Prints, per experiment, how many common rows are identical, and lists the others; exit 1 if any differs.
``--rtol``: numbers may differ by this relative amount (for runs whose evaluation geodesics were
computed by different exact solvers: the same answers then score the same to ~1e-15).
"""

from __future__ import annotations

import argparse
import sys

from benchmarks import run_rows

FIELDS = ("feature_no_flip", "feature_flip_allowed", "flipped", "dense_no_flip", "orientation")


def same(x, y, rtol: float) -> bool:
    """``x == y``, numbers (also inside dicts and lists) within ``rtol`` of each other."""
    if isinstance(x, dict) and isinstance(y, dict):
        return x.keys() == y.keys() and all(same(x[k], y[k], rtol) for k in x)
    if isinstance(x, (list, tuple)) and isinstance(y, (list, tuple)):
        return len(x) == len(y) and all(same(u, v, rtol) for u, v in zip(x, y))
    if isinstance(x, float) and isinstance(y, float):
        return x == y or abs(x - y) <= rtol * max(abs(x), abs(y))
    return x == y


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_a")
    ap.add_argument("run_b")
    ap.add_argument("--rtol", type=float, default=0.0, help="relative tolerance on numbers (default: exact)")
    args = ap.parse_args()
    a, b = run_rows(args.run_a), run_rows(args.run_b)
    differ = 0
    for exp in sorted(set(a) & set(b), key=str):
        common = sorted(set(a[exp]) & set(b[exp]), key=str)
        bad = [k for k in common if not all(same(a[exp][k].get(f), b[exp][k].get(f), args.rtol) for f in FIELDS)]
        differ += len(bad)
        tol = f" (to rtol {args.rtol:g})" if args.rtol else ""
        print(f"{exp[0]} {exp[1]}: {len(common) - len(bad)} of {len(common)} common rows identical{tol}"
              f" (A {len(a[exp])} rows, B {len(b[exp])})")
        for k in bad:
            print("  differs:", k, {f: (a[exp][k].get(f), b[exp][k].get(f)) for f in FIELDS})
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
