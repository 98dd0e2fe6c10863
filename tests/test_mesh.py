import numpy as np
import pytest
import trimesh

from pgse_torch import Mesh, MeshError, load_mesh, prepare_mesh, simplify_mesh
from pgse_torch.mesh import check_manifold, face_areas, mesh_topology, nearly_closed
from pgse_torch.mesh.topology import used_vertices
from pgse_torch.synthetic import hand


def sphere(sub=3):
    s = trimesh.creation.icosphere(sub)
    return Mesh(s.vertices, s.faces, "sphere")


def test_clean_mesh_is_untouched():
    m = sphere(2)
    p = prepare_mesh(m)
    assert p.repairs == []
    assert np.array_equal(p.index, np.arange(m.num_vertices))
    assert np.array_equal(p.to_working, np.arange(m.num_vertices))
    assert np.allclose(p.vertices, m.vertices)


def test_duplicate_vertices_are_merged_with_map():
    m = sphere(1)
    v = np.concatenate([m.vertices, m.vertices[:5]])
    f = m.faces.copy()
    # faces now use the duplicates for some corners
    f[f < 5] += len(m.vertices)
    p = prepare_mesh(Mesh(v, f, "dups"))
    assert any("duplicate vertex" in r for r in p.repairs)
    assert p.num_vertices == m.num_vertices
    # every original vertex maps to a working vertex at the same place
    assert np.allclose(p.vertices[p.to_working], v)


def test_duplicates_keep_the_first_vertex_of_each_group():
    """Each group of coincident vertices is represented by its lowest id, wherever the copies lie
    (the working vertex's original id), and the unused ids are left out."""
    m = sphere(1)
    n = m.num_vertices
    v = np.concatenate([m.vertices[[7, 3]], m.vertices, m.vertices[[3]]])  # copies before and after
    f = m.faces + 2
    f[f == 9] = 0   # vertex 7 used through its copy at id 0 only
    f[f == 5] = n + 2  # vertex 3 used through its copy after the others only
    p = prepare_mesh(Mesh(v, f, "dups"))
    assert p.num_vertices == n
    # groups {0, 9} and {1, 5, n + 2}: represented by 0 and 1
    assert {0, 1} <= set(p.index.tolist()) and not {5, 9, n + 2} & set(p.index.tolist())
    assert np.allclose(p.vertices[p.to_working], v)


def test_used_vertices_is_unique_of_the_faces():
    rng = np.random.default_rng(0)
    for n in (1, 7, 500):
        f = rng.integers(0, n, size=(rng.integers(1, 300), 3))
        assert np.array_equal(used_vertices(f, n), np.unique(f))


def test_degenerate_and_duplicate_faces_dropped():
    m = sphere(1)
    f = np.concatenate([m.faces, m.faces[:3], [[0, 0, 1]]])
    p = prepare_mesh(Mesh(m.vertices, f, "faces"))
    assert len(p.faces) == len(m.faces)
    assert any("duplicate face" in r for r in p.repairs)
    assert any("degenerate" in r for r in p.repairs)


def test_bowtie_vertex_is_split_keeping_ids():
    # two tetrahedra sharing one vertex (0): a pinch
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [-1, 0, 0], [0, -1, 0], [0, 0, -1]], float)
    t1 = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
    t2 = [[0, 4, 5], [0, 6, 4], [0, 5, 6], [4, 6, 5]]
    m = Mesh(v, np.array(t1 + t2), "bowtie")
    assert len(mesh_topology(m.vertices, m.faces).bowtie_vertices) == 1
    with pytest.raises(MeshError, match="bow-tie"):
        check_manifold(m.vertices, m.faces, "bowtie")
    p = prepare_mesh(m, keep_components="largest")
    assert any("bow-tie" in r for r in p.repairs)
    assert mesh_topology(p.vertices, p.faces).is_manifold


def test_nonmanifold_edge_refused_with_name():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.raises(MeshError, match=r"fin\.off: .*non-manifold edge"):
        prepare_mesh(Mesh(v, f, "fin.off"))


def test_components_keep_largest():
    a = sphere(2)
    b = sphere(1)
    v = np.concatenate([a.vertices, b.vertices * 0.3 + 5])
    f = np.concatenate([a.faces, b.faces + len(a.vertices)])
    p = prepare_mesh(Mesh(v, f, "two"))
    assert p.num_vertices == a.num_vertices
    assert any("components" in r for r in p.repairs)
    assert p.to_working.shape == (len(v),) and p.to_working.min() >= 0


def test_orientation_repaired_and_outward():
    m = sphere(2)
    f = m.faces.copy()
    f[::3] = f[::3, ::-1]
    p = prepare_mesh(Mesh(m.vertices, f, "mixed"))
    assert any("re-oriented" in r for r in p.repairs)
    tm = trimesh.Trimesh(p.vertices, p.faces, process=False)
    assert tm.is_winding_consistent and tm.volume > 0


@pytest.mark.parametrize("problem,mesh", [
    ("NaN", Mesh(np.array([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]]), np.array([[0, 1, 2]]), "nan")),
    ("no faces", Mesh(np.zeros((3, 3)), np.zeros((0, 3), int), "empty")),
    ("coincide", Mesh(np.ones((3, 3)), np.array([[0, 1, 2]]), "point")),
    ("positive area", Mesh(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]]), np.array([[0, 1, 2], [1, 2, 3]]), "line")),
    ("face indices", Mesh(np.zeros((3, 3)), np.array([[0, 1, 5]]), "range")),
])
def test_refused_inputs(problem, mesh):
    with pytest.raises(MeshError, match=f"{mesh.name}: .*{problem}"):
        prepare_mesh(mesh)


def test_load_mesh_errors(tmp_path):
    with pytest.raises(MeshError, match="does not exist"):
        load_mesh(tmp_path / "missing.off")
    (tmp_path / "empty.off").write_text("")
    with pytest.raises(MeshError, match="empty.off: file is empty"):
        load_mesh(tmp_path / "empty.off")
    (tmp_path / "junk.off").write_text("this is not a mesh\n")
    with pytest.raises(MeshError, match="junk.off"):
        load_mesh(tmp_path / "junk.off")


def _off_text(v, f, header="OFF\n", face_prefix="3 "):
    return header + f"{len(v)} {len(f)} 0\n" + "".join(" ".join(repr(float(x)) for x in p) + "\n" for p in v) + \
        "".join(face_prefix + " ".join(str(int(i)) for i in t) + "\n" for t in f)


def test_triangle_off_read_as_trimesh_reads_it(tmp_path):
    """The fast OFF reader gives trimesh's arrays, bit for bit; files it does not take (comments,
    quads, counts that do not match, another header) still load through trimesh or fail with a
    MeshError naming the file."""
    from pgse_torch.mesh.io import _read_triangle_off

    m = sphere(2)
    rng = np.random.default_rng(0)
    v = m.vertices + rng.normal(scale=1e-3, size=m.vertices.shape)
    path = tmp_path / "plain.off"
    path.write_text(_off_text(v, m.faces))
    assert _read_triangle_off(str(path)) is not None
    fast = load_mesh(path)
    slow = trimesh.load(path, process=False, force="mesh")
    assert fast.vertices.tobytes() == np.asarray(slow.vertices, np.float64).tobytes()
    assert np.array_equal(fast.faces, slow.faces) and fast.faces.dtype == np.int64
    # a comment: trimesh reads it
    path = tmp_path / "comment.off"
    path.write_text("OFF\n# made by hand\n" + _off_text(v, m.faces, header=""))
    assert _read_triangle_off(str(path)) is None
    assert np.array_equal(load_mesh(path).faces, m.faces)
    # quads: trimesh splits them into triangles
    path = tmp_path / "quad.off"
    path.write_text("OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n")
    assert _read_triangle_off(str(path)) is None
    assert load_mesh(path).faces.shape == (2, 3)
    # fewer faces than declared: not taken here; whatever trimesh makes of it, a Mesh or a MeshError
    path = tmp_path / "short.off"
    path.write_text(_off_text(v, m.faces)[: -40])
    assert _read_triangle_off(str(path)) is None
    try:
        load_mesh(path)
    except MeshError as exc:
        assert "short.off" in str(exc)


def test_load_keeps_vertex_order(tmp_path):
    m = sphere(1)
    path = tmp_path / "s.ply"
    trimesh.Trimesh(m.vertices, m.faces, process=False).export(path)
    back = load_mesh(path)
    assert np.allclose(back.vertices, m.vertices) and np.array_equal(back.faces, m.faces)


@pytest.mark.parametrize("make", [lambda: sphere(4), lambda: hand(0.05)[0]])
def test_simplify_keeps_topology(make):
    m = make()
    before = mesh_topology(m.vertices, m.faces)
    v, f, kept, collapse = simplify_mesh(m.vertices, m.faces, 400)
    after = mesh_topology(v, f)
    assert len(v) == 400
    assert after.is_manifold
    assert after.euler == before.euler
    assert after.components == before.components
    assert (after.boundary_edges > 0) == (before.boundary_edges > 0)
    assert np.allclose(v, m.vertices[kept])  # kept vertices stay where they were
    assert collapse.min() >= 0 and collapse.max() < len(v)
    check_manifold(v, f)  # safe for pygeodesic
    assert np.all(face_areas(v, f) > 0)
    # surface area roughly preserved
    assert abs(face_areas(v, f).sum() / face_areas(m.vertices, m.faces).sum() - 1) < 0.05


@pytest.mark.parametrize("make", [lambda: sphere(4), lambda: hand(0.05)[0]])
def test_native_mesh_loops_are_bit_identical_to_numpy(make, monkeypatch):
    """The mesh code's native loops (mesh/_native.c) give numpy's bits: unique edges, the stable
    corner order, the collapse costs, the faces' geometry and the collapse checks, the adjacency
    counts, and so the whole simplified mesh (a sphere; a hand, with a boundary)."""
    import pgse_torch.mesh._native as N
    import pgse_torch.mesh.simplify as S
    from pgse_torch.mesh.topology import unique_edges

    if N.LIB is None:
        pytest.skip("the native mesh loops are not built (no C compiler at install)")
    m = make()
    rng = np.random.default_rng(0)
    v = m.vertices + rng.normal(scale=1e-3, size=m.vertices.shape)
    f = m.faces[rng.permutation(len(m.faces))]  # edges in no particular order
    n = len(v)
    q = S._quadrics(v, f)
    q += rng.normal(size=q.shape)  # any quadrics: the same operations in the same order
    u, w, _ = S._collapse_directions(f, n)
    assert np.array_equal(S._collapse_costs(v, q, u, w), S._collapse_costs(v, q, u, w, native=False))
    geometry = S._geometry(v, f)
    for a, b in zip(geometry, S._geometry(v, f, native=False)):
        assert a.tobytes() == b.tobytes()
    corners = S._corner_index(f, n)
    uu, ww = np.r_[u, rng.integers(0, n, 50)], np.r_[w, rng.integers(0, n, 50)]  # also non-edges
    assert np.array_equal(S._collapse_ok(v, f, corners, geometry, uu, ww),
                          S._collapse_ok(v, f, corners, geometry, uu, ww, native=False))
    edges = unique_edges(f, n)[0]
    (ip, ix), common = S._edge_links(edges, n)
    (ip0, ix0), common0 = S._edge_links(edges, n, native=False)
    assert np.array_equal(common, common0) and np.array_equal(ip, ip0)
    assert all(np.array_equal(np.sort(ix[ip[i]:ip[i + 1]]), np.sort(ix0[ip0[i]:ip0[i + 1]])) for i in range(n))
    fast = [unique_edges(g, n) for g in (f, np.r_[f, f[:7], f[:3, ::-1]])]  # also repeated sides
    order, ptr = S._corner_index(f, n)
    native = simplify_mesh(v, f, 300)
    assert N.unique_edges(np.r_[f, [[0, 1, n]]], n) is None  # a vertex id out of range: numpy's turn
    monkeypatch.setattr(N, "LIB", None)
    monkeypatch.setattr(S, "_NATIVE", None)
    for got, g in zip(fast, (f, np.r_[f, f[:7], f[:3, ::-1]])):
        for a, b in zip(got, unique_edges(g, n)):
            assert a.dtype == b.dtype and np.array_equal(a, b)
    for a, b in zip((order, ptr), S._corner_index(f, n)):
        assert np.array_equal(a, b)
    for a, b in zip(native, simplify_mesh(v, f, 300)):
        assert np.array_equal(a, b)


def test_quadrics_add_every_term_in_turn():
    """The quadrics (natively, or one np.bincount per entry) are the sums np.add.at makes, bit for
    bit: each face's term at its three corners, then each boundary side's at its two ends."""
    import pgse_torch.mesh.simplify as S
    from pgse_torch.mesh.topology import unique_edges

    m, _ = hand(0.05)
    v, f = m.vertices, m.faces
    a, b = v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
    nrm = np.cross(a, b)
    area2 = np.linalg.norm(nrm, axis=1)
    nrm = nrm / np.maximum(area2, 1e-300)[:, None]
    p = np.concatenate([nrm, -np.einsum("ij,ij->i", nrm, v[f[:, 0]])[:, None]], 1)
    q = np.zeros((len(v), 4, 4))
    for j in range(3):
        np.add.at(q, f[:, j], 0.5 * area2[:, None, None] * p[:, :, None] * p[:, None, :])
    sides = f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    _, face_edge, counts = unique_edges(f, len(v))
    bnd = counts[face_edge.reshape(-1)] == 1
    assert bnd.any()  # the hand has a boundary
    s = sides[bnd]
    e = v[s[:, 1]] - v[s[:, 0]]
    bn = np.cross(e, nrm[np.nonzero(bnd)[0] // 3])
    bn = bn / np.maximum(np.linalg.norm(bn, axis=1), 1e-300)[:, None]
    bp = np.concatenate([bn, -np.einsum("ij,ij->i", bn, v[s[:, 0]])[:, None]], 1)
    for j in range(2):
        np.add.at(q, s[:, j], 10.0 * (np.linalg.norm(e, axis=1) ** 2)[:, None, None] * bp[:, :, None] * bp[:, None, :])
    assert S._quadrics(v, f).tobytes() == q.tobytes()
    assert S._quadrics(v, f, native=False).tobytes() == q.tobytes()


def test_prepare_with_target_maps_every_vertex():
    m, _ = hand(0.05)
    p = prepare_mesh(m, target_vertices=300)
    assert p.num_vertices == 300
    assert p.to_working.shape == (m.num_vertices,)
    # each original vertex is represented by a nearby working vertex
    dist = np.linalg.norm(p.vertices[p.to_working] - m.vertices, axis=1)
    assert dist.max() < 0.6
    assert np.array_equal(p.index, np.arange(m.num_vertices)[p.index])


def test_inward_closed_mesh_is_turned_outward():
    m = sphere(2)
    p = prepare_mesh(Mesh(m.vertices, m.faces[:, ::-1], "inward"))
    assert any("re-oriented" in r for r in p.repairs)
    assert trimesh.Trimesh(p.vertices, p.faces, process=False).volume > 0


def test_open_sheet_keeps_its_orientation():
    m, _ = hand(0.2)
    for faces in (m.faces, m.faces[:, ::-1]):
        p = prepare_mesh(Mesh(m.vertices, faces, "sheet"))
        assert np.array_equal(p.faces, faces)


def test_nearly_closed_tells_a_body_with_a_pinhole_from_a_holed_one():
    sphere = trimesh.creation.icosphere(subdivisions=3)
    v, f = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    assert nearly_closed(v, f)
    assert nearly_closed(v, f[1:])  # one face missing: a pinhole
    top = v[f].mean(axis=1)[:, 2] > 0.6  # a cap of ~20% of the area cut away
    assert not nearly_closed(v, f[~top])
    m, _ = hand(0.2)
    assert not nearly_closed(m.vertices, m.faces)  # an open sheet


def test_the_integer_keys_give_unique_rows_as_numpy_does():
    """Duplicate faces and bow-tie fans are found through one integer key per row: the same
    rows, order, first indices and inverse as ``np.unique(..., axis=0)``."""
    from pgse_torch.mesh.prepare import _unique_rows
    from pgse_torch.mesh.topology import vertex_fans

    rng = np.random.default_rng(0)
    rows = rng.integers(0, 40, size=(500, 3))
    rows[100:120] = rows[:20]  # repeated rows: the first occurrence must be reported
    want, want_first = np.unique(rows, axis=0, return_index=True)
    got, got_first = _unique_rows(rows, return_index=True)
    assert np.array_equal(got, want) and np.array_equal(got_first, want_first)
    vertex, fan = rng.integers(0, 50, size=900), rng.integers(0, 7, size=900)
    want, want_inv = np.unique(np.stack([vertex, fan], 1), axis=0, return_inverse=True)
    got, got_inv = vertex_fans(vertex, fan, return_inverse=True)
    assert np.array_equal(got, want) and np.array_equal(got_inv, want_inv.reshape(-1))
    assert np.array_equal(vertex_fans(vertex, fan), want)
