"""The CRF's potentials, equations (1) and (2) of the paper, in the log domain.

Pairwise (eq. 1): ``log psi(c_k = x, c_l = y) = -(h_X(x, y) - h_Z(k, l))^2 / (2 sigma_kl^2)``
with ``sigma_kl = sigma_ratio * h_Z(k, l)`` (paper: 0.1), floored at ``sigma_floor``.
The Gaussian's normalizer depends on (k, l) only and is dropped: it shifts a whole
message by a constant, which message normalization removes.

Expanded as ``a * D^2 + b * D + const`` with ``a = -1 / (2 sigma^2)``,
``b = h_Z / sigma^2``: only two scalars vary per marker pair, so the LBP kernel
reads the model distance matrix once per pair and never materializes potentials.

Unary (eq. 2): ``log phi(c_k = x) = -(g_X(x) - g_Z(k))^2 / (2 sigma_k^2)`` where
``g`` is the mean normalized geodesic distance to all vertices (the geodesic
signature). The paper leaves ``sigma_k`` to the user; the default here is 0.05
(normalized units; signatures span about 0.25-0.6 on human and animal shapes).

Descriptor term (not in the paper; ``descriptor="wks"``): ``-d(w_X(x), w_Z(k))^2 / (2 sigma_d^2)``
with ``d`` the RMS difference of log-normalized wave kernel signatures
(:mod:`pgse_torch.descriptors`), added to the unary.
"""

from __future__ import annotations

import torch

__all__ = ["pairwise_coefficients", "unary_log_potential", "pairwise_log_potential", "descriptor_log_potential"]


def pairwise_coefficients(dz: torch.Tensor, sigma_ratio: float = 0.1, sigma_floor: float = 1e-3):
    """Coefficients of the pairwise log potential.

    Args:
        dz: ``(B, K, K)`` normalized data geodesics between markers.

    Returns:
        ``a, b``: ``(B, K, K)`` so that ``log psi_kl(x, y) = a_kl D_xy^2 + b_kl D_xy`` (+ const).
    """
    sigma = torch.clamp(sigma_ratio * dz, min=sigma_floor)
    inv = 1.0 / (sigma * sigma)
    return -0.5 * inv, dz * inv


def pairwise_log_potential(dz_kl: torch.Tensor, dx: torch.Tensor, sigma_ratio: float = 0.1, sigma_floor: float = 1e-3):
    """The plain form of eq. (1) in the log domain (reference; normalizer dropped)."""
    sigma = torch.clamp(sigma_ratio * dz_kl, min=sigma_floor)
    return -((dx - dz_kl) ** 2) / (2 * sigma * sigma)


def unary_log_potential(g_model: torch.Tensor, g_data: torch.Tensor, sigma_k: float = 0.05) -> torch.Tensor:
    """Eq. (2) in the log domain.

    Args:
        g_model: ``(..., K, L)`` signatures of each marker's candidate model vertices.
        g_data: ``(..., K)`` signatures of the markers.
    """
    return -((g_model - g_data[..., None]) ** 2) / (2 * sigma_k * sigma_k)


def descriptor_log_potential(w_model: torch.Tensor, w_data: torch.Tensor, sigma_d: float = 0.05,
                             cap: float | None = 0.2) -> torch.Tensor:
    """The descriptor term of the unary in the log domain: a truncated quadratic.

    ``-min(d, cap)^2 / (2 sigma_d^2)`` with ``d`` the RMS descriptor difference. The cap makes
    the term robust: a marker whose local shape has no counterpart on the model (fingers on the
    data, mittens on the template) costs at most ``cap^2 / (2 sigma_d^2)`` anywhere, so it falls
    back on the geodesic terms instead of outvoting them (measured: SCAPE mesh000 against TOSCA
    michael0, fingertip markers are at d ~1.5 from their true match, everything else under 0.4).

    Args:
        w_model: ``(..., K, L, E)`` descriptors of each marker's candidate model vertices.
        w_data: ``(..., K, E)`` descriptors of the markers.
        cap: truncation of ``d`` (None: plain quadratic).
    """
    d2 = ((w_model - w_data[..., None, :]) ** 2).mean(-1)
    if cap is not None:
        d2 = torch.clamp(d2, max=float(cap) ** 2)
    return -d2 / (2 * sigma_d * sigma_d)
