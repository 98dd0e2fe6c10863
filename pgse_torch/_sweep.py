"""One sequential LBP sweep as a single native call.

The eager schedule of :func:`pgse_torch.lbp.max_product_lbp` runs one torch kernel
call per sender, K per sweep, each a few operations over a ``(K, L, L)`` temporary: on
a 2-core machine that run is dominated by memory traffic and call overhead, not by the
arithmetic. ``_sweep.c`` does a whole sweep (every sender in turn, its receivers split
over threads) in one loop nest that never builds the temporary.

Its arithmetic is the eager kernel's, operation for operation, in float32, compiled
without fused multiply-add: ``((a * D) + b) * D + cavity``, an exact max, the same
normalisation and damping. The results are bit-identical to the eager schedule
(``tests/test_lbp.py`` checks it on random problems, padded and unpadded, round 1 and
round 2).

The C file is compiled by ``pip install`` (setuptools, as the extension module
``pgse_torch._sweep_native``; the module itself is empty and the function is called
through ctypes, which releases the GIL). Where it could not be built,
:data:`AVAILABLE` is False and the LBP falls back to the torch kernels.
"""

from __future__ import annotations

import ctypes
import logging

import numpy as np

logger = logging.getLogger(__name__)

__all__ = ["AVAILABLE", "sequential_sweep", "gather_blocks"]

_P = ctypes.c_void_p
_I = ctypes.c_int64


def _load():
    try:
        from . import _sweep_native
    except ImportError as exc:
        logger.info("native LBP sweep not built (%s); using the torch kernels", exc)
        return None
    lib = ctypes.CDLL(_sweep_native.__file__)
    fn = lib.pgse_sequential_sweep
    fn.restype = ctypes.c_int
    fn.argtypes = [_P, _P, _P, _P, _P, _P, _P, _I, _P, ctypes.c_double, _P, _I, _I, _I, _P, ctypes.c_int]
    gather = lib.pgse_gather_blocks
    gather.restype = None
    gather.argtypes = [_P, _I, _P, _I, _I, _I, _P]
    return fn, gather


_FN, _GATHER = _load() or (None, None)
AVAILABLE = _FN is not None


def _ptr(arr: np.ndarray | None):
    return None if arr is None else arr.ctypes.data


def sequential_sweep(messages: np.ndarray, beliefs: np.ndarray, a: np.ndarray, b: np.ndarray, dist: np.ndarray,
                     domains: np.ndarray | None, mask: np.ndarray | None, damping: float, act: np.ndarray,
                     res: np.ndarray, threads: int, blocks: np.ndarray | None = None) -> None:
    """One sequential sweep for meshes ``act``, in place on ``messages`` and ``beliefs``.

    Args (C-contiguous numpy arrays):
        messages: ``(B, K, K, L) float32`` ``[mesh, sender, receiver, state]``.
        beliefs: ``(B, K, L) float32``.
        a, b: ``(B, K, K) float32`` pairwise coefficients.
        dist: ``(L, L) float32`` (round 1) or ``(N_X, N_X) float32`` read through
            ``domains (B, K, L) int64`` (round 2).
        blocks: round 2 only, ``(B, K (K - 1) / 2, L, L) float32`` from :func:`gather_blocks`:
            the distances of each marker pair's states, gathered once (fast); without it
            ``dist`` is read through ``domains`` (no extra memory, but random access).
        mask: ``(B, K, L) bool`` valid states, or None when none is padded.
        act: ``(A,) int64`` meshes to update; ``res (A,) float32`` receives each one's
            largest message change.
        threads: threads that share the receivers of each sender.
    """
    B, K, L = beliefs.shape
    for arr, dt in ((messages, np.float32), (beliefs, np.float32), (a, np.float32), (b, np.float32),
                    (dist, np.float32), (act, np.int64), (res, np.float32)):
        if arr.dtype != dt or not arr.flags.c_contiguous:
            raise TypeError(f"sequential_sweep needs C-contiguous {np.dtype(dt).name} arrays, got {arr.dtype}")
    nx = 0
    if domains is not None:
        if domains.dtype != np.int64 or not domains.flags.c_contiguous:
            raise TypeError("domains must be C-contiguous int64")
        nx = dist.shape[0]
    if blocks is not None and (blocks.dtype != np.float32 or not blocks.flags.c_contiguous
                               or blocks.shape != (B, K * (K - 1) // 2, L, L)):
        raise TypeError("blocks must be C-contiguous float32 (B, K (K - 1) / 2, L, L)")
    if mask is not None and (mask.dtype != np.bool_ or not mask.flags.c_contiguous):
        raise TypeError("mask must be C-contiguous bool")
    rc = _FN(_ptr(messages), _ptr(beliefs), _ptr(a), _ptr(b), _ptr(dist), _ptr(blocks), _ptr(domains), nx, _ptr(mask),
             float(damping), _ptr(act), len(act), K, L, _ptr(res), int(threads))
    if rc != 0:
        raise MemoryError("the native LBP sweep could not allocate its working memory")


def gather_blocks(dist: np.ndarray, domains: np.ndarray) -> np.ndarray:
    """Round 2's distance blocks, each unordered marker pair once: ``(B, K (K - 1) / 2, L, L) float32``
    with ``out[b, p, x, y] = dist[domains[b, k, x], domains[b, l, y]]`` for the p-th pair ``k < l``
    (row-major order of the upper triangle). Half the memory of all ordered pairs, so that a
    round-2 sweep at K = 100, L = 32 (20 MB per mesh) can stay in the cache."""
    if dist.dtype != np.float32 or not dist.flags.c_contiguous or dist.ndim != 2:
        raise TypeError("dist must be a C-contiguous float32 matrix")
    if domains.dtype != np.int64 or not domains.flags.c_contiguous or domains.ndim != 3:
        raise TypeError("domains must be C-contiguous int64 (B, K, L)")
    if domains.size and (domains.min() < 0 or domains.max() >= dist.shape[0]):
        raise IndexError("domains index outside dist")
    B, K, L = domains.shape
    out = np.empty((B, K * (K - 1) // 2, L, L), np.float32)
    _GATHER(_ptr(dist), dist.shape[0], _ptr(domains), B, K, L, _ptr(out))
    return out
