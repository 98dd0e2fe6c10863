"""A second opinion through a hub, and a vote of several: the data matched onto a template in a
neutral pose (the hub) and carried to the target by the target's own map onto the hub.

The answers PGSE gets wrong (turned or mixed front/back) come with some *templates* in unusual
poses (kneeling, squatting, arms over the head), and every mesh is matched right, or nearly,
onto a template in a neutral pose (BENCHMARKS.md: E8, 0 mirrored of 69 SCAPE meshes onto
mesh000; "Probe: do the wrong answers follow the template's pose?"). So a second route from the
data to the target, data -> hub -> target, fails on other pairs than the direct one: where the
two disagree, one of them is wrong (cycle consistency, as in Nguyen et al. 2011 and Huang &
Guibas 2013 on collections of shape maps). A third route breaks the tie without a judge: where
the first hub disagrees, later hubs are asked, and two hubs that agree with each other against the
direct answer outvote it. The target's map onto each hub is computed once (on first use, or given
as ``maps``); each data mesh then costs one more match for the first hub (stages 2-5 only, its
preparation shared when the matchers prepare data alike) and one more per later hub asked.

    hubs = [PGSEMatcher.from_mesh(load_mesh(p)) for p in ("neutral.off", "other.off", "third.off")]
    check = HubCheck(matcher, *hubs)                         # one hub: the flag only
    result, opinion = check.match(data)
    opinion.answer, opinion.flagged, opinion.verdict         # the labels to use, the flag, why

The carried map is the hub's answer for each data vertex, taken to the target working vertex whose
own image on the hub is nearest (hub geodesics): its resolution is the hub's working resolution;
where the hubs outvote the direct answer it is refined by ZoomOut on the data and the target.

Measured on every row of E2, E4 and E5-E8 (569; ``scripts/probe_hub.py``,
``scripts/probe_hub_vote.py``; BENCHMARKS.md, "The hub's second opinion", "The hubs' vote"): the
direct answers are wrong on 22 (12 mirrored); one hub flags 21 of them at 1.6% of the right ones;
three hubs leave 4 wrong (all mirrored, 3 flagged) at 2.7% of the right ones flagged. What escapes
the vote is data that every neutral hub maps wrong alike (SCAPE mesh035, mesh070); asked until most
of them agree (``ask="majority"``), the three hubs flag all 4 at 3.1% of the right answers of E2
SCAPE and E4-E8, and on E3, held out, 1 of 1 at 4.9% (``results/probe_hub_all/``). A hub that is
the target itself says nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from .errors import SettingsError
from .markers import DataPrep
from .mesh import Mesh, as_mesh
from .refine import zoomout
from .result import MatchResult

__all__ = ["ASK", "HubCheck", "HubOpinion", "HUB_FLAG", "images_apart", "nearest_preimage", "working_ids"]

#: the answers are flagged where the mean distance between the direct and the hub's images of the
#: data's markers exceeds this (the target's geodesics, normalized by their maximum): about three
#: times two right answers' mutual distance (each 0.02-0.04 off), a fifth of a turn's or a mirror's
#: (chosen a priori; BENCHMARKS.md reports the disagreement of every answer on E2 SCAPE, E5, E6, E8)
HUB_FLAG = 0.1

#: ``HubCheck(ask=...)``: the hubs asked only as the vote needs them, until most of them agree with
#: the answer (or cannot), or every hub on every mesh
ASK = ("needed", "majority", "all")


def checked_ask(ask: str, name: str = "ask") -> str:
    """``ask`` if it is one of :data:`ASK`, else a :class:`~pgse_torch.SettingsError` naming ``name``."""
    if ask not in ASK:
        raise SettingsError(f"{name}={ask!r}: one of {', '.join(map(repr, ASK))}")
    return ask


@dataclass
class HubOpinion:
    """The hubs' opinion on one answer.

    Attributes:
        labels: ``(N_Z,) int64`` target vertex (original ids) for every original data vertex, through
            the first hub.
        disagreement: mean target geodesic distance (normalized by the target's diameter) between the
            direct answer's and the first hub's images of the data's markers.
        flagged: not every hub asked agrees with the answer given: every verdict but ``"agrees"``,
            and ``"corrected"`` by the first two hubs (a correction by a later hub is flagged: a hub
            asked before it disagreed with the answer). With ``ask="majority"`` also where most hubs
            do not agree with the answer; with ``"all"``: unless every hub agrees, whatever the verdict.
        hub_result: the data's own match onto the first hub.
        verdict: ``"agrees"`` (the first hub agrees with the direct answer), ``"disagrees"`` (it does
            not, and there is no other hub), ``"corrected"`` (two hubs agree with each other and not
            with the direct answer: the answer is theirs), ``"confirmed"`` (two later hubs agree with
            the direct answer: it is given), ``"kept"`` (the hubs are spent, one of them agreed with
            the direct answer: it is given), ``"split"`` (no two routes agree: the direct answer is
            given).
        answer: ``(N_Z,) int64`` the labels to use (original ids at both ends): the direct answer's, or
            where the hubs outvote it (``"corrected"``) their route's map refined by ZoomOut on the
            data and the target (the matcher's schedule).
        answer_confidence: ``(N_Z,) float32`` the confidence of :attr:`answer` where it is the hubs'
            (their route's data match onto its hub, :attr:`MatchResult.dense_confidence`), else None
            (the direct answer's own).
        disagreements: the mean distance between every two routes' images of the markers that were
            compared, keyed ``"direct/<hub>"`` and ``"<hub>/<hub>"`` (hubs by their order, from 0); with
            ``ask="majority"`` or ``"all"`` every pair asked, and where corrected ``"answer/<hub>"``.
        route_labels: ``(N_Z,) int64`` labels through each hub (original ids), in the hubs' order; None
            for a hub not asked.
    """

    labels: np.ndarray
    disagreement: float
    flagged: bool
    hub_result: MatchResult
    verdict: str = "agrees"
    answer: np.ndarray | None = None
    answer_confidence: np.ndarray | None = None
    disagreements: dict = field(default_factory=dict)
    route_labels: list = field(default_factory=list)

    @property
    def corrected(self) -> bool:
        """The hubs outvoted the direct answer: :attr:`answer` is theirs."""
        return self.verdict == "corrected"

    def outputs(self, result: MatchResult) -> dict:
        """The arrays a labelling run writes for ``result`` (the direct answer) with this opinion:
        ``labels`` and ``confidence`` (the answer's), ``flagged`` (the opinion's; where the direct
        answer is given, also its own orientation flag), ``hub_disagreement``, ``hub_labels``,
        ``hub_verdict``, and where corrected ``direct_labels``."""
        out = {"labels": np.asarray(self.answer, np.int64),
               "confidence": np.asarray(result.dense_confidence if self.answer_confidence is None
                                        else self.answer_confidence, np.float32),
               "flagged": np.bool_(self.flagged or (not self.corrected and result.flagged)),
               "hub_disagreement": np.float32(self.disagreement), "hub_labels": self.labels.astype(np.int64),
               "hub_verdict": np.str_(self.verdict)}
        if self.corrected:
            out["direct_labels"] = result.dense.astype(np.int64)
        return out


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


def images_apart(geodesics: torch.Tensor, markers: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Mean distance (``geodesics``: the template's, normalized) between two maps' images of the
    data's ``markers`` (original data ids); ``a``, ``b``: template working vertex per original data
    vertex. The measure every second opinion compares with :data:`HUB_FLAG`."""
    m = torch.from_numpy(np.asarray(markers, np.int64))
    return float(geodesics[torch.from_numpy(a)[m], torch.from_numpy(b)[m]].double().mean())


def nearest_preimage(hub_geodesics: torch.Tensor, images: np.ndarray) -> np.ndarray:
    """``(N_H,) int64``: for each hub working vertex, the index ``i`` of ``images`` (hub working ids,
    the image of each target working vertex) nearest to it on the hub (the first on ties)."""
    images = np.asarray(images, np.int64)
    distinct, first = np.unique(images, return_index=True)
    d = hub_geodesics[:, torch.from_numpy(distinct)]  # (N_H, distinct)
    return first[d.argmin(dim=1).numpy()]


class _Route:
    """data -> hub -> target: the target's working mesh matched onto the hub once (on first use)."""

    def __init__(self, matcher, hub):
        self.matcher, self.hub = matcher, hub
        self._preimage = None

    @property
    def preimage(self) -> np.ndarray:
        """``(N_H,) int64`` target working vertex for each hub working vertex."""
        if self._preimage is None:
            m = self.matcher
            target = Mesh(m.model_vertices.double().numpy(), m.model_faces.numpy(), "<target working mesh>")
            self.target_result = self.hub(target)
            images = working_ids(self.hub.model_index.numpy(), self.target_result.dense)  # (N_X,) hub working
            self._preimage = nearest_preimage(self.hub.geodesics, images)
        return self._preimage

    def carry(self, hub_result: MatchResult) -> np.ndarray:
        """``(N_Z,) int64`` target working vertex for every original data vertex of ``hub_result``."""
        return self.preimage[working_ids(self.hub.model_index.numpy(), hub_result.dense)]


_PREP_KEYS = ("num_markers", "target_vertices", "geodesic_backend", "seed", "descriptor", "fill_holes",
              "hole_fill", "orientation", "zoomout", "dense")


class HubCheck:
    """The second opinion of one hub, or the vote of several, on a matcher's answers (module docstring).

    Args:
        matcher: the target's :class:`~pgse_torch.PGSEMatcher`.
        hub: a :class:`~pgse_torch.PGSEMatcher` of a template in a neutral pose, not the target itself.
        maps: :meth:`maps` of a check of the same matcher and hubs (else each is computed on first use).
        *more: further hubs, asked in turn only where the first disagrees with the direct answer,
            until two hubs agree with each other against it (they outvote it: ``"corrected"``), or
            two agree with it (``"confirmed"``), or all are asked (``"kept"`` where one agreed with it,
            else ``"split"``). The answer is flagged unless every hub asked agrees with it.
        ask: ``"needed"`` (as above); ``"majority"``: the same labels (the vote reads the hubs in the
            same order), but hubs are asked in turn until most of them agree with the answer (or can
            no longer), and it is also flagged where most do not: a flag for the answers the first
            hub gets wrong alike, at one match per hub until a majority (two of three hubs: two
            matches per mesh at least); ``"all"``: every hub matched on every mesh, flagged unless
            every hub agrees (for measuring: every route's labels and disagreements recorded).
    """

    def __init__(self, matcher, hub, *more, maps: list | None = None, ask: str = "needed"):
        self.matcher, self.ask = matcher, checked_ask(ask)
        for h in (hub, *more):
            if h.model_vertices.shape == matcher.model_vertices.shape and torch.equal(h.model_vertices,
                                                                                     matcher.model_vertices):
                raise SettingsError("a hub is the template itself: its route is the direct one and says nothing "
                                 "(choose another template in a neutral pose)")
        # a hub answers once per mesh: the units' second opinion (``units_check``) is for the direct answer
        hubs = [h if not h.config.units_check else type(h).from_state_dict(h.state_dict(), units_check=False)
                for h in (hub, *more)]
        self.routes = [_Route(matcher, h) for h in hubs]
        if maps is not None:
            if len(maps) != len(self.routes):
                raise SettingsError(f"{len(maps)} maps of the template onto its hubs for {len(self.routes)} hubs")
            for route, pre in zip(self.routes, maps):
                route._preimage = np.asarray(pre, np.int64)

    def maps(self) -> list[np.ndarray]:
        """The template's map onto every hub (each hub working vertex's target working vertex),
        computed now where not yet: pass them as ``maps=`` to a check of the same matcher and hubs
        (a labelling run's workers) so that none computes them again."""
        return [route.preimage for route in self.routes]

    @property
    def hub(self):
        """The first hub."""
        return self.routes[0].hub

    def shares_preparation_with(self, hub) -> bool:
        """Whether ``hub`` prepares a data mesh as the matcher does, so that one :class:`DataPrep` serves both."""
        sa, sb = self.matcher.settings(), hub.settings()
        return all(sa.get(k) == sb.get(k) for k in _PREP_KEYS)

    @property
    def shares_preparation(self) -> bool:
        """Whether every hub prepares a data mesh as the matcher does, so that one :class:`DataPrep` serves all."""
        return all(self.shares_preparation_with(r.hub) for r in self.routes)

    def match(self, data) -> tuple[MatchResult, HubOpinion]:
        """The matcher's answer for ``data`` and the hubs' opinion on it (the data prepared once for
        the hubs that prepare data alike)."""
        mesh = as_mesh(data)
        prep = self.matcher.prepare(mesh)
        result = self.matcher(prep)
        return result, self._opinion(mesh, prep, result)

    def __call__(self, data, result: MatchResult) -> HubOpinion:
        """The hubs' opinion on ``result``, the matcher's answer for ``data``: a mesh, or the
        :class:`~pgse_torch.DataPrep` the matcher prepared (only where :attr:`shares_preparation`)."""
        if isinstance(data, DataPrep):
            if not self.shares_preparation:
                raise ValueError("a hub prepares data otherwise than the matcher: pass the mesh, not its DataPrep")
            return self._opinion(None, data, result)
        return self._opinion(as_mesh(data), None, result)

    def _opinion(self, mesh, prep, result: MatchResult) -> HubOpinion:
        G, index = self.matcher.geodesics, self.matcher.model_index.numpy()

        def apart(a: np.ndarray, b: np.ndarray) -> float:
            return images_apart(G, result.markers, a, b)

        carried: dict[int, tuple[np.ndarray, MatchResult]] = {}

        def route_map(k: int) -> tuple[np.ndarray, MatchResult]:
            if k not in carried:
                hub = self.routes[k].hub
                shared = prep is not None and self.shares_preparation_with(hub)
                hub_result = hub(prep if shared else mesh)  # mesh is None only where every hub shares
                carried[k] = self.routes[k].carry(hub_result), hub_result
            return carried[k]

        direct = working_ids(index, result.dense)
        opinion = self._vote(mesh, prep, result, direct, route_map, apart)
        if self.ask != "needed":
            self._ask_the_rest(opinion, direct, route_map, apart)
        opinion.route_labels = [index[carried[k][0]].astype(np.int64) if k in carried else None
                                for k in range(len(self.routes))]
        return opinion

    def _vote(self, mesh, prep, result, direct, route_map, apart) -> HubOpinion:
        """The hubs asked in turn (the class docstring's rule)."""
        via, hub_result = route_map(0)
        index = self.matcher.model_index.numpy()
        disagreement = apart(direct, via)
        opinion = HubOpinion(index[via].astype(np.int64), disagreement, not disagreement <= HUB_FLAG, hub_result,
                             verdict="agrees" if disagreement <= HUB_FLAG else "disagrees", answer=result.dense,
                             disagreements={"direct/0": disagreement})
        if not opinion.flagged or len(self.routes) == 1:
            return opinion
        maps = [(0, via, hub_result)]  # (hub, its route, its match) of the hubs that disagree with the direct answer
        support = 0  # later hubs that agree with the direct answer
        for k in range(1, len(self.routes)):
            other, other_result = route_map(k)
            d = opinion.disagreements[f"direct/{k}"] = apart(direct, other)
            if d <= HUB_FLAG:
                support += 1
                if support == 2:  # two later hubs for the direct answer: given (flagged: the first is against)
                    opinion.verdict = "confirmed"
                    return opinion
                continue
            for j, earlier, earlier_result in maps:
                dj = opinion.disagreements[f"{j}/{k}"] = apart(earlier, other)
                if dj <= HUB_FLAG:  # flagged where another hub was asked: it disagreed with this answer
                    opinion.verdict, opinion.flagged = "corrected", k > 1
                    opinion.answer = self._refined(mesh, prep, earlier)
                    opinion.answer_confidence = earlier_result.dense_confidence
                    return opinion
            maps.append((k, other, other_result))
        opinion.verdict = "kept" if support else "split"  # the direct answer given, flagged
        return opinion

    def _ask_the_rest(self, opinion: HubOpinion, direct, route_map, apart) -> None:
        """``ask="majority"`` or ``"all"``: the hubs matched in order (every one, or until most of them
        agree with the answer or cannot), every two asked routes' disagreement recorded, and the answer
        flagged where the vote flagged it or most hubs do not agree with it (where not every hub agrees
        with it). The labels are the vote's, as with ``"needed"``."""
        n = len(self.routes)
        answer = direct if not opinion.corrected else working_ids(self.matcher.model_index.numpy(), opinion.answer)
        agree = 0
        for k in range(n):
            if self.ask == "majority" and (2 * agree > n or 2 * (agree + n - k) <= n):
                break
            via = route_map(k)[0]
            opinion.disagreements.setdefault(f"direct/{k}", apart(direct, via))
            for j in range(k):
                opinion.disagreements.setdefault(f"{j}/{k}", apart(route_map(j)[0], via))
            d = opinion.disagreements[f"direct/{k}"]
            if opinion.corrected:
                d = opinion.disagreements[f"answer/{k}"] = apart(answer, via)
            agree += d <= HUB_FLAG
        # "majority": the vote's own doubt (a hub it asked disagrees) stays; "all": every hub must agree
        opinion.flagged = agree < n if self.ask == "all" else opinion.flagged or 2 * agree <= n

    def _refined(self, mesh, prep, carried: np.ndarray) -> np.ndarray:
        """The carried map (target working vertex per original data vertex) refined by ZoomOut on the
        data and the target with the matcher's schedule, on original ids (unrefined where the matcher
        does not refine)."""
        schedule = self.matcher.config.zoomout
        if prep is None:
            prep = self.matcher.prepare(mesh)
        index = self.matcher.model_index.numpy()
        if not schedule or prep.spectrum is None:
            return index[carried].astype(np.int64)
        labels = torch.from_numpy(carried[prep.prepared.index])  # per data working vertex
        refined = zoomout(prep.spectrum, self.matcher.template.spectrum(), labels, *schedule)
        return index[refined.numpy()[prep.prepared.to_working]].astype(np.int64)
