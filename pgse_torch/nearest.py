"""Nearest neighbours in an embedding, as ``torch.cdist`` and ``argmin`` / ``min`` give them, faster.

ZoomOut (:mod:`pgse_torch.refine`) spends most of its time finding, for every data vertex, the
nearest of the model's carried vertices. ``torch.cdist`` (its matrix-product path) pads both
sides so that one matrix product gives the squared distances, then takes ``sqrt(clamp_min(., 0))``
of every entry, and ``argmin`` reads the whole result again. Here the padded product is the same
(the same operands, the same product: the same bits, ``tests/test_nearest.py``), and one native
pass over each row (``_nearest.c``) finds the first minimum of the roots without taking them: the
same indices and distances as ``torch.cdist(...).argmin()`` / ``.min()``, bit for bit. Where the
extension was not built, the torch expressions run (:data:`AVAILABLE` is False).
"""

from __future__ import annotations

import ctypes

import torch

from ._extension import load_extension

__all__ = ["AVAILABLE", "padded_queries", "padded_targets", "native_groups", "nearest_in_groups", "nearest_distances"]

_P, _I = ctypes.c_void_p, ctypes.c_int64
SIGNATURES = {"pgse_nearest_groups": (ctypes.c_int, [_P, _I, _I, _I, _P, _P, ctypes.c_int])}
_LIB = load_extension("pgse_torch._nearest_native", SIGNATURES, "torch.cdist")
AVAILABLE = _LIB is not None


def padded_queries(x: torch.Tensor) -> torch.Tensor:
    """``(N, k + 2)``: torch.cdist's left operand for queries ``x (N, k)``: ``[-2 x, |x|^2, 1]``."""
    norm = x.pow(2).sum(-1, keepdim=True)
    return torch.cat([x.mul(-2), norm, torch.ones_like(norm)], -1)


def padded_targets(y: torch.Tensor) -> torch.Tensor:
    """``(M, k + 2)``: torch.cdist's right operand for targets ``y (M, k)``: ``[y, 1, |y|^2]``."""
    norm = y.pow(2).sum(-1, keepdim=True)
    return torch.cat([y, torch.ones_like(norm), norm], -1)


def _native(rows: int, targets: int) -> bool:
    """Whether the native pass stands in for torch.cdist on ``rows`` queries and ``targets``
    targets: where it is built and cdist takes its matrix-product path (more than 25 rows on
    either side; below, cdist computes the distances directly, with other bits)."""
    return _LIB is not None and (rows > 25 or targets > 25)


def native_groups(d: torch.Tensor, groups: int, use: int = -1) -> tuple[torch.Tensor, torch.Tensor]:
    """``(index, value)``, both ``(N, groups)``, of squared distances ``d (N, groups * M) float32``
    (contiguous): each block's first argmin of ``sqrt(clamp_min(d, 0))`` and its smallest
    ``clamp_min(d, 0)``. ``use``: -1 the CPU's best build, 0 the generic one, 1 AVX2 (tests
    compare them)."""
    n, width = d.shape[0], d.shape[1] // groups
    index, value = torch.empty((n, groups), dtype=torch.int64), torch.empty((n, groups), dtype=torch.float32)
    _LIB.pgse_nearest_groups(d.data_ptr(), n, groups, width, index.data_ptr(), value.data_ptr(), use)
    return index, value


def _chunks(queries: torch.Tensor, targets: torch.Tensor, groups: int, chunk: int):
    """Per chunk of ``chunk`` queries: ``(index, distance)``, both ``(C, groups)``, each block's
    first nearest target and its distance (the native pass where :func:`_native`, else cdist)."""
    n, q, t = len(targets) // groups, padded_queries(queries), padded_targets(targets)
    for s in range(0, len(queries), chunk):
        if _native(len(q[s:s + chunk]), len(t)):
            index, value = native_groups((q[s:s + chunk] @ t.mT).contiguous(), groups)
            yield index, value.sqrt()
        else:
            d = torch.cdist(queries[s:s + chunk], targets).view(-1, groups, n)
            yield d.argmin(dim=2), d.min(dim=2).values


def nearest_in_groups(queries: torch.Tensor, targets: torch.Tensor, groups: int, chunk: int = 256) -> torch.Tensor:
    """``(N, groups) int64``: for each query row of ``queries (N, k) float32``, the index of its
    nearest row in each of ``groups`` equal blocks of ``targets (groups * M, k) float32`` (the
    first one on a tie): ``torch.cdist(queries, targets).view(N, groups, M).argmin(2)``, bit for bit."""
    return torch.cat([index for index, _ in _chunks(queries, targets, groups, chunk)])


def nearest_distances(queries: torch.Tensor, targets: torch.Tensor, chunk: int = 256) -> torch.Tensor:
    """``(N,) float32``: each query's distance to its nearest target,
    ``torch.cdist(queries, targets).min(1).values``, bit for bit."""
    return torch.cat([dist[:, 0] for _, dist in _chunks(queries, targets, 1, chunk)])
