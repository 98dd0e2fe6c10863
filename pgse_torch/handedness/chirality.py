"""The orientation at the extremities: the check a turned answer cannot pass.

The orientation score (:mod:`.score`) counts marker triples over the whole body. It tells a
mirrored answer (the left/right mirror reverses the orientation everywhere) from a right one, but
not the turn of a body (front/back and left/right swapped), which is a rotation and keeps the
orientation on the torso. A turn cannot keep it everywhere, though: hands and feet have a front
that the geodesics fix (toes forward, the toes being farther from the ankle than the heel), so a
turned answer maps the right foot onto the left one toes onto toes, a reflection, and must fold
the orientation over somewhere on the limbs. At the extremities, a right answer keeps the sense of
rotation and a turned one reverses it.

:func:`local_orientation` measures that sense at every data vertex: the least-squares Jacobian
``J (2, 2)`` of the map between the tangent planes, over the vertices within ``radius``, and its
conformal orientation ``det J / (|J|_F^2 / 2)`` in [-1, 1] (1: a rotation, -1: a reflection, near 0:
no coherent local map). :func:`extremities` marks the template's working vertices whose mean
geodesic distance to the others is in the top ``1 - EXTREMITY`` of its range (on a human: hands and
feet); :func:`chirality_score` is the mean local orientation over the data vertices whose images lie
there (NaN where none is measurable).

The reading is noisy (a right answer reads from about -0.2 to 0.8 on humans), so it decides
relatively too: between candidates whose residuals tie (within :data:`CHIRALITY_TIE`), the isometry
cannot tell the truth from the turn, and one out-read by another by more than
:data:`CHIRALITY_GAP` (:func:`is_outread`) is taken for turned; an answer that a refined
candidate out-reads is flagged (:func:`chirality_flagged`, ``info["chirality_best"]``).

On the shapes of TOSCA other than humans (cats, dogs, horses, centaurs, wolves) the score stays
near 0 on right answers (their extremities' local maps are not coherent), so the flag's line is
below 0. The constants (:data:`EXTREMITY`, :data:`CHIRALITY_RADIUS` and :data:`CHIRALITY_FLAG`)
were chosen on 108 answers of the protocol: every wrong default answer of E2 SCAPE and E4-E7 (21),
71 right ones of those experiments and 16 right ones of E2 TOSCA (BENCHMARKS.md, "The
extremities' orientation"; the other rows and E1, E3, E8 are held out); :data:`CHIRALITY_GAP`
and :data:`CHIRALITY_TIE` on every answer of E2 and E4-E7 of the run at 70646c1 that used them.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["EXTREMITY", "CHIRALITY_RADIUS", "CHIRALITY_NEIGHBOURS", "CHIRALITY_FLAG", "CHIRALITY_GAP", "CHIRALITY_TIE",
           "extremities", "local_orientation", "chirality_score", "map_chirality", "is_turned", "is_outread",
           "best_chirality", "chirality_flagged"]

#: template vertices whose normalized mean geodesic distance is at least this are extremities
EXTREMITY = 0.7
#: the local Jacobian's neighbourhood, in units of the data's geodesic diameter
CHIRALITY_RADIUS = 0.08
#: at most this many neighbours (the nearest within the radius) per vertex
CHIRALITY_NEIGHBOURS = 128
#: an answer whose extremities' mean local orientation is under this is flagged as possibly turned
#: (the lowest right answer of the 108 it was chosen on scored -0.18, the mirrored ones -0.62 to 0.07)
CHIRALITY_FLAG = -0.2
#: a candidate that another one out-reads at the extremities by more than this is taken for turned
#: where their residuals tie (:data:`CHIRALITY_TIE`), and an answer some refined candidate out-reads by
#: more than this is flagged. Chosen on the rows of E2, E4-E7 at 70646c1 (the run of the line above):
#: the 4 mirrored answers left there were out-read by 0.215-0.556, the 486 right ones by at most
#: 0.157 (E5 mesh062 -> mesh026) where their rivals' residuals tie and by 0.328 once (E2 TOSCA
#: cat4 -> cat1, the rival's residual 62% larger); E1, E3 and E8 held out.
CHIRALITY_GAP = 0.2
#: residuals (what the isometry decision's pick minimizes) within this ratio tie: there the
#: extremities' orientation decides (the mirrored answers' rivals were within 2.2-2.6%, cat4 -> cat1's 62%)
CHIRALITY_TIE = 0.1


def extremities(geodesics: np.ndarray, line: float = EXTREMITY) -> np.ndarray:
    """``(N_X,) bool``: the template vertices whose mean geodesic distance to all others is at least
    ``line`` of the way from its smallest to its largest value."""
    ecc = np.asarray(geodesics, np.float64).mean(axis=1)
    span = ecc.max() - ecc.min()
    if not span > 0:
        return np.zeros(len(ecc), bool)
    return (ecc - ecc.min()) / span >= line


def _frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangent vectors per normal (a right-handed frame ``(u, v, n)``)."""
    a = np.where(np.abs(normals[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    u = np.cross(normals, a)
    u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-300)
    return u, np.cross(normals, u)


def local_orientation(points: np.ndarray, normals: np.ndarray, model_points: np.ndarray, model_normals: np.ndarray,
                      labels: np.ndarray, radius: float, at: np.ndarray | None = None,
                      neighbours: int = CHIRALITY_NEIGHBOURS) -> np.ndarray:
    """The conformal orientation of the map ``labels`` (a model vertex per data vertex) at data vertices.

    Args:
        points, normals: ``(N_Z, 3)`` the data vertices and their unit normals (outward).
        model_points, model_normals: ``(N_X, 3)`` the model's.
        labels: ``(N_Z,) int`` the model vertex of each data vertex.
        radius: neighbourhood of the least-squares Jacobian (data coordinates).
        at: the data vertices to measure (default all).
        neighbours: the nearest this many within ``radius`` are used.

    Returns:
        ``(len(at),) float64`` in [-1, 1]: 1 where the map is locally a rotation, -1 a reflection;
        NaN where fewer than 6 neighbours lie within ``radius`` or the images collapse to a point.
    """
    P = np.asarray(points, np.float64)
    at = np.arange(len(P)) if at is None else np.asarray(at, np.int64)
    out = np.full(len(at), np.nan)
    if len(at) == 0 or len(P) < 2:
        return out
    labels = np.asarray(labels, np.int64)
    X = np.asarray(model_points, np.float64)
    dist, nb = cKDTree(P).query(P[at], k=min(neighbours + 1, len(P)), distance_upper_bound=radius)
    ok = np.isfinite(dist) & (nb != at[:, None])
    nb = np.where(ok, nb, 0)
    u, v = _frames(np.asarray(normals, np.float64)[at])
    U, V = _frames(np.asarray(model_normals, np.float64)[labels[at]])
    d = (P[nb] - P[at, None]) * ok[..., None]
    D = (X[labels[nb]] - X[labels[at], None]) * ok[..., None]
    a = np.stack([np.einsum("knj,kj->kn", d, u), np.einsum("knj,kj->kn", d, v)], -1)  # (n, k, 2) data tangent
    b = np.stack([np.einsum("knj,kj->kn", D, U), np.einsum("knj,kj->kn", D, V)], -1)  # image tangent
    ata = np.einsum("kni,knj->kij", a, a)
    atb = np.einsum("kni,knj->kij", a, b)
    det_a = ata[:, 0, 0] * ata[:, 1, 1] - ata[:, 0, 1] * ata[:, 1, 0]
    usable = (ok.sum(1) >= 6) & (det_a > 1e-12 * np.maximum(np.einsum("kii->k", ata), 1e-300) ** 2)
    if not usable.any():
        return out
    J = np.linalg.solve(ata[usable], atb[usable])  # a @ J ~ b
    frob = (J ** 2).sum(axis=(1, 2))
    c = np.full(len(J), np.nan)
    pos = frob > 0
    c[pos] = np.linalg.det(J[pos]) / (frob[pos] / 2)
    out[np.where(usable)[0]] = c
    return out


def chirality_score(prep, template, ends: np.ndarray, labels: np.ndarray, unit: float) -> float:
    """Mean local orientation of the map ``labels (N_Z,)`` (template working vertex per data working
    vertex of ``prep``, a :class:`~pgse_torch.markers.DataPrep`) over the data vertices whose image
    is one of the template's extremities ``ends`` (:func:`extremities`); ``unit``: the data's geodesic
    diameter (the radius is :data:`CHIRALITY_RADIUS` of it). NaN where none is measurable."""
    labels = np.asarray(labels, np.int64)
    at = np.where(ends[labels])[0]
    if len(at) == 0:
        return float("nan")
    c = local_orientation(prep.prepared.vertices, prep.normals(), template.vertices, template.normals(), labels,
                          CHIRALITY_RADIUS * unit, at=at)
    return float(np.nanmean(c)) if np.isfinite(c).any() else float("nan")


def map_chirality(prep, template, labels) -> float:
    """:func:`chirality_score` of the dense map ``labels`` (a template working vertex per data working
    vertex of ``prep``) onto ``template`` (a :class:`~pgse_torch.template.Template`, its
    :meth:`~pgse_torch.template.Template.extremities`), the radius in the data's own geodesic
    diameter (whatever unit ``prep``'s geodesics are in)."""
    own = prep.own if getattr(prep, "own", None) is not None else prep
    return chirality_score(own, template, template.extremities(), np.asarray(labels), own.unit)


def is_turned(chirality: float) -> bool:
    """Whether a map whose extremities' orientation is ``chirality`` is taken for turned (under
    :data:`CHIRALITY_FLAG`; NaN, not measurable, is not)."""
    return bool(chirality < CHIRALITY_FLAG)


def is_outread(chirality: float, rival: float) -> bool:
    """Whether a rival map reading ``rival`` at the extremities out-reads one reading ``chirality``
    (by more than :data:`CHIRALITY_GAP`; NaN on either side does not)."""
    return bool(rival - chirality > CHIRALITY_GAP)


def best_chirality(info: dict) -> float:
    """The highest extremities' orientation of an answer (``info["chirality"]``) and of the candidates
    the isometry decision refined (``info["handedness_chirality"]``), NaN where none is measured."""
    values = [x for x in [*info.get("handedness_chirality", ()), info.get("chirality", float("nan"))]
              if x is not None and np.isfinite(x)]
    return max(values) if values else float("nan")


def chirality_flagged(info: dict) -> bool:
    """Whether an answer's info says it may be turned: its extremities' orientation
    (``info["chirality"]``) under :data:`CHIRALITY_FLAG`, or a refined candidate out-reads it
    (``info["chirality_best"]``, :func:`is_outread`)."""
    c = info.get("chirality", float("nan"))
    return is_turned(c) or is_outread(c, info.get("chirality_best", float("nan")))
