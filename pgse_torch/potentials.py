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

from dataclasses import dataclass, replace

import numpy as np
import torch

__all__ = ["pairwise_coefficients", "unary_log_potential", "pairwise_log_potential", "descriptor_log_potential",
           "UnaryTerms", "CRFBatch"]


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


@dataclass(frozen=True)
class UnaryTerms:
    """The model side of the unary: signatures ``(N_X,)`` and descriptors ``(N_X, E)`` (or None,
    ``descriptor="none"``) of every model vertex, and the terms' sigmas."""

    signature: torch.Tensor
    descriptor: torch.Tensor | None
    sigma_k: float
    sigma_d: float
    descriptor_cap: float | None

    def __call__(self, idx: torch.Tensor, gz: torch.Tensor, wz: torch.Tensor | None) -> torch.Tensor:
        """Log unary of model vertices ``idx (..., K, M)`` for markers with signatures ``gz (..., K)``
        and descriptors ``wz (..., K, E)``: eq. (2), plus the descriptor term."""
        un = unary_log_potential(self.signature[idx], gz, self.sigma_k)
        if self.descriptor is not None and wz is not None:
            un = un + descriptor_log_potential(self.descriptor[idx], wz, self.sigma_d, self.descriptor_cap)
        return un


@dataclass(frozen=True)
class CRFBatch:
    """The CRF of ``B`` data meshes against one model: everything LBP needs besides the states.

    Attributes:
        a, b: ``(B, K, K)`` pairwise coefficients (:func:`pairwise_coefficients`).
        gz: ``(B, K)`` geodesic signatures of the markers.
        wz: ``(B, K, E)`` descriptors of the markers, or None.
        unary_terms: the model side of the unary.
        geodesics: ``(N_X, N_X)`` the model's normalized geodesics (for scores).
    """

    a: torch.Tensor
    b: torch.Tensor
    gz: torch.Tensor
    wz: torch.Tensor | None
    unary_terms: UnaryTerms
    geodesics: torch.Tensor

    @classmethod
    def from_preps(cls, preps, unary_terms: UnaryTerms, geodesics: torch.Tensor, sigma_ratio: float,
                   sigma_floor: float) -> "CRFBatch":
        """The CRF of prepared data meshes (:class:`~pgse_torch.markers.DataPrep`), in the geodesics' dtype."""
        dtype = geodesics.dtype
        dz = torch.from_numpy(np.stack([p.dz for p in preps])).to(dtype)
        gz = torch.from_numpy(np.stack([p.gz for p in preps])).to(dtype)
        wz = None
        if unary_terms.descriptor is not None:
            if any(p.wz is None for p in preps):
                raise ValueError("the matcher uses descriptors but a DataPrep has none (prepared with descriptor='none')")
            wz = torch.from_numpy(np.stack([p.wz for p in preps])).to(dtype)
        a, b = pairwise_coefficients(dz, sigma_ratio, sigma_floor)
        return cls(a, b, gz, wz, unary_terms, geodesics)

    def __len__(self) -> int:
        return int(self.gz.shape[0])

    @property
    def num_markers(self) -> int:
        return int(self.gz.shape[1])

    def take(self, rows) -> "CRFBatch":
        """The batch of meshes ``rows`` (a slice, or an index tensor: rows may repeat)."""
        return replace(self, a=self.a[rows], b=self.b[rows], gz=self.gz[rows],
                       wz=None if self.wz is None else self.wz[rows])

    def row(self, i: int) -> "CRFBatch":
        """Mesh ``i`` alone, as a batch of one."""
        return self.take(slice(i, i + 1))

    def expand(self, m: int) -> "CRFBatch":
        """A batch of one repeated ``m`` times (views, no copies)."""
        def ex(t):
            return None if t is None else t.expand(m, *t.shape[1:])
        return replace(self, a=ex(self.a), b=ex(self.b), gz=ex(self.gz), wz=ex(self.wz))

    def unary(self, idx: torch.Tensor, markers=None) -> torch.Tensor:
        """Log unary of states ``idx (B, K', M)`` (model vertices) for all markers, or for the
        markers ``markers`` of a batch of one (then ``idx`` is ``(K', M)``)."""
        if markers is None:
            return self.unary_terms(idx, self.gz, self.wz)
        return self.unary_terms(idx, self.gz[0][markers], None if self.wz is None else self.wz[0][markers])

    def score(self, v: torch.Tensor, i: int = 0) -> float:
        """The CRF's log-score (up to a constant) of model vertices ``v (K,)`` for mesh ``i``."""
        un = self.unary_terms(v[:, None], self.gz[i], None if self.wz is None else self.wz[i]).sum()
        d = self.geodesics[v][:, v]
        return float(un.double() + 0.5 * ((self.a[i] * d + self.b[i]) * d).double().sum())
