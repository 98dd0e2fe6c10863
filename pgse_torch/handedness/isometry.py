"""The handedness decision on refined maps (``orientation="isometry"``).

Geodesics and the WKS are intrinsic, so every answer ``v`` of the CRF has twins of nearly the same
probability: its images under the template's near-isometries (:mod:`.modes`, found once per
template: the mirror S, the turn T, the front/back mirror). The candidates are ``v`` and those
images, each solved again in its basin (one LBP batch for all meshes and modes,
:func:`~.modes.mode_images`). Each candidate's dense map is refined as stage 5 refines the answer
(ZoomOut, :mod:`pgse_torch.refine`), and two properties of the refined maps choose:

1. orientation: the surfaces are oriented, and a map that keeps left and right keeps the sense of
   rotation of most marker triples (:mod:`.score`), measured on the refined map at the markers.
   That is far more decisive than the same score of the CRF's markers, which sit on coarse
   samples (on the probed pairs, ``scripts/probe_candidates.py``: right answers 0.69-0.90,
   mirrored ones 0.08-0.24, where the CRF's markers gave 0.51 to a right answer and 0.54 to its
   mirror). Candidates under ``mirrored`` (more triples reversed than kept) are out.
2. isometry: of the rest, the one whose refined map leaves the smallest spectral residual
   (:func:`~pgse_torch.refine.map_residual` at the refinement's last size): the truth and the turn
   both keep the orientation, but the turn of a body (toes onto heels, the face onto the back
   of the head) is farther from an isometry. The residuals are compared within the pair.

3. with ``turn_check`` (the default): the orientation at the template's extremities (:mod:`.chirality`).
   The turn keeps the orientation on the whole but reverses it at the hands and feet; of the
   candidates left by 1, those whose refined map reads under ``CHIRALITY_FLAG`` there are out
   too, where any other is left (:func:`turned_out`), and so are those another candidate out-reads
   there by more than ``CHIRALITY_GAP`` at a residual within ``CHIRALITY_TIE`` of theirs (where
   the residuals tie, the extremities decide). The clear test of the hybrid
   (:func:`~.hybrid.isometry_margin`) still counts them.

No threshold but the mirrored line (a majority of triples), the extremities' lines and the
refinement's own schedule.
The option ``twin_judge="curvature"`` takes, of the orientation-keeping candidates, the one whose
dense map carries the data's signed mean curvature best instead (:class:`~.curvature.CurvatureJudge`,
extrinsic: a chest is not a back), since the residuals of the truth and its turn often differ by a
percent or two (docs/notes.md has the probe). The option ``twin_judge="trimmed"`` keeps the residual but
leaves out the ``residual_trim`` share of data vertices farthest from their carried template vertex
(on a scan with holes, the holes' rims); ``"median"`` takes its median on a data mesh with a
boundary; ``"rigid"`` takes the refined map's patch-by-patch misfit to a proper rotation
(:mod:`.rigidity`, chiral). All options under study, with their runs in BENCHMARKS.md.
Where no candidate keeps the orientation (a template without modes, the cats of TOSCA, or a
half-mirrored mixture whose images are mixtures too), the orientation search (:mod:`.search`)
gives alternatives and the decision is made again among them and their images. The answer's
orientation score is then its refined map's.

The option ``judge_vertices`` (default 0: off) reads both properties from cheap ZoomOuts: each
candidate's map refined on a random subset of the data's and the model's vertices (the data's
markers included, the same subsets for every candidate of a mesh), and only the candidate taken
refined on the whole meshes, for stage 5 and for its score; a pick whose full refinement scores
mirrored counts as no pick. Their residuals differ less between candidates, so the hybrid's margin
line is lower for them (:mod:`.hybrid`). On the probed pairs the subsets picked the same candidate
as refining every candidate fully (``scripts/probe_subsampled_judgment.py``), but on the protocol
one E2 SCAPE pair whose full residuals nearly tie passed as clear on the subsets and came out
turned (BENCHMARKS.md), so it is not the default.

Cost per mesh: one LBP solve per mode (one batch for all meshes and modes) and a dense map and a
ZoomOut per candidate (with ``judge_vertices``: a ZoomOut on the subsets per candidate and one
full ZoomOut). No turn search, no curvature, no polish of the candidates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..dense import solution_labels
from ..potentials import CRFBatch
from ..refine import map_residual, zoomout, zoomout_on_subsets, zoomout_progress
from ..rounds import Solution
from .chirality import CHIRALITY_TIE, is_outread, is_turned, map_chirality
from .context import Context
from .curvature import CurvatureJudge
from .modes import mode_images
from .polish import polish_mesh
from .rigidity import patch_misfit
from .score import solution_orientation
from .search import orientation_search

__all__ = ["decide_by_isometry", "finish_candidate", "judge_on_subsets", "judgment_subsets",
           "pick_isometric", "refined_candidate", "refined_candidates", "RefinedCandidate", "turned_out", "twin_keys"]


@dataclass
class RefinedCandidate:
    """A candidate answer's refined dense map and what the decision reads of it.

    Attributes:
        labels: ``(N_Z,) int64`` model working vertex per data working vertex (after ZoomOut).
        orientation: the orientation score of ``labels`` at the markers.
        residual: :func:`~pgse_torch.refine.map_residual` of ``labels`` at the schedule's last size
            (NaN where not computed, or where the refinement stopped early).
        size: the ZoomOut size ``labels`` was refined to (the schedule's last unless it stopped early).
        stopped: whether the refinement stopped early (its map scored mirrored on the way:
            ``labels`` is then a map of size ``size``, not yet the refined one).
    """

    labels: torch.Tensor
    orientation: float
    residual: float
    size: int = 0
    stopped: bool = False


def refined_candidate(ctx: Context, prep, v: torch.Tensor, schedule: tuple, residual: bool = True) -> RefinedCandidate:
    """The dense map of the solution ``v (K,)`` of data mesh ``prep``, refined by ZoomOut
    (``schedule = (start, stop, step)``), with its orientation score and spectral residual (NaN
    with ``residual=False``)."""
    return refined_candidates(ctx, prep, [v], schedule, residual)[0]


def refined_candidates(ctx: Context, prep, vs: list, schedule: tuple, residual: bool = True,
                       stop_mirrored: bool = False) -> list[RefinedCandidate]:
    """:func:`refined_candidate` of several solutions ``vs`` of one data mesh, their ZoomOuts in one
    pass (:func:`~pgse_torch.refine.zoomout_many`: the same maps).

    ``stop_mirrored``: a candidate whose map scores under ``refine_stop`` at two successive sizes
    is refined no further (its refined map would score mirrored: the decision never takes it; see
    :class:`~.settings.HandednessSettings`); it comes back ``stopped``, with the score it had and
    no residual, and :func:`finish_candidate` completes it where it is needed after all."""
    fields = torch.from_numpy(prep.fields)
    dense = [solution_labels(fields, ctx.template.geodesics, v, ctx.dense_tau)[0] for v in vs]
    start, stop, step = schedule
    data, model = prep.spectrum, ctx.template.spectrum()
    markers = torch.from_numpy(prep.markers)
    last = last_size(schedule)
    stop_early, scored = None, {}
    if stop_mirrored:
        line, under = ctx.settings.refine_stop, [0] * len(dense)

        def stop_early(k: int, j: int, T: torch.Tensor) -> bool:
            scored[j] = o = solution_orientation(prep, ctx.template, T[markers])
            under[j] = under[j] + 1 if o < line else 0
            return k < last and under[j] >= 2
    out, reading = [], residual_reading(ctx.settings, prep)
    for j, (T, k) in enumerate(zoomout_progress(data, model, dense, start, stop, step, stop_early=stop_early)):
        if k < last:
            out.append(RefinedCandidate(T, scored[j], float("nan"), k, True))
        else:
            out.append(RefinedCandidate(T, solution_orientation(prep, ctx.template, T[markers]),
                                        map_residual(data, model, T, last, **reading) if residual else float("nan"),
                                        last))
    return out


def last_size(schedule: tuple) -> int:
    """The last size ZoomOut reaches with ``schedule = (start, stop, step)``."""
    start, stop, step = schedule
    return start + (stop - start) // step * step


def residual_reading(settings, prep) -> dict:
    """How the candidates' residuals of data mesh ``prep`` read the per-vertex distances
    (:func:`~pgse_torch.refine.map_residual`'s keywords): ``twin_judge="trimmed"`` leaves out the
    ``residual_trim`` share farthest off; ``twin_judge="median"`` takes the median on a mesh with a
    boundary (its holes' rims and fill are far off under every map) and the mean on a closed one;
    otherwise the plain mean."""
    if settings.twin_judge == "trimmed":
        return {"trim": settings.residual_trim}
    if settings.twin_judge == "median" and prep.open:
        return {"median": True}
    return {}


def finish_candidate(ctx: Context, prep, cand: RefinedCandidate, schedule: tuple) -> RefinedCandidate:
    """A candidate whose refinement stopped early, refined to the end (the same map as never
    stopping), with its orientation score and residual; any other candidate as it is."""
    if not cand.stopped:
        return cand
    start, stop, step = schedule
    last = last_size(schedule)
    data, model = prep.spectrum, ctx.template.spectrum()
    T = zoomout(data, model, cand.labels, cand.size + step, stop, step) if cand.size < last else cand.labels
    markers = torch.from_numpy(prep.markers)
    return RefinedCandidate(T, solution_orientation(prep, ctx.template, T[markers]),
                            map_residual(data, model, T, last, **residual_reading(ctx.settings, prep)), last)


def decide_by_isometry(ctx: Context, sol: Solution, batch: CRFBatch, preps: list,
                       scores: np.ndarray) -> tuple[list[dict], list[RefinedCandidate]]:
    """Choose each mesh's answer among its first answer and its mode images (in place in ``sol``
    and ``scores``: a mesh's score becomes its refined map's); returns each mesh's info entries and
    the chosen candidate's refined map (stage 5 takes it instead of refining the answer again).
    The candidates are refined with ``ctx.refinement``, the matcher's ZoomOut schedule."""
    schedule = ctx.refinement
    infos, chosen = _decide(ctx, sol, batch, preps, scores, range(len(preps)), schedule, finish=False)
    lost = [i for i, info in enumerate(infos) if info["handedness_choice"] < 0]
    searched = np.zeros(len(preps), bool)
    if lost:  # no candidate keeps the orientation: the orientation search's alternatives, then again
        # the first answer's refined score, where the search's choice needs it (its refinement
        # may have stopped early: finishing it costs a ZoomOut, usually not needed)
        first = {i: (lambda i=i: finish_candidate(ctx, preps[i], chosen[i], schedule).orientation) for i in lost}
        searched, _, _ = orientation_search(ctx, sol, batch, preps, scores, rows=lost, first=first)
        again, chosen_again = _decide(ctx, sol, batch, preps, scores, lost, schedule)
        for i, info, c in zip(lost, again, chosen_again):
            infos[i] = {**info, "handedness_first_orientations": infos[i]["handedness_orientations"],
                        "handedness_first_refined_to": infos[i].get("handedness_refined_to")}
            chosen[i] = c
    for i, info in enumerate(infos):
        info["orientation_searched"] = bool(searched[i])
    return infos, chosen


def _decide(ctx: Context, sol: Solution, batch: CRFBatch, preps: list, scores: np.ndarray, rows,
            schedule: tuple, finish: bool = True) -> tuple[list[dict], list[RefinedCandidate]]:
    """Each mesh of ``rows``: its candidates refined and the pick (in place in ``sol`` and
    ``scores``). ``finish=False``: where no candidate keeps the orientation, the first answer's map
    is left as its refinement stopped (the caller searches again and finishes it if needed)."""
    s, modes = ctx.settings, ctx.modes
    rows = list(rows)
    n = len(modes)
    alt = None
    if n and rows:
        sub = Solution(sol.v1[rows], sol.v2[rows], sol.conf[rows], sol.r1, sol.r2)
        alt = mode_images(ctx, sub, batch.take(torch.tensor(rows)), modes)
    infos, chosen = [], []
    for r, i in enumerate(rows):
        prep = preps[i]
        cands = [(sol.v1[i].clone(), sol.v2[i].clone(), sol.conf[i].clone())]
        if alt is not None:
            cands += [(alt.v1[t], alt.v2[t], alt.conf[t]) for t in range(r * n, (r + 1) * n)]
        vs = [c[1] for c in cands]
        extra: dict = {}
        subsets = judgment_subsets(prep, ctx.template, s.judge_vertices)
        if subsets is not None:  # judged on subsets; only the pick is refined on the whole meshes
            ori, residual = judge_on_subsets(ctx, prep, vs, schedule, subsets)
            key = twin_keys(ctx, prep, vs, ori, residual, extra)  # (rigid: no whole-mesh maps here)
            j = pick_isometric(ori, key, s.mirrored)
            pick = refined_candidates(ctx, prep, [vs[max(j, 0)]], schedule, residual=False)[0]
            if j >= 0 and not pick.orientation >= s.mirrored:  # refined, it reverses the orientation:
                if j > 0:  # as the judgment on the whole meshes would find, none keeps it
                    pick = refined_candidates(ctx, prep, [vs[0]], schedule, residual=False)[0]
                j = -1
            answer = pick
            extra = {"handedness_judged_on": [len(subsets[0]), len(subsets[1])],
                     "handedness_refined_orientation": round(pick.orientation, 4)}
        else:
            refined = refined_candidates(ctx, prep, vs, schedule, stop_mirrored=True)
            ori = [c.orientation for c in refined]
            residual = [c.residual for c in refined]
            extra = {"handedness_refined_to": [c.size for c in refined]}
            keys = twin_keys(ctx, prep, vs, ori, residual, extra, [c.labels for c in refined])
            j = pick_isometric(turned_out(ctx, prep, refined, ori, keys, extra), keys, s.mirrored)
            if j < 0 and finish:  # none keeps the orientation: the first answer's map is the one kept, refined to the end
                refined[0] = finish_candidate(ctx, prep, refined[0], schedule)
                ori[0], residual[0] = refined[0].orientation, refined[0].residual
            answer = refined[max(j, 0)]
        if j > 0:
            sol.v1[i], sol.v2[i], sol.conf[i] = cands[j]
            if s.polish_twin:
                answer = _polish_twin(ctx, sol, i, prep, batch, answer, cands[j], schedule, extra)
        scores[i] = answer.orientation
        chosen.append(answer)
        infos.append({"handedness_candidates": len(cands), "handedness_choice": int(j),
                      "handedness_switched": bool(j > 0),
                      "handedness_markers_orientations": [round(solution_orientation(prep, ctx.template, v), 4)
                                                          for v in vs],
                      "handedness_orientations": [round(o, 4) for o in ori],
                      "handedness_residuals": [round(x, 5) for x in residual], **extra})
    return infos, chosen


def _polish_twin(ctx: Context, sol: Solution, i: int, prep, batch: CRFBatch, answer: RefinedCandidate,
                 twin: tuple, schedule: tuple, info: dict) -> RefinedCandidate:
    """``polish_twin``: the twin taken for mesh ``i`` (in ``sol``) polished as the first answer was,
    and refined again; kept where its refined map still keeps the orientation and its residual is
    no larger than the unpolished twin's (the polish maximizes the CRF score, which cannot tell a
    twin from its turn, so it can carry the twin into the turn's basin: BENCHMARKS.md), else the
    unpolished twin and ``answer``, its refined map, stay. Records the moves kept in
    ``info["handedness_twin_polish_moves"]``. (With ``judge_vertices`` the twin's map was refined
    without a residual: it is measured here, so the guard compares like with like.)"""
    moves = polish_mesh(ctx, sol, i, prep, batch)
    info["handedness_twin_polish_moves"] = int(moves)
    if not moves:
        return answer
    if np.isnan(answer.residual):
        answer = RefinedCandidate(answer.labels, answer.orientation,
                                  map_residual(prep.spectrum, ctx.template.spectrum(), answer.labels, last_size(schedule),
                                               **residual_reading(ctx.settings, prep)), answer.size, answer.stopped)
    again = refined_candidates(ctx, prep, [sol.v2[i]], schedule)[0]
    if again.orientation >= ctx.settings.mirrored and not again.residual > answer.residual:
        return again
    sol.v1[i], sol.v2[i], sol.conf[i] = twin
    info["handedness_twin_polish_moves"] = 0
    return answer


def judgment_subsets(prep, template, vertices: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray] | None:
    """The data and model vertices the candidates of ``prep`` are judged on (sorted ``int64``): the
    data's markers and ``vertices`` random data vertices, ``vertices`` random model vertices (a
    generator seeded with ``seed``, so the same meshes give the same subsets); None where
    ``vertices`` is 0 or either mesh is not larger than it (the whole meshes are judged)."""
    nz, nx = prep.spectrum.vectors.shape[0], template.spectrum().vectors.shape[0]
    if vertices <= 0 or nz <= vertices or nx <= vertices:
        return None
    rng = np.random.default_rng(seed)
    data = np.unique(np.concatenate([prep.markers, rng.choice(nz, vertices, replace=False)]))
    model = np.sort(rng.choice(nx, vertices, replace=False))
    return data.astype(np.int64), model.astype(np.int64)


def judge_on_subsets(ctx: Context, prep, vs: list, schedule: tuple,
                     subsets: tuple[np.ndarray, np.ndarray]) -> tuple[list[float], list[float]]:
    """Orientation scores (at the markers) and residuals of the candidates ``vs`` from ZoomOuts on
    the ``subsets`` of :func:`judgment_subsets` (:func:`~pgse_torch.refine.zoomout_on_subsets`,
    the refinement's schedule): what the decision reads of a candidate, at a fraction of the cost
    of refining it. The residuals compare candidates of one call only."""
    fields = torch.from_numpy(prep.fields[:, subsets[0]])  # the dense maps at the data subset only
    dense = [solution_labels(fields, ctx.template.geodesics, v, ctx.dense_tau)[0] for v in vs]
    start, stop, step = schedule
    maps, residual = zoomout_on_subsets(prep.spectrum, ctx.template.spectrum(), dense, subsets[0], subsets[1],
                                        start, stop, step)
    at_markers = torch.from_numpy(np.searchsorted(subsets[0], prep.markers))
    return [solution_orientation(prep, ctx.template, T[at_markers]) for T in maps], residual


def twin_keys(ctx: Context, prep, vs: list, orientation: list, residual: list, info: dict,
              maps: list | None = None) -> list[float]:
    """What the decision minimizes over the candidates ``vs`` of ``prep`` (``twin_judge``): their
    ``residual``; or with ``twin_judge="curvature"`` the curvature discrepancy of each candidate's
    dense map (:class:`~.curvature.CurvatureJudge`), computed for the candidates that can be taken
    (refined map scoring at least ``mirrored``, a residual) and NaN for the others; those go into
    ``info["handedness_curvatures"]``. With ``twin_judge="rigid"`` and the candidates' refined
    ``maps`` (whole meshes), the same for :func:`~.rigidity.patch_misfit` (radius ``rigid_radius``),
    into ``info["handedness_rigidity"]``; without ``maps`` (the ``judge_vertices`` path) the residual."""
    s = ctx.settings
    if s.twin_judge == "rigid" and maps is not None:
        keys = [patch_misfit(prep.prepared.vertices, ctx.template.vertices, prep.fields, T.numpy(), s.rigid_radius)
                if o >= s.mirrored and not np.isnan(r) else float("nan") for T, o, r in zip(maps, orientation, residual)]
        info["handedness_rigidity"] = [round(k, 5) for k in keys]
        return keys
    if s.twin_judge != "curvature":
        return list(residual)
    judge = None
    keys = []
    for v, o, r in zip(vs, orientation, residual):
        if o >= s.mirrored and not np.isnan(r):
            judge = judge or CurvatureJudge(prep, ctx.template, s.curvature_time, s.curvature_tolerance, ctx.dense_tau)
            keys.append(judge(v))
        else:
            keys.append(float("nan"))
    info["handedness_curvatures"] = [round(k, 5) for k in keys]
    return keys


def turned_out(ctx: Context, prep, refined: list, orientation: list, keys: list, info: dict) -> list:
    """The orientation scores the pick reads (``turn_check``): those of the candidates whose refined
    map is turned set to -1 (they do not keep the orientation), where at least one candidate that
    can be taken is not turned. A candidate is turned where its extremities' orientation
    (:mod:`.chirality`) is under ``CHIRALITY_FLAG``, or another candidate that can be taken
    out-reads it there (``is_outread``) at a residual (``keys``) within ``CHIRALITY_TIE`` of its
    own: between candidates the isometry cannot tell apart, the extremities decide. The
    extremities' orientation of each candidate that could be taken goes into
    ``info["handedness_chirality"]`` (NaN for the others). Without ``turn_check``, ``orientation``."""
    s = ctx.settings
    if not s.turn_check:
        return orientation
    can = [o >= s.mirrored and not np.isnan(k) for o, k in zip(orientation, keys)]
    chir = [map_chirality(prep, ctx.template, c.labels) if ok else float("nan") for c, ok in zip(refined, can)]
    info["handedness_chirality"] = [round(x, 4) for x in chir]
    turned = [ok and (is_turned(x) or any(can[t] and t != j and is_outread(x, chir[t])
                                          and keys[t] <= keys[j] * (1 + CHIRALITY_TIE) for t in range(len(can))))
              for j, (ok, x) in enumerate(zip(can, chir))]
    if not any(ok and not t for ok, t in zip(can, turned)):
        return orientation
    return [-1.0 if t else o for o, t in zip(orientation, turned)]


def pick_isometric(orientation: list, residual: list, mirrored: float) -> int:
    """Index of the candidate to keep (0: the first answer), or -1 if none keeps the orientation.

    Of the candidates whose refined map scores at least ``mirrored``, the one with the smallest
    residual; ties go to the earlier candidate, the first answer first.
    """
    ok = [j for j, o in enumerate(orientation) if o >= mirrored and not np.isnan(residual[j])]
    if not ok:
        return -1
    return min(ok, key=lambda j: (residual[j], j))
