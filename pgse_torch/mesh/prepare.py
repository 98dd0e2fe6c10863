"""Cleaning a mesh for geodesics, with maps back to the caller's vertex ids.

* ``PreparedMesh.index (n,) int64``: for each working vertex, the original
  vertex id it stands for (a split bow-tie vertex keeps its id on every copy);
* ``PreparedMesh.to_working (N,) int64``: for each original vertex, the working
  vertex that represents it (itself if kept, the vertex it was collapsed into
  by simplification, the nearest kept vertex if its component was dropped).

What is repaired and what is refused is listed in the README ("Input handling"); each repair is
logged as a warning and recorded in ``PreparedMesh.repairs``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from ..errors import MeshError
from .io import Mesh
from .simplify import simplify_mesh
from .topology import _bowtie_fans, face_areas, orient_faces, unique_edges, used_vertices, vertex_fans

logger = logging.getLogger(__name__)

__all__ = ["PreparedMesh", "prepare_mesh", "simplify_prepared"]


@dataclass
class PreparedMesh:
    """A cleaned (and optionally simplified) mesh ready for geodesics.

    Attributes:
        vertices: ``(n, 3) float64`` working vertices, in the input's units.
        faces: ``(f, 3) int64`` consistently oriented where the surface allows.
        index: ``(n,) int64`` original vertex id of each working vertex.
        to_working: ``(N,) int64`` working vertex standing for each original vertex.
        num_original: ``N``, the vertex count of the mesh as given.
        repairs: what cleaning changed, one line each.
        name: the source's name, for messages.
        oriented: faces are consistently oriented (False for a non-orientable surface).
    """

    vertices: np.ndarray
    faces: np.ndarray
    index: np.ndarray
    to_working: np.ndarray
    num_original: int
    name: str
    repairs: list = field(default_factory=list)
    oriented: bool = True

    @property
    def num_vertices(self) -> int:
        return int(len(self.vertices))


def _repair(report: list, name: str, msg: str):
    report.append(msg)
    logger.warning("%s: %s", name, msg)


def prepare_mesh(
    mesh: Mesh,
    target_vertices: int | None = None,
    *,
    min_vertices: int = 4,
    keep_components: str = "largest",
    min_component_fraction: float = 0.5,
) -> PreparedMesh:
    """Check and clean a mesh, then simplify it to ``target_vertices`` if it has more.

    Repairs (each logged as a warning): duplicate vertices merged, zero-area and
    duplicate faces dropped, unreferenced vertices dropped, bow-tie vertices
    split (every copy keeps the original id), all components but the largest
    (by area) dropped (their vertices are labelled through the nearest kept
    vertex; refused if the largest holds less than ``min_component_fraction`` of
    the area), face orientation made consistent (and outward on closed surfaces).

    Refused with :class:`MeshError`: no vertices or faces, non-finite
    coordinates, face indices out of range, all vertices on one point or line
    (nothing with positive area), edges shared by three or more faces, fewer
    than ``min_vertices`` usable vertices.
    """
    name = mesh.name
    n0 = len(mesh.vertices)
    report: list[str] = []
    v, used0, centre, scale = _normalized(mesh)
    rep, f = _merge_duplicates(v, mesh.faces, used0, report, name)
    f = _drop_bad_faces(v, f, report, name)
    _refuse_nonmanifold_edges(f, n0, name)
    f, index, vw = _split_bowties(v, f, n0, report, name)
    f = _largest_component(vw, f, report, name, keep_components, min_component_fraction)
    # compact
    used = used_vertices(f, len(vw))
    if len(used) < min_vertices:
        raise MeshError(name, f"only {len(used)} usable vertices, at least {min_vertices} needed")
    remap = -np.ones(len(vw), np.int64)
    remap[used] = np.arange(len(used))
    f = remap[f]
    vw = vw[used]
    index = index[used]
    nunref = n0 - len(used0)
    if nunref:
        _repair(report, name, f"ignored {nunref} unreferenced vertex/vertices")
    f, oriented, flipped = orient_faces(vw, f)
    if not oriented:
        _repair(report, name, "surface is not orientable; face orientation left as is")
    elif flipped:
        _repair(report, name, f"re-oriented {flipped} face(s) to a consistent (outward where closed) orientation")
    to_working = _original_to_working(v, index, len(vw), rep, n0)
    prepared = PreparedMesh(vertices=vw * scale + centre, faces=f, index=index, to_working=to_working,
                            num_original=n0, name=name, repairs=report, oriented=oriented)
    if target_vertices is not None and prepared.num_vertices > target_vertices:
        prepared = simplify_prepared(prepared, target_vertices)
    return prepared


def _normalized(mesh: Mesh):
    """The vertices in a frame centred on the used vertices' box, its diagonal 1 (extreme scales are
    safe), after the checks that refuse a mesh outright. Returns ``(v, used ids, centre, scale)``."""
    name, v0, f0 = mesh.name, mesh.vertices, mesh.faces
    n0 = len(v0)
    if n0 == 0:
        raise MeshError(name, "mesh has no vertices")
    if len(f0) == 0:
        raise MeshError(name, "mesh has no faces")
    if f0.min() < 0 or f0.max() >= n0:
        raise MeshError(name, f"face indices must lie in [0, {n0 - 1}], got [{f0.min()}, {f0.max()}]")
    used0 = used_vertices(f0, n0)
    bad = ~np.all(np.isfinite(v0[used0]), axis=1)
    if bad.any():
        raise MeshError(name, f"{int(bad.sum())} vertex/vertices with NaN or infinite coordinates (e.g. vertex {used0[bad][0]})")
    lo, hi = v0[used0].min(0), v0[used0].max(0)
    scale = float(np.linalg.norm(hi - lo))
    if not np.isfinite(scale) or scale <= 0:
        raise MeshError(name, "all vertices coincide")
    v = (v0 - 0.5 * (lo + hi)) / scale
    v[~np.all(np.isfinite(v), axis=1)] = 0.0  # unreferenced junk, dropped below
    return v, used0, 0.5 * (lo + hi), scale


def _merge_duplicates(v, f0, used0, report, name):
    """Vertices identical after rounding to 1e-9 of the diagonal become one: ``(representative
    original id per vertex, faces on the representatives)``."""
    q = np.round(v / 1e-9).astype(np.int64)
    # each vertex's representative is the first vertex with the same rounded coordinates
    # (``first[inverse]`` of np.unique(q, axis=0), without sorting rows as records): a stable
    # sort by the three columns puts the first of each group first
    order = np.lexsort((q[:, 2], q[:, 1], q[:, 0]))
    sq = q[order]
    starts = np.ones(len(q), bool)
    starts[1:] = np.any(sq[1:] != sq[:-1], axis=1)
    rep = np.empty(len(q), np.int64)
    rep[order] = order[starts][np.cumsum(starts) - 1]
    ndup = int(np.sum(rep[used0] != used0))
    if ndup:
        _repair(report, name, f"merged {ndup} duplicate vertex/vertices")
    return rep, rep[f0]


def _drop_bad_faces(v, f, report, name):
    """Faces without positive area, and repeated faces, are dropped."""
    area = face_areas(v, f)
    degenerate = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2]) | (area <= 1e-14)
    if degenerate.any():
        _repair(report, name, f"dropped {int(degenerate.sum())} degenerate (zero-area) face(s)")
        f = f[~degenerate]
    if len(f) == 0:
        raise MeshError(name, "no face has positive area (all vertices on a point or a line?)")
    _, uf = _unique_rows(np.sort(f, axis=1), return_index=True)
    if len(uf) < len(f):
        _repair(report, name, f"dropped {len(f) - len(uf)} duplicate face(s)")
        f = f[np.sort(uf)]
    return f


def _unique_rows(a: np.ndarray, return_index: bool = False):
    """``np.unique(a, axis=0, return_index=...)`` of non-negative integer rows of width 3, through
    one integer key per row where the keys fit in 63 bits (the same rows, order and first
    indices; unique rows are several times slower)."""
    n = int(a.max()) + 1 if a.size else 1
    if a.shape[1] != 3 or n > 2_000_000 or (a.size and a.min() < 0):
        return np.unique(a, axis=0, return_index=return_index)
    key = (a[:, 0].astype(np.int64) * n + a[:, 1]) * n + a[:, 2]
    uniq, first = np.unique(key, return_index=True)
    rows = np.stack([uniq // (n * n), uniq // n % n, uniq % n], 1)
    return (rows, first) if return_index else rows


def _refuse_nonmanifold_edges(f, n0, name) -> None:
    """An edge in three or more faces has no unique surface to repair towards."""
    edges, _, counts = unique_edges(f, n0)
    if np.any(counts > 2):
        e = edges[counts > 2][0]
        raise MeshError(
            name,
            f"{int(np.sum(counts > 2))} non-manifold edge(s) shared by three or more faces "
            f"(e.g. vertices {e[0]}-{e[1]}); repair the mesh (e.g. remove the extra sheets) first",
        )


def _split_bowties(v, f, n0, report, name):
    """One copy of each bow-tie vertex per fan, every copy keeping the original id.

    Returns ``(faces, index: original id of each working vertex, working vertices)``.
    """
    labels, bowties = _bowtie_fans(f, n0)
    index = np.arange(n0)
    if not len(bowties):
        return f, index, v
    pairs, inv = vertex_fans(f.reshape(-1), labels, return_inverse=True)
    # first fan of each vertex keeps the vertex; others get new ids
    is_first = np.ones(len(pairs), bool)
    is_first[1:] = pairs[1:, 0] != pairs[:-1, 0]
    new_id = np.where(is_first, pairs[:, 0], 0)
    extra = np.nonzero(~is_first)[0]
    new_id[extra] = n0 + np.arange(len(extra))
    f = new_id[inv].reshape(-1, 3)
    index = np.concatenate([index, pairs[extra, 0]])
    vw = np.concatenate([v, v[pairs[extra, 0]]])
    _repair(report, name, f"split {len(bowties)} non-manifold (bow-tie) vertex/vertices into one copy per fan, e.g. {bowties[0]}")
    return f, index, vw


def _largest_component(vw, f, report, name, keep_components: str, min_component_fraction: float):
    """The faces of the largest component by area (refused if it holds too little of the area)."""
    nw = len(vw)
    edges, _, _ = unique_edges(f, nw)
    graph = sparse.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(nw, nw))
    _, comp = csgraph.connected_components(graph, directed=False)
    fcomp = comp[f[:, 0]]
    ucomp = np.unique(fcomp)
    if len(ucomp) <= 1:
        return f
    carea = np.bincount(fcomp, weights=face_areas(vw, f), minlength=comp.max() + 1)
    best = int(np.argmax(carea))
    frac = 1.0 - carea[best] / carea.sum()
    if keep_components != "largest":
        raise MeshError(name, f"mesh has {len(ucomp)} connected components")
    if frac > 1.0 - min_component_fraction:
        raise MeshError(name, f"mesh is in {len(ucomp)} pieces and the largest has only {100 * (1 - frac):.0f}% "
                              f"of the area (at least {100 * min_component_fraction:.0f}% needed)")
    _repair(report, name, f"kept the largest of {len(ucomp)} connected components, dropped {100 * frac:.1f}% of the area")
    return f[fcomp == best]


def _original_to_working(v_norm, index, nw, rep, n0):
    """For each original vertex: a working vertex with its id, else its duplicate's, else the nearest one."""
    to_working = -np.ones(n0, np.int64)
    # reversed so that the first copy of a split vertex wins
    to_working[index[::-1]] = np.arange(nw)[::-1]
    via_rep = to_working[rep]
    missing = to_working < 0
    to_working[missing] = via_rep[missing]
    missing = np.nonzero(to_working < 0)[0]
    if len(missing):
        from scipy.spatial import cKDTree

        tree = cKDTree(v_norm[index])
        _, nn = tree.query(v_norm[missing])
        to_working[missing] = nn
    return to_working


def simplify_prepared(prepared: PreparedMesh, target_vertices: int) -> PreparedMesh:
    """Simplify a :class:`PreparedMesh`, composing the vertex maps."""
    v, f, kept, collapse = simplify_mesh(prepared.vertices, prepared.faces, target_vertices, name=prepared.name)
    index = prepared.index[kept]
    to_working = collapse[prepared.to_working]
    out = PreparedMesh(vertices=v, faces=f, index=index, to_working=to_working, num_original=prepared.num_original,
                       name=prepared.name, repairs=list(prepared.repairs), oriented=prepared.oriented)
    return out
