"""The native loops of the mesh code (``_native.c``, the extension ``pgse_torch.mesh._mesh_native``).

Each gives the bits of the numpy code it stands in for (``tests/test_mesh.py`` compares them);
where the extension was not built (no C compiler at install), :data:`LIB` is None and the
numpy code runs.
"""

from __future__ import annotations

import ctypes

import numpy as np

from .._extension import load_extension

__all__ = ["LIB", "unique_edges", "stable_buckets"]

_P, _I = ctypes.c_void_p, ctypes.c_int64


#: the native functions and their ctypes signatures
SIGNATURES = {
    "pgse_collapse_costs": (None, [_P, _P, _P, _P, _I, _P]),
    "pgse_pick_collapses": (_I, [_P, _I, _P, _P, _P, _P, _P, _I, _I, _P, _P]),
    "pgse_edge_links": (ctypes.c_int, [_P, _I, _I, _P, _P, _P]),
    "pgse_unique_edges": (_I, [_P, _I, _I, _P, _P, _P]),
    "pgse_stable_buckets": (ctypes.c_int, [_P, _I, _I, _P, _P]),
    "pgse_face_geometry": (None, [_P, _P, _I, _P, _P, _P]),
    "pgse_quadrics": (None, [_P, _P, _P, _I, _P, _P, _P, _I, _I, _P]),
    "pgse_collapse_ok": (None, [_P, _P, _P, _P, _P, _P, _P, _P, _P, _I, ctypes.c_double, ctypes.c_double, _P]),
}

LIB = load_extension("pgse_torch.mesh._mesh_native", SIGNATURES, "numpy")


def unique_edges(faces: np.ndarray, n: int):
    """:func:`~pgse_torch.mesh.topology.unique_edges` natively: ``(edges, face_edge, counts)``, or
    None where the extension is missing or a vertex id lies outside ``[0, n)``."""
    if LIB is None:
        return None
    f = np.ascontiguousarray(faces, np.int64)
    S = 3 * len(f)
    edges, face_edge, counts = np.empty((S, 2), np.int64), np.empty(S, np.int64), np.empty(S, np.int64)
    E = LIB.pgse_unique_edges(f.ctypes.data, len(f), int(n), edges.ctypes.data, face_edge.ctypes.data,
                              counts.ctypes.data)
    if E == -2:
        raise MemoryError("unique_edges could not allocate its working memory")
    if E < 0:
        return None
    return edges[:E].copy(), face_edge.reshape(-1, 3), counts[:E].copy()


def stable_buckets(values: np.ndarray, m: int):
    """``(order, ptr)``: ``order`` sorts ``values`` (integers in ``[0, m)``) stably, as
    ``np.argsort(values, kind="stable")``, and value ``v``'s positions are
    ``order[ptr[v]:ptr[v + 1]]``; None where the extension is missing or a value lies outside."""
    if LIB is None:
        return None
    v = np.ascontiguousarray(values, np.int64)
    order, ptr = np.empty(len(v), np.int64), np.empty(int(m) + 1, np.int64)
    rc = LIB.pgse_stable_buckets(v.ctypes.data, len(v), int(m), order.ctypes.data, ptr.ctypes.data)
    if rc == -2:
        raise MemoryError("stable_buckets could not allocate its working memory")
    return (order, ptr) if rc == 0 else None
