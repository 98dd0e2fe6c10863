"""Correspondence error metrics of ``../shared/benchmarks/PROTOCOL.md``.

* Geodesic error (Kim et al. 2011): ``d_geo(p, t) / sqrt(area of target)`` for a
  source point with true image ``t`` and predicted image ``p`` on the target.
  At feature points it is taken "flip allowed": the better mean of the map and
  of the map composed with the left/right swap.
* Cumulative curve: fraction of points with error under each threshold (0-0.25).
* Voronoi error T_e (the paper's eq. 3): geodesic Voronoi regions of the
  markers on the data mesh and of their images on the model mesh, areas as
  fractions of each mesh's area; markers collapsed onto one model vertex: the
  region goes to the first of them, the others get area 0 (error 1 each).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geodesics import GeodesicSolver
from .mesh import face_areas, vertex_areas

__all__ = [
    "geodesic_errors",
    "feature_point_errors",
    "cumulative_curve",
    "summarize",
    "read_sym_info",
    "symmetry_permutation",
    "voronoi_error",
    "FeatureErrors",
    "THRESHOLDS",
]

THRESHOLDS = np.linspace(0.0, 0.25, 51)


def geodesic_errors(solver: GeodesicSolver, pred: np.ndarray, truth: np.ndarray, area: float | None = None,
                    fields: dict | None = None) -> np.ndarray:
    """``(P,) float64``: geodesic distance on the target between ``pred`` and ``truth`` vertex ids, / sqrt(area).

    Args:
        solver: geodesics on the (full-resolution) target.
        pred, truth: ``(P,) int64`` target vertex ids.
        area: target surface area (computed from the solver's mesh if None).
        fields: optional cache ``{vertex: (N,) distances}``, filled as sources are computed.
    """
    pred = np.asarray(pred, np.int64).reshape(-1)
    truth = np.asarray(truth, np.int64).reshape(-1)
    if pred.shape != truth.shape:
        raise ValueError(f"pred and truth must have the same shape, got {pred.shape} and {truth.shape}")
    if area is None:
        area = float(face_areas(solver.vertices, solver.faces).sum())
    out = np.empty(len(pred))
    uniq, inv = np.unique(truth, return_inverse=True)
    fields = {} if fields is None else fields
    for i, t in enumerate(uniq):
        sel = inv == i
        if int(t) not in fields:
            fields[int(t)] = solver.distances(t)
        out[sel] = fields[int(t)][pred[sel]]
    return out / np.sqrt(area)


def read_sym_info(path) -> tuple[list[tuple[int, int]], list[int]]:
    """Parse a ``.sym.info`` file: symmetric pairs, a blank line, then self-symmetric indices."""
    pairs, selfs = [], []
    section = 0
    for line in open(path).read().splitlines():
        s = line.split()
        if not s:
            if pairs:
                section = 1
            continue
        if section == 0 and len(s) >= 2:
            pairs.append((int(s[0]), int(s[1])))
        else:
            selfs.append(int(s[0]))
    return pairs, selfs


def symmetry_permutation(num_points: int, pairs) -> np.ndarray:
    """``(P,) int64``: the left/right swap of feature indices (identity on self-symmetric ones)."""
    perm = np.arange(num_points)
    for a, b in pairs:
        perm[a], perm[b] = b, a
    return perm


@dataclass
class FeatureErrors:
    """Feature-point errors of one map.

    Attributes:
        errors: ``(P,)`` the kept errors (flip allowed: the better of the two).
        direct: ``(P,)`` errors of the map as it is.
        swapped: ``(P,)`` errors of the map composed with the left/right swap.
        flipped: True if the swapped version was kept.
    """

    errors: np.ndarray
    direct: np.ndarray
    swapped: np.ndarray
    flipped: bool


def feature_point_errors(solver: GeodesicSolver, pred: np.ndarray, truth: np.ndarray, sym: np.ndarray,
                         area: float | None = None, fields: dict | None = None) -> FeatureErrors:
    """Errors at feature points, flip allowed.

    Args:
        pred: ``(P,)`` predicted target vertex of each source feature point.
        truth: ``(P,)`` true target vertex of each feature point.
        sym: ``(P,)`` left/right swap permutation (:func:`symmetry_permutation`).
        fields: optional cache of the truth's distance fields (see :func:`geodesic_errors`), to
            evaluate several maps of one pair.
    """
    pred = np.asarray(pred, np.int64)
    truth = np.asarray(truth, np.int64)
    cache: dict = {} if fields is None else fields
    direct = geodesic_errors(solver, pred, truth, area, cache)
    swapped = geodesic_errors(solver, pred, truth[np.asarray(sym)], area, cache)
    flipped = bool(swapped.mean() < direct.mean())
    return FeatureErrors(errors=swapped if flipped else direct, direct=direct, swapped=swapped, flipped=flipped)


def cumulative_curve(errors: np.ndarray, thresholds: np.ndarray = THRESHOLDS) -> np.ndarray:
    """``(T,)`` fraction of errors ``<=`` each threshold."""
    e = np.sort(np.asarray(errors, float).reshape(-1))
    return np.searchsorted(e, thresholds, side="right") / max(len(e), 1)


def summarize(errors: np.ndarray) -> dict:
    """Mean and the fractions under 0.05, 0.10 and 0.25 (the protocol's summary)."""
    e = np.asarray(errors, float)
    return {"mean": float(e.mean()), "lt_0.05": float(np.mean(e < 0.05)), "lt_0.10": float(np.mean(e < 0.10)),
            "lt_0.25": float(np.mean(e < 0.25)), "n": int(e.size)}


def _voronoi_areas(solver: GeodesicSolver, sites: np.ndarray, varea: np.ndarray) -> np.ndarray:
    fields = solver.from_sources(sites)
    owner = np.argmin(fields, axis=0)
    return np.bincount(owner, weights=varea, minlength=len(sites)) / varea.sum()


def voronoi_error(data_solver: GeodesicSolver, data_markers: np.ndarray, model_solver: GeodesicSolver,
                  model_markers: np.ndarray) -> dict:
    """The paper's T_e (eq. 3) for one map of markers.

    Args:
        data_solver, model_solver: geodesics on the meshes the regions are measured on.
        data_markers: ``(K,)`` marker vertex ids on the data mesh.
        model_markers: ``(K,)`` their images on the model mesh.

    Returns:
        ``{"T_e": float, "per_marker": (K,) errors, "collapsed": number of markers that
        share a model vertex with an earlier marker}``.
    """
    data_markers = np.asarray(data_markers, np.int64)
    model_markers = np.asarray(model_markers, np.int64)
    vs = _voronoi_areas(data_solver, data_markers, vertex_areas(data_solver.vertices, data_solver.faces))
    uniq, first = np.unique(model_markers, return_index=True)
    vm_u = _voronoi_areas(model_solver, uniq, vertex_areas(model_solver.vertices, model_solver.faces))
    vm = np.zeros(len(model_markers))
    vm[first] = vm_u
    per = np.abs(vs - vm) / np.maximum(vs, 1e-300)
    return {"T_e": float(per.mean()), "per_marker": per, "collapsed": int(len(model_markers) - len(uniq))}
