"""The native exact geodesic solver (pgse_torch/exact.py) against pygeodesic's MMP."""

import numpy as np
import pytest
import trimesh

from pgse_torch import exact
from pgse_torch.geodesics import GeodesicSolver
from pgse_torch.mesh import Mesh, prepare_mesh

pytestmark = pytest.mark.skipif(not exact.AVAILABLE, reason="the native geodesic extension is not built")


def sheet(n=21, noise=0.0, seed=0):
    xs = np.linspace(0, 1, n)
    gx, gy = np.meshgrid(xs, xs, indexing="ij")
    z = noise * np.random.default_rng(seed).standard_normal(gx.shape)
    v = np.stack([gx.ravel(), gy.ravel(), z.ravel()], 1)
    idx = np.arange(n * n).reshape(n, n)
    f = [(idx[i, j], idx[i + 1, j], idx[i + 1, j + 1]) for i in range(n - 1) for j in range(n - 1)]
    f += [(idx[i, j], idx[i + 1, j + 1], idx[i, j + 1]) for i in range(n - 1) for j in range(n - 1)]
    return v, np.array(f)


def holed_sphere(seed):
    """A bumpy sphere with 40 faces removed at random, cleaned as the matcher cleans (the removal
    leaves bow-tie vertices, which are split): boundaries everywhere, saddles from the bumps."""
    rng = np.random.default_rng(seed)
    s = trimesh.creation.icosphere(3)
    v = np.asarray(s.vertices) * (1 + 0.1 * rng.standard_normal((len(s.vertices), 1)))
    keep = np.ones(len(s.faces), bool)
    keep[rng.choice(len(s.faces), 40, replace=False)] = False
    p = prepare_mesh(Mesh(v, np.asarray(s.faces)[keep], name="holed"), None)
    return p.vertices, p.faces


def shapes():
    box = trimesh.creation.box().subdivide().subdivide()
    cyl = trimesh.creation.cylinder(0.5, 2.0, sections=30).subdivide()
    torus = trimesh.creation.torus(1.0, 0.3, 40, 20)
    sphere = trimesh.creation.icosphere(3)
    return {
        "sphere": (sphere.vertices, sphere.faces),
        "box": (box.vertices, box.faces),
        "cylinder": (cyl.vertices, cyl.faces),
        "torus": (torus.vertices, torus.faces),
        "flat sheet": sheet(),
        "bumpy sheet": sheet(noise=0.05),
        "holed sphere 0": holed_sphere(0),
        "holed sphere 1": holed_sphere(1),
    }


@pytest.mark.parametrize("name", list(shapes()))
def test_native_fields_equal_pygeodesic_to_rounding(name):
    v, f = (np.ascontiguousarray(x) for x in shapes()[name])
    native = GeodesicSolver(v, f, native=True, name=name)
    mmp = GeodesicSolver(v, f, native=False, name=name)
    size = np.linalg.norm(v.max(0) - v.min(0))
    for source in range(0, len(v), max(1, len(v) // 25)):
        d, r = native.distances(source), mmp.distances(source)
        assert d[source] == 0.0
        assert np.max(np.abs(d - r)) <= 1e-12 * size, (name, source)


def test_flat_sheet_distances_are_euclidean():
    v, f = sheet(15)
    d = GeodesicSolver(v, f, native=True).distances(7)
    assert np.allclose(d, np.linalg.norm(v - v[7], axis=1), rtol=0, atol=1e-12)


def test_unreachable_vertices_are_an_error():
    v1, f1 = sheet(5)
    v = np.concatenate([v1, v1 + [0, 0, 5]])
    f = np.concatenate([f1, f1 + len(v1)])
    solver = GeodesicSolver(v, f, native=True, name="two sheets")
    with pytest.raises(Exception, match="two sheets: 25 vertices unreachable"):
        solver.distances(0)


def test_the_fallback_is_pygeodesic(monkeypatch):
    monkeypatch.setattr(exact, "AVAILABLE", False)
    v, f = sheet(7)
    solver = GeodesicSolver(v, f)
    assert solver._native is None
    assert np.allclose(solver.distances(3), np.linalg.norm(v - v[3], axis=1), atol=1e-12)
    with pytest.raises(RuntimeError, match="not built"):
        GeodesicSolver(v, f, native=True)
