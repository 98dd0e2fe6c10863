"""Probe for issue 21: do a data mesh's holes mislead the handedness, and does filling them help?

    python scripts/probe_fill_holes.py --out results/probe_fill_holes_e5.json -- --dataset e5 \
        --holes 0.01,0.03,0.05 --pairs mesh009:mesh070,... --target-vertices 2000 --dense-samples 0

A scan's holes change its intrinsic geometry: geodesics go around them and the Laplace-Beltrami
spectrum gets a boundary. The template (a closed SCAPE or TOSCA mesh) has neither, so every
intrinsic term of the match (the CRF's geodesics, the WKS, the ZoomOut residual that tells the
truth from the turn) compares unlike with unlike. Here each data mesh's boundary loops shorter than
``--max-perimeter`` x sqrt(area) are closed by a fan around the loop's centroid before its
geodesics and spectrum are computed (nothing is tuned: the limit only keeps a scan's intended
border open, and E5's holes are far under it). The markers stay on the data's own vertices (the
fill vertices never become samples), the fields and the refinement's spectrum are read at the data's
own vertices only, so labels, markers and the evaluation are unchanged in kind.

Runs ``scripts/benchmark.py`` with the matcher's data preparation replaced (nothing in the package
changes) and writes its usual JSON; ``scripts/compare_runs.py`` compares it with a protocol run.
Closed meshes are unchanged by construction (no boundary loop).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

MAX_PERIMETER = 1.0  # loops up to this x sqrt(area) are holes, longer ones a scan's border


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """The mesh's boundary loops, each as its vertices in the order of its directed boundary
    edges (each edge ``a -> b`` of a face whose reverse is in no face)."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = e[:, 0] * (faces.max() + 1) + e[:, 1]
    rkey = e[:, 1] * (faces.max() + 1) + e[:, 0]
    bnd = e[~np.isin(key, rkey)]
    nxt = {int(a): int(b) for a, b in bnd}
    loops, seen = [], set()
    for start in nxt:
        if start in seen:
            continue
        loop, v = [], start
        while v not in seen and v in nxt:
            seen.add(v)
            loop.append(v)
            v = nxt[v]
        if v == start and len(loop) >= 3:
            loops.append(np.array(loop, dtype=np.int64))
    return loops


def fill_holes(vertices: np.ndarray, faces: np.ndarray, max_perimeter: float = MAX_PERIMETER):
    """``(vertices, faces, filled)``: the mesh with every boundary loop shorter than
    ``max_perimeter * sqrt(area)`` closed by a fan around its centroid (one new vertex per loop,
    appended after the mesh's own), oriented like the faces around it; ``filled`` the loops closed."""
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    new_v, new_f, filled = [vertices], [faces], 0
    n = len(vertices)
    for loop in boundary_loops(faces):
        ring = vertices[loop]
        perimeter = np.linalg.norm(ring - np.roll(ring, -1, axis=0), axis=1).sum()
        if perimeter > max_perimeter * np.sqrt(area):
            continue
        c = n + sum(len(x) for x in new_v[1:])
        new_v.append(ring.mean(axis=0, keepdims=True))
        a, b = loop, np.roll(loop, -1)  # boundary edges a -> b; the fill's faces hold b -> a
        new_f.append(np.stack([b, a, np.full_like(a, c)], axis=1))
        filled += 1
    return np.concatenate(new_v), np.concatenate(new_f), filled


def install(max_perimeter: float, log: list) -> None:
    """Replace the matcher's data preparation by one that computes geodesics and spectrum on the
    mesh with its holes filled (see the module docstring)."""
    import pgse_torch.matcher as matcher_mod
    from pgse_torch import markers as markers_mod
    from pgse_torch.descriptors import Spectrum, unit_area_spectrum, wave_kernel_signature
    from pgse_torch.geodesics import GeodesicSolver
    from pgse_torch.mesh import prepare_mesh
    from pgse_torch.sampling import DATA_TIE

    plain = markers_mod.prepare_data

    def prepare_data(mesh, num_markers, target_vertices=3000, backend="exact", seed=0, descriptor="wks",
                     spectrum=False, workers=1):
        t0 = time.perf_counter()
        prepared = prepare_mesh(mesh, target_vertices)
        n = prepared.num_vertices
        vertices, faces, filled = fill_holes(prepared.vertices, prepared.faces, max_perimeter)
        log.append({"mesh": mesh.name, "vertices": n, "holes_filled": filled})
        if not filled:
            return plain(mesh, num_markers, target_vertices, backend, seed, descriptor, spectrum, workers)
        t1 = time.perf_counter()
        solver = GeodesicSolver(vertices, faces, backend, mesh.name)
        own = solver.distances

        def distances(v):  # the fill vertices are never the farthest: no marker on them
            d = np.array(own(v), dtype=np.float64, copy=True)
            d[n:] = 0.0
            return d
        solver.distances = distances
        markers, fields, start = solver.farthest_point_fields(num_markers, seed=seed, workers=workers, tie=DATA_TIE)
        assert markers.max() < n
        fields, start = fields[:, :n], start[:n]
        norm = max(float(fields.max()), float(start.max()))
        fields /= norm
        dz = fields[:, markers]
        dz = 0.5 * (dz + dz.T)
        np.fill_diagonal(dz, 0.0)
        gz = fields.mean(axis=1)
        t2 = time.perf_counter()
        full = unit_area_spectrum(vertices, faces, name=mesh.name)
        spec = Spectrum(full.values, np.ascontiguousarray(full.vectors[:n]), np.ascontiguousarray(full.mass[:n]))
        wz = wave_kernel_signature(vertices, faces, name=mesh.name, spectrum=full)[markers] if descriptor == "wks" else None
        t3 = time.perf_counter()
        return markers_mod.DataPrep(prepared=prepared, markers=markers, fields=fields.astype(np.float32), dz=dz, gz=gz,
                                    wz=wz, spectrum=spec,
                                    timings={"prepare": t1 - t0, "geodesics": t2 - t1, "descriptor": t3 - t2})

    matcher_mod.prepare_data = prepare_data


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    rest = argv[argv.index("--") + 1:] if "--" in argv else []
    own = argv[:argv.index("--")] if "--" in argv else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-perimeter", type=float, default=MAX_PERIMETER)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(own)
    log: list = []
    install(args.max_perimeter, log)
    import benchmark

    code = benchmark.main(rest + ["--out", args.out])
    filled = [r["holes_filled"] for r in log]
    print(f"data meshes prepared: {len(log)}, holes filled per mesh: {sorted(set(filled))}")
    return code


if __name__ == "__main__":
    sys.exit(main())
