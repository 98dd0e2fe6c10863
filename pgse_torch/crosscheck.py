"""A second opinion without a second template: the same match in the other geodesic unit.

The CRF compares the data's geodesics with the template's, each in a unit of its own: by default
its largest distance (the paper's "normalized geodesic distances"), which follows the
extremities. Between two poses of one SCAPE subject the diameter varies by up to 16% and the
area by 2% (``settings.MatcherSettings.geodesic_units``), a scale error as large as the pairwise
term's tolerance (``sigma_ratio`` = 10%). Where the CRF nearly ties between the truth and a turned
or mixed answer, which of them wins moves with that unit; where it does not tie, both units give
the same answer. So the match is run again with the data scaled to the template's area instead
(``geodesic_units="area"``, or the other way round): the two answers disagree where one of them is
wrong, and agree, right, almost everywhere else. The data's preparation (its geodesics, the costly
part) is shared; the second match costs stages 2-5 again (about two thirds of a match).

    check = UnitsCheck(matcher)
    result, opinion = check.match(data)
    opinion.flagged, opinion.disagreement, opinion.labels     # the flag, by how much, the other answer

Agreement is :data:`~pgse_torch.hub.HUB_FLAG`, the hubs' line (chosen a priori for them, not
again here). Measured on every row of E2-E8 (``benchmark.py --units-check``, tabled by
``scripts/units_flags.py``; BENCHMARKS.md, "The units' second opinion"). The labels stay the matcher's: the check flags, it does not choose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .hub import HUB_FLAG, images_apart, working_ids
from .markers import DataPrep
from .mesh import as_mesh
from .result import MatchResult

__all__ = ["UnitsCheck", "UnitsOpinion"]


@dataclass
class UnitsOpinion:
    """The other unit's opinion on one answer.

    Attributes:
        labels: ``(N_Z,) int64`` the other unit's answer: a template vertex (original ids) for every
            original data vertex.
        disagreement: mean template geodesic distance (normalized by the template's diameter)
            between the two answers' images of the data's markers.
        flagged: ``disagreement`` over :data:`~pgse_torch.hub.HUB_FLAG`.
        units: the other unit ("area" or "diameter").
        result: the other unit's match.
    """

    labels: np.ndarray
    disagreement: float
    flagged: bool
    units: str
    result: MatchResult

    def outputs(self, result: MatchResult) -> dict:
        """The arrays a labelling run writes with ``result`` (the matcher's answer): ``flagged``
        (this opinion's, or the answer's own orientation flag), ``units_disagreement``,
        ``units_labels``."""
        return {"flagged": np.bool_(self.flagged or result.flagged),
                "units_disagreement": np.float32(self.disagreement), "units_labels": self.labels.astype(np.int64)}


class UnitsCheck:
    """The matcher's answers checked against the same match in the other geodesic unit (module
    docstring).

    Args:
        matcher: a :class:`~pgse_torch.PGSEMatcher`; the check's second matcher shares its tensors
            and settings but ``geodesic_units`` (and ``units_check``, off: the setting that runs
            this check inside every match).
    """

    def __init__(self, matcher):
        from .matcher import PGSEMatcher

        self.matcher = matcher
        self.units = "area" if matcher.config.geodesic_units == "diameter" else "diameter"
        self.other = PGSEMatcher.from_state_dict(matcher.state_dict(), **{**matcher.settings(),
                                                                         "geodesic_units": self.units, "units_check": False})

    def match(self, data) -> tuple[MatchResult, UnitsOpinion]:
        """The matcher's answer for ``data`` and the other unit's opinion on it (one preparation)."""
        prep = data if isinstance(data, DataPrep) else self.matcher.prepare(as_mesh(data))
        result = self.matcher(prep)
        return result, self(prep, result)

    def __call__(self, prep: DataPrep, result: MatchResult) -> UnitsOpinion:
        """The other unit's opinion on ``result``, the matcher's answer for the prepared ``prep``."""
        other = self.other(prep)
        index = self.matcher.model_index.numpy()
        disagreement = images_apart(self.matcher.geodesics, result.markers, working_ids(index, result.dense),
                                    working_ids(index, other.dense))
        return UnitsOpinion(other.dense.astype(np.int64), disagreement, not disagreement <= HUB_FLAG, self.units,
                            other)
