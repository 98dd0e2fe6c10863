"""How far a dense map is from rigid, patch by patch: the twins' judge that reads chirality.

The truth and its turn (front/back and left/right swapped together) both keep the orientation and
are both nearly isometric, so the geodesics, the spectrum and the orientation score tie them. A
body part is, locally, nearly a rigid motion of its image under the truth, and the best *proper*
rotation (no reflection) fits it; under the turn a patch lands on its partner's mirror-placed
counterpart (a left foot's sole on the right foot's, a chest on a back), which no proper rotation
fits as well: a left foot is not a rotated right foot. Each patch (the data vertices within
``radius`` of a marker) and its image are centred and scaled to unit RMS, so a patch's size, a
subject's proportions and a pose's bending matter less than its shape and handedness.

On every row of E5, E6 and E7 (``scripts/probe_open_residual.py``, results/probe_procrustes/) the
smallest misfit picked the best orientation-keeping twin in 185 of 191 decisive E5 judgments (the
mean residual 167), all 68 of E6 and 40 of 40 on E7; with reflections allowed, 167 on E5: the
chirality is what tells the twins apart.
"""

from __future__ import annotations

import numpy as np
import torch

from ..dense import solution_labels

__all__ = ["patch_misfit", "RigidJudge"]


def patch_misfit(data_vertices: np.ndarray, model_vertices: np.ndarray, fields: np.ndarray, labels: np.ndarray,
                 radius: float, proper: bool = True) -> float:
    """The mean, over the markers, of the misfit left by the best rotation between each marker's
    patch and its image under ``labels``.

    Args:
        data_vertices: ``(N_Z, 3)`` the data's working vertices.
        model_vertices: ``(N_X, 3)`` the model's working vertices.
        fields: ``(K, N_Z)`` normalized geodesics from each marker (the patch: vertices within ``radius``).
        labels: ``(N_Z,)`` model working vertex per data working vertex.
        radius: the patches' geodesic radius (normalized units).
        proper: rotations only (default); False allows reflections too.

    Returns:
        ``mean_k min_R mean_i |R p_i - q_i|^2`` with both sides centred and scaled to unit RMS (0: every
        patch a rotated copy of its image; 2 at most per patch on average), NaN without patches of at
        least 6 vertices.
    """
    dv = np.asarray(data_vertices, np.float64)
    mv = np.asarray(model_vertices, np.float64)
    lab = np.asarray(labels)
    out = []
    for row in np.asarray(fields):
        idx = np.flatnonzero(row < radius)
        if len(idx) < 6:
            continue
        P = dv[idx] - dv[idx].mean(axis=0)
        Q = mv[lab[idx]] - mv[lab[idx]].mean(axis=0)
        P /= max(float(np.sqrt((P * P).sum(axis=1).mean())), 1e-300)
        Q /= max(float(np.sqrt((Q * Q).sum(axis=1).mean())), 1e-300)
        U, S, Vt = np.linalg.svd(P.T @ Q)
        d = float(np.sign(np.linalg.det(U @ Vt))) if proper else 1.0
        out.append(2.0 - 2.0 * (S[0] + S[1] + d * S[2]) / len(idx))
    return float(np.mean(out)) if out else float("nan")


class RigidJudge:
    """The patch misfit (:func:`patch_misfit`, proper rotations) of solutions on one data mesh, the
    same interface as :class:`~.curvature.CurvatureJudge` (lower: fits better): ``judge(v)`` takes
    the dense map of the solution ``v (K,)`` and measures it on the working meshes, the patches
    being the data's markers' geodesic discs of ``radius``."""

    def __init__(self, prep, template, radius: float, dense_tau: float):
        self.data_vertices = np.asarray(prep.prepared.vertices, np.float64)
        self.model_vertices = np.asarray(template.vertices, np.float64)
        self.fields = torch.from_numpy(prep.fields)
        self.geodesics = template.geodesics
        self.radius = radius
        self.dense_tau = dense_tau

    def __call__(self, v: torch.Tensor) -> float:
        lab, _ = solution_labels(self.fields, self.geodesics, v, self.dense_tau)
        return patch_misfit(self.data_vertices, self.model_vertices, self.fields.numpy(), lab.numpy(), self.radius)
