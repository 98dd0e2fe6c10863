"""What every handedness step works with: the template, the rounds that solve its CRF, the settings."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import torch

from .settings import HandednessSettings

if TYPE_CHECKING:
    from ..rounds import Rounds
    from ..template import Template

__all__ = ["Context"]


@dataclass(frozen=True)
class Context:
    """template: the model side; rounds: LBP's two rounds on it; settings: the thresholds;
    symmetry: ``(N_X,) int64`` the template's left/right self-map (empty if none; orientation="symmetry");
    modes: ``(n, N_X) int64`` the template's near-isometric self-maps (:mod:`.modes`; n may be 0);
    dense_tau: the dense map's width (the curvature judge maps solutions densely);
    refinement: the ZoomOut schedule ``(start, stop, step)`` that refines candidates
    (orientation="isometry"; the matcher's ``zoomout``, or its default where that is off);
    polished: the polish's results by their inputs (:func:`.polish.polish`), for one match: the
    turn search polishes the orientation search's pick again otherwise."""

    template: Template
    rounds: Rounds
    settings: HandednessSettings
    symmetry: torch.Tensor
    modes: torch.Tensor
    dense_tau: float = 0.15
    refinement: tuple = (20, 100, 4)
    polished: dict = field(default_factory=dict, compare=False, repr=False)
