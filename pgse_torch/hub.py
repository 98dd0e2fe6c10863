"""A second opinion through a hub: the data matched onto a template in a neutral pose (the hub) and
carried to the target by the target's own map onto the hub.

The answers PGSE gets wrong (turned or mixed front/back) come with some *templates* in unusual
poses (kneeling, squatting, arms over the head), and every mesh is matched right, or nearly,
onto a template in a neutral pose (BENCHMARKS.md: E8, 0 mirrored of 69 SCAPE meshes onto
mesh000; "Probe: do the wrong answers follow the template's pose?"). So a second route from the
data to the target, data -> hub -> target, fails on other pairs than the direct one: where the
two disagree, one of them is wrong (cycle consistency, as in Nguyen et al. 2011 and Huang &
Guibas 2013 on collections of shape maps). The hub's map of the target is computed once, when the
check is built; each data mesh then costs one more match (stages 2-5 only, its preparation shared
when the two matchers prepare data alike).

    hub = PGSEMatcher.from_mesh(load_mesh("neutral.off"))   # e.g. SCAPE mesh000
    check = HubCheck(matcher, hub)                           # the target's working mesh onto the hub
    result = matcher(data)
    opinion = check(data, result)                            # labels via the hub, disagreement, flagged

The carried map is the hub's answer for each data vertex, taken to the target working vertex whose
own image on the hub is nearest (hub geodesics): its resolution is the hub's working resolution.

Measured on every row of E2, E4, E5, E6 and E8 (``scripts/probe_hub.py``, results/probe_hub/;
BENCHMARKS.md, "The hub's second opinion"): 20 of the 21 wrong direct answers flagged, 10 of the
468 right ones. A wrong answer escapes where the data is one the hub maps wrong in the same way
(E5 mesh035 -> mesh047); a hub that is the target itself says nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .markers import DataPrep
from .mesh import Mesh, as_mesh
from .result import MatchResult

__all__ = ["HubCheck", "HubOpinion", "HUB_FLAG", "nearest_preimage", "working_ids"]

#: the answers are flagged where the mean distance between the direct and the hub's images of the
#: data's markers exceeds this (the target's geodesics, normalized by their maximum): about three
#: times two right answers' mutual distance (each 0.02-0.04 off), a fifth of a turn's or a mirror's
#: (chosen a priori; BENCHMARKS.md reports the disagreement of every answer on E2 SCAPE, E5, E6, E8)
HUB_FLAG = 0.1


@dataclass
class HubOpinion:
    """The hub's second opinion on one answer.

    Attributes:
        labels: ``(N_Z,) int64`` target vertex (original ids) for every original data vertex, through
            the hub.
        disagreement: mean target geodesic distance (normalized by the target's diameter) between the
            direct answer's and the hub route's images of the data's markers.
        flagged: ``disagreement`` over :data:`HUB_FLAG`: one of the two routes is wrong.
        hub_result: the data's own match onto the hub.
    """

    labels: np.ndarray
    disagreement: float
    flagged: bool
    hub_result: MatchResult


def working_ids(model_index: np.ndarray, original: np.ndarray) -> np.ndarray:
    """Working vertex ids of ``original`` template vertex ids that are working vertices (a matcher's
    dense labels always are: :func:`~pgse_torch.result.labels_on_original`)."""
    model_index = np.asarray(model_index, np.int64)
    back = np.full(int(model_index.max()) + 1, -1, np.int64)
    back[model_index] = np.arange(len(model_index))
    out = back[np.asarray(original, np.int64)]
    if (out < 0).any():
        raise ValueError("labels that are not working vertices of this template")
    return out


def nearest_preimage(hub_geodesics: torch.Tensor, images: np.ndarray) -> np.ndarray:
    """``(N_H,) int64``: for each hub working vertex, the index ``i`` of ``images`` (hub working ids,
    the image of each target working vertex) nearest to it on the hub (the first on ties)."""
    images = np.asarray(images, np.int64)
    distinct, first = np.unique(images, return_index=True)
    d = hub_geodesics[:, torch.from_numpy(distinct)]  # (N_H, distinct)
    return first[d.argmin(dim=1).numpy()]


class HubCheck:
    """The second opinion of a hub on a matcher's answers (module docstring).

    Args:
        matcher: the target's :class:`~pgse_torch.PGSEMatcher`.
        hub: a :class:`~pgse_torch.PGSEMatcher` of a template in a neutral pose, not the target itself.
    """

    def __init__(self, matcher, hub):
        self.matcher, self.hub = matcher, hub
        target = Mesh(matcher.model_vertices.double().numpy(), matcher.model_faces.numpy(), "<target working mesh>")
        self.target_result = hub(target)
        images = working_ids(hub.model_index.numpy(), self.target_result.dense)  # (N_X,) hub working
        self.preimage = nearest_preimage(hub.geodesics, images)  # (N_H,) target working

    def carry(self, hub_result: MatchResult) -> np.ndarray:
        """``(N_Z,) int64`` target working vertex for every original data vertex of ``hub_result``."""
        return self.preimage[working_ids(self.hub.model_index.numpy(), hub_result.dense)]

    @property
    def shares_preparation(self) -> bool:
        """Whether the two matchers prepare a data mesh alike, so that one :class:`DataPrep` serves both."""
        keys = ("num_markers", "target_vertices", "geodesic_backend", "seed", "descriptor", "fill_holes",
                "hole_fill", "orientation", "zoomout", "dense")
        sa, sb = self.matcher.settings(), self.hub.settings()
        return all(sa.get(k) == sb.get(k) for k in keys)

    def match(self, data) -> tuple[MatchResult, HubOpinion]:
        """The matcher's answer for ``data`` and the hub's opinion on it (the data prepared once
        where :attr:`shares_preparation`)."""
        mesh = as_mesh(data)
        prep = self.matcher.prepare(mesh)
        result = self.matcher(prep)
        return result, self(prep if self.shares_preparation else mesh, result)

    def __call__(self, data, result: MatchResult) -> HubOpinion:
        """The hub's opinion on ``result``, the matcher's answer for ``data``: a mesh, or the
        :class:`~pgse_torch.DataPrep` the matcher prepared (only where :attr:`shares_preparation`)."""
        if isinstance(data, DataPrep) and not self.shares_preparation:
            raise ValueError("the hub prepares data otherwise than the matcher: pass the mesh, not its DataPrep")
        hub_result = self.hub(data)
        via = self.carry(hub_result)
        direct = working_ids(self.matcher.model_index.numpy(), result.dense)
        m = np.asarray(result.markers, np.int64)
        G = self.matcher.geodesics
        disagreement = float(G[torch.from_numpy(direct[m]), torch.from_numpy(via[m])].double().mean())
        labels = self.matcher.model_index.numpy()[via].astype(np.int64)
        return HubOpinion(labels, disagreement, not disagreement <= HUB_FLAG, hub_result)

