"""Dense labels: a model vertex for every data vertex, from the matched markers.

For a data vertex z with normalized geodesic distances ``f_k = h(z, marker_k; Z)``
and the matched model vertices ``c_k``, the label is the model vertex x whose
distances to the matched vertices agree best, weighted toward near markers:

    x*(z) = argmin_x  sum_k w_k (h(x, c_k; X) - f_k)^2,   w_k = exp(-f_k^2 / (2 tau^2))

(geodesic trilateration). The sum expands into two matrix products, computed
in chunks of data vertices. ``dense_confidence`` is
``exp(-r^2 / (2 s^2))`` with r the weighted RMS mismatch at the optimum (normalized
units) and ``s = confidence_scale``: 1 where the distances agree exactly,
small where no model vertex fits (a wrong marker nearby, missing data).
"""

from __future__ import annotations

import torch

__all__ = ["dense_labels", "solution_labels", "labels_confidence"]


def dense_labels(fields: torch.Tensor, model_rows: torch.Tensor, tau: float = 0.15, confidence_scale: float = 0.02,
                 chunk: int = 256, marker_valid: torch.Tensor | None = None):
    """Label every data vertex.

    Args:
        fields: ``(K, N_Z)`` normalized data geodesics from the markers.
        model_rows: ``(K, N_X)`` normalized model geodesics from the matched model vertices.
        tau: width of the weight toward near markers (normalized units).
        confidence_scale: s of the confidence.
        marker_valid: ``(K,) bool``, markers to use (default all).

    Returns:
        ``labels (N_Z,) int64`` model (working) vertex per data vertex, ``confidence (N_Z,) float32``.
    """
    F = fields.to(torch.float64)
    G = model_rows.to(torch.float64)
    if marker_valid is not None:
        F, G = F[marker_valid], G[marker_valid]
    G2 = G * G
    n = F.shape[1]
    labels = torch.empty(n, dtype=torch.int64)
    conf = torch.empty(n, dtype=torch.float32)
    # the (C, N_X) products in two buffers reused by every chunk (the same values as the plain
    # expression w @ G2 - 2 * (w * f) @ G + s, operation for operation, without a fresh tensor each)
    quad, lin = (torch.empty(min(chunk, n), G.shape[1], dtype=torch.float64) for _ in range(2))
    for s in range(0, n, chunk):
        f = F[:, s:s + chunk].T  # (C, K)
        c = f.shape[0]
        w = torch.exp(-(f * f) / (2 * tau * tau))
        w = w / w.sum(1, keepdim=True)
        cost = torch.matmul(w, G2, out=quad[:c])
        cost -= torch.matmul(2 * (w * f), G, out=lin[:c])
        cost += (w * f * f).sum(1, keepdim=True)  # (C, N_X)
        best = cost.min(dim=1)
        labels[s:s + chunk] = best.indices
        r2 = best.values.clamp(min=0)
        conf[s:s + chunk] = torch.exp(-r2 / (2 * confidence_scale**2)).to(torch.float32)
    return labels, conf


def solution_labels(fields: torch.Tensor, geodesics: torch.Tensor, v: torch.Tensor, tau: float = 0.15):
    """The dense map of a solution: :func:`dense_labels` with the model rows of the matched
    vertices ``v (K,)`` (working ids) taken from the model's ``geodesics (N_X, N_X)``."""
    return dense_labels(fields, geodesics[v], tau=tau)


def labels_confidence(fields: torch.Tensor, model_rows: torch.Tensor, labels: torch.Tensor, tau: float = 0.15,
                      confidence_scale: float = 0.02) -> torch.Tensor:
    """``(N_Z,) float32`` the confidence of :func:`dense_labels` for given ``labels (N_Z,)`` (model
    working vertices, e.g. refined ones): the same weighted mismatch, at those labels."""
    F = fields.to(torch.float64)
    G = model_rows.to(torch.float64)[:, labels]  # (K, N_Z)
    w = torch.exp(-(F * F) / (2 * tau * tau))
    w = w / w.sum(0, keepdim=True)
    r2 = (w * (G - F) ** 2).sum(0)
    return torch.exp(-r2 / (2 * confidence_scale**2)).to(torch.float32)
