"""The native sweep on real problems: capture a match's round-1 sweeps, replay them on two builds.

    python scripts/bench_sweep_replay.py                         # this build: generic against AVX2
    python scripts/bench_sweep_replay.py --other /path/to/_sweep_native.so   # this build against another

A match of TOSCA cat1 -> cat0 (template cached, 3,000 vertices, one thread) runs once with
``_sweep.sequential_sweep`` wrapped: the inputs of the first and the fourth sweep of the first
round-1 problem of each kind (its marker count, masked or not, with the mean valid states, and
how many problems the call solves together) are kept in memory (derived from ../shared data:
never written to disk). Each is then replayed for ``--sweeps`` sweeps on both sides, 3 times
interleaved; the table gives the CPU time per problem-sweep (``time.process_time``: unlike wall
time it holds while other work shares the machine; with ``--threads N`` above 1 the sweeps run on
N threads and the table gives wall time) and whether the messages, beliefs and residuals are the
same bits. Run by hand; it records nothing unless ``--out`` is given.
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


def _load(path: str):
    from pgse_torch._sweep import SIGNATURES

    fn = ctypes.CDLL(path).pgse_sequential_sweep
    fn.restype, fn.argtypes = SIGNATURES["pgse_sequential_sweep"]
    return fn


def _ptr(x):
    return None if x is None else x.ctypes.data


def capture(cache_dir: str) -> dict:
    """Round-1 sweep inputs from one match, by kind: ``{(K, mask kind, sweep): arrays}``."""
    from pgse_torch import PGSEMatcher, _sweep, load_mesh

    caps, count = {}, {}
    orig = _sweep.sequential_sweep

    def wrap(messages, beliefs, a, b, dist, domains, mask, damping, act, res, threads, blocks=None):
        if domains is None:
            kind = "all" if mask is None else f"valid {mask[act].sum(2).mean():.0f}"
            key = (beliefs.shape[1], kind if len(act) == 1 else f"{kind} x{len(act)}")
            count[key] = count.get(key, 0) + 1
            if count[key] in (1, 4):
                caps[key + (count[key],)] = dict(messages=messages.copy(), beliefs=beliefs.copy(), a=a.copy(), b=b.copy(),
                                                 dist=dist.copy(), mask=None if mask is None else mask.copy(),
                                                 damping=damping, act=act.copy())
        orig(messages, beliefs, a, b, dist, domains, mask, damping, act, res, threads, blocks)

    _sweep.sequential_sweep = wrap
    try:
        m = PGSEMatcher.from_mesh(load_mesh(DATA / "tosca/cat0.off"), cache_dir=cache_dir)
        m(load_mesh(DATA / "tosca/cat1.off"))
    finally:
        _sweep.sequential_sweep = orig
    return caps


def replay(fn, c: dict, sweeps: int, threads: int = 1):
    msg, bel = c["messages"].copy(), c["beliefs"].copy()
    B, K, L = bel.shape
    act = c["act"]
    res = np.zeros(len(act), np.float32)
    out = []
    clock = time.process_time if threads == 1 else time.perf_counter
    t = clock()
    for _ in range(sweeps):
        if fn(_ptr(msg), _ptr(bel), _ptr(c["a"]), _ptr(c["b"]), _ptr(c["dist"]), None, None, None, None, 0,
              _ptr(c["mask"]), float(c["damping"]), _ptr(act), len(act), K, L, _ptr(res), threads) != 0:
            raise MemoryError("the native sweep failed")
        out.append(res.copy())
    return clock() - t, (msg, bel, np.array(out))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--other", default="", help="another build of _sweep_native to compare with (default: this "
                                                "build's generic code against its AVX2 code)")
    ap.add_argument("--sweeps", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1, help="threads per sweep (above 1 the table gives wall time)")
    ap.add_argument("--cache-dir", default=str(Path(__file__).resolve().parents[1] / "results" / "cache"))
    ap.add_argument("--out", default="")
    args = ap.parse_args(argv)
    if not (DATA / "tosca/cat1.off").exists():
        print("../shared/data absent: nothing to replay")
        return 0
    import torch

    from pgse_torch import _sweep

    if not _sweep.AVAILABLE:
        sys.exit("the native sweep is not built")
    torch.set_num_threads(1)
    caps = capture(args.cache_dir)
    from pgse_torch import _sweep_native

    before = _sweep.build()

    this = _load(_sweep_native.__file__)
    if args.other:
        sides = [("this build", this, None), ("other", _load(args.other), None)]
    else:
        sides = [("generic", this, "generic"), ("avx2", this, "avx2")]
    rows, total = [], [0.0, 0.0]
    for key, c in sorted(caps.items()):
        times, got = [[], []], [None, None]
        for _ in range(3):
            for s, (_, fn, build) in enumerate(sides):
                if build:
                    _sweep.build(build)
                t, got[s] = replay(fn, c, args.sweeps, args.threads)
                times[s].append(t)
        _sweep.build(before)
        same = all(np.array_equal(x, y) for x, y in zip(*got))
        per = [1000 * min(t) / args.sweeps / len(c["act"]) for t in times]
        total = [total[0] + min(times[0]), total[1] + min(times[1])]
        rows.append({"markers": key[0], "states": key[1], "sweep": key[2], "problems": len(c["act"]),
                     "ms_per_problem_sweep": per, "same_bits": same})
        print(f"K={key[0]:3d} {key[1]:>9s} sweep {key[2]}: {sides[0][0]} {per[0]:.1f} ms, {sides[1][0]} {per[1]:.1f} ms "
              f"per problem-sweep, {'same bits' if same else 'DIFFERENT BITS'}", flush=True)
    print(f"total {'CPU' if args.threads == 1 else 'wall'}: {sides[0][0]} {total[0]:.2f} s, {sides[1][0]} {total[1]:.2f} s, ratio {total[0] / total[1]:.2f}")
    if args.out:
        Path(args.out).write_text(json.dumps({"machine": machine(), "sides": [s[0] for s in sides], "rows": rows,
                                              "threads": args.threads,
                                              ("total_cpu_s" if args.threads == 1 else "total_wall_s"): total}, indent=1))
    return 0 if all(r["same_bits"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
