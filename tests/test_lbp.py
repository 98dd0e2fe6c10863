import subprocess
import sys

import numpy as np
import pytest
import torch

from pgse_torch.errors import ResourceError, ShapeError
from pgse_torch.lbp import brute_force_map, lbp_reference, max_product_lbp, parse_memory


def random_problem(K, L, edges, seed=0, B=1):
    g = torch.Generator().manual_seed(seed)
    pts = torch.rand(L, 2, generator=g)
    D = torch.cdist(pts, pts)
    unary = torch.randn(B, K, L, generator=g)
    a = torch.zeros(B, K, K)
    b = torch.zeros(B, K, K)
    for (k, l) in edges:
        av = -torch.rand(B, generator=g) * 20 - 1
        bv = torch.rand(B, generator=g) * 10
        a[:, k, l] = a[:, l, k] = av
        b[:, k, l] = b[:, l, k] = bv
    return unary, a, b, D


def explicit(unary, a, b, D, edges, i=0):
    return unary[i], {(k, l): a[i, k, l] * D * D + b[i, k, l] * D for (k, l) in edges}


@pytest.mark.parametrize("edges", [
    [(0, 1), (1, 2), (2, 3), (3, 4)],  # chain
    [(0, 1), (0, 2), (1, 3), (1, 4)],  # tree
])
@pytest.mark.parametrize("schedule", ["sequential", "synchronous"])
def test_exact_on_trees(edges, schedule):
    for seed in range(3):
        unary, a, b, D = random_problem(5, 4, edges, seed)
        res = max_product_lbp(unary, a, b, D, kernel="eager", schedule=schedule, tol=1e-6, max_iter=50, patience=50)
        assert bool(res.converged[0])
        u, pw = explicit(unary, a, b, D, edges)
        assert torch.equal(res.labels[0], brute_force_map(u, pw))


@pytest.mark.parametrize("schedule", ["sequential", "synchronous"])
@pytest.mark.parametrize("damping", [0.0, 0.5])
def test_loopy_matches_reference(schedule, damping):
    K, L = 6, 5
    edges = [(k, l) for k in range(K) for l in range(k + 1, K)]
    unary, a, b, D = random_problem(K, L, edges, seed=3)
    u, pw = explicit(unary, a, b, D, edges)
    for n in (1, 2, 5):
        res = max_product_lbp(unary, a, b, D, kernel="eager", schedule=schedule, damping=damping, tol=0,
                              max_iter=n, patience=100)
        bel, it = lbp_reference(u, pw, damping=damping, tol=0, max_iter=n, schedule=schedule)
        assert it == int(res.iterations[0]) == n
        got = res.last_beliefs[0] - res.last_beliefs[0].amax(1, keepdim=True)
        assert torch.allclose(got, bel - bel.amax(1, keepdim=True), atol=1e-3)

        def score(lab):
            return float(sum(u[k, lab[k]] for k in range(K)) + sum(p[lab[k], lab[l]] for (k, l), p in pw.items()))

        # the returned decoding is the best-scoring of the sweeps, never worse than the last one
        assert score(res.labels[0]) >= score(bel.argmax(1)) - 1e-3
        assert abs(score(res.labels[0]) - float(res.score[0])) < 1e-2


@pytest.mark.parametrize("round2", [False, True])
def test_chunking_is_bit_identical(round2):
    K, L = 8, 12
    edges = [(k, l) for k in range(K) for l in range(k + 1, K)]
    unary, a, b, D = random_problem(K, L, edges, seed=1, B=2)
    kw = {}
    if round2:  # per-marker domains into a 30-vertex distance matrix
        g = torch.Generator().manual_seed(1)
        pts = torch.rand(30, 2, generator=g)
        D = torch.cdist(pts, pts)
        kw = dict(domains=torch.randint(0, 30, (2, K, L), generator=g))
    base = max_product_lbp(unary, a, b, D, kernel="eager", max_memory="1GB", **kw)
    assert base.chunk_size == 2 * K  # everything in one chunk
    budget, seen = base.work_bytes, set()
    while True:  # shrink the budget until it is refused; every run must give the same bits
        try:
            res = max_product_lbp(unary, a, b, D, kernel="eager", max_memory=budget, **kw)
        except ResourceError:
            break
        assert res.work_bytes <= budget
        assert torch.equal(res.beliefs, base.beliefs)
        assert torch.equal(res.labels, base.labels)
        seen.add(res.chunk_size)
        budget = int(budget * 0.93)
    assert 1 in seen and len(seen) >= 4, seen


def test_batch_equals_single():
    K, L = 7, 9
    edges = [(k, l) for k in range(K) for l in range(k + 1, K)]
    unary, a, b, D = random_problem(K, L, edges, seed=2, B=3)
    batch = max_product_lbp(unary, a, b, D, kernel="eager")
    for i in range(3):
        one = max_product_lbp(unary[i:i + 1], a[i:i + 1], b[i:i + 1], D, kernel="eager")
        assert torch.equal(one.labels[0], batch.labels[i])
        assert torch.equal(one.beliefs[0], batch.beliefs[i])
        assert one.iterations[0] == batch.iterations[i]


def test_domains_and_masks():
    # round-2 form: per-marker domains into a bigger distance matrix, padded states masked
    K, L, N = 5, 4, 20
    g = torch.Generator().manual_seed(0)
    pts = torch.rand(N, 2, generator=g)
    G = torch.cdist(pts, pts)
    dom = torch.randint(0, N, (1, K, L), generator=g)
    mask = torch.ones(1, K, L, dtype=torch.bool)
    mask[0, 1, 3] = False
    unary = torch.randn(1, K, L, generator=g)
    a = -torch.rand(1, K, K, generator=g) * 5
    a = 0.5 * (a + a.transpose(1, 2))
    b = torch.zeros(1, K, K)
    res = max_product_lbp(unary, a, b, G, domains=dom, state_mask=mask, kernel="eager")
    assert res.labels[0, 1] != 3
    assert res.beliefs[0, 1, 3] < -1e20


def test_budget_too_small_is_refused():
    unary, a, b, D = random_problem(10, 10, [(0, 1)])
    with pytest.raises(ResourceError, match="over the budget"):
        max_product_lbp(unary, a, b, D, max_memory="1KB")


def test_shapes_checked():
    unary, a, b, D = random_problem(4, 5, [(0, 1)])
    with pytest.raises(ShapeError, match=r"\(B, K, K\)"):
        max_product_lbp(unary, a[:, :3], b, D)
    with pytest.raises(ShapeError, match="dist"):
        max_product_lbp(unary, a, b, D[:3])


def test_parse_memory():
    assert parse_memory("512MB") == 512 * 2**20
    assert parse_memory("2GiB") == 2 * 2**30
    assert parse_memory(1000) == 1000
    with pytest.raises(ValueError, match="512MB"):
        parse_memory("lots")


LARGE = r"""
import resource, torch, sys
from pgse_torch.lbp import max_product_lbp
torch.manual_seed(0)
B, K, L = 1, 100, 200          # full K*K*L*L float32 tensor: 1.6 GB
unary = torch.randn(B, K, L); a = -torch.rand(B, K, K) * 50; b = torch.rand(B, K, K) * 10
a = 0.5 * (a + a.transpose(1, 2)); b = 0.5 * (b + b.transpose(1, 2))
D = torch.rand(L, L); D = 0.5 * (D + D.T)
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
res = max_product_lbp(unary, a, b, D, max_memory=sys.argv[1], max_iter=1, kernel="eager")
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(res.work_bytes, after - before, res.chunk_size)
"""


@pytest.mark.slow
def test_memory_budget_holds_on_a_large_configuration():
    budget = 16 * 2**20  # the unchunked potentials would take 1.6 GB, 100 times the budget
    out = subprocess.run([sys.executable, "-c", LARGE, str(budget)], capture_output=True, text=True, check=True)
    work, growth, chunk = map(int, out.stdout.split())
    assert work <= budget
    assert chunk < 100  # really chunked: a sender's 100 receivers do not fit in one step
    assert growth <= budget + 32 * 2**20, f"peak RSS grew by {growth / 2**20:.0f} MiB for a {budget / 2**20:.0f} MiB budget"


@pytest.mark.slow
def test_compiled_kernel_matches_eager():
    pytest.importorskip("torch._inductor")
    K, L = 6, 16
    edges = [(k, l) for k in range(K) for l in range(k + 1, K)]
    unary, a, b, D = random_problem(K, L, edges, seed=4)
    eager = max_product_lbp(unary, a, b, D, kernel="eager")
    try:
        comp = max_product_lbp(unary, a, b, D, kernel="compiled")
    except Exception as exc:  # no compiler on this machine: the "auto" path falls back
        pytest.skip(f"torch.compile unavailable: {exc}")
    # bit-identical: "auto" switches kernels within a process without changing any label
    assert torch.equal(comp.labels, eager.labels)
    assert torch.equal(comp.beliefs, eager.beliefs)


def test_auto_falls_back_to_eager_without_the_native_sweep(monkeypatch):
    import pgse_torch._sweep as native
    import pgse_torch.lbp as lbp

    monkeypatch.delenv("PGSE_KERNEL", raising=False)
    monkeypatch.setattr(native, "AVAILABLE", False)
    assert lbp.resolve_kernel("auto") == "eager"
    with pytest.raises(RuntimeError, match="not built"):
        lbp.resolve_kernel("native")
    monkeypatch.setattr(native, "AVAILABLE", True)
    assert lbp.resolve_kernel("auto") == "native"
    assert lbp.resolve_kernel("auto", schedule="synchronous") == "eager"
    monkeypatch.setenv("PGSE_KERNEL", "eager")
    assert lbp.resolve_kernel("auto") == "eager"
    with pytest.raises(ValueError, match="kernel must be"):
        lbp.resolve_kernel("fast")


def _native_problem(B, K, L, seed, nx=None):
    g = torch.Generator().manual_seed(seed)
    unary = torch.randn(B, K, L, generator=g) * 3
    a = -torch.rand(B, K, K, generator=g) * 50
    b = torch.rand(B, K, K, generator=g) * 10
    a, b = 0.5 * (a + a.transpose(1, 2)), 0.5 * (b + b.transpose(1, 2))
    n = L if nx is None else nx
    D = torch.rand(n, n, generator=g)
    D = 0.5 * (D + D.T)
    D.fill_diagonal_(0)
    dom = None if nx is None else torch.randint(0, nx, (B, K, L), generator=g)
    mask = torch.rand(B, K, L, generator=g) > 0.3
    mask[..., 0] = True
    return unary, a, b, D, dom, mask


@pytest.fixture(params=["generic", "avx2"])
def native_build(request):
    """Each build of the native sweep in turn (the CPU picks one; the other is forced here): both
    must give eager's bits."""
    import pgse_torch._sweep as native

    if not native.AVAILABLE:
        pytest.skip("the native LBP sweep was not built")
    before = native.build()
    if native.build(request.param) != request.param:
        native.build(before)
        pytest.skip(f"this CPU cannot run the {request.param} build")
    yield request.param
    native.build(before)


@pytest.mark.parametrize("B,K,L,nx,padded,damping,budget,threads", [
    (1, 30, 40, None, False, 0.5, "1GB", 2),     # round 1
    (3, 15, 25, None, True, 0.5, "1GB", 2),      # padded states, meshes converging apart
    (2, 12, 16, 200, True, 0.3, "1GB", 1),       # round 2 (domains), another damping
    (2, 12, 16, 200, False, 0.0, "2MB", 3),      # no damping; a budget that makes eager chunk
])
def test_native_sweep_is_bit_identical_to_eager(B, K, L, nx, padded, damping, budget, threads, native_build):
    unary, a, b, D, dom, mask = _native_problem(B, K, L, seed=B * K + L, nx=nx)
    mask = mask if padded else None
    kw = dict(damping=damping, max_memory=budget, max_iter=40)
    ref = max_product_lbp(unary, a, b, D, dom, mask, kernel="eager", **kw)
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        res = max_product_lbp(unary, a, b, D, dom, mask, kernel="native", **kw)
    finally:
        torch.set_num_threads(before)
    for field in ("beliefs", "last_beliefs", "labels", "score", "iterations", "residual", "converged"):
        assert torch.equal(getattr(res, field), getattr(ref, field)), field
    assert int(ref.iterations.min()) > 1  # several sweeps really ran


@pytest.mark.parametrize("masked", ["none", "dense", "sparse", "held"])
def test_native_round1_pruning_is_bit_identical_on_crf_potentials(masked, native_build):
    """Round 1 as the matcher builds it (geodesic-like distances on a sphere, the CRF's sharp
    Gaussian pair terms from marker distances, some pairs without a term), where the native
    sweep skips most sender states by its bounds: the same bits as eager, sweep after sweep."""
    from pgse_torch.potentials import pairwise_coefficients

    g = torch.Generator().manual_seed(7)
    B, K, L = 2, 24, 150

    def sphere(n):
        p = torch.randn(n, 3, generator=g)
        return p / p.norm(dim=1, keepdim=True)

    def geodesic(p, q):
        return torch.arccos(torch.clamp(p @ q.T, -1, 1)) / torch.pi

    S = sphere(L)
    D = geodesic(S, S).float()
    D.fill_diagonal_(0)
    markers = torch.stack([sphere(K) for _ in range(B)])
    dz = torch.stack([geodesic(m, m) for m in markers]).float()
    a, b = pairwise_coefficients(dz)
    a[:, 0, 1] = a[:, 1, 0] = b[:, 0, 1] = b[:, 1, 0] = 0.0  # a pair without a term: the plain loop
    truth = torch.stack([geodesic(m, S) for m in markers])  # (B, K, L): near the marker is likely
    unary = (-(truth ** 2) / 0.02 + 0.5 * torch.randn(B, K, L, generator=g)).float()
    mask = None
    if masked == "held":  # one marker held, the others free (the orientation search's anchored starts),
        mask = torch.ones(B, K, L, dtype=torch.bool)
        mask[0, 3] = False
        mask[0, 3, 5] = True
        mask[1, :, 7] = False  # and a mesh whose markers all lack one state
    elif masked != "none":  # dense: most states valid (pruned); sparse: ~10 of 150, as the mode images'
        # guided masks (the valid states' lists), with a few markers dense among them (both paths meet)
        mask = torch.rand(B, K, L, generator=g) > (0.2 if masked == "dense" else 0.93)
        if masked == "sparse":
            mask[:, :3] = torch.rand(B, 3, L, generator=g) > 0.2
        mask[..., 0] = True
        mask[0, 3] = False
        mask[0, 3, 5] = True  # a held marker
        mask[1, 4] = False  # a marker without a valid state (every state stands in)
    for sweeps in (1, 2, 6):
        kw = dict(damping=0.5, max_iter=sweeps, tol=0.0, patience=100)
        ref = max_product_lbp(unary, a, b, D, None, mask, kernel="eager", **kw)
        res = max_product_lbp(unary, a, b, D, None, mask, kernel="native", **kw)
        for field in ("beliefs", "last_beliefs", "labels", "score"):
            assert torch.equal(getattr(res, field), getattr(ref, field)), (sweeps, field)


def test_round2_compact_blocks_change_nothing():
    """Round 2 from compact blocks (each pair's valid states only, both directions), or, where the
    budget does not hold them, through the domains: the same bits as eager either way."""
    import pgse_torch._sweep as native
    import pgse_torch.lbp as lbp

    if not native.AVAILABLE:
        pytest.skip("the native LBP sweep was not built")
    unary, a, b, D, dom, mask = _native_problem(2, 12, 16, seed=7, nx=200)
    mask[0, 3] = False  # a marker without a valid state: all of them count, in the blocks as in the sweep
    mask[1, 5, :10] = True  # and a prefix, as round 2's domains are
    mask[1, 5, 10:] = False
    ref = max_product_lbp(unary, a, b, D, dom, mask, kernel="eager", damping=0.5, max_iter=40)
    seen = set()
    for budget in ("1GB", "60KB"):
        p = lbp._Problem(unary, a, b, D, dom, mask, 0.5, budget, "native", "sequential")
        seen.add(p.blocks is not None)
        res = p.run(40, 1e-3, 5, 2)
        for field in ("beliefs", "labels", "score", "iterations", "residual"):
            assert torch.equal(getattr(res, field), getattr(ref, field)), (budget, field)
        assert p.work_bytes <= lbp.parse_memory(budget)
    assert seen == {True, False}


def test_round2_compact_blocks_hold_each_pair_once():
    import pgse_torch._sweep as native
    import pgse_torch.lbp as lbp

    if not native.AVAILABLE:
        pytest.skip("the native LBP sweep was not built")
    g = torch.Generator().manual_seed(3)
    D = torch.rand(50, 50, generator=g)
    dom = torch.randint(0, 50, (2, 5, 7), generator=g)
    mask = torch.rand(2, 5, 7, generator=g) > 0.4
    mask[0, 1] = False
    full = lbp._gather_blocks(D, dom)  # (B, K, K, L, L), what the torch kernels read
    for m in (None, mask):
        blocks, tblocks, offsets = native.gather_blocks(D.numpy(), dom.numpy(), None if m is None else m.numpy())
        assert offsets.shape == (2, 10)
        p = 0
        for k in range(5):
            for l in range(k + 1, 5):
                for bi in range(2):
                    xs = [x for x in range(7) if m is None or m[bi, k, x] or not m[bi, k].any()]
                    ys = [y for y in range(7) if m is None or m[bi, l, y] or not m[bi, l].any()]
                    o = offsets[bi, p]
                    blk = blocks[o:o + len(xs) * len(ys)].reshape(len(xs), len(ys))
                    assert np.array_equal(blk, full[bi, k, l][xs][:, ys].numpy())
                    assert np.array_equal(tblocks[o:o + blk.size].reshape(len(ys), len(xs)), blk.T)
                p += 1
    with pytest.raises(IndexError):
        native.gather_blocks(D.numpy(), (dom + 50).numpy())


def test_native_sweep_checks_its_arrays():
    import numpy as np

    import pgse_torch._sweep as native

    if not native.AVAILABLE:
        pytest.skip("the native LBP sweep was not built")
    m = np.zeros((1, 2, 2, 3), np.float64)  # wrong dtype: refused before any native code runs
    bel, ab, d = np.zeros((1, 2, 3), np.float32), np.zeros((1, 2, 2), np.float32), np.zeros((3, 3), np.float32)
    with pytest.raises(TypeError, match="float32"):
        native.sequential_sweep(m, bel, ab, ab, d, None, None, 0.5, np.zeros(1, np.int64), np.zeros(1, np.float32), 1)
