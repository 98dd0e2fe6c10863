"""The nearest-neighbour pass (pgse_torch.nearest) gives torch.cdist's argmin and min, bit for bit."""

import pytest
import torch

from pgse_torch import nearest

needs_native = pytest.mark.skipif(not nearest.AVAILABLE, reason="the _nearest_native extension is not built")


def _problem(seed: int, n: int = 300, m: int = 400, k: int = 24, groups: int = 3):
    g = torch.Generator().manual_seed(seed)
    q = torch.randn(n, k, generator=g)
    t = torch.randn(groups * m, k, generator=g)
    t[5] = t[17]  # exact ties: the first of equal targets must win
    q[3] = t[40]  # a query on a target: squared distance ~0, may round below 0 (clamped)
    t[m + 9] = q[8]
    return q, t


def test_the_padded_product_is_cdists():
    q, t = _problem(0)
    d = (nearest.padded_queries(q) @ nearest.padded_targets(t).mT).clamp_min_(0).sqrt_()
    assert torch.equal(d, torch.cdist(q, t))


@needs_native
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_nearest_in_groups_is_cdists_argmin(seed):
    q, t = _problem(seed)
    groups = 3
    expect = torch.cdist(q, t).view(len(q), groups, -1).argmin(dim=2)
    for chunk in (7, 64, 256, 1000):
        assert torch.equal(nearest.nearest_in_groups(q, t, groups, chunk), expect)


@needs_native
def test_nearest_distances_is_cdists_min():
    q, t = _problem(3)
    expect = torch.cdist(q, t).min(dim=1).values
    assert torch.equal(nearest.nearest_distances(q, t, chunk=100), expect)


@needs_native
def test_both_builds_find_the_first_minimum_of_the_roots():
    """Squared distances whose roots tie although the squares differ by an ulp: torch's argmin of
    the roots takes the first, and so must both builds; negatives count as 0, a NaN wins."""
    base = torch.full((2, 3, 37), 5.0)
    base[0, 0, 20] = 4.0
    base[0, 0, 30] = torch.nextafter(torch.tensor(4.0), torch.tensor(5.0))  # same root as 4.0? checked below
    base[0, 0, 10] = torch.nextafter(torch.tensor(4.0), torch.tensor(5.0))
    base[0, 1, 33] = -1e-7  # clamped to 0: the minimum
    base[0, 1, 35] = 0.0
    base[1, 0, 12] = float("nan")
    base[1, 0, 3] = 0.5
    base[1, 2, :] = float("inf")
    d = base.reshape(2, -1).contiguous()
    roots = d.clamp_min(0).sqrt().view(2, 3, 37)
    expect_index, expect_value = roots.argmin(dim=2), roots.min(dim=2).values
    for use in (0, 1):
        index, value = nearest.native_groups(d, 3, use)
        assert torch.equal(index, expect_index)
        finite = ~torch.isnan(expect_value)
        assert torch.equal(value.sqrt()[finite], expect_value[finite])
    assert expect_index[0, 0] == 10 and expect_index[0, 1] == 33 and expect_index[1, 0] == 12


def test_small_problems_take_cdists_direct_path():
    """cdist computes distances directly (other bits) for at most 25 rows on both sides: there the
    torch expression runs, so the answer is cdist's either way."""
    q, t = torch.randn(10, 5), torch.randn(20, 5)
    assert torch.equal(nearest.nearest_in_groups(q, t, 2), torch.cdist(q, t).view(10, 2, 10).argmin(dim=2))
    assert torch.equal(nearest.nearest_distances(q, t), torch.cdist(q, t).min(dim=1).values)
