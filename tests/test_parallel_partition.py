"""Recursive coordinate bisection and its Partition (dem_core.parallel.partition).

Reference: Berger & Bokhari (1987), recursive coordinate bisection; the boxes
tile space (half-open, outer faces infinite), so every point has one owner.
"""
import numpy as np
import pytest

from coupling.io import read_checkpoint, write_checkpoint
from dem_core.parallel import Partition, rcb_partition


def _points(n, seed=0, scale=(3.0, 1.0, 1.0)):
    return np.random.default_rng(seed).random((n, 3)) * np.asarray(scale)


def _box_distance(part, x):
    """Brute force: distance of each point to each (closed) box, shape (n, P)."""
    out = np.maximum(0.0, np.maximum(part.lo[None] - x[:, None], x[:, None] - part.hi[None]))
    return np.sqrt((out ** 2).sum(axis=-1))


def _leaves_below(part, node):
    if part.axis[node] == -1:
        return 1
    return _leaves_below(part, part.left[node]) + _leaves_below(part, part.right[node])


@pytest.mark.parametrize("n_parts", [1, 2, 3, 4, 5, 7, 8])
def test_rcb_boxes_tile_space_and_balance(n_parts):
    """Each point lies in the box locate names, boxes tile space, counts balanced.

    1000 distinct random points: each bisection rounds its quantile to the
    nearest point, so a part is off its share n/P by less than one point per
    level (log2(8) = 3 levels): |count - n/P| <= 3.
    """
    x = _points(1000)
    part = rcb_partition(x, n_parts)
    owner = part.locate(x)
    assert owner.dtype == np.int32 and owner.shape == (1000,)
    assert np.all((x >= part.lo[owner]) & (x < part.hi[owner]))
    counts = part.counts(owner)
    assert counts.sum() == 1000
    assert np.all(np.abs(counts - 1000 / n_parts) <= 3)
    assert part.imbalance(counts) == pytest.approx(counts.max() / counts.mean() - 1)
    # tiling: random probes far outside the points too are in exactly one closed-open box
    probe = np.random.default_rng(1).normal(0.0, 5.0, (2000, 3))
    inside = np.all((probe[:, None] >= part.lo[None]) & (probe[:, None] < part.hi[None]), axis=-1)
    assert np.all(inside.sum(axis=1) == 1)
    assert np.array_equal(np.argmax(inside, axis=1), part.locate(probe))


@pytest.mark.parametrize("n_parts", [3, 5, 6, 7])
def test_rcb_halves_floor_and_ceil(n_parts):
    """A node of k parts sends floor(k/2) parts below the cut and ceil(k/2) above."""
    part = rcb_partition(_points(500, seed=2), n_parts)
    for node in np.flatnonzero(part.axis != -1):
        k = _leaves_below(part, node)
        assert _leaves_below(part, part.left[node]) == k // 2
        assert _leaves_below(part, part.right[node]) == k - k // 2


def test_rcb_cuts_longest_extent_midway():
    """The root cut is along the longest axis (x here, 3x longer), midway between
    the two points it separates, with half the points on each side."""
    x = _points(101, seed=3)
    part = rcb_partition(x, 2)
    assert part.axis[0] == 0
    xs = np.sort(x[:, 0])
    below = int(np.sum(x[:, 0] < part.cut[0]))
    assert below in (50, 51)
    assert part.cut[0] == 0.5 * (xs[below - 1] + xs[below])


def test_rcb_same_partition_whatever_the_order():
    """Every rank must derive the same boxes: the partition of distinct points does
    not depend on their order (bit for bit)."""
    x = _points(777, seed=4)
    perm = np.random.default_rng(5).permutation(777)
    a, b = rcb_partition(x, 5), rcb_partition(x[perm], 5)
    assert np.array_equal(a.lo, b.lo) and np.array_equal(a.hi, b.hi)
    assert np.array_equal(a.locate(x)[perm], b.locate(x[perm]))


def test_rcb_weights_balance_the_weight():
    """Points twice as heavy on the left half: the two parts carry equal weight
    (within the largest weight, the granularity of a cut), not equal counts."""
    x = _points(2000, seed=6, scale=(1.0, 0.2, 0.2))
    w = np.where(x[:, 0] < 0.5, 2.0, 1.0)
    part = rcb_partition(x, 2, w)
    owner = part.locate(x)
    sums = np.bincount(owner, weights=w, minlength=2)
    assert abs(sums[0] - sums[1]) <= 2.0 * w.max()
    assert part.counts(owner)[0] < part.counts(owner)[1]


@pytest.mark.parametrize("n_parts", [2, 3, 4])
def test_rcb_never_splits_equal_coordinates(n_parts):
    """A simple cubic lattice has whole planes of equal coordinates: cuts fall
    between planes, so no part is empty and locate gives the points their part
    (the plane granularity, 1/10 of the points, bounds the imbalance)."""
    g = np.arange(10) * 1e-3
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    part = rcb_partition(x, n_parts)
    counts = part.counts(part.locate(x))
    assert counts.min() > 0 and counts.sum() == 1000
    assert np.all(np.isin(part.cut[part.axis != -1], g) == False)  # noqa: E712
    assert np.all(np.abs(counts - 1000 / n_parts) <= 100)


def test_grid_partition_cells():
    """grid=(3, 2, 1): a regular grid of the bounding box, part (ix * gy + iy) * gz + iz."""
    x = _points(3000, seed=7, scale=(3.0, 2.0, 1.0))
    part = rcb_partition(x, 6, grid=(3, 2, 1))
    lo, hi = x.min(axis=0), x.max(axis=0)
    cell = np.minimum(((x - lo) / (hi - lo) * [3, 2, 1]).astype(int), [2, 1, 0])
    expected = (cell[:, 0] * 2 + cell[:, 1]) * 1 + cell[:, 2]
    assert np.array_equal(part.locate(x), expected)
    assert np.allclose(part.hi[0, :2], lo[:2] + (hi[:2] - lo[:2]) / [3, 2])


@pytest.mark.parametrize("n_parts", [2, 3, 8])
def test_neighbours_vs_brute_force(n_parts):
    """neighbours lists exactly the other boxes within reach (closest-point
    distance, brute force over all boxes), ascending, for scalar and per-point reach."""
    rng = np.random.default_rng(8)
    x = _points(600, seed=9)
    part = rcb_partition(x, n_parts)
    owner = part.locate(x)
    dist = _box_distance(part, x)
    for reach in (0.0, 0.07, rng.random(600) * 0.4):
        ptr, parts = part.neighbours(x, reach)
        assert ptr.dtype == np.int64 and parts.dtype == np.int32 and ptr[-1] == len(parts)
        near = dist <= np.broadcast_to(reach, (600,))[:, None]
        near[np.arange(600), owner] = False
        for i in range(600):
            assert np.array_equal(parts[ptr[i]:ptr[i + 1]], np.flatnonzero(near[i]))
    # a point on a cut is owned by the upper box and is at distance 0 from the lower one
    on_cut = np.array([[part.cut[0] if part.axis[0] == 0 else 1.5, 0.5, 0.5]])
    if part.axis[0] == 0:
        ptr, parts = part.neighbours(on_cut, 0.0)
        assert len(parts) >= 1 and part.locate(on_cut)[0] not in parts


def test_partition_tree_roundtrip(tmp_path):
    """to_tree is a checkpoint state tree; from_tree of what HDF5 gave back locates alike."""
    x = _points(400, seed=10)
    part = rcb_partition(x, 5)
    write_checkpoint(tmp_path / "p.h5", {"partition": part.to_tree()}, kind="test")
    back = Partition.from_tree(read_checkpoint(tmp_path / "p.h5", kind="test")["partition"])
    assert back.n_parts == 5
    assert np.array_equal(back.lo, part.lo) and np.array_equal(back.hi, part.hi)
    assert np.array_equal(back.locate(x), part.locate(x))


def test_imbalance_values():
    """max / mean - 1: 0 for equal counts, 1 when one of two parts holds everything."""
    assert Partition.imbalance([5, 5, 5]) == 0.0
    assert Partition.imbalance([10, 0]) == 1.0
    assert Partition.imbalance([0, 0]) == 0.0
