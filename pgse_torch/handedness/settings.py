"""Every threshold of the handedness stage, named once.

The first block comes from the matcher's settings (:class:`~pgse_torch.settings.MatcherSettings`,
part of the label-cache key); the rest are fixed. Distances are normalized geodesics (the
model's largest geodesic distance is 1); curvature times are in unit-area units. A value marked
"(tuned: ...)" was chosen on those benchmark pairs, so figures on them are not held out for it;
E5-E7 (``scripts/run_protocol.sh untuned``) were not used to choose anything.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["HandednessSettings"]


@dataclass(frozen=True)
class HandednessSettings:
    #: "hybrid", "isometry", "modes", "search", "symmetry" or "report" (MatcherSettings.orientation)
    mode: str = "hybrid"
    #: a solution scoring at least this keeps the orientation (tuned: E2, where true answers score 0.7-0.95)
    orientation_min: float = 0.7
    #: an alternative may be this much (relative CRF log-score) less probable than the first solution
    orientation_margin: float = 0.02
    #: anchored restarts per searched mesh (0: none)
    starts: int = 4
    #: region counts of the polish (large-neighbourhood search)
    polish: tuple = (2, 3)
    #: run the turn search on every mesh
    turn_search: bool = True
    #: a turn candidate must fit the curvature this much (relative) better than the answer (the
    #: mirror's image, on its side) (tuned: E2 SCAPE, E4, for the turn search; kept for the modes)
    turn_margin: float = 0.05
    #: (MatcherSettings.turn_judge) the turn search's judge: "curvature" or "rigid" (:mod:`.rigidity`)
    turn_judge: str = "curvature"

    #: under this a solution scores mirrored (more triples flipped than kept)
    mirrored: float = 0.5
    #: (MatcherSettings.judge_vertices; an option, default 0) the isometry decision judges its
    #: candidates on ZoomOuts restricted to this many random data and model vertices (the data's
    #: markers added), then refines only the one it picks on the whole meshes (0, or a mesh not
    #: larger than this: every candidate refined on the whole meshes). On 18 pairs at 3,000
    #: vertices 1,000 picked the full judgment's candidate 18 times, 500 8 of 10 times
    #: (scripts/probe_subsampled_judgment.py, results/probe_subsampled_*.json); on the protocol
    #: (results/protocol_db9b60a/) it mirrored E2 SCAPE mesh069 -> mesh024: a near tie of the full
    #: residuals (0.013%) that the subsets saw as a 2.1% margin, so its answer passed as clear
    judge_vertices: int = 0
    #: (MatcherSettings.twin_judge) the isometry decision's key among orientation-keeping twins:
    #: "residual" (the refined map's spectral residual) or "curvature" (the twin's dense map's
    #: :class:`~.curvature.CurvatureJudge` discrepancy, ``curvature_time`` and ``curvature_tolerance``)
    twin_judge: str = "residual"
    #: twin_judge="trimmed": the share of data vertices farthest from their carried template vertex
    #: that the residual leaves out (the rims of holes); chosen a priori, not tuned (the probe's
    #: ``spectrim_100``, scripts/probe_candidates.py, uses the same share)
    residual_trim: float = 0.1
    #: twin_judge="rigid": the patches' geodesic radius of :func:`~.rigidity.patch_misfit` (about a
    #: hand's breadth; of 0.05 and 0.1, tried on every E5-E7 row, 0.05 picked the best twin more
    #: often: 185 / 177 of 191 on E5, all of E6 and E7 with either; results/probe_procrustes/)
    rigid_radius: float = 0.05
    #: (MatcherSettings.polish_twin) polish a twin the isometry decision takes, then refine it again
    polish_twin: bool = False
    #: (MatcherSettings.turn_check) a refined map whose extremities' orientation is under
    #: CHIRALITY_FLAG (:mod:`.chirality`), or out-read there by a candidate whose residual ties,
    #: counts as turned in the isometry decision and the hybrid
    turn_check: bool = True
    #: orientation="hybrid": the isometry decision's answer is taken without the search where its
    #: refined map scores at least ``isometry_accept`` and the next orientation-keeping candidate's
    #: residual is more than ``isometry_margin`` (relative) larger (tuned: E2 + E4 offline, runs at
    #: 6618f85 and a821fef, results/hybrid_offline.json; E5-E7 held out). With ``judge_vertices``
    #: the subsets' margins are about 0.45x as large, and the line is ``isometry_margin_subsets``
    #: (chosen on 94 E2 + E4 first decisions at 2,000 vertices: the same route and answer as the
    #: full judgment at 2% on 91 of 94; 2%: 86; results/probe_subsampled_e2_*.json, _e4.json)
    isometry_accept: float = 0.85
    isometry_margin: float = 0.02
    isometry_margin_subsets: float = 0.005
    #: the isometry decision refines a candidate no further once its map scores under this at two
    #: successive ZoomOut sizes (it would end mirrored: the decision never takes it). Mirrored
    #: candidates score 0.05-0.35 from the first size on and stay there, orientation-keeping ones
    #: 0.57-0.95 (18 pairs against michael0 and SCAPE mesh000, docs/notes.md, session 21); a
    #: stopped candidate that would have ended at 0.5 or more is the only way this changes an answer
    refine_stop: float = 0.3
    #: two solutions whose markers lie this far apart on average are in different basins
    other_basin: float = 0.1
    #: a restart within this of an earlier solution (mean marker distance) came back to its basin
    same_basin: float = 0.05
    #: anchored starts hold the anchor at samples at least this far apart (distinct extremities)
    anchor_separation: float = 0.15
    #: round-2 radius scale of the exclusion search (markers on the symmetry axis can come back)
    exclusion_radius_scale: float = 2.0
    #: round-2 radius scale of the symmetric image's refinement (orientation="symmetry")
    symmetry_radius_scale: float = 1.5
    #: the turn search's restart keeps each marker this far (inner, outer) from a mirrored solution's
    #: vertex: a body's thickness, where the front/back flip is the nearest mode left (tuned: 25 E2/E4 pairs)
    turn_annulus: tuple = (0.05, 0.22)
    #: heat time of the curvature judge: a patch of radius about 0.03, a few working edges (tuned: 25 E2/E4 pairs)
    curvature_time: float = 0.001
    #: the judge compares with the model's curvature range within this radius of each image, which forgives
    #: LBP's imprecision (0.02-0.04) but not a front/back mirror (0.06-0.07) (tuned: 22 E2/E4 pairs)
    curvature_tolerance: float = 0.03

    #: the template's modes (:mod:`.modes`, once per template): markers (its first samples), anchors,
    #: look-alike partners per anchor (chosen on 7 SCAPE templates, scripts/probe_template_modes.py)
    mode_markers: int = 60
    mode_anchors: int = 6
    mode_partners: int = 3
    #: fewer markers than this (a tiny template): no modes
    mode_min_markers: int = 8
    #: a partner lies at least this far from its anchor
    mode_min_separation: float = 0.15
    #: the turn's search makes every marker move at least this far (no near-identity left)
    mode_move: float = 0.1
    #: a mode is nearly isometric: the markers' geodesics change by less than this on average
    mode_max_distortion: float = 0.04
    #: anchors of the search around the turn (its front/back flip), and the score under which its
    #: answer reverses the orientation (templates' mirrors score 0.21-0.35 there, half-mirrored
    #: mixtures 0.45-0.7; 7 SCAPE templates, scripts/probe_template_modes.py)
    mode_flip_anchors: int = 4
    mode_reversing: float = 0.4
    #: a mode's image of an answer is solved again with each marker's round-1 states within this
    #: of its image (about the modes' own imprecision, 0.02-0.03, plus a sample spacing or two)
    mode_basin: float = 0.1
    #: the template's left/right symmetry (orientation="symmetry") is the first mode scoring under
    #: this, with a distortion under ``symmetry_max_distortion``, that is an involution: s(s(x))
    #: within ``symmetry_max_involution`` of x on average; a mode that passes only once settled in its
    #: own basin must also be under ``symmetry_max_distortion`` (:func:`.modes._collect`: the
    #: asymmetric synthetic hand's spurious answers settle at 0.036-0.038, a cat's mirror at 0.021)
    symmetry_reversing: float = 0.3
    symmetry_max_distortion: float = 0.025
    symmetry_max_involution: float = 0.05

    @classmethod
    def from_matcher(cls, config) -> "HandednessSettings":
        """The handedness settings of a :class:`~pgse_torch.settings.MatcherSettings`."""
        return cls(mode=config.orientation, orientation_min=config.orientation_min,
                   orientation_margin=config.orientation_margin, starts=config.orientation_starts,
                   polish=config.polish, turn_search=config.turn_search, turn_margin=config.turn_margin,
                   turn_judge=config.turn_judge,
                   judge_vertices=config.judge_vertices, twin_judge=config.twin_judge,
                   polish_twin=config.polish_twin, turn_check=config.turn_check)
