"""Chunked, batched max-product loopy belief propagation in the log domain.

The graph is the paper's: fully connected over the ``K`` markers of each data
mesh, ``L`` states (model candidates) per marker. Pairwise log potentials have
the form ``a_kl * D(x, y)^2 + b_kl * D(x, y)`` (see :mod:`pgse_torch.potentials`)
where ``D`` is the model's normalized geodesic distance between the states, so
the ``(K, K, L, L)`` potential tensor is never built: messages are computed in
chunks of marker pairs, each chunk reading (or gathering) its ``(C, L, L)``
distances, with ``C`` chosen so the step's working memory stays under
``max_memory``.

Notation: ``B`` data meshes, ``K`` markers, ``L`` states. ``messages[b, k, l]``
is the message from marker k to marker l, a log-function over l's states.

Schedules: "sequential" (default; markers send in turn and the receivers'
beliefs are updated at once, a sweep costs one synchronous iteration and
converges in several times fewer sweeps) or "synchronous" (flooding). Updates
are damped in the log domain ``m <- damping * m_old + (1 - damping) * m_new``
(default damping 0.5 in the matcher and here), each message normalized to a maximum of 0; a mesh stops when the largest change of its messages falls under
``tol``, when its best decoding has not improved for ``patience`` sweeps, or
after ``max_iter`` sweeps; the result is the decoding with the best CRF score
seen (the anytime answer for graphs where LBP oscillates). Meshes of a batch converge
independently, so a batch gives the same result as one-by-one calls.

Kernels: ``"native"`` (``_sweep.c``: a whole sequential sweep in one call, the receivers
of each sender split over ``torch.get_num_threads()`` threads, no temporaries),
``"eager"`` (plain PyTorch, one call per sender, in place, in chunks), ``"compiled"``
(``torch.compile`` of the eager expression), ``"auto"`` (native where it was built,
else eager). All compute the same float32 operations in the same order and take an
exact max, so they give bit-identical results, independent of the chunk size.
"""

from __future__ import annotations

import logging
import os
import re
from dataclasses import dataclass

import numpy as np
import torch

from . import _sweep
from .errors import ResourceError, ShapeError

logger = logging.getLogger(__name__)

__all__ = ["LBPResult", "max_product_lbp", "lbp_reference", "brute_force_map", "parse_memory", "NEG"]

NEG = -1e30  # log of "impossible" (finite, so NEG - NEG is not NaN)


def parse_memory(value) -> int:
    """``"512MB"``, ``"2GiB"``, ``"1.5G"``, ``1e9`` -> bytes (int). None -> 1 GiB."""
    if value is None:
        return 1 << 30
    if isinstance(value, (int, float)):
        if value <= 0:
            raise ValueError(f"max_memory must be positive, got {value}")
        return int(value)
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([kKmMgGtT]?)(i?)[bB]?\s*", str(value))
    if not m:
        raise ValueError(f"max_memory must look like '512MB' or '2GB', got {value!r}")
    num = float(m.group(1))
    unit = m.group(2).upper()
    base = 1024 if (m.group(3) or unit) else 1
    mult = {"": 1, "K": base, "M": base**2, "G": base**3, "T": base**4}[unit]
    return int(num * mult)


@dataclass
class LBPResult:
    """Output of :func:`max_product_lbp`.

    Attributes:
        beliefs: ``(B, K, L) float32`` log max-marginals (up to a constant per marker)
            of the sweep that gave ``labels``.
        labels: ``(B, K) int64`` decoded states: of all sweeps' decodings (argmax of the
            beliefs), the one with the highest CRF score (LBP on these dense loopy graphs
            can oscillate between nearby solutions instead of converging).
        score: ``(B,) float64`` that CRF log-score (up to a constant).
        last_beliefs: ``(B, K, L)`` beliefs after the last sweep.
        iterations: ``(B,) int64`` iterations run per mesh.
        converged: ``(B,) bool``.
        residual: ``(B,) float32`` last largest message change.
        chunk_size: receiver rows (marker pairs) per kernel call.
        work_bytes: estimated peak working memory of a step.
    """

    beliefs: torch.Tensor
    last_beliefs: torch.Tensor
    labels: torch.Tensor
    score: torch.Tensor
    iterations: torch.Tensor
    converged: torch.Tensor
    residual: torch.Tensor
    chunk_size: int
    work_bytes: int


# --------------------------------------------------------------------------- kernels


def _kernel_eager(cav: torch.Tensor, a: torch.Tensor, b: torch.Tensor, dist: torch.Tensor) -> torch.Tensor:
    """``out[c, y] = max_x cav[c, x] + (a[c] * D[x, y] + b[c]) * D[x, y]``; D is ``(L, L)`` or ``(C, L, L)``."""
    t = dist * a[:, None, None]
    t.add_(b[:, None, None])
    t.mul_(dist)
    t.add_(cav[:, :, None])
    return t.amax(dim=1)


def _kernel_expr(cav, a, b, dist):
    return (((dist * a[:, None, None]) + b[:, None, None]) * dist + cav[:, :, None]).amax(dim=1)


_COMPILED = None
KERNELS = ("auto", "native", "compiled", "eager")


def resolve_kernel(kernel: str, schedule: str = "sequential") -> str:
    """The kernel that ``kernel`` stands for.

    "auto" is the native sweep (``_sweep.c``, one call per sweep) where it was built and the
    schedule is sequential, else eager; ``PGSE_KERNEL=eager`` (or ``compiled``) in the
    environment overrides "auto". All kernels give bit-identical results (tests/test_lbp.py).
    """
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be one of {KERNELS}, got {kernel!r}")
    if kernel == "native" and not _sweep.AVAILABLE:
        raise RuntimeError("kernel='native': the native LBP sweep was not built (reinstall with a C compiler)")
    if kernel == "native" and schedule != "sequential":
        raise ValueError("kernel='native' runs the sequential schedule only")
    if kernel == "auto":
        forced = os.environ.get("PGSE_KERNEL", "").lower()
        if forced in ("eager", "compiled"):
            return forced
        return "native" if _sweep.AVAILABLE and schedule == "sequential" else "eager"
    return kernel


def _run_kernel(kernel: str, cav, a, b, dist):
    """One sender's messages with the torch kernels ("eager", or "compiled": ``torch.compile``
    of the same expression, which compiles once per process and raises where it cannot)."""
    global _COMPILED
    if kernel == "eager":
        return _kernel_eager(cav, a, b, dist)
    if _COMPILED is None:
        _COMPILED = torch.compile(_kernel_expr, dynamic=True)
    return _COMPILED(cav, a, b, dist)


# --------------------------------------------------------------------------- LBP


def _gather_blocks(dist: torch.Tensor, domains: torch.Tensor) -> torch.Tensor:
    """``(B, K, K, L, L)``: ``out[b, k, l, x, y] = dist[domains[b, k, x], domains[b, l, y]]``, one
    sender row at a time (no temporary larger than ``(L, K * L)``)."""
    B, K, L = domains.shape
    out = torch.empty(B, K, K, L, L, dtype=dist.dtype)
    for i in range(B):
        cols = domains[i].reshape(K * L)
        for k in range(K):
            out[i, k] = dist[domains[i, k]][:, cols].reshape(L, K, L).transpose(0, 1)
    return out


def max_product_lbp(
    unary: torch.Tensor,
    a: torch.Tensor,
    b: torch.Tensor,
    dist: torch.Tensor,
    domains: torch.Tensor | None = None,
    state_mask: torch.Tensor | None = None,
    *,
    damping: float = 0.5,
    tol: float = 1e-3,
    max_iter: int = 100,
    max_memory="1GB",
    kernel: str = "auto",
    schedule: str = "sequential",
    patience: int = 5,
) -> LBPResult:
    """Max-product LBP on fully connected graphs of ``K`` markers, batched over ``B`` meshes.

    Args:
        unary: ``(B, K, L) float32`` unary log potentials (padded states are ignored via ``state_mask``).
        a, b: ``(B, K, K)`` pairwise coefficients, symmetric in (k, l); pairs with
            ``a = b = 0`` carry no constraint (so chains and trees are special cases).
        dist: without ``domains``: ``(L, L)`` distances between the states, shared by
            all markers (round 1). With ``domains``: ``(N_X, N_X)`` distances between all
            model vertices (round 2).
        domains: ``(B, K, L) int64`` model vertex of each state of each marker (round 2).
        state_mask: ``(B, K, L) bool``, False for padding.
        damping: weight of the old message, in [0, 1).
        schedule: "sequential" (default: markers send in turn, each receiver's belief
            updated at once; converges in several times fewer sweeps here) or
            "synchronous" (all messages from the previous iteration's beliefs).
        tol: convergence threshold on the largest message change (log units).
        max_iter: iteration (sweep) cap.
        patience: also stop once the best decoding has not improved for this many sweeps.
        max_memory: budget for the step's working memory ("512MB", bytes, ...).
        kernel: "auto", "native", "compiled" or "eager".

    Raises:
        ResourceError: the messages alone exceed ``max_memory``.
    """
    problem = _Problem(unary, a, b, dist, domains, state_mask, damping, max_memory, kernel, schedule)
    # the native sweep's threads do the parallel work: torch's own (OpenMP) threads, which spin
    # between the small per-sweep operations, would take their cores; restored after
    torch_threads = torch.get_num_threads()
    if problem.use_native and torch_threads > 1:
        torch.set_num_threads(1)
    try:
        return problem.run(max_iter, tol, patience, torch_threads)
    finally:
        torch.set_num_threads(torch_threads)


class _Problem:
    """One :func:`max_product_lbp` call: the checked inputs, the memory plan, the messages."""

    def __init__(self, unary, a, b, dist, domains, state_mask, damping, max_memory, kernel, schedule):
        if unary.dim() != 3:
            raise ShapeError(f"unary must be (B, K, L), got {tuple(unary.shape)}")
        B, K, L = self.shape = unary.shape
        if a.shape != (B, K, K) or b.shape != (B, K, K):
            raise ShapeError(f"a and b must be (B, K, K) = {(B, K, K)}, got {tuple(a.shape)} and {tuple(b.shape)}")
        if schedule not in ("sequential", "synchronous"):
            raise ValueError(f"schedule must be 'sequential' or 'synchronous', got {schedule!r}")
        if not 0.0 <= damping < 1.0:
            raise ValueError(f"damping must lie in [0, 1), got {damping}")
        kernel = resolve_kernel(kernel, schedule)
        self.dtype = dtype = unary.dtype
        if kernel == "native" and dtype != torch.float32:
            kernel = "eager"  # the native sweep is float32 only
        self.kernel, self.schedule, self.damping = kernel, schedule, damping
        self.use_native = kernel == "native"
        self.a, self.b, self.domains = a, b, domains
        if domains is None:
            if dist.shape != (L, L):
                raise ShapeError(f"dist must be (L, L) = {(L, L)} without domains, got {tuple(dist.shape)}")
            self.dist = dist.to(dtype).contiguous()
        else:
            if domains.shape != (B, K, L):
                raise ShapeError(f"domains must be (B, K, L) = {(B, K, L)}, got {tuple(domains.shape)}")
            self.n_x = dist.shape[0]
            self.flat_dist = dist.to(dtype).reshape(-1)
        if state_mask is None:
            state_mask = torch.ones(B, K, L, dtype=torch.bool)
        self.state_mask = state_mask
        self.unary = torch.where(state_mask, unary, torch.full_like(unary, NEG))
        self.padded = not bool(state_mask.all())
        self.offdiag = ~torch.eye(K, dtype=torch.bool)
        self._plan(parse_memory(max_memory))
        self.messages = torch.zeros(B, K, K, L, dtype=dtype)

    def _plan(self, budget: int) -> None:
        """Chunk size and round-2 distance blocks within ``budget`` bytes (or a ResourceError)."""
        B, K, L = self.shape
        esize = torch.finfo(self.dtype).bits // 8
        msg_bytes = B * K * K * L * esize
        # messages (+ the synchronous schedule's next messages), beliefs, unary, coefficients
        fixed = (2 if self.schedule == "synchronous" else 1) * msg_bytes + 3 * B * K * L * esize + 2 * B * K * K * esize
        per_row = 5 * L * esize  # cavity, new message, old, update, mask (per receiver row of a sender)
        per_row += L * L * esize  # the eager kernel's (C, L, L) temporary (counted for compiled too: fallback)
        self.blocks = None
        if self.use_native:  # the native sweep has no temporaries but three rows per thread
            per_row = 3 * L * esize
            fixed += B * K * (L + 3) * 8  # its valid-state lists and ranges
        if self.domains is not None:
            # round-2 distance blocks, gathered once for all sweeps (the native sweep keeps each
            # unordered pair's valid states once, compact, and the transpose beside it)
            mask = self.state_mask.contiguous().numpy() if self.padded else None
            if self.use_native:
                block_bytes = 2 * _sweep.block_offsets(mask, B, K, L)[1] * esize
            else:
                block_bytes = B * K * K * L * L * esize
            if fixed + block_bytes + K * (per_row if self.use_native else per_row + L * L * esize) <= budget:
                fixed += block_bytes
                square = self.flat_dist.reshape(self.n_x, self.n_x)
                if self.use_native:
                    self.blocks = _sweep.gather_blocks(square.contiguous().numpy(),
                                                       self.domains.to(torch.int64).contiguous().numpy(), mask)
                else:
                    self.blocks = _gather_blocks(square, self.domains)
            elif not self.use_native:
                per_row += L * L * (esize + 8)  # gathered distances and their linear index, per chunk
        if fixed + per_row > budget:
            raise ResourceError(
                f"LBP messages for B={B}, K={K}, L={L} need {(fixed + per_row) / 2**20:.0f} MiB, over the budget of "
                f"{budget / 2**20:.0f} MiB: raise max_memory, or use fewer markers, samples or meshes per batch"
            )
        self.chunk = int(max(1, min((budget - fixed) // per_row, B * K)))
        self.work_bytes = int(fixed + self.chunk * per_row)

    def _distances(self, k: int, act, all_active: bool, s: int, e: int, dk):
        """The distances a chunk of receiver rows ``s:e`` of sender ``k`` reads."""
        if self.domains is None:
            return self.dist
        if self.blocks is not None:
            return dk[s:e]
        K = self.shape[1]
        rows = torch.arange(s, e)
        cb, cl = act[rows // K], rows % K
        lin = self.domains[cb, k][:, :, None] * self.n_x + self.domains[cb, cl][:, None, :]
        return self.flat_dist[lin]

    def sender_messages(self, beliefs, act, k):
        """Normalized messages from marker k to every marker of meshes ``act``: ``(len(act), K, L)``.

        The row l = k is zero (no self-message). Rows are computed in chunks of ``chunk``.
        With all meshes active, slices stand in for the index gathers (same values, fewer copies).
        """
        B, K, L = self.shape
        A = len(act)
        all_active = A == B
        pick = (lambda t: t[:, k]) if all_active else (lambda t: t[act, k])
        if all_active:
            cav = (beliefs[:, k][:, None, :] - self.messages[:, :, k]).reshape(A * K, L)
        else:
            cav = (beliefs[act, k][:, None, :] - self.messages[act, :, k]).reshape(A * K, L)
        ak, bk = pick(self.a).reshape(A * K), pick(self.b).reshape(A * K)
        valid = (self.state_mask if all_active else self.state_mask[act]).reshape(A * K, L)
        dk = pick(self.blocks).reshape(A * K, L, L) if self.blocks is not None else None
        new = None if self.chunk >= A * K else torch.empty(A * K, L, dtype=self.dtype)
        for s in range(0, A * K, self.chunk):
            e = min(s + self.chunk, A * K)
            out = _run_kernel(self.kernel, cav[s:e], ak[s:e], bk[s:e], self._distances(k, act, all_active, s, e, dk))
            if self.padded:
                v = valid[s:e]
                out = torch.where(v, out, NEG)
                out = out - out.amax(dim=1, keepdim=True)
                out = torch.where(v, out, 0.0)
            else:
                out = out - out.amax(dim=1, keepdim=True)
            if new is None:
                new = out
            else:
                new[s:e] = out
        new = new.reshape(A, K, L)
        new[:, k] = 0.0
        return new

    def score(self, bs, labels):
        """CRF log-score (up to a constant) of ``labels (len(bs), K)`` for meshes ``bs``."""
        un = self.unary[bs].gather(2, labels[..., None])[..., 0].sum(1)
        if self.domains is None:
            d = self.dist[labels[:, :, None], labels[:, None, :]]
        else:
            v = self.domains[bs].gather(2, labels[..., None])[..., 0]
            d = self.flat_dist[v[:, :, None] * self.n_x + v[:, None, :]]
        pw = ((self.a[bs] * d + self.b[bs]) * d).masked_fill(~self.offdiag, 0.0).sum((1, 2)) * 0.5
        return un.double() + pw.double()

    def sweep_synchronous(self, beliefs, act):
        """All messages from the previous beliefs; returns ``(beliefs, residual per active mesh)``."""
        K = self.shape[1]
        nxt = torch.stack([self.sender_messages(beliefs, act, k) for k in range(K)], dim=1)  # (A, K, K, L)
        old = self.messages[act]
        damping = self.damping
        upd = damping * old + (1.0 - damping) * nxt if damping > 0 else nxt
        res = (upd - old).abs().amax(dim=(1, 2, 3))
        self.messages[act] = upd
        return self.unary + self.messages.sum(dim=1), res

    def sweep_sequential(self, beliefs, act):
        """One sender at a time, its receivers' beliefs updated at once (in place); returns the residuals."""
        B, K, _ = self.shape
        res = torch.zeros(len(act), dtype=self.dtype)
        all_active = len(act) == B
        damping = self.damping
        for k in range(K):
            new = self.sender_messages(beliefs, act, k)
            old = self.messages[:, k] if all_active else self.messages[act, k]
            upd = damping * old + (1.0 - damping) * new if damping > 0 else new
            delta = upd - old
            if all_active:
                self.messages[:, k] = upd
                beliefs += delta
            else:
                self.messages[act, k] = upd
                beliefs[act] += delta
            res = torch.maximum(res, delta.abs().amax(dim=(1, 2)))
        return res

    def native_arrays(self, threads: int) -> dict:
        """The numpy views the native sweep reads and writes (the messages in place)."""
        dist = self.dist if self.domains is None else self.flat_dist.reshape(self.n_x, self.n_x)
        return dict(msg=self.messages.numpy(), a=self.a.to(self.dtype).contiguous().numpy(),
                    b=self.b.to(self.dtype).contiguous().numpy(), dist=dist.contiguous().numpy(),
                    dom=None if self.domains is None else self.domains.to(torch.int64).contiguous().numpy(),
                    blocks=self.blocks if self.use_native else None,
                    mask=self.state_mask.contiguous().numpy() if self.padded else None, threads=threads)

    def sweep_native(self, beliefs, act, arrays: dict):
        """The sequential schedule in one native call (bit-identical, see ``_sweep``); returns the residuals."""
        res = np.zeros(len(act), dtype=np.float32)
        _sweep.sequential_sweep(arrays["msg"], beliefs.numpy(), arrays["a"], arrays["b"], arrays["dist"], arrays["dom"],
                                arrays["mask"], self.damping, act.numpy().astype(np.int64), res, arrays["threads"],
                                arrays["blocks"])
        return torch.from_numpy(res)

    def run(self, max_iter: int, tol: float, patience: int, threads: int) -> LBPResult:
        """Sweeps until each mesh converges, stalls for ``patience`` sweeps, or ``max_iter``."""
        B, K, L = self.shape
        iterations = torch.zeros(B, dtype=torch.int64)
        converged = torch.zeros(B, dtype=torch.bool)
        residual = torch.full((B,), float("inf"), dtype=self.dtype)
        active = torch.ones(B, dtype=torch.bool)
        best = _Best(B, K, L, self.dtype)
        arrays = self.native_arrays(threads) if self.use_native else None
        beliefs = self.unary + self.messages.sum(dim=1)  # (B, K, L): sum over senders
        for it in range(max_iter):
            act = torch.nonzero(active).reshape(-1)
            if len(act) == 0:
                break
            if self.schedule == "synchronous":
                beliefs, res = self.sweep_synchronous(beliefs, act)
            elif self.use_native:
                beliefs = beliefs.contiguous()
                res = self.sweep_native(beliefs, act, arrays)
            else:
                res = self.sweep_sequential(beliefs, act)
            residual[act] = res
            iterations[act] += 1
            dec = beliefs[act].argmax(dim=2)
            stable = best.update(act, dec, self.score(act, dec), beliefs)
            done = act[(res < tol) | (stable >= patience)]
            converged[act[res < tol]] = True
            active[done] = False
            logger.debug("LBP sweep %d: residual %s", it + 1, residual.tolist())
        mask = self.state_mask
        last = torch.where(mask, self.unary + self.messages.sum(dim=1), torch.full_like(self.unary, NEG))
        beliefs = torch.where(mask, best.beliefs, torch.full_like(best.beliefs, NEG))
        return LBPResult(beliefs=beliefs, last_beliefs=last, labels=best.labels, score=best.score, iterations=iterations,
                         converged=converged, residual=residual, chunk_size=self.chunk, work_bytes=self.work_bytes)


class _Best:
    """The best-scoring decoding of each mesh so far (the anytime answer), and sweeps since it improved."""

    def __init__(self, B: int, K: int, L: int, dtype):
        self.score = torch.full((B,), -float("inf"), dtype=torch.float64)
        self.labels = torch.zeros(B, K, dtype=torch.int64)
        self.beliefs = torch.zeros(B, K, L, dtype=dtype)
        self.stable = torch.zeros(B, dtype=torch.int64)

    def update(self, act, dec, sc, beliefs):
        """Keep decodings ``dec`` of meshes ``act`` that score better; returns their sweeps without improvement."""
        better = sc > self.score[act]
        upd = act[better]
        self.score[upd] = sc[better]
        self.labels[upd] = dec[better]
        self.beliefs[upd] = beliefs[upd]
        self.stable[act] = torch.where(better, torch.zeros_like(self.stable[act]), self.stable[act] + 1)
        return self.stable[act]


# --------------------------------------------------------------------------- references (tests)


def lbp_reference(unary, pairwise, damping=0.0, tol=1e-3, max_iter=100, schedule="sequential"):
    """LBP written the obvious way, for tests: one mesh, explicit potentials.

    Args:
        unary: ``(K, L)`` log potentials.
        pairwise: dict ``{(k, l): (L, L) tensor}`` for k < l, ``P[x_k, x_l]``.

    Returns ``(beliefs (K, L), iterations)``, same schedule as :func:`max_product_lbp`.
    """
    K, L = unary.shape
    pot = {}
    for (k, l), p in pairwise.items():
        pot[(k, l)] = p
        pot[(l, k)] = p.T
    msg = {(k, l): torch.zeros(L, dtype=unary.dtype) for k in range(K) for l in range(K) if k != l}
    def compute(k, l, bel):
        cav = bel[k] - msg[(l, k)]
        p = pot.get((k, l))
        m = (cav[:, None] + p).amax(0) if p is not None else cav.amax().expand(L)
        return m - m.max()

    for it in range(max_iter):
        change = 0.0
        if schedule == "synchronous":
            bel = [unary[k] + sum(msg[(j, k)] for j in range(K) if j != k) for k in range(K)]
            new = {key: compute(*key, bel) for key in msg}
            for key in msg:
                u = damping * msg[key] + (1 - damping) * new[key]
                change = max(change, float((u - msg[key]).abs().max()))
                msg[key] = u
        else:
            for k in range(K):
                bel = [unary[i] + sum(msg[(j, i)] for j in range(K) if j != i) for i in range(K)]
                for l in range(K):
                    if l == k:
                        continue
                    u = damping * msg[(k, l)] + (1 - damping) * compute(k, l, bel)
                    change = max(change, float((u - msg[(k, l)]).abs().max()))
                    msg[(k, l)] = u
        if change < tol:
            break
    bel = torch.stack([unary[k] + sum(msg[(j, k)] for j in range(K) if j != k) for k in range(K)])
    return bel, it + 1


def brute_force_map(unary, pairwise):
    """Exhaustive MAP for tiny graphs: ``unary (K, L)``, ``pairwise {(k, l): (L, L)}``. Returns ``(K,)`` states."""
    import itertools

    K, L = unary.shape
    best, best_x = -float("inf"), None
    for x in itertools.product(range(L), repeat=K):
        s = sum(float(unary[k, x[k]]) for k in range(K))
        s += sum(float(p[x[k], x[l]]) for (k, l), p in pairwise.items())
        if s > best:
            best, best_x = s, x
    return torch.tensor(best_x)
