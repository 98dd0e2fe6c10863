"""The benchmark protocol (``../shared/benchmarks/PROTOCOL.md``): pairs, truth, holes, dense errors.

``SHARED`` is ``$PGSE_SHARED`` if set, else ``../shared`` beside the repository. The data there is
for tests and benchmarks only; nothing here copies it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import torch

from pgse_torch.geodesics import GeodesicSolver
from pgse_torch.mesh import Mesh, prepare_mesh, vertex_areas
from pgse_torch.metrics import read_sym_info, symmetry_permutation

SHARED = Path(os.environ.get("PGSE_SHARED", Path(__file__).resolve().parents[3] / "shared"))
#: the meshes and their ground truth
DATA = SHARED / "data"

__all__ = ["SHARED", "DATA", "shared_available", "corrs", "dense_errors", "cut_holes", "e1_pairs", "protocol_pairs",
           "truth_markers", "protocol_template", "protocol_rows", "FeatureTruth", "E5_HOLES"]


def shared_available() -> bool:
    """Whether the shared benchmark data is present."""
    return (SHARED / "data").is_dir()


def corrs(dataset: str, name: str):
    """The class of mesh ``name``, its feature points ``(P,) int64`` and their left/right permutation."""
    d = SHARED / "data" / dataset / "corrs"
    cls = "1" if dataset == "scape" else "".join(c for c in name if c.isalpha())
    pid = np.loadtxt(d / f"{cls}.pid", ndmin=2)[:, 0].astype(np.int64)
    pairs, _ = read_sym_info(d / f"{cls}.sym.info")
    return cls, pid, symmetry_permutation(len(pid), pairs)


def dense_errors(Xp, Z, dense, area, n, to_working, cache: dict | None = None):
    """Dense no-flip error at ``n`` farthest-point samples of the source (ids correspond within a class).

    The samples are Euclidean farthest points (seeded); distances on the full-resolution target
    are edge-graph Dijkstra (exact geodesics from 1,000 sources would take ~30 min per pair here;
    the "dijkstra" backend's overestimate is reported in the README). ``cache``: a dict kept between
    calls for one pair (the samples and their distance fields do not depend on the map).
    """
    if cache is not None and cache.get("n") == n:
        pick, dist = cache["pick"], cache["dist"]
        return dist[np.arange(len(pick)), dense[pick]] / np.sqrt(area)
    from scipy.sparse import csgraph

    v = Z.vertices
    rng = np.random.default_rng(0)
    pick = [int(rng.integers(len(v)))]
    d = np.linalg.norm(v - v[pick[0]], axis=1)
    for _ in range(n - 1):
        pick.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(v - v[pick[-1]], axis=1))
    pick = np.asarray(pick)
    g = GeodesicSolver(Xp.vertices, Xp.faces, "dijkstra").edge_graph
    dist = csgraph.dijkstra(g, directed=False, indices=to_working[pick])
    if cache is not None:
        cache.update(n=n, pick=pick, dist=dist)
    return dist[np.arange(len(pick)), dense[pick]] / np.sqrt(area)


def cut_holes(Z, fraction: float, holes: int = 3, seed: int = 0):
    """E5: ``Z`` with ``holes`` geodesic (edge-graph) disks removed, totalling ``fraction`` of its area.

    Returns the cut mesh (all vertices kept, so ids still correspond; vertices left without a
    face are dropped by cleaning) and ``(N,) bool``: the vertices that still lie on a face.
    """
    from scipy.sparse import csgraph

    v, f = Z.vertices, Z.faces
    va = vertex_areas(v, f)
    pm = prepare_mesh(Z)  # cleaned (bow-ties split), so the edge graph is manifold
    g = GeodesicSolver(pm.vertices, pm.faces, "dijkstra").edge_graph
    area_w = np.bincount(pm.to_working, weights=va, minlength=len(pm.vertices))
    rng = np.random.default_rng(seed)
    removed = np.zeros(len(v), bool)
    for _ in range(holes):
        d = csgraph.dijkstra(g, directed=False, indices=pm.to_working[int(rng.integers(len(v)))])
        order = np.argsort(d)
        take = order[: int(np.searchsorted(np.cumsum(area_w[order]), fraction / holes * va.sum())) + 1]
        removed |= np.isin(pm.to_working, take)
    keep_faces = ~removed[f].any(1)
    kept = np.zeros(len(v), bool)
    kept[f[keep_faces].reshape(-1)] = True
    return Mesh(v, f[keep_faces], f"{Z.name}-holes{fraction:g}"), kept


def e1_pairs():
    """E1: within each TOSCA class, every mesh to the class's lowest-numbered mesh."""
    d = SHARED / "data" / "tosca"
    by = {}
    for f in d.glob("*.off"):
        cls = "".join(c for c in f.stem if c.isalpha())
        by.setdefault(cls, []).append(int(f.stem[len(cls):]))
    return [{"source": f"{c}{i}", "target": f"{c}{min(ids)}", "algorithms": {}}
            for c, ids in sorted(by.items()) for i in sorted(ids) if i != min(ids)]


def protocol_pairs(dataset: str):
    """The protocol's pairs of ``dataset`` (tosca, scape, e3, e5: the published pairs whose meshes are
    in ../shared; e4 and e7: each TOSCA michael onto SCAPE mesh000; e6: every SCAPE mesh onto TOSCA
    michael0, the 36 human feature points shared by both sets giving the truth; e8: every other SCAPE mesh onto
    SCAPE mesh000, the labelling of a dataset against one template in a neutral pose) as ``(pairs, source set,
    target set)``, each pair a dict with "source" and "target" (and the published "algorithms")."""
    if dataset in ("e4", "e7"):
        src_dir = SHARED / "data" / "tosca"
        return ([{"source": f"michael{i}", "target": "mesh000", "algorithms": {}} for i in range(20)
                 if (src_dir / f"michael{i}.off").exists()], "tosca", "scape")
    if dataset == "e6":
        src_dir = SHARED / "data" / "scape"
        return ([{"source": f"mesh{i:03d}", "target": "michael0", "algorithms": {}} for i in range(71)
                 if (src_dir / f"mesh{i:03d}.off").exists()], "scape", "tosca")
    if dataset == "e8":
        src_dir = SHARED / "data" / "scape"
        return ([{"source": f"mesh{i:03d}", "target": "mesh000", "algorithms": {}} for i in range(1, 71)
                 if (src_dir / f"mesh{i:03d}.off").exists()], "scape", "scape")
    ds = "scape" if dataset in ("e3", "e5") else dataset
    pub = json.loads((SHARED / "benchmarks" / f"published_bim_{ds}.json").read_text())
    d = SHARED / "data" / ds
    return [p for p in pub["pairs"] if (d / f"{p['source']}.off").exists() and (d / f"{p['target']}.off").exists()], ds, ds


def truth_markers(matcher, model: Mesh, prep) -> torch.Tensor:
    """``(K,)`` the true model working vertex of each data marker of ``prep``, for pairs whose vertex
    ids correspond (the marker's own id on the model; the nearest working vertex to that id's
    position where simplification dropped it)."""
    to_working = {int(o): w for w, o in enumerate(matcher.model_index.tolist())}
    working = matcher.model_vertices.numpy()
    return torch.tensor([to_working[int(o)] if int(o) in to_working
                         else int(np.argmin(((working - model.vertices[o]) ** 2).sum(1)))
                         for o in prep.prepared.index[prep.markers]])


def protocol_template(dataset: str, name: str, cache_dir):
    """The protocol's template ``name`` of ``dataset`` ("scape", "tosca") as the protocol runs build
    it (2,000 working vertices, 150 samples, 100 markers, default settings; cached in ``cache_dir``)
    and, for each of its full-resolution vertices, the nearest working vertex: ``(matcher, nearest)``."""
    from scipy.spatial import cKDTree

    from pgse_torch import PGSEMatcher, load_mesh

    X = load_mesh(DATA / dataset / f"{name}.off")
    matcher = PGSEMatcher.from_mesh(X, cache_dir=cache_dir, num_model_samples=150, model_target_vertices=2000,
                                    target_vertices=2000, num_markers=100)
    working = X.vertices[matcher.model_index.numpy()]
    return matcher, cKDTree(working).query(X.vertices)[1]


#: E5's hole sizes in the protocol runs (``benchmark.py --holes 0.01,0.03,0.05``)
E5_HOLES = (0.01, 0.03, 0.05)
#: E7's variants in the protocol runs (``benchmark.py --resolutions 1000,2000,4000``, then the holed one)
E7_RESOLUTIONS = (1000, 2000, 4000)


def hole_seed(position: int, variant: int, variants: int) -> int:
    """The seed ``benchmark.py`` cuts a row's holes with: its pair's place in the experiment's full
    list (``position``) and its variant's place among the experiment's ``variants`` (E5: the hole
    sizes; E7: the resolutions, then the holed variant), so a subset (``--every``, ``--pairs``) cuts
    the same holes as the full run."""
    return position * variants + variant


def protocol_rows(experiment: str) -> tuple[list, str, str]:
    """The rows of an experiment as the protocol runs cut them: ``([(source, target, holes, hole seed)],
    source set, target set)``; E5's rows are each pair at :data:`E5_HOLES`, seeded as ``benchmark.py``
    seeds them (the row's place in the experiment's full list), the others ``holes = 0``."""
    pairs, src_set, tgt_set = protocol_pairs(experiment)
    if experiment == "e5":
        return ([(p["source"], p["target"], h, hole_seed(n, k, len(E5_HOLES))) for n, p in enumerate(pairs)
                 for k, h in enumerate(E5_HOLES)], src_set, tgt_set)
    return [(p["source"], p["target"], 0.0, 0) for p in pairs], src_set, tgt_set


def row_data(src_set: str, src: str, tgt_set: str, tgt: str, holes: float = 0.0, hole_seed: int = 0):
    """One row's data mesh and feature points, as the protocol runs cut them: ``(Z, pid_s, pid_t, sym,
    keep)``, the data mesh with its holes (``holes`` of its area, seeded by ``hole_seed``), the source's
    and the target's feature point ids and the source's symmetry (:func:`corrs`), and which feature
    points the holes left (``(len(pid_s),) bool``)."""
    from pgse_torch import load_mesh

    Z = load_mesh(DATA / src_set / f"{src}.off")
    kept = np.ones(len(Z.vertices), bool)
    if holes:
        Z, kept = cut_holes(Z, holes, seed=hole_seed)
    _, pid_s, sym = corrs(src_set, src)
    _, pid_t, _ = corrs(tgt_set, tgt)
    return Z, pid_s, pid_t, sym, kept[pid_s]


class FeatureTruth:
    """The protocol's feature-point errors on one full-resolution target (``dataset``, ``name``):
    its cleaned mesh, exact geodesics and the truth's distance fields, cached for every map onto it."""

    def __init__(self, dataset: str, name: str):
        from pgse_torch import load_mesh
        from pgse_torch.mesh import face_areas

        self.name = name
        self.prepared = prepare_mesh(load_mesh(DATA / dataset / f"{name}.off"))
        self.solver = GeodesicSolver(self.prepared.vertices, self.prepared.faces, name=name)
        self.area = float(face_areas(self.prepared.vertices, self.prepared.faces).sum())
        self.fields: dict = {}

    def errors(self, labels: np.ndarray, pid_s: np.ndarray, pid_t: np.ndarray, sym: np.ndarray, keep: np.ndarray) -> dict:
        """``{"no_flip", "flip_allowed", "flipped"}`` of a dense map ``labels`` (target original vertex per
        source original vertex) at the feature points ``pid_s -> pid_t``, means over those ``keep`` selects."""
        from pgse_torch.metrics import feature_point_errors

        tw = self.prepared.to_working
        fe = feature_point_errors(self.solver, tw[np.asarray(labels)[pid_s]], tw[pid_t], sym, self.area, self.fields)
        return {"no_flip": float(fe.direct[keep].mean()), "flip_allowed": float(fe.errors[keep].mean()),
                "flipped": fe.flipped}
