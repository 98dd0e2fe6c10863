"""The answer of a match: :class:`MatchResult`, on the caller's original vertex ids."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from .dense import solution_labels
from .handedness.chirality import chirality_flagged
from .handedness.settings import HandednessSettings

__all__ = ["MatchResult", "make_result", "dense_on_original", "labels_on_original", "MIRRORED_FLAG", "is_flagged"]

#: an answer whose orientation score falls under this is flagged as possibly mirrored: more of its
#: marker triples flip their sense of rotation than keep it (the handedness stage's own line,
#: ``HandednessSettings.mirrored``).
#: Measured over the 568 answers of the protocol run at bc2fa52 (E1-E7, BENCHMARKS.md, "`result.orientation`
#: ... as a flag"): it flags 1 of the 25 mirrored answers and 0.2% of the correct ones. The
#: fallback has decided again every answer scoring under it; the 24 other mirrored answers score
#: 0.57-0.90, like correct ones (a line of 0.8 would catch 12 of them and flag 6.6%).
MIRRORED_FLAG = HandednessSettings.mirrored


def is_flagged(orientation: float) -> bool:
    """Whether an answer with this orientation score may be mirrored (under :data:`MIRRORED_FLAG`, or NaN)."""
    return not float(orientation) >= MIRRORED_FLAG


@dataclass
class MatchResult:
    """Correspondences of one data mesh, on the caller's original vertex ids.

    Attributes:
        markers: ``(K,) int64`` data vertex of each marker.
        model_vertices: ``(K,) int64`` model vertex matched to each marker.
        confidence: ``(K,) float32`` in [0, 1]: the round-1 max-marginal probability of
            the chosen model sample (low where the solution is ambiguous).
        round1_model_vertices: ``(K,) int64`` the coarse (round-1) solution.
        info: iterations, convergence, sizes, repairs, memory.
        timings: seconds per stage.
        name: the data mesh's name.
        dense: ``(N_Z,) int64`` model vertex for every original data vertex (``dense=True``).
        dense_confidence: ``(N_Z,) float32`` in [0, 1] (see :mod:`pgse_torch.dense`).
        orientation: fraction of marker triples whose sense of rotation the map keeps
            (1: orientation-preserving, 0: mirrored, about 0.5: handedness uncertain): of the
            ZoomOut-refined dense map at the markers where stage 5 refines (whether or not its guard
            took that map), else of the PGSE answer (``info["orientation_markers"]``, always the
            answer's own).
        flagged (property): ``orientation`` under :data:`MIRRORED_FLAG` (or not computable), or
            the orientation at the template's extremities under
            :data:`~pgse_torch.handedness.chirality.CHIRALITY_FLAG` (``info["chirality"]``: the
            answer may be turned) or more than :data:`~pgse_torch.handedness.chirality.CHIRALITY_GAP` under that of a candidate the
            handedness decision refined (``info["chirality_best"]``), or with ``units_check`` the match in the other geodesic unit
            disagrees (``info["units_flagged"]``): check these labels before training on them.
    """

    markers: np.ndarray
    model_vertices: np.ndarray
    confidence: np.ndarray
    round1_model_vertices: np.ndarray
    info: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    name: str = "<mesh>"
    dense: np.ndarray | None = None
    dense_confidence: np.ndarray | None = None
    orientation: float = float("nan")

    @property
    def flagged(self) -> bool:
        """Whether the answer may be wrong: its orientation score under :data:`MIRRORED_FLAG` (or
        NaN), its extremities' orientation under :data:`~pgse_torch.handedness.chirality.CHIRALITY_FLAG`
        or more than :data:`~pgse_torch.handedness.chirality.CHIRALITY_GAP` under a refined candidate's
        (``info["chirality_best"]``), or the units' second opinion disagrees (``units_check``)."""
        return (is_flagged(self.orientation) or chirality_flagged(self.info)
                or bool(self.info.get("units_flagged", False)))

    def to_npz_dict(self) -> dict:
        out = {
            "markers": self.markers.astype(np.int64),
            "model_vertices": self.model_vertices.astype(np.int64),
            "confidence": self.confidence.astype(np.float32),
            "orientation": np.float32(self.orientation),
            "flagged": np.bool_(self.flagged),
        }
        for key in ("chirality", "chirality_best", "units_disagreement"):
            if key in self.info:
                out[key] = np.float32(self.info[key])
        if self.dense is not None:
            out["dense"] = self.dense.astype(np.int64)
            out["dense_confidence"] = self.dense_confidence.astype(np.float32)
        return out


def dense_on_original(prep, geodesics: torch.Tensor, model_index: np.ndarray, v: torch.Tensor, tau: float):
    """The dense map of the solution ``v (K,)`` on data mesh ``prep``, on original ids at both ends:
    ``(labels (N_Z,) int64 model vertex per original data vertex, confidence (N_Z,) float32)``."""
    lab, conf = solution_labels(torch.from_numpy(prep.fields), geodesics, v, tau)
    return labels_on_original(prep, model_index, lab, conf)


def labels_on_original(prep, model_index: np.ndarray, labels: torch.Tensor, confidence: torch.Tensor):
    """A dense map on working ids (``labels (N_Z,)`` model working vertex per data working vertex,
    and its confidence) on original ids at both ends: ``(labels (N_Z_original,) int64, confidence)``."""
    to_w = prep.prepared.to_working
    return model_index[labels.numpy()[to_w]].astype(np.int64), confidence.numpy()[to_w]


def make_result(prep, model_index: np.ndarray, v1, v2, conf, orientation: float, info: dict, timings: dict,
                dense=(None, None)) -> MatchResult:
    """A :class:`MatchResult` for data mesh ``prep`` from working-vertex solutions ``v1, v2 (K,)``
    (torch or numpy) and their confidence; ``dense``: the output of :func:`dense_on_original`."""
    v1, v2, conf = (np.asarray(x) for x in (v1, v2, conf))
    return MatchResult(
        markers=prep.prepared.index[prep.markers].astype(np.int64),
        model_vertices=model_index[v2].astype(np.int64),
        confidence=conf.astype(np.float32),
        round1_model_vertices=model_index[v1].astype(np.int64),
        info=info, timings=timings, name=prep.name, dense=dense[0], dense_confidence=dense[1],
        orientation=float(orientation),
    )
