"""Speed of the exact geodesic solvers (native, pygeodesic's MMP) and the "dijkstra" backend's error, on shared meshes.

Per mesh, the same random sources: the native exact solver (``pgse_torch.exact``, what the
"exact" backend computes full fields with where it is built), pygeodesic's MMP (the fallback, and
the reference: the largest difference between the two over the mesh's size), and Dijkstra along
the edges (its overestimate against exact).

    python scripts/bench_geodesics.py --out results/bench_geodesics.json
    python scripts/bench_geodesics.py --other /path/to/_geodesic_native.so   # this build against another

``--other``: instead, this checkout's native solver against another build of it (a worktree's
``pgse_torch/_geodesic_native*.so``) on the 3,000-vertex meshes: both run each source in turn
(which goes first alternates), CPU time per field (``time.process_time``), and whether the
distances are the same bits. Interleaving per source keeps this shared machine's drift out of
the ratio. Records nothing unless ``--out`` is given.

Falls back to a synthetic hand where ../shared is absent. Never a test.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import sys
import time
from pathlib import Path

import numpy as np
from benchmarks import DATA, machine

from pgse_torch import load_mesh, prepare_mesh
from pgse_torch.geodesics import GeodesicSolver

ROOT = Path(__file__).resolve().parents[1]



def _field_fn(path: str):
    from pgse_torch.exact import SIGNATURES

    fn = ctypes.CDLL(path).pgse_geodesic_field
    fn.restype, fn.argtypes = SIGNATURES["pgse_geodesic_field"]
    return fn


def against_other(meshes, other: str, sources: int) -> list:
    """This build's native fields against ``other``'s, interleaved per source (see the docstring)."""
    from pgse_torch import _geodesic_native
    from pgse_torch.exact import ExactGeodesics

    fns = [_field_fn(_geodesic_native.__file__), _field_fn(other)]
    rows = []
    for name, p in meshes:
        g = ExactGeodesics(p.vertices, p.faces)
        ptrs = [x.ctypes.data for x in g._arrays]
        cpu, same = [0.0, 0.0], True
        for i, src in enumerate(np.random.default_rng(0).choice(g.n, sources, replace=False)):
            got = [None, None]
            for side in ((0, 1) if i % 2 == 0 else (1, 0)):
                out = np.empty(g.n)
                t = time.process_time()
                fns[side](g.n, len(g._arrays[0]), *ptrs, int(src), out.ctypes.data)
                cpu[side] += time.process_time() - t
                got[side] = out
            same &= bool(np.array_equal(got[0], got[1]))
        rows.append({"mesh": name, "vertices": g.n, "this_ms_per_field": 1e3 * cpu[0] / sources,
                     "other_ms_per_field": 1e3 * cpu[1] / sources, "ratio": cpu[0] / cpu[1], "same_bits": same})
        print(rows[-1], flush=True)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="default results/bench_geodesics.json (with --other: none)")
    ap.add_argument("--sources", type=int, default=20)
    ap.add_argument("--other", default="", help="another build of _geodesic_native to time this one against")
    args = ap.parse_args(argv)
    meshes = []
    if DATA.is_dir():
        for rel in ("tosca/cat0.off", "tosca/michael0.off", "scape/mesh000.off"):
            m = load_mesh(DATA / rel)
            meshes += [(f"{rel} full", prepare_mesh(m)), (f"{rel} at 3000", prepare_mesh(m, 3000))]
    else:
        from pgse_torch.synthetic import hand

        meshes = [("hand", prepare_mesh(hand(0.03, jitter=0.3)[0]))]
    if args.other:
        rows = against_other([m for m in meshes if not m[0].endswith(" full")], args.other, max(args.sources, 60))
        if args.out:
            Path(args.out).write_text(json.dumps({"machine": machine(), "other": args.other, "rows": rows}, indent=1))
        return 0 if all(r["same_bits"] for r in rows) else 1
    rows = []
    rng = np.random.default_rng(0)
    for name, p in meshes:
        src = rng.choice(p.num_vertices, args.sources, replace=False)
        ex, dj = GeodesicSolver(p.vertices, p.faces, "exact"), GeodesicSolver(p.vertices, p.faces, "dijkstra")
        mmp = GeodesicSolver(p.vertices, p.faces, "exact", native=False)
        t = time.perf_counter()
        e = ex.from_sources(src)
        te = (time.perf_counter() - t) / len(src)
        t = time.perf_counter()
        m = mmp.from_sources(src)
        tm = (time.perf_counter() - t) / len(src)
        size = float(np.linalg.norm(p.vertices.max(0) - p.vertices.min(0)))
        t = time.perf_counter()
        d = dj.from_sources(src)
        td = (time.perf_counter() - t) / len(src)
        far = e > 0.05 * e.max()
        rel = (d[far] - e[far]) / e[far]
        norm = np.abs(d / d.max() - e / e.max())  # after each is normalized by its own maximum
        rows.append({"mesh": name, "vertices": p.num_vertices, "exact_s_per_source": te, "native": ex._native is not None,
                     "pygeodesic_s_per_source": tm, "exact_vs_pygeodesic_max_over_size": float(np.abs(e - m).max() / size),
                     "dijkstra_s_per_source": td,
                     "rel_over_mean": float(rel.mean()), "rel_over_p95": float(np.quantile(rel, 0.95)),
                     "normalized_abs_err_mean": float(norm.mean()), "normalized_abs_err_max": float(norm.max())})
        print(rows[-1], flush=True)
    out = {"machine": machine(), "when": time.strftime("%Y-%m-%d %H:%M:%S"), "rows": rows}
    path = Path(args.out or ROOT / "results" / "bench_geodesics.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
