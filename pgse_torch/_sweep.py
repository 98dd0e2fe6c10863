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

Work on invalid (masked) states is skipped, which changes no bit: a masked sender state has
a cavity of -1e30 and never wins a max while one valid state exists, and a masked receiver
state's message is 0 and stays 0. Masks are the rule, not the exception: round-2 domains are
padded to the largest one (about 30 states) but hold about 12 on average, and the turn
search's restarts keep each marker in an annulus of a few samples. Round 2 reads compact
distance blocks (each marker pair's valid states only, both directions, gathered once per
problem: :func:`gather_blocks`).

Round 1 (every marker on the same L states, one shared L x L distance matrix) prunes exactly:
the states are split into 8 groups of nearby states, each sender state's term on a group is
bounded from above (its cavity plus the Gaussian pair term's maximum over the distances to the
group's states), the best-bounded state's terms bound the message from below, and the states
that cannot reach it (by a margin far above float32 rounding) are skipped. Once the beliefs
have peaked (two or three sweeps), 2-5% of the terms are computed; the max is exact, so the
messages are the same bits (``tests/test_lbp.py``, on CRF potentials, masked and unmasked).

The implementation (``_sweep_impl.h``) is compiled twice, for any CPU (``_sweep.c``) and for
AVX2 (``_sweep_avx2.c``: the loop nest in 256-bit vectors, the pruning's state scan by movemask,
about 1.4x faster on captured round-1 problems), and the CPU chooses at run time (:func:`build`);
both give the same bits. The C files are compiled by ``pip install`` (setuptools, as the extension module
``pgse_torch._sweep_native``; the module itself is empty and the function is called
through ctypes, which releases the GIL). Where it could not be built,
:data:`AVAILABLE` is False and the LBP falls back to the torch kernels.
"""

from __future__ import annotations

import ctypes

import numpy as np

from ._extension import load_extension

__all__ = ["AVAILABLE", "build", "sequential_sweep", "gather_blocks"]

_P = ctypes.c_void_p
_I = ctypes.c_int64


#: the native functions and their ctypes signatures
SIGNATURES = {
    "pgse_sequential_sweep": (ctypes.c_int, [_P, _P, _P, _P, _P, _P, _P, _P, _P, _I, _P, ctypes.c_double, _P, _I, _I,
                                             _I, _P, ctypes.c_int]),
    "pgse_gather_blocks": (ctypes.c_int, [_P, _I, _P, _P, _I, _I, _I, _P, _P, _P]),
    "pgse_sweep_avx2": (ctypes.c_int, [ctypes.c_int]),
}
_LIB = load_extension("pgse_torch._sweep_native", SIGNATURES, "the torch kernels")
_FN, _GATHER, _AVX2 = ((_LIB.pgse_sequential_sweep, _LIB.pgse_gather_blocks, _LIB.pgse_sweep_avx2) if _LIB is not None
                       else (None, None, None))
AVAILABLE = _FN is not None


def build(use: str | None = None) -> str | None:
    """Which build of the native sweep runs: ``"avx2"`` (the CPU has AVX2) or ``"generic"``
    (None: not built). ``use``: set it (``"avx2"`` only takes where the CPU has it; tests compare
    the two builds, which give the same bits)."""
    if _AVX2 is None:
        return None
    mode = _AVX2(-1 if use is None else int(use == "avx2"))
    return "avx2" if mode else "generic"


def _ptr(arr: np.ndarray | None):
    return None if arr is None else arr.ctypes.data


def sequential_sweep(messages: np.ndarray, beliefs: np.ndarray, a: np.ndarray, b: np.ndarray, dist: np.ndarray,
                     domains: np.ndarray | None, mask: np.ndarray | None, damping: float, act: np.ndarray,
                     res: np.ndarray, threads: int, blocks: tuple | None = None) -> None:
    """One sequential sweep for meshes ``act``, in place on ``messages`` and ``beliefs``.

    Args (C-contiguous numpy arrays):
        messages: ``(B, K, K, L) float32`` ``[mesh, sender, receiver, state]``.
        beliefs: ``(B, K, L) float32``.
        a, b: ``(B, K, K) float32`` pairwise coefficients.
        dist: ``(L, L) float32`` (round 1) or ``(N_X, N_X) float32`` read through
            ``domains (B, K, L) int64`` (round 2).
        blocks: round 2 only, ``(blocks, tblocks, offsets)`` from :func:`gather_blocks` for the
            same ``domains`` and ``mask``: the distances of each marker pair's valid states,
            gathered once (fast); without them ``dist`` is read through ``domains`` (no extra
            memory, but random access).
        mask: ``(B, K, L) bool`` valid states, or None when none is padded. Work on invalid
            states is skipped (it cannot change a bit: see ``_sweep.c``).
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
    if blocks is not None:
        out, tout, offsets = blocks
        if (domains is None or any(x.dtype != t or not x.flags.c_contiguous for x, t in
                                   ((out, np.float32), (tout, np.float32), (offsets, np.int64)))
                or offsets.shape != (B, K * (K - 1) // 2) or tout.shape != out.shape):
            raise TypeError("blocks must be gather_blocks' (blocks, tblocks, offsets) for these domains")
    if mask is not None and (mask.dtype != np.bool_ or not mask.flags.c_contiguous):
        raise TypeError("mask must be C-contiguous bool")
    out, tout, offsets = blocks if blocks is not None else (None, None, None)
    rc = _FN(_ptr(messages), _ptr(beliefs), _ptr(a), _ptr(b), _ptr(dist), _ptr(out), _ptr(tout), _ptr(offsets),
             _ptr(domains), nx, _ptr(mask),
             float(damping), _ptr(act), len(act), K, L, _ptr(res), int(threads))
    if rc != 0:
        raise MemoryError("the native LBP sweep could not allocate its working memory")


def block_offsets(mask: np.ndarray | None, B: int, K: int, L: int) -> tuple[np.ndarray, int]:
    """Where each marker pair's compact block starts (``(B, K (K - 1) / 2) int64``, pairs ``k < l``
    in row-major order of the upper triangle) and the floats all blocks take: a pair's block is
    ``n_k x n_l``, its markers' valid state counts."""
    n = np.full((B, K), L, np.int64) if mask is None else mask.reshape(B, K, L).sum(axis=2).astype(np.int64)
    n[n == 0] = L  # a marker without a valid state: every state, as the sweep does
    k, l = np.triu_indices(K, 1)
    sizes = (n[:, k] * n[:, l]).reshape(-1)
    offsets = np.zeros(len(sizes), np.int64)
    np.cumsum(sizes[:-1], out=offsets[1:])
    return offsets.reshape(B, len(k)), int(sizes.sum())


def gather_blocks(dist: np.ndarray, domains: np.ndarray, mask: np.ndarray | None = None):
    """Round 2's distance blocks for :func:`sequential_sweep`: ``(blocks, tblocks, offsets)``.

    Each unordered marker pair ``k < l`` once, compact: at ``offsets[b, p]`` (the p-th pair, see
    :func:`block_offsets`) ``blocks`` holds the ``n_k x n_l`` matrix
    ``dist[domains[b, k, x], domains[b, l, y]]`` over the valid states ``x`` of k and ``y`` of l
    (``mask``; None: all) in order, row-major, and ``tblocks`` its transpose (the other direction,
    read as the sender's rows). Round-2 domains are padded to the largest (about 30 states) but
    hold about 12 on average: compact blocks are several times smaller than padded ones, and a
    sweep streams them from memory."""
    if dist.dtype != np.float32 or not dist.flags.c_contiguous or dist.ndim != 2:
        raise TypeError("dist must be a C-contiguous float32 matrix")
    if domains.dtype != np.int64 or not domains.flags.c_contiguous or domains.ndim != 3:
        raise TypeError("domains must be C-contiguous int64 (B, K, L)")
    if mask is not None and (mask.dtype != np.bool_ or not mask.flags.c_contiguous or mask.shape != domains.shape):
        raise TypeError("mask must be C-contiguous bool of the domains' shape")
    if domains.size and (domains.min() < 0 or domains.max() >= dist.shape[0]):
        raise IndexError("domains index outside dist")
    B, K, L = domains.shape
    offsets, size = block_offsets(mask, B, K, L)
    out = np.empty(max(size, 1), np.float32)
    tout = np.empty_like(out)
    if _GATHER(_ptr(dist), dist.shape[0], _ptr(domains), _ptr(mask), B, K, L, _ptr(offsets), _ptr(out), _ptr(tout)) != 0:
        raise MemoryError("the native block gather could not allocate its working memory")
    return out, tout, offsets
