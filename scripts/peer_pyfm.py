"""pyFM (pyfmaps) as a user would run it: the peer system of PROTOCOL.md, for scripts/benchmark.py.

Both meshes decimated to ~5,000 vertices (our simplifier), WKS descriptors, functional map fit,
ZoomOut refinement, exactly the calls and parameters of ../shared/benchmarks/PROTOCOL.md; the map
is lifted to the full-resolution source by nearest kept vertex. Needs ``pip install pyfmaps``
(a benchmark-only dependency, ``pip install -e '.[bench]'``).
"""

from __future__ import annotations

import time

import numpy as np


def pyfm_dense_map(X, Z, target_vertices: int = 5000):
    """``(dense, seconds)``: a target (X) original vertex for every source (Z) original vertex."""
    from pyFM.functional import FunctionalMapping
    from pyFM.mesh import TriMesh

    from pgse_torch.mesh import prepare_mesh

    t0 = time.perf_counter()
    Xp = prepare_mesh(X, target_vertices)
    Zp = prepare_mesh(Z, target_vertices)
    mesh1 = TriMesh(Xp.vertices, Xp.faces)
    mesh2 = TriMesh(Zp.vertices, Zp.faces)
    fm = FunctionalMapping(mesh1, mesh2)
    fm.preprocess(n_descr=100, descr_type="WKS", subsample_step=2, k_process=200)
    fm.fit(K=30, w_descr=1, w_lap=0.1, w_dcomm=1, w_orient=1)
    fm.zoomout_refine(nit=16, step=5)
    p2p_21 = np.asarray(fm.get_p2p())  # for each mesh2 (source) vertex, a mesh1 (target) vertex
    dense = Xp.index[p2p_21[Zp.to_working]].astype(np.int64)
    return dense, time.perf_counter() - t0
