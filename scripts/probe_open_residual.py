"""Does the isometry decision's residual choose the truth over the turn on meshes with holes when
it is read away from the holes? (A probe for issue 21; nothing in the matcher uses it.)

    python scripts/probe_open_residual.py results/probe_open_residual.json [--rows mirrored|all] [--limit N] [--experiment e5|e6|e7]

The pairs: E5 rows (SCAPE pairs with 1% / 3% / 5% holes, the protocol's cuts, 2,000 working
vertices, default settings, templates cached in results/cache) of ``--run`` (default the a081cc0
protocol run): the mirrored ones, then as many correct ones as controls (``--rows all``: every
row up to ``--limit``). Each pair is matched with default settings; at every call of the isometry
decision's judgment, each candidate twin is also refined on the whole meshes (the full
judgment) and recorded with:

* its marker error against the truth (SCAPE meshes share vertex ids: data marker ``i``'s truth is
  template vertex ``i``, taken at the nearest working vertex; normalized template geodesics);
* its refined map's orientation score;
* its residual (:func:`~pgse_torch.refine.map_residual`, every data vertex), its median
  (``residual_median``) and means without the 25% / 50% of vertices farthest off, and the same mean over
  the data vertices farther than ``r`` from the holes' boundary (edge-graph distance normalized by
  the graph's distance from the first marker to its farthest vertex; ``r`` in ``--radii``);
* its curvature discrepancy (:func:`~pgse_torch.handedness.curvature.curvature_discrepancy` of the
  data's and the template's signed mean curvature under the refined map, plain and forgiving an
  offset of 0.05 of the template's size): the extrinsic measure that tells a chest from a back;
* ``curvature_anticorr_<t>``: minus the area-weighted correlation of the data's and the carried
  template's curvature (heat time ``t``): blind to a curvature scale or offset that differs
  between subjects (SCAPE against TOSCA michael), which the squared difference is not;
* ``distortion``: the mean absolute change of the markers' geodesics to every data vertex under
  the refined map (``|d_Z(m_k, x) - d_X(T m_k, T x)|``, both normalized: the CRF's pairwise
  criterion read on the dense map); ``distortion_near``: the same over the pairs closer than 0.2
  (the scale where a turn bends the surface: toes against heels);
* ``extremity_<r>``: the mean distance from the image of each of the data's extremities to the
  nearest of the template's (an extremity: a local maximum of the geodesic signature within
  ``r``; the data's among its markers, whose signatures its fields give): an isometry maps tips
  to tips, the turn maps the toes onto the heels;
* ``procrustes_<r>``: how far the map is from rigid, patch by patch: around each marker, the data
  vertices within ``r`` and their images, each side centred and scaled to unit RMS, the best proper
  rotation between them (SVD, det +1), and the mean squared misfit left; averaged over the markers
  (``procrustes_any_<r>``: reflections allowed too). Extrinsic and local like the curvature, but
  blind to a patch's scale and bending, and chiral: a left foot is not a rotated right foot;
* with ``--fine K`` (e.g. 200): ``residual_at_K``, the refined map's residual read at ``K``
  eigenfunctions of both meshes (their spectra computed again to ``K``; the data's on its filled
  mesh), and ``residual_zoomed_K``, the same after ZoomOut continued from 100 to ``K`` (step 10):
  the twins differ in fine detail (a face, the feet), which 100 eigenfunctions resolve coarsely.

``--experiment e6`` / ``e7`` (with ``--run`` the protocol run's e6.json / e7.json) takes the same
measures on E6 (SCAPE meshes onto TOSCA michael0) and on E7's 2,000-vertex and 3%-holes rows (TOSCA
michael onto SCAPE mesh000), the error at the 36 feature points both sets share instead;
``--experiment scape`` (the run's e2_scape.json) on E2's SCAPE pairs, whole meshes.

The summary (``--summary FILE``) counts, per way of reading the residual or the curvature, how often the
orientation-keeping candidate it prefers is the one with the smallest marker error.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch
from benchmarks import SHARED, corrs, cut_holes, protocol_pairs, protocol_template
from scipy import sparse
from scipy.sparse import csgraph

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from pgse_torch import load_mesh  # noqa: E402
from pgse_torch.descriptors import Spectrum, unit_area_spectrum  # noqa: E402
from pgse_torch.handedness import isometry as I  # noqa: E402
from pgse_torch.handedness.curvature import curvature_discrepancy, curvature_range, mean_curvature  # noqa: E402
from pgse_torch.mesh import vertex_areas  # noqa: E402
from pgse_torch.mesh.holes import fill_holes  # noqa: E402
from pgse_torch.refine import embedding_distances, map_residual, zoomout  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
HOLES = [0.01, 0.03, 0.05]


def boundary_distance(vertices: np.ndarray, faces: np.ndarray, start: int) -> np.ndarray:
    """Edge-graph distance of every vertex to the nearest boundary vertex, over the graph's
    distance from ``start`` to its farthest vertex (inf where there is no boundary)."""
    e = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    uniq, count = np.unique(e, axis=0, return_counts=True)
    w = np.linalg.norm(vertices[uniq[:, 0]] - vertices[uniq[:, 1]], axis=1)
    n = len(vertices)
    g = sparse.coo_matrix((w, (uniq[:, 0], uniq[:, 1])), shape=(n, n)).tocsr()
    border = np.unique(uniq[count == 1])
    scale = csgraph.dijkstra(g, directed=False, indices=start).max()
    if len(border) == 0:
        return np.full(n, np.inf)
    return csgraph.dijkstra(g, directed=False, indices=border, min_only=True) / scale


def patch_misfit(data_v: np.ndarray, model_v: np.ndarray, fields: np.ndarray, labels: np.ndarray,
                 radius: float) -> tuple[float, float]:
    """(proper rotations only, reflections allowed): the mean over the markers' patches (data
    vertices within ``radius`` of the marker) of the misfit left by the best rotation between the
    patch and its image, both centred and scaled to unit RMS."""
    proper, anyr = [], []
    for k in range(len(fields)):
        idx = np.flatnonzero(fields[k] < radius)
        if len(idx) < 6:
            continue
        P = data_v[idx] - data_v[idx].mean(axis=0)
        Q = model_v[labels[idx]] - model_v[labels[idx]].mean(axis=0)
        P /= max(np.sqrt((P * P).sum(axis=1).mean()), 1e-300)
        Q /= max(np.sqrt((Q * Q).sum(axis=1).mean()), 1e-300)
        U, S, Vt = np.linalg.svd(P.T @ Q)
        d = np.sign(np.linalg.det(U @ Vt))
        fit_any = S.sum() / len(idx)
        fit_proper = (S[0] + S[1] + d * S[2]) / len(idx)
        proper.append(2 - 2 * fit_proper)  # mean |R P - Q|^2 with unit-RMS sides
        anyr.append(2 - 2 * fit_any)
    return float(np.mean(proper)), float(np.mean(anyr))


def restricted(spec: Spectrum, n: int) -> Spectrum:
    """``spec`` at the first ``n`` vertices (a filled mesh's own)."""
    return Spectrum(spec.values, np.ascontiguousarray(spec.vectors[:n]), np.ascontiguousarray(spec.mass[:n]))


def weighted_correlation(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> float:
    """Correlation of ``a`` and ``b`` weighted by ``w``."""
    w = w / w.sum()
    a, b = a - (w * a).sum(), b - (w * b).sum()
    return float((w * a * b).sum() / np.sqrt((w * a * a).sum() * (w * b * b).sum()))


def extremities(signature: np.ndarray, distances: np.ndarray, radius: float) -> np.ndarray:
    """Indices whose ``signature`` is the largest within ``radius`` (``distances`` between the
    same points)."""
    near = np.asarray(distances) <= radius
    best = np.where(near, signature[None, :], -np.inf).max(axis=1)
    return np.flatnonzero(signature >= best)


def summary(paths: list[str]) -> None:
    rows = [r for path in paths for r in json.loads(Path(path).read_text())]
    ways = [k for k in rows[0]["calls"][0]["candidates"][0]
            if k.startswith(("residual", "curvature", "distortion", "extremity", "procrustes"))] if rows else []
    for way in ways:
        right = total = 0
        for r in rows:
            for c in r["calls"]:
                ok = [x for x in c["candidates"] if x["orientation"] >= 0.5 and np.isfinite(x[way])]
                if len(ok) < 2:
                    continue
                errors = sorted(x["marker_error"] for x in ok)
                if errors[1] - errors[0] < 0.02:  # no candidate clearly the best: nothing to tell
                    continue
                total += 1
                right += min(ok, key=lambda x: x[way]) is min(ok, key=lambda x: x["marker_error"])
        print(f"{way}: the smallest {way} is the best candidate in {right} of {total} calls "
              "(calls with an oriented candidate 0.02 better than the others)")


def main() -> None:
    if sys.argv[1:2] == ["--summary"]:
        summary(sys.argv[2:])
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--run", default=str(ROOT / "results" / "protocol_a081cc0" / "e5.json"))
    ap.add_argument("--rows", choices=["mirrored", "all"], default="mirrored")
    ap.add_argument("--limit", type=int, default=40)
    ap.add_argument("--radii", default="0.03,0.06,0.1")
    ap.add_argument("--fine", type=int, default=0, help="also the residuals at this many eigenfunctions (0: not)")
    ap.add_argument("--shard", default="0/1", help="i/n: every n-th job from the i-th (run n processes)")
    ap.add_argument("--experiment", choices=["e5", "e6", "e7", "scape"], default="e5",
                    help="e6 / e7 (the run's e6.json / e7.json): the error is taken at the 36 shared feature "
                         "points; e7: its 2,000-vertex and 3%%-holes rows; scape: E2's SCAPE pairs (the run's "
                         "e2_scape.json), whole meshes, the error as on E5")
    args = ap.parse_args()
    torch.set_num_threads(1)
    radii = [float(x) for x in args.radii.split(",")]
    done = json.loads(Path(args.run).read_text())["pairs"]
    if args.experiment == "e7":
        done = [r for r in done if r.get("data_vertices") == 2000 or r.get("holes")]
    key = lambda r: (r["source"], r["target"], r.get("holes") or 0.0)  # noqa: E731
    mirrored = [key(r) for r in done if r["flipped"]]
    others = [key(r) for r in done if not r["flipped"]]
    jobs = (mirrored + others[::max(1, len(others) // max(1, len(mirrored)))][:len(mirrored)]
            if args.rows == "mirrored" else [key(r) for r in done])[:args.limit]
    shard, shards = (int(x) for x in args.shard.split("/"))
    jobs = jobs[shard::shards]
    pairs, src_set, tgt_set = protocol_pairs(args.experiment)
    position = {(p["source"], p["target"]): n for n, p in enumerate(pairs)}
    cache = str(ROOT / "results" / "cache")
    calls: list = []
    state: dict = {}
    orig = I.refined_candidates

    def spy(ctx, prep, vs, schedule, residual=True, stop_mirrored=False):
        out = orig(ctx, prep, vs, schedule, residual, stop_mirrored)
        if not stop_mirrored:  # not the decision's judgment of its twins (a pick, a finish)
            return out
        full = orig(ctx, prep, vs, schedule)  # every twin refined to the end
        data, model = prep.spectrum, ctx.template.spectrum()
        k = schedule[0] + (schedule[1] - schedule[0]) // schedule[2] * schedule[2]
        far = boundary_distance(prep.prepared.vertices, prep.prepared.faces, int(prep.markers[0]))
        geo = ctx.template.geodesics
        # the data's and the model's signed mean curvature (handedness/curvature.py), for the
        # curvature discrepancy of each twin's refined map (plain, and forgiving a 0.05 offset)
        cz = mean_curvature(prep.prepared.vertices, prep.prepared.faces)
        cx = mean_curvature(ctx.template.vertices, ctx.template.faces)
        curv = {t: (mean_curvature(prep.prepared.vertices, prep.prepared.faces, time=t),
                    ctx.template.curvature(t)) for t in (0.003, 0.01, 0.03)}
        fields = torch.from_numpy(prep.fields).to(torch.float64)
        near = fields < 0.2
        g_data = prep.fields.mean(axis=1)  # each marker's geodesic signature
        g_model = ctx.template.signature.numpy()
        tips = {r: (extremities(g_data, prep.dz, r), extremities(g_model, geo.numpy(), r)) for r in (0.1, 0.15, 0.2)}
        if "range" not in state or state.get("range_of") != state["target"]:
            state.update(range=curvature_range(cx, geo, 0.05), range_of=state["target"])
        areas = vertex_areas(prep.prepared.vertices, prep.prepared.faces)
        cands = []
        for j, c in enumerate(full):
            d = embedding_distances(data, model, c.labels, k).numpy()
            row = {"orientation": c.orientation, "residual": c.residual,
                   "marker_error": state["error"](prep, c.labels, geo),
                   "decision_orientation": out[j].orientation, "decision_stopped": out[j].stopped,
                   "curvature": curvature_discrepancy(cz, cx, c.labels.numpy(), areas),
                   "curvature_range": curvature_discrepancy(cz, cx, c.labels.numpy(), areas, state["range"])}
            for t, (a, b) in curv.items():
                row[f"curvature_anticorr_{t}"] = -weighted_correlation(a, b[c.labels.numpy()], areas)
            G = geo[c.labels[torch.from_numpy(prep.markers)]][:, c.labels].to(torch.float64)
            diff = (G - fields).abs()
            row["distortion"] = float(diff.mean())
            row["distortion_near"] = float(diff[near].mean())
            for r in (0.05, 0.1):
                row[f"procrustes_{r}"], row[f"procrustes_any_{r}"] = patch_misfit(
                    prep.prepared.vertices, ctx.template.vertices, prep.fields, c.labels.numpy(), r)
            if args.fine:
                fd, fm = fine_spectra(prep, ctx.template)
                row[f"residual_at_{args.fine}"] = map_residual(fd, fm, c.labels, args.fine)
                T = zoomout(fd, fm, c.labels, 110, args.fine, 10)
                row[f"residual_zoomed_{args.fine}"] = map_residual(fd, fm, T, args.fine)
            at = c.labels[torch.from_numpy(prep.markers)].numpy()
            for r, (td, tm) in tips.items():
                row[f"extremity_{r}"] = float(geo.numpy()[np.ix_(at[td], tm)].min(axis=1).mean())
                row[f"extremity_max_{r}"] = float(geo.numpy()[np.ix_(at[td], tm)].min(axis=1).max())
            # robust readings of the same per-vertex distances: the median, and the mean without
            # the share q of vertices farthest off (twin_judge="trimmed" is q = 0.1)
            row["residual_median"] = float(np.median(d)) / k ** 0.5
            for q in (0.25, 0.5):
                row[f"residual_trim_{q}"] = float(np.sort(d)[:int(round((1 - q) * len(d)))].mean()) / k ** 0.5
            for r in radii:
                mask = far > r
                row[f"residual_far_{r}"] = float(d[mask].mean()) / k ** 0.5 if mask.any() else float("nan")
            cands.append(row)
        calls.append({"candidates": cands, "interior_share": {str(r): float(np.mean(far > r)) for r in radii}})
        return out

    fine_cache: dict = {}

    def fine_spectra(prep, template):
        """The data's and the template's spectra to ``--fine`` eigenpairs, read at their own vertices."""
        key = id(prep)
        if fine_cache.get("data_of") != key:
            n = prep.prepared.num_vertices
            v, f, _ = fill_holes(prep.prepared.vertices, prep.prepared.faces)
            fine_cache.update(data=restricted(unit_area_spectrum(v, f, args.fine), n), data_of=key)
        if fine_cache.get("model_of") != state["target"]:
            v, f = template.vertices, template.faces
            n = len(v)
            if template.holes_filled:
                v, f, _ = fill_holes(v, f)
            fine_cache.update(model=restricted(unit_area_spectrum(v, f, args.fine), n), model_of=state["target"])
        return fine_cache["data"], fine_cache["model"]

    I.refined_candidates = spy
    rows = []
    matcher = None
    for src, tgt, holes in jobs:
        if matcher is None or state.get("target") != tgt:
            matcher, nearest = protocol_template(tgt_set, tgt, cache)
            state.update(target=tgt, truth_working=nearest)
        Z = load_mesh(SHARED / "data" / src_set / f"{src}.off")
        kept = np.ones(len(Z.vertices), bool)
        if args.experiment == "e5":  # the protocol run's cuts (its variants: HOLES)
            Z, kept = cut_holes(Z, holes, seed=position[(src, tgt)] * len(HOLES) + HOLES.index(holes))
        elif holes:  # E7's holed variant: the 4th of run_protocol.sh's variants (1,000 / 2,000 / 4,000 vertices, holes)
            Z, kept = cut_holes(Z, holes, seed=position[(src, tgt)] * 4 + 3)
        if args.experiment in ("e5", "scape"):  # SCAPE meshes share vertex ids: each marker's own id on the model
            def error(prep, labels, geo):
                truth = state["truth_working"][prep.prepared.index[prep.markers]]  # the cut mesh keeps every id
                return float(geo[labels[torch.from_numpy(prep.markers)], torch.from_numpy(truth)].mean())
        else:  # the 36 feature points both sets share (those the holes left)
            _, pid_s, _ = corrs(src_set, src)
            _, pid_t, _ = corrs(tgt_set, tgt)
            keep = kept[pid_s]

            def error(prep, labels, geo, pid_s=pid_s[keep], pid_t=pid_t[keep]):
                z = torch.from_numpy(prep.prepared.to_working[pid_s])
                return float(geo[labels[z], torch.from_numpy(state["truth_working"][pid_t])].mean())
        state["error"] = error
        calls.clear()
        res = matcher(Z)
        info = res.info
        rows.append({"source": src, "target": tgt, "holes": holes, "decision": info.get("hybrid_decision"),
                     "choice": info.get("handedness_choice"), "orientation": res.orientation, "calls": list(calls)})
        Path(args.out).write_text(json.dumps(rows, indent=1, default=float))
        print(src, tgt, holes, info.get("hybrid_decision"), flush=True)


if __name__ == "__main__":
    main()
