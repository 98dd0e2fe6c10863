"""The matcher's settings, declared once.

:class:`MatcherSettings` is what ``PGSEMatcher(..., **settings)`` and ``PGSEMatcher.from_mesh(...,
**settings)`` accept, what ``matcher.settings()`` returns, what a saved matcher keeps as its extra
state, and (less ``max_memory`` and ``kernel``, which do not change labels) what keys the label
cache (:func:`pgse_torch.template_cache.label_key`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from .descriptors import SPECTRUM_SIZE
from .geodesics import BACKENDS
from .lbp import KERNELS, parse_memory
from .mesh.holes import FILL_METHODS

__all__ = ["MatcherSettings", "DESCRIPTORS", "GEODESIC_UNITS", "ORIENTATION_MODES", "SETTING_NAMES", "TWIN_JUDGES",
           "TURN_JUDGES", "FAST"]

DESCRIPTORS = ("wks", "none")
ORIENTATION_MODES = ("hybrid", "isometry", "modes", "search", "symmetry", "report")
#: what the isometry decision picks its orientation-keeping twin by (``twin_judge``)
TWIN_JUDGES = ("residual", "curvature", "trimmed", "median", "rigid")
#: what the turn search judges its orientation-keeping candidates by (``turn_judge``)
TURN_JUDGES = ("curvature", "rigid")
#: the unit of the data's geodesics (``geodesic_units``)
GEODESIC_UNITS = ("diameter", "area")


@dataclass(frozen=True)
class MatcherSettings:
    """Settings of a :class:`~pgse_torch.PGSEMatcher` (each also readable and settable as an attribute).

    CRF (section 2 of the paper):
        num_markers: K markers on each data mesh (paper 75-100).
        target_vertices: simplify data meshes with more vertices to this count (paper 2,000-4,000;
            None: never).
        sigma_ratio: ``sigma_kl = sigma_ratio * h(k, l; Z)`` of the pairwise term (paper 0.1).
        sigma_floor: lower bound of ``sigma_kl`` (normalized units).
        sigma_k: sigma of the geodesic-signature unary (eq. 2).
        descriptor: "wks": the unary also compares the wave kernel signature
            (:mod:`pgse_torch.descriptors`), which tells apart points the mean geodesic distance
            cannot (a chest from a back); "none": the paper's unary only.
        sigma_d: sigma of the descriptor term (RMS log-ratio units).
        descriptor_cap: the descriptor difference is truncated here, so local shape the model
            lacks cannot outvote the geodesic terms (None: not truncated).
        geodesic_units: the unit of the data's geodesics, which the CRF compares with the
            template's (each over its own largest distance): "diameter" (default, the paper's),
            the data's over its own largest too; "area", the data's scaled to the template's area
            (``data_unit = sqrt(data area) * template diameter / sqrt(template area)``, areas of
            the meshes the geodesics ran on, holes closed). The diameter follows the extremities
            (on SCAPE it varies by 16% between poses of one subject, the area by 2%, and on a
            mesh with holes by where the holes fall); the answers move with the unit on the
            pairs where the CRF nearly ties. "area" is an option, and the second opinion of
            :class:`~pgse_torch.crosscheck.UnitsCheck` (BENCHMARKS.md).

    LBP (:mod:`pgse_torch.lbp`):
        damping, tol, max_iter, patience, schedule: the message schedule.
        max_memory: budget of an LBP step's working memory ("512MB", bytes).
        kernel: "auto" (native where built, else eager), "native", "compiled", "eager";
            all bit-identical.

    Rounds (:mod:`pgse_torch.rounds`):
        refine: run round 2 (paper: yes).
        radius_factor: round-2 radius as a fraction of the mean distance between neighbouring
            model samples (paper 1/2).
        max_domain: the round-2 domain size: at most this many model vertices per marker.

    Handedness (:mod:`pgse_torch.handedness`):
        orientation: "hybrid" (default): the isometry decision ("isometry", below) on every
            answer, taken where it is clear (the template has modes, the refined map scores at
            least 0.85, no other orientation-keeping candidate within 2% in residual); elsewhere
            "search" from the same first answer, kept unless its refined map scores mirrored
            (:mod:`pgse_torch.handedness.hybrid`); "search": a solution scoring under
            ``orientation_min`` gets alternatives (an exclusion search and anchored restarts)
            and the most probable oriented one wins, then the turn search (restarts judged by
            curvature); "modes": the same search, then instead of the turn search the answer's
            images under the template's own near-isometries (its mirror and turn, found once
            per template), judged by orientation and curvature; "isometry": the answer's images
            under the template's modes, judged by orientation and by how nearly isometric their
            ZoomOut-refined maps are (:mod:`pgse_torch.handedness.isometry`; no turn search);
            "symmetry": "search" plus the mirror image through the template's symmetry;
            "report": only score it. BENCHMARKS.md compares them.
        orientation_min: the orientation score of an orientation-preserving solution.
        orientation_margin: an alternative may be this much (relative) less probable than the first.
        orientation_starts: anchored restarts (0: none, which also turns the turn search off).
        polish: region counts of the large-neighbourhood search after LBP (``()``: off).
        turn_search: judge orientation-preserving candidates by curvature (the 180-degree turn);
            off, only the orientation score chooses.
        turn_margin: a turn candidate replaces the answer (the mirror's image, on its side) only if it
            fits the curvature this much (relative) better.
        turn_judge: what the turn search (and ``orientation="modes"``) judges its orientation-keeping
            candidates by: "curvature" (default; :class:`~pgse_torch.handedness.curvature.CurvatureJudge`)
            or "rigid", each candidate's dense map's patch-by-patch misfit to a proper rotation
            (:class:`~pgse_torch.handedness.rigidity.RigidJudge`: chirality), under the same
            ``turn_margin``. An option under study (BENCHMARKS.md).
        isometry_fallback: with ``orientation="search"`` and the refinement on, an answer whose
            refined map scores mirrored is decided again by the isometry decision
            (:mod:`pgse_torch.handedness.fallback`; the template's modes are searched on first use).
            On by default (it acts only with ``orientation="search"``; "hybrid" has it built in).
        judge_vertices: 0 (default): the isometry decision ("hybrid", "isometry") refines every
            candidate on the whole meshes; n > 0 (an option, faster): judges them on ZoomOuts
            restricted to n random data and model vertices and refines only the one it takes
            (the hybrid's margin line is then 0.5%). Not the default: at n = 1000 it left one E2
            SCAPE pair mirrored that the default gets right (BENCHMARKS.md).
        twin_judge: what the isometry decision ("hybrid", "isometry") picks among the twins whose
            refined maps keep the orientation by: "residual" (default), the refined map's
            spectral residual (intrinsic); "curvature", how well the twin's dense map carries
            the data's signed mean curvature onto the template's
            (:class:`~pgse_torch.handedness.curvature.CurvatureJudge`: extrinsic, it tells the
            truth from its turn, front from back); "trimmed", the residual over the 90% of data
            vertices nearest to their carried template vertex (``HandednessSettings.residual_trim``:
            the rims of holes left out); "median", the residual's median on a data mesh with a
            boundary (holes, filled or not) and its mean on a closed one; "rigid", how far the
            refined map is from a proper rotation patch by patch
            (:func:`~pgse_torch.handedness.rigidity.patch_misfit`: chirality). Options under study
            (docs/notes.md, BENCHMARKS.md).
        units_check: also match every data mesh in the other ``geodesic_units`` and flag the answer
            where the two disagree (:class:`~pgse_torch.crosscheck.UnitsCheck`; ``info["units_disagreement"]``,
            ``result.flagged``): a second opinion that needs no second template, at about two thirds
            of a match more. The labels stay this unit's. Off by default.
        turn_check: the orientation at the template's extremities
            (:mod:`~pgse_torch.handedness.chirality`) in the handedness decision: a candidate's refined map
            under ``CHIRALITY_FLAG`` there counts as turned, and so does one another candidate out-reads
            there by more than ``CHIRALITY_GAP`` at a residual within ``CHIRALITY_TIE`` of its own; the
            isometry decision takes, of the candidates that keep the orientation, one that is not turned
            where there is one, and the hybrid keeps the isometry decision's answer over the search's
            where the search's is turned or out-read by it (BENCHMARKS.md, "The extremities decide
            between tied candidates"). With ``judge_vertices`` (the
            candidates judged on subsets, as ``FAST`` does) only the hybrid's part applies. On by
            default (since algorithm 10; the tie rule since 11); off, the whole-body criteria alone decide.
        polish_twin: where the isometry decision takes a twin (a mode image) over the first answer,
            polish it as the first answer was (``polish``) and refine it again; the polished map
            is kept unless it scores mirrored. Off by default (an option under study: the mode
            images are solved in their basins but not polished).

    Data side:
        geodesic_backend: "exact" (the native solver of :mod:`pgse_torch.exact`, else pygeodesic)
            or "dijkstra", for data meshes.
        seed: farthest-point start on data meshes.
        fill_holes: compute the data's geodesics and spectrum with its holes closed (boundary
            loops shorter than sqrt(area), :mod:`pgse_torch.mesh.holes`), for scans with holes;
            a template built by ``PGSEMatcher.from_mesh`` with it has its holes closed the same
            way, so both sides are alike. On by default (closed meshes are untouched); off, open
            meshes are solved as they are (BENCHMARKS.md has both).
        hole_fill: how ``fill_holes`` closes a hole (:data:`~pgse_torch.mesh.holes.FILL_METHODS`):
            "fan" (one vertex per hole, a flat cap) or "faired" (a patch sampled like the mesh
            around it and faired to continue its surface; an option under study, docs/notes.md).
        dense: also label every data vertex (:mod:`pgse_torch.dense`).
        dense_tau: width of the dense labels' weight toward near markers.
        zoomout: spectral refinement of the dense labels (:mod:`pgse_torch.refine`):
            ``(start, stop, step)`` Laplace-Beltrami eigenfunctions (at most
            :data:`~pgse_torch.descriptors.SPECTRUM_SIZE`); ``()``: off.
    """

    num_markers: int = 100
    target_vertices: int | None = 3000
    sigma_ratio: float = 0.1
    sigma_floor: float = 1e-3
    sigma_k: float = 0.05
    damping: float = 0.5
    tol: float = 1e-3
    max_iter: int = 100
    patience: int = 5
    max_memory: str | int | float = "1GB"
    kernel: str = "auto"
    schedule: str = "sequential"
    geodesic_backend: str = "exact"
    seed: int = 0
    refine: bool = True
    max_domain: int = 32
    radius_factor: float = 0.5
    dense: bool = True
    dense_tau: float = 0.15
    zoomout: tuple = (20, 100, 4)
    orientation: str = "hybrid"
    orientation_margin: float = 0.02
    orientation_min: float = 0.7
    orientation_starts: int = 4
    polish: tuple = (2, 3)
    descriptor: str = "wks"
    sigma_d: float = 0.05
    descriptor_cap: float | None = 0.2
    turn_search: bool = True
    turn_margin: float = 0.05
    turn_judge: str = "curvature"
    isometry_fallback: bool = True
    judge_vertices: int = 0
    fill_holes: bool = True
    twin_judge: str = "residual"
    polish_twin: bool = False
    turn_check: bool = True
    hole_fill: str = "fan"
    geodesic_units: str = "diameter"
    units_check: bool = False

    def __post_init__(self):
        conv = {"num_markers": int, "sigma_ratio": float, "sigma_floor": float, "sigma_k": float, "damping": float,
                "tol": float, "max_iter": int, "patience": int, "refine": bool, "max_domain": int,
                "radius_factor": float, "dense": bool, "dense_tau": float, "orientation_margin": float,
                "orientation_min": float, "orientation_starts": int, "sigma_d": float, "turn_search": bool,
                "turn_margin": float, "isometry_fallback": bool, "judge_vertices": int, "fill_holes": bool,
                "polish_twin": bool, "units_check": bool, "turn_check": bool}
        for name, kind in conv.items():
            object.__setattr__(self, name, kind(getattr(self, name)))
        object.__setattr__(self, "polish", tuple(int(n) for n in self.polish))
        object.__setattr__(self, "zoomout", tuple(int(n) for n in self.zoomout))
        if self.descriptor_cap is not None:
            object.__setattr__(self, "descriptor_cap", float(self.descriptor_cap))
        self._validate()

    def _validate(self) -> None:
        if self.geodesic_backend not in BACKENDS:
            raise ValueError(f"geodesic_backend must be one of {BACKENDS}, got {self.geodesic_backend!r}")
        if self.num_markers < 2:
            raise ValueError(f"num_markers must be at least 2, got {self.num_markers}")
        parse_memory(self.max_memory)
        if self.kernel not in KERNELS:
            raise ValueError(f"kernel must be one of {KERNELS}, got {self.kernel!r}")
        if self.orientation not in ORIENTATION_MODES:
            raise ValueError(f"orientation must be one of {ORIENTATION_MODES}, got {self.orientation!r}")
        if any(n < 2 for n in self.polish):
            raise ValueError(f"polish region counts must be at least 2, got {self.polish!r}")
        if self.zoomout and not (len(self.zoomout) == 3 and 1 <= self.zoomout[0] <= self.zoomout[1] <= SPECTRUM_SIZE
                                 and self.zoomout[2] >= 1):
            raise ValueError(f"zoomout must be () or (start, stop, step) with 1 <= start <= stop <= {SPECTRUM_SIZE} "
                             f"and step >= 1, got {self.zoomout!r}")
        if self.descriptor not in DESCRIPTORS:
            raise ValueError(f"descriptor must be one of {DESCRIPTORS}, got {self.descriptor!r}")
        if self.descriptor_cap is not None and not self.descriptor_cap > 0:
            raise ValueError(f"descriptor_cap must be positive or None, got {self.descriptor_cap!r}")
        if self.hole_fill not in FILL_METHODS:
            raise ValueError(f"hole_fill must be one of {FILL_METHODS}, got {self.hole_fill!r}")
        if self.turn_judge not in TURN_JUDGES:
            raise ValueError(f"turn_judge must be one of {TURN_JUDGES}, got {self.turn_judge!r}")
        if self.twin_judge not in TWIN_JUDGES:
            raise ValueError(f"twin_judge must be one of {TWIN_JUDGES}, got {self.twin_judge!r}")
        if self.judge_vertices < 0:
            raise ValueError(f"judge_vertices must be 0 or more, got {self.judge_vertices!r}")
        if self.geodesic_units not in GEODESIC_UNITS:
            raise ValueError(f"geodesic_units must be one of {GEODESIC_UNITS}, got {self.geodesic_units!r}")
        if not 0 <= self.turn_margin < 1:
            raise ValueError(f"turn_margin must be in [0, 1), got {self.turn_margin!r}")

    def replace(self, **changes) -> "MatcherSettings":
        """A copy with ``changes`` (validated); unknown names raise ``TypeError``."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        return {name: getattr(self, name) for name in SETTING_NAMES}

    def lbp_kwargs(self) -> dict:
        """The LBP schedule, as keyword arguments of :func:`pgse_torch.lbp.max_product_lbp`."""
        return dict(damping=self.damping, tol=self.tol, max_iter=self.max_iter, max_memory=self.max_memory,
                    kernel=self.kernel, schedule=self.schedule, patience=self.patience)


SETTING_NAMES = tuple(f.name for f in dataclasses.fields(MatcherSettings))

#: The fast mode (``pgse match --fast``; ``PGSEMatcher.from_mesh(mesh, **FAST)``): the data's
#: geodesics along the mesh's edges (Dijkstra) instead of exact; the isometry decision's
#: candidates judged on 1,000 vertices of each mesh with only the one taken refined on the whole
#: meshes; one polish pass (2 regions, not 2 then 3); ZoomOut in steps of 8 eigenfunctions, not 4.
#: The template keeps its exact geodesics. Under 2 s per 3,000-vertex pair on 2 cores, at the
#: accuracy cost measured on the protocol (README, Cost: more mirrored answers).
FAST = {"geodesic_backend": "dijkstra", "judge_vertices": 1000, "polish": (2,), "zoomout": (20, 100, 8)}
