"""Loading, checking, cleaning and simplifying triangle meshes.

Everything here works on numpy arrays: ``vertices (N, 3) float64`` and
``faces (F, 3) int64``. Results are always reported on the caller's original
vertex ids, so every step that changes the vertex set keeps a map back:

* ``PreparedMesh.index (n,) int64``: for each working vertex, the original
  vertex id it stands for (a split bow-tie vertex keeps its id on every copy);
* ``PreparedMesh.to_working (N,) int64``: for each original vertex, the working
  vertex that represents it (itself if kept, the vertex it was collapsed into
  by simplification, the nearest kept vertex if its component was dropped).

What is repaired and what is refused is listed in the README ("Input
handling"); each repair is logged as a warning and recorded in
``PreparedMesh.repairs``.
"""

from __future__ import annotations

import hashlib
import logging
import os
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from .errors import MeshError

logger = logging.getLogger(__name__)

__all__ = [
    "Mesh",
    "PreparedMesh",
    "load_mesh",
    "prepare_mesh",
    "simplify_mesh",
    "check_manifold",
    "nearly_closed",
    "mesh_topology",
]


@dataclass
class Mesh:
    """A triangle mesh as loaded: ``vertices (N, 3) float64``, ``faces (F, 3) int64``.

    ``name`` is the file it came from (or any label) and is used in error messages.
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = "<mesh>"

    def __post_init__(self):
        self.vertices = np.asarray(self.vertices, dtype=np.float64)
        self.faces = np.asarray(self.faces)
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3:
            raise MeshError(self.name, f"vertices must be (N, 3), got {tuple(self.vertices.shape)}")
        if self.faces.size == 0:
            self.faces = self.faces.reshape(0, 3)
        if self.faces.ndim != 2 or self.faces.shape[1] != 3:
            raise MeshError(self.name, f"faces must be (F, 3) triangles, got {tuple(self.faces.shape)}")
        if not np.issubdtype(self.faces.dtype, np.integer):
            if self.faces.size and not np.all(np.isfinite(self.faces)):
                raise MeshError(self.name, "face indices are not finite")
            if self.faces.size and np.any(self.faces != np.round(self.faces)):
                raise MeshError(self.name, "face indices are not integers")
        self.faces = self.faces.astype(np.int64)

    @classmethod
    def from_trimesh(cls, tm, name: str | None = None) -> "Mesh":
        return cls(np.asarray(tm.vertices), np.asarray(tm.faces), name or "<trimesh>")

    def content_hash(self) -> str:
        """SHA-1 of the vertex and face arrays (a cache key independent of the file name)."""
        h = hashlib.sha1()
        h.update(np.ascontiguousarray(self.vertices, dtype=np.float64).tobytes())
        h.update(np.ascontiguousarray(self.faces, dtype=np.int64).tobytes())
        return h.hexdigest()

    @property
    def num_vertices(self) -> int:
        return int(self.vertices.shape[0])

    def __repr__(self) -> str:
        return f"Mesh(name={self.name!r}, vertices={self.vertices.shape[0]}, faces={self.faces.shape[0]})"


def load_mesh(path, name: str | None = None) -> Mesh:
    """Read a triangle mesh with trimesh (OFF, PLY, OBJ, STL, GLB, ...) without processing.

    trimesh's default ``process=True`` merges vertices and would renumber them;
    labels are vertex ids, so the file's vertex order is kept here and cleaning
    happens in :func:`prepare_mesh` with a map back.

    Raises:
        MeshError: the file is missing, empty, not a mesh, or has no triangles.
    """
    import trimesh

    path = os.fspath(path)
    name = name or path
    if not os.path.exists(path):
        raise MeshError(name, "file does not exist")
    if os.path.getsize(path) == 0:
        raise MeshError(name, "file is empty")
    try:
        loaded = trimesh.load(path, process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types on broken files
        raise MeshError(name, f"could not be read as a mesh ({type(exc).__name__}: {exc})") from None
    if isinstance(loaded, trimesh.Scene) or not hasattr(loaded, "faces"):
        raise MeshError(name, "file holds no triangle mesh")
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    faces = np.asarray(loaded.faces)
    if vertices.shape[0] == 0:
        raise MeshError(name, "mesh has no vertices")
    if faces.size == 0:
        raise MeshError(name, "mesh has no faces (a point cloud is not supported)")
    return Mesh(vertices, faces, name)


# --------------------------------------------------------------------------- topology


def _edges(faces: np.ndarray, n: int):
    """Unique undirected edges of ``faces``.

    Returns ``edges (E, 2) int64`` sorted per row, ``face_edge (F, 3)`` the edge of
    each face side (side j joins corners j and j+1), ``counts (E,)`` faces per edge.
    """
    sides = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    lo = sides.min(1)
    hi = sides.max(1)
    key = lo * n + hi
    uniq, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    edges = np.stack([uniq // n, uniq % n], axis=1)
    return edges, inv.reshape(-1, 3), counts


@dataclass
class Topology:
    """Counts describing a mesh's topology (see :func:`mesh_topology`)."""

    num_vertices: int
    num_faces: int
    num_edges: int
    boundary_edges: int
    nonmanifold_edges: np.ndarray  # (k, 2) int64
    bowtie_vertices: np.ndarray  # (k,) int64
    components: int
    euler: int

    @property
    def is_manifold(self) -> bool:
        return len(self.nonmanifold_edges) == 0 and len(self.bowtie_vertices) == 0


def _corner_components(faces: np.ndarray, n: int):
    """Group the face corners around each vertex into fans.

    Two corners of the same vertex are joined when their faces share a manifold
    edge that contains the vertex. Returns ``labels (3F,)`` the fan id of each
    corner (corner c = 3 f + j).
    """
    nf = len(faces)
    edges, face_edge, counts = _edges(faces, n)
    flat_edge = face_edge.reshape(-1)  # side index s = 3 f + j -> edge id
    order = np.argsort(flat_edge, kind="stable")
    sorted_e = flat_edge[order]
    # manifold interior edges: exactly two sides
    starts = np.searchsorted(sorted_e, np.arange(len(edges)))
    two = np.nonzero(counts == 2)[0]
    s1 = order[starts[two]]
    s2 = order[starts[two] + 1]
    f1, j1 = s1 // 3, s1 % 3
    f2, j2 = s2 // 3, s2 % 3
    rows, cols = [], []
    for a_end in (0, 1):
        # vertex at this end of side s1
        va = faces[f1, (j1 + a_end) % 3]
        # find the corner of f2 holding the same vertex
        c2 = np.where(faces[f2, j2] == va, 3 * f2 + j2, 3 * f2 + (j2 + 1) % 3)
        c1 = 3 * f1 + (j1 + a_end) % 3
        rows.append(c1)
        cols.append(c2)
    rows = np.concatenate(rows) if rows else np.zeros(0, np.int64)
    cols = np.concatenate(cols) if cols else np.zeros(0, np.int64)
    graph = sparse.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(3 * nf, 3 * nf))
    _, labels = csgraph.connected_components(graph, directed=False)
    return labels


def _bowtie_fans(faces: np.ndarray, n: int):
    """Per corner, a fan id; plus the vertices whose corners form more than one fan."""
    labels = _corner_components(faces, n)
    corner_vertex = faces.reshape(-1)
    pairs = np.unique(np.stack([corner_vertex, labels], 1), axis=0)
    fans_per_vertex = np.bincount(pairs[:, 0], minlength=n)
    return labels, np.nonzero(fans_per_vertex > 1)[0]


def mesh_topology(vertices: np.ndarray, faces: np.ndarray) -> Topology:
    """Edges, boundary, non-manifold edges and vertices, components, Euler characteristic."""
    n = len(vertices)
    edges, face_edge, counts = _edges(faces, n)
    nonmanifold = edges[counts > 2]
    if len(nonmanifold) == 0:
        _, bowties = _bowtie_fans(faces, n)
    else:
        bowties = np.zeros(0, np.int64)
    used = np.unique(faces)
    graph = sparse.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    ncomp, labels = csgraph.connected_components(graph, directed=False)
    ncomp = len(np.unique(labels[used]))
    return Topology(
        num_vertices=len(used),
        num_faces=len(faces),
        num_edges=len(edges),
        boundary_edges=int(np.sum(counts == 1)),
        nonmanifold_edges=nonmanifold,
        bowtie_vertices=bowties,
        components=ncomp,
        euler=int(len(used) - len(edges) + len(faces)),
    )


def check_manifold(vertices: np.ndarray, faces: np.ndarray, name: str = "<mesh>") -> None:
    """Raise :class:`MeshError` unless the mesh is safe for native geodesic code.

    Safe means: finite coordinates, face indices in range, no repeated index in
    a face, no zero-area face, every edge in at most two faces, no bow-tie
    vertex. pygeodesic aborts the whole process on some of these.
    """
    n = len(vertices)
    if n == 0 or len(faces) == 0:
        raise MeshError(name, "mesh is empty")
    if not np.all(np.isfinite(vertices)):
        raise MeshError(name, "vertex coordinates are not all finite")
    if faces.min() < 0 or faces.max() >= n:
        raise MeshError(name, f"face indices must lie in [0, {n - 1}], got [{faces.min()}, {faces.max()}]")
    if np.any((faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])):
        raise MeshError(name, "a face repeats a vertex")
    area = face_areas(vertices, faces)
    scale = max(np.ptp(vertices, axis=0).max(), 1e-300)
    if np.any(area <= 1e-14 * scale * scale):
        raise MeshError(name, f"{int(np.sum(area <= 1e-14 * scale * scale))} zero-area face(s)")
    topo = mesh_topology(vertices, faces)
    if len(topo.nonmanifold_edges):
        e = topo.nonmanifold_edges[0]
        raise MeshError(name, f"{len(topo.nonmanifold_edges)} non-manifold edge(s), e.g. ({e[0]}, {e[1]}) is shared by more than two faces")
    if len(topo.bowtie_vertices):
        raise MeshError(name, f"{len(topo.bowtie_vertices)} non-manifold (bow-tie) vertex/vertices, e.g. {topo.bowtie_vertices[0]}")


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(F,) float64`` triangle areas."""
    a = vertices[faces[:, 1]] - vertices[faces[:, 0]]
    b = vertices[faces[:, 2]] - vertices[faces[:, 0]]
    return 0.5 * np.linalg.norm(np.cross(a, b), axis=1)


def vertex_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(N,) float64``: one third of the area of the adjacent triangles."""
    fa = face_areas(vertices, faces) / 3.0
    out = np.zeros(len(vertices))
    for j in range(3):
        np.add.at(out, faces[:, j], fa)
    return out


# --------------------------------------------------------------------------- cleaning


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
    v0 = mesh.vertices
    f0 = mesh.faces
    n0 = len(v0)
    report: list[str] = []
    if n0 == 0:
        raise MeshError(name, "mesh has no vertices")
    if len(f0) == 0:
        raise MeshError(name, "mesh has no faces")
    if f0.min() < 0 or f0.max() >= n0:
        raise MeshError(name, f"face indices must lie in [0, {n0 - 1}], got [{f0.min()}, {f0.max()}]")
    used0 = np.unique(f0)
    bad = ~np.all(np.isfinite(v0[used0]), axis=1)
    if bad.any():
        raise MeshError(name, f"{int(bad.sum())} vertex/vertices with NaN or infinite coordinates (e.g. vertex {used0[bad][0]})")
    # work in a normalized frame: centre and bbox diagonal 1 (extreme scales are safe)
    lo, hi = v0[used0].min(0), v0[used0].max(0)
    scale = float(np.linalg.norm(hi - lo))
    if not np.isfinite(scale) or scale <= 0:
        raise MeshError(name, "all vertices coincide")
    v = (v0 - 0.5 * (lo + hi)) / scale
    v[~np.all(np.isfinite(v), axis=1)] = 0.0  # unreferenced junk, dropped below

    # 1. merge duplicate vertices (identical after rounding to 1e-9 of the diagonal)
    q = np.round(v / 1e-9).astype(np.int64)
    _, first, merge = np.unique(q, axis=0, return_index=True, return_inverse=True)
    merge = merge.reshape(-1)
    rep = first[merge]  # representative original id per vertex
    ndup = int(np.sum(rep[used0] != used0))
    if ndup:
        _repair(report, name, f"merged {ndup} duplicate vertex/vertices")
    f = rep[f0]

    # 2. drop degenerate and duplicate faces
    area = face_areas(v, f)
    degenerate = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2]) | (area <= 1e-14)
    if degenerate.any():
        _repair(report, name, f"dropped {int(degenerate.sum())} degenerate (zero-area) face(s)")
        f = f[~degenerate]
    if len(f) == 0:
        raise MeshError(name, "no face has positive area (all vertices on a point or a line?)")
    _, uf = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    if len(uf) < len(f):
        _repair(report, name, f"dropped {len(f) - len(uf)} duplicate face(s)")
        f = f[np.sort(uf)]

    # 3. non-manifold edges are refused: there is no unique surface to repair towards
    edges, _, counts = _edges(f, n0)
    if np.any(counts > 2):
        e = edges[counts > 2][0]
        raise MeshError(
            name,
            f"{int(np.sum(counts > 2))} non-manifold edge(s) shared by three or more faces "
            f"(e.g. vertices {e[0]}-{e[1]}); repair the mesh (e.g. remove the extra sheets) first",
        )

    # 4. split bow-tie vertices: one copy per fan, all copies keep the original id
    labels, bowties = _bowtie_fans(f, n0)
    index = np.arange(n0)  # working vertex -> original id (before compaction)
    vw = v
    if len(bowties):
        corner_vertex = f.reshape(-1)
        pairs, inv = np.unique(np.stack([corner_vertex, labels], 1), axis=0, return_inverse=True)
        inv = inv.reshape(-1)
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

    # 5. keep the largest component (by area)
    nw = len(vw)
    edges, _, _ = _edges(f, nw)
    graph = sparse.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(nw, nw))
    _, comp = csgraph.connected_components(graph, directed=False)
    fcomp = comp[f[:, 0]]
    ucomp = np.unique(fcomp)
    if len(ucomp) > 1:
        carea = np.bincount(fcomp, weights=face_areas(vw, f), minlength=comp.max() + 1)
        best = int(np.argmax(carea))
        frac = 1.0 - carea[best] / carea.sum()
        if keep_components != "largest":
            raise MeshError(name, f"mesh has {len(ucomp)} connected components")
        if frac > 1.0 - min_component_fraction:
            raise MeshError(name, f"mesh is in {len(ucomp)} pieces and the largest has only {100 * (1 - frac):.0f}% "
                                  f"of the area (at least {100 * min_component_fraction:.0f}% needed)")
        _repair(report, name, f"kept the largest of {len(ucomp)} connected components, dropped {100 * frac:.1f}% of the area")
        f = f[fcomp == best]

    # 6. compact
    used = np.unique(f)
    if len(used) < min_vertices:
        raise MeshError(name, f"only {len(used)} usable vertices, at least {min_vertices} needed")
    remap = -np.ones(nw, np.int64)
    remap[used] = np.arange(len(used))
    f = remap[f]
    vw = vw[used]
    index = index[used]
    nunref = n0 - len(used0)
    if nunref:
        _repair(report, name, f"ignored {nunref} unreferenced vertex/vertices")

    # 7. orientation
    f, oriented, flipped = orient_faces(vw, f)
    if not oriented:
        _repair(report, name, "surface is not orientable; face orientation left as is")
    elif flipped:
        _repair(report, name, f"re-oriented {flipped} face(s) to a consistent (outward where closed) orientation")

    # map from original vertices to working vertices
    to_working = _original_to_working(v, index, len(vw), rep, n0)
    prepared = PreparedMesh(vertices=vw * scale + 0.5 * (lo + hi), faces=f, index=index, to_working=to_working,
                            num_original=n0, name=name, repairs=report, oriented=oriented)
    if target_vertices is not None and prepared.num_vertices > target_vertices:
        prepared = simplify_prepared(prepared, target_vertices)
    return prepared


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


#: A surface counts as nearly closed when its boundary is short against its area:
#: (boundary length)^2 < NEARLY_CLOSED * area (a closed body with a few small holes, e.g. TOSCA's
#: ~0.02; three holes of 1% of a body's area already give ~0.5).
NEARLY_CLOSED = 0.05


def _closed_enough(vertices: np.ndarray, boundary: np.ndarray, area: float) -> bool:
    """The :data:`NEARLY_CLOSED` test for a surface of ``area`` whose boundary edges are ``boundary (B, 2)``."""
    length = float(np.linalg.norm(vertices[boundary[:, 0]] - vertices[boundary[:, 1]], axis=1).sum())
    return length * length < NEARLY_CLOSED * area


def nearly_closed(vertices: np.ndarray, faces: np.ndarray) -> bool:
    """Whether the whole surface is closed or nearly so (see :data:`NEARLY_CLOSED`)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    edges, _, counts = _edges(f, len(v))
    return _closed_enough(v, edges[counts == 1], float(face_areas(v, f).sum()))


def _consistent(faces: np.ndarray, n: int) -> bool:
    """True if every edge between two faces runs in opposite directions in them."""
    sides = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    key = sides[:, 0] * n + sides[:, 1]
    return len(np.unique(key)) == len(key)


def orient_faces(vertices: np.ndarray, faces: np.ndarray):
    """Make the winding consistent across each connected surface.

    Returns ``(faces, orientable, n_flipped)``. On a closed or nearly closed
    surface (small holes) the result is outward (positive signed volume);
    an open sheet keeps its given orientation. Non-orientable input is returned as is.
    """
    n = len(vertices)
    nf = len(faces)
    sides = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    edges, face_edge, counts = _edges(faces, n)
    flat = face_edge.reshape(-1)
    order = np.argsort(flat, kind="stable")
    starts = np.searchsorted(flat[order], np.arange(len(edges)))
    two = np.nonzero(counts == 2)[0]
    s1 = order[starts[two]]
    s2 = order[starts[two] + 1]
    # consistent when the shared edge runs in opposite directions in the two faces
    same_dir = sides[s1, 0] == sides[s2, 0]
    f1, f2 = s1 // 3, s2 // 3
    adj = sparse.coo_matrix((np.ones(2 * len(f1)), (np.concatenate([f1, f2]), np.concatenate([f2, f1]))), shape=(nf, nf)).tocsr()
    pair_key = np.concatenate([np.minimum(f1, f2) * nf + np.maximum(f1, f2)])
    korder = np.argsort(pair_key)
    pair_key = pair_key[korder]
    pair_same = same_dir[korder]
    ncomp, comp = csgraph.connected_components(adj, directed=False)
    flip = np.zeros(nf, bool)
    for c in range(ncomp):
        root = int(np.argmax(comp == c))
        order_bfs, pred = csgraph.breadth_first_order(adj, root, directed=False, return_predecessors=True)
        if len(order_bfs) < 2:
            continue
        child = order_bfs[1:]
        par = pred[child]
        key = np.minimum(par, child) * nf + np.maximum(par, child)
        parity = pair_same[np.searchsorted(pair_key, key)]
        pos = np.empty(nf, np.int64)
        pos[order_bfs] = np.arange(len(order_bfs))
        # flip[child] = flip[parent] ^ parity, in BFS order (parents come first)
        fl = [False] * len(order_bfs)
        ppos = pos[par].tolist()
        for i, (pp, pr) in enumerate(zip(ppos, parity.tolist())):
            fl[i + 1] = fl[pp] ^ pr
        flip[order_bfs] = fl
    out = faces.copy()
    out[flip] = out[flip][:, ::-1]
    # verify (side indices change when a face is reversed, so recompute them)
    orientable = _consistent(out, n)
    if not orientable:
        return faces, False, 0
    # outward on closed and nearly closed components (holes small against the surface:
    # boundary length^2 < NEARLY_CLOSED area); an open sheet keeps the orientation it was given
    bnd = edges[counts == 1]
    for c in range(ncomp):
        sel = comp == c
        fv = vertices[out[sel]]
        area = 0.5 * np.linalg.norm(np.cross(fv[:, 1] - fv[:, 0], fv[:, 2] - fv[:, 0]), axis=1).sum()
        cverts = np.unique(out[sel])
        cb = bnd[np.isin(bnd[:, 0], cverts)]
        if not _closed_enough(vertices, cb, area):
            continue
        fv = fv - fv.reshape(-1, 3).mean(0)
        vol = np.einsum("ij,ij->i", fv[:, 0], np.cross(fv[:, 1], fv[:, 2])).sum()
        if vol < 0:
            out[sel] = out[sel][:, ::-1]
            flip[sel] = ~flip[sel]
    return out, True, int(flip.sum())


# --------------------------------------------------------------------------- simplification


def simplify_prepared(prepared: PreparedMesh, target_vertices: int) -> PreparedMesh:
    """Simplify a :class:`PreparedMesh`, composing the vertex maps."""
    v, f, kept, collapse = simplify_mesh(prepared.vertices, prepared.faces, target_vertices, name=prepared.name)
    index = prepared.index[kept]
    to_working = collapse[prepared.to_working]
    out = PreparedMesh(vertices=v, faces=f, index=index, to_working=to_working, num_original=prepared.num_original,
                       name=prepared.name, repairs=list(prepared.repairs), oriented=prepared.oriented)
    return out


def _quadrics(v, f, boundary_weight=10.0):
    """Per-vertex error quadrics ``(n, 4, 4)`` of the face planes (area weighted) and boundary planes."""
    n = len(v)
    a = v[f[:, 1]] - v[f[:, 0]]
    b = v[f[:, 2]] - v[f[:, 0]]
    nrm = np.cross(a, b)
    area2 = np.linalg.norm(nrm, axis=1)
    nrm = nrm / np.maximum(area2, 1e-300)[:, None]
    d = -np.einsum("ij,ij->i", nrm, v[f[:, 0]])
    p = np.concatenate([nrm, d[:, None]], 1)
    kf = 0.5 * area2[:, None, None] * p[:, :, None] * p[:, None, :]
    q = np.zeros((n, 4, 4))
    for j in range(3):
        np.add.at(q, f[:, j], kf)
    # boundary edges: a plane through the edge perpendicular to its face, heavily weighted
    sides = f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    edges, face_edge, counts = _edges(f, n)
    bnd = counts[face_edge.reshape(-1)] == 1
    if bnd.any():
        s = sides[bnd]
        fn = nrm[np.nonzero(bnd)[0] // 3]
        e = v[s[:, 1]] - v[s[:, 0]]
        elen = np.linalg.norm(e, axis=1)
        bn = np.cross(e, fn)
        bn = bn / np.maximum(np.linalg.norm(bn, axis=1), 1e-300)[:, None]
        bd = -np.einsum("ij,ij->i", bn, v[s[:, 0]])
        bp = np.concatenate([bn, bd[:, None]], 1)
        kb = boundary_weight * (elen**2)[:, None, None] * bp[:, :, None] * bp[:, None, :]
        for j in range(2):
            np.add.at(q, s[:, j], kb)
    return q


def _collapse_ok(v, f, n, u_all, w_all, min_cos=0.2, min_quality=0.05):
    """For each half-edge collapse ``u -> w``: no moved face flips, degenerates or becomes a sliver.

    A face that moves may get worse only down to ``min_quality`` (1 for an
    equilateral triangle), or not at all if it was already below.
    """
    corner_v = f.reshape(-1)
    order = np.argsort(corner_v, kind="stable")
    ptr = np.searchsorted(corner_v[order], np.arange(n + 1))
    deg = ptr[u_all + 1] - ptr[u_all]
    cand = np.repeat(np.arange(len(u_all)), deg)
    starts = np.repeat(ptr[u_all], deg)
    offs = np.arange(len(cand)) - np.repeat(np.cumsum(deg) - deg, deg)
    face = order[starts + offs] // 3
    fo = f[face]
    w = w_all[cand]
    keep = ~(fo == w[:, None]).any(1)  # faces on the edge disappear
    fo, cand, w = fo[keep], cand[keep], w[keep]
    fn = np.where(fo == u_all[cand][:, None], w[:, None], fo)

    def geom(tri):
        p0, p1, p2 = v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]]
        e0, e1, e2 = p1 - p0, p2 - p1, p0 - p2
        nrm = np.cross(e0, -e2)
        area2 = np.sqrt(np.einsum("ij,ij->i", nrm, nrm))
        perim2 = np.einsum("ij,ij->i", e0, e0) + np.einsum("ij,ij->i", e1, e1) + np.einsum("ij,ij->i", e2, e2)
        return nrm, area2, np.sqrt(3) * area2 / np.maximum(perim2, 1e-300)

    n_old, a_old, q_old = (x[face[keep]] for x in geom(f))
    n_new, a_new, q_new = geom(fn)
    cosang = np.einsum("ij,ij->i", n_old, n_new) / np.maximum(a_old * a_new, 1e-300)
    bad = (cosang < min_cos) | (a_new <= 1e-12 * np.maximum(a_old, 1e-300)) | (q_new < np.minimum(min_quality, q_old))
    return np.bincount(cand[bad], minlength=len(u_all)) == 0


def simplify_mesh(vertices: np.ndarray, faces: np.ndarray, target_vertices: int, *, name: str = "<mesh>",
                  max_passes: int = 200, candidate_fraction: float = 0.4):
    """Topology-preserving quadric simplification by half-edge collapses.

    Each pass picks an independent set of cheap edges (no two within one ring of
    each other), checks each collapse ``u -> v`` for the link condition (keeps
    the surface a manifold of the same genus and boundary count), for face
    flips and for slivers, and applies the good ones at once. Kept vertices keep
    their original positions, so every simplified vertex is an input vertex.

    Args:
        vertices: ``(N, 3) float64``; faces: ``(F, 3) int64``, manifold.
        target_vertices: stop at or below this count (a warning if it cannot be reached).

    Returns:
        ``vertices (n, 3)``, ``faces (f, 3)``, ``kept (n,) int64`` input id of each
        output vertex, ``collapse (N,) int64`` output vertex each input vertex went into.
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64).copy()
    n = len(v)
    parent = np.arange(n)
    alive = np.zeros(n, bool)
    alive[np.unique(f)] = True
    q = _quadrics(v, f)
    n_alive = int(alive.sum())
    for _pass in range(max_passes):
        if n_alive <= target_vertices:
            break
        logger.debug('pass %d: %d vertices, fraction %.2f', _pass, n_alive, candidate_fraction)
        edges, face_edge, counts = _edges(f, n)
        ne = len(edges)
        bvert = np.zeros(n, bool)
        bvert[edges[counts == 1].reshape(-1)] = True
        adj = sparse.coo_matrix((np.ones(2 * ne), (np.concatenate([edges[:, 0], edges[:, 1]]), np.concatenate([edges[:, 1], edges[:, 0]]))), shape=(n, n)).tocsr()
        deg = np.diff(adj.indptr)
        common = np.asarray(adj[edges[:, 0]].multiply(adj[edges[:, 1]]).sum(1)).reshape(-1)
        link_ok = common == counts
        # opposite vertices must keep degree >= 3 after losing one edge
        opp_ok = np.ones(ne, bool)
        fe = face_edge.reshape(-1)
        opp = f[:, [2, 0, 1]].reshape(-1)  # vertex opposite each side
        low = deg[opp] <= 3
        opp_ok[fe[low]] = False
        cand = link_ok & opp_ok
        # directions: remove u keep w. A boundary u may only slide along a boundary edge.
        u_all = np.concatenate([edges[:, 0], edges[:, 1]])
        w_all = np.concatenate([edges[:, 1], edges[:, 0]])
        e_all = np.concatenate([np.arange(ne), np.arange(ne)])
        allowed = cand[e_all] & (~bvert[u_all] | (counts[e_all] == 1))
        # tiny closed meshes: never go below a tetrahedron
        if not allowed.any():
            break
        u_all, w_all, e_all = u_all[allowed], w_all[allowed], e_all[allowed]
        ph = np.concatenate([v[w_all], np.ones((len(w_all), 1))], 1)
        qs = q[u_all] + q[w_all]
        cost = np.einsum("ij,ijk,ik->i", ph, qs, ph)
        cost = cost + 1e-12 * np.sum((v[u_all] - v[w_all]) ** 2, 1)  # prefer short edges on flat parts
        order = np.argsort(cost, kind="stable")
        order = order[:max(1, int(candidate_fraction * len(order)))]
        ok = _collapse_ok(v, f, n, u_all[order], w_all[order])
        if not ok.any():
            if candidate_fraction >= 1.0:
                break
            candidate_fraction = min(1.0, 2 * candidate_fraction)
            continue
        order = order[ok]
        need = n_alive - target_vertices
        marked = np.zeros(n, bool)
        indptr, indices = adj.indptr, adj.indices
        sel_u, sel_w = [], []
        for i in order.tolist():
            a, b = u_all[i], w_all[i]
            if marked[a] or marked[b]:
                continue
            sel_u.append(a)
            sel_w.append(b)
            marked[indices[indptr[a]:indptr[a + 1]]] = True
            marked[indices[indptr[b]:indptr[b + 1]]] = True
            marked[a] = marked[b] = True
            if len(sel_u) >= need:
                break
        if not sel_u:
            break
        # the selected collapses touch disjoint sets of faces, so they can be applied at once
        sel_u = np.asarray(sel_u)
        sel_w = np.asarray(sel_w)
        mapping = np.arange(n)
        mapping[sel_u] = sel_w
        nf = mapping[f]
        dead = (nf[:, 0] == nf[:, 1]) | (nf[:, 1] == nf[:, 2]) | (nf[:, 0] == nf[:, 2])
        f = nf[~dead]
        q[sel_w] += q[sel_u]
        parent[sel_u] = sel_w
        alive[sel_u] = False
        n_alive -= len(sel_u)
    if n_alive > target_vertices:
        logger.warning("%s: simplification stopped at %d vertices (target %d): no more collapses keep the topology", name, n_alive, target_vertices)
    # resolve collapse chains
    root = parent.copy()
    while True:
        nxt = root[root]
        if np.array_equal(nxt, root):
            break
        root = nxt
    kept = np.nonzero(alive)[0]
    remap = -np.ones(n, np.int64)
    remap[kept] = np.arange(len(kept))
    collapse = remap[root]
    return v[kept], remap[f], kept, collapse
