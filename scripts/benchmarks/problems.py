"""Synthetic LBP problems of the matcher's shape (for kernel timings)."""

from __future__ import annotations

import torch

__all__ = ["random_lbp_problem"]


def random_lbp_problem(K: int, L: int, seed: int = 0):
    """A round-1 LBP problem: ``unary (1, K, L)``, symmetric ``a, b (1, K, K)``, ``D (L, L)``."""
    g = torch.Generator().manual_seed(seed)
    unary = torch.randn(1, K, L, generator=g)
    a = -torch.rand(1, K, K, generator=g) * 50
    b = torch.rand(1, K, K, generator=g) * 10
    a, b = 0.5 * (a + a.transpose(1, 2)), 0.5 * (b + b.transpose(1, 2))
    D = torch.rand(L, L, generator=g)
    return unary, a, b, 0.5 * (D + D.T)
