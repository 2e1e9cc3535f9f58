"""Tests of dem_core.packing and dem_core.measures_geometry.

References are exact: brute-force pair distances, the sphere and cap volumes,
symmetric fractions of a sphere (1/2, 1/4, 1/8), additivity of volume over a
partition of space, and the simple cubic solid fraction pi/6.
"""
import math
import re

import numpy as np
import pytest
from scipy.spatial import cKDTree

from dem_core.measures_geometry import porosity_in_box, sphere_volume_in_box
from dem_core.packing import (
    place_by_random_sequential_addition,
    random_cloud,
    regular_lattice,
    spatial_order,
)

LO = np.zeros(3)
HI = np.array([12.0, 10.0, 8.0])
BOX_VOLUME = float(np.prod(HI - LO))

#: quadrature error of the multi-face path, relative to the sphere volume
#: (the documented accuracy is ~1e-12; measured errors are a few 1e-15)
QUADRATURE_RTOL = 1e-12


def sphere_volume(r):
    return 4.0 / 3.0 * math.pi * np.asarray(r) ** 3


def cap_volume(h, r):
    return math.pi * h * h * (3.0 * r - h) / 3.0


def assert_valid_packing(centers, radii, lo, hi):
    """No overlap (brute force over all pairs within 2 r_max) and all inside the box."""
    assert centers.shape == (radii.size, 3) and centers.dtype == np.float64
    assert centers.flags.c_contiguous and radii.flags.c_contiguous
    # 1e-12 relative slack: touching spheres of a lattice differ by round-off
    slack = 1e-12 * radii.max()
    assert np.all(centers - radii[:, None] >= lo - slack)
    assert np.all(centers + radii[:, None] <= hi + slack)
    pairs = cKDTree(centers).query_pairs(2.0 * radii.max(), output_type="ndarray")
    if pairs.size:
        distance = np.linalg.norm(centers[pairs[:, 0]] - centers[pairs[:, 1]], axis=1)
        gap = distance - radii[pairs[:, 0]] - radii[pairs[:, 1]]
        assert gap.min() >= -slack


# --------------------------------------------------------------------------- random_cloud
def test_cloud_no_overlap_inside_box():
    centers, radii = random_cloud(LO, HI, n=1500, radius=0.25, seed=3)
    assert radii.shape == (1500,) and np.all(radii == 0.25)
    assert_valid_packing(centers, radii, LO, HI)


def test_cloud_no_overlap_brute_force_all_pairs():
    centers, radii = random_cloud(LO, HI, n=800, radius_range=(0.1, 0.6), seed=4)
    distance = np.linalg.norm(centers[:, None, :] - centers[None, :, :], axis=2)
    contact = radii[:, None] + radii[None, :]
    np.fill_diagonal(distance, np.inf)
    assert np.all(distance >= contact)


@pytest.mark.parametrize("kwargs", [
    dict(radius=0.3),
    dict(radius_range=(0.1, 0.5), distribution="uniform"),
    dict(radius_range=(0.1, 0.5), distribution="uniform_volume"),
])
def test_cloud_porosity_within_half_a_sphere_of_target(kwargs):
    # the count is the one whose total volume is closest to (1 - phi) V_box,
    # so the porosity error is at most half the largest sphere over V_box
    target = 0.72
    centers, radii = random_cloud(LO, HI, porosity=target, seed=1, **kwargs)
    achieved = 1.0 - float(np.sum(sphere_volume(radii))) / BOX_VOLUME
    assert abs(achieved - target) <= 0.5 * sphere_volume(radii.max()) / BOX_VOLUME
    # all spheres are inside, so the measured porosity is the same to round-off
    assert porosity_in_box(centers, radii, LO, HI) == pytest.approx(achieved, abs=1e-13)
    assert_valid_packing(centers, radii, LO, HI)


def test_cloud_same_seed_same_cloud_other_seed_other_cloud():
    a = random_cloud(LO, HI, porosity=0.8, radius_range=(0.2, 0.4), seed=7)
    b = random_cloud(LO, HI, porosity=0.8, radius_range=(0.2, 0.4), seed=7)
    c = random_cloud(LO, HI, porosity=0.8, radius_range=(0.2, 0.4), seed=8)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert a[0].shape != c[0].shape or not np.array_equal(a[0], c[0])


@pytest.mark.parametrize("distribution", ["uniform", "uniform_volume"])
def test_cloud_polydisperse_size_ratio_1_to_10(distribution):
    rmin, rmax = 0.05, 0.5
    centers, radii = random_cloud(LO, HI, porosity=0.75, radius_range=(rmin, rmax),
                                  distribution=distribution, seed=2)
    assert radii.min() >= rmin and radii.max() <= rmax
    assert radii.max() > 0.9 * rmax and radii.min() < 1.1 * rmin
    assert_valid_packing(centers, radii, LO, HI)


def test_cloud_radius_distributions():
    # uniform: mean radius (rmin + rmax) / 2; uniform_volume: equal solid volume
    # in equal radius steps, so the lower and upper halves of the radius range
    # hold the same volume. Tolerance: 5 standard errors of the sample.
    rmin, rmax, n = 0.05, 0.25, 4000
    _, r = random_cloud(LO, HI, n=n, radius_range=(rmin, rmax), seed=5)
    assert abs(r.mean() - 0.5 * (rmin + rmax)) < 5 * (rmax - rmin) / math.sqrt(12 * n)
    _, r = random_cloud(LO, HI, n=n, radius_range=(rmin, rmax), distribution="uniform_volume", seed=5)
    v = sphere_volume(r)
    lower = v[r < 0.5 * (rmin + rmax)].sum() / v.sum()
    assert abs(lower - 0.5) < 5 * 0.5 / math.sqrt(np.sum(r >= 0.5 * (rmin + rmax)))


def test_cloud_rows_are_spatially_sorted():
    centers, radii = random_cloud(LO, HI, n=1500, radius=0.25, seed=3)
    np.testing.assert_array_equal(spatial_order(centers, LO, HI, 2 * radii.max()), np.arange(1500))
    step = np.linalg.norm(np.diff(centers, axis=0), axis=1).mean()
    shuffled = centers[np.random.default_rng(0).permutation(1500)]
    assert step < 0.3 * np.linalg.norm(np.diff(shuffled, axis=0), axis=1).mean()


def test_cloud_kernel_compiled_equals_python():
    # the compiled kernel consumes the Generator exactly like the Python code
    radius = np.sort(np.random.default_rng(0).uniform(0.2, 0.5, 200))[::-1].copy()
    span = HI - LO
    n_cells = np.maximum(1, np.floor(span / (2 * radius.max()))).astype(np.int64)
    results = []
    python_kernel = getattr(place_by_random_sequential_addition, "py_func",
                            place_by_random_sequential_addition)   # NUMBA_DISABLE_JIT=1
    for kernel in (place_by_random_sequential_addition, python_kernel):
        position = np.zeros((200, 3))
        count = kernel(radius, LO, span, span / n_cells, n_cells, 1000, np.random.default_rng(9),
                       position, np.empty(int(np.prod(n_cells)), np.int64), np.empty(200, np.int64))
        results.append((count, position))
    assert results[0][0] == results[1][0] and results[0][0][0] == 200
    np.testing.assert_array_equal(results[0][1], results[1][1])


def test_cloud_empty():
    centers, radii = random_cloud(LO, HI, n=0, radius=0.5)
    assert centers.shape == (0, 3) and radii.shape == (0,)


def test_cloud_beyond_rsa_jamming_raises_with_count():
    # porosity 0.55 (solid 0.45) is above RSA jamming (~0.38 solid fraction)
    with pytest.raises(ValueError, match=r"placed only \d+ of \d+ requested spheres") as info:
        random_cloud(LO, [6.0, 6.0, 6.0], porosity=0.55, radius=0.5, seed=0, max_attempts=200)
    placed, requested = map(int, re.search(r"placed only (\d+) of (\d+)", str(info.value)).groups())
    assert 0 < placed < requested
    assert "porosity" in str(info.value)


def test_cloud_denser_than_kepler_raises():
    with pytest.raises(ValueError, match="densest packing"):
        random_cloud(LO, [4.0, 4.0, 4.0], porosity=0.2, radius=0.5)


@pytest.mark.parametrize("kwargs, match", [
    (dict(lo=[0, 0, 0], hi=[1, 0, 1], n=1, radius=0.1), "lo must be < hi"),
    (dict(lo=[0, 2, 0], hi=[1, 1, 1], n=1, radius=0.1), "lo must be < hi"),
    (dict(lo=[0, np.nan, 0], hi=[1, 1, 1], n=1, radius=0.1), "finite"),
    (dict(lo=[0, 0, 0], hi=[1, np.inf, 1], n=1, radius=0.1), "finite"),
    (dict(lo=[0, 0], hi=[1, 1], n=1, radius=0.1), "shape"),
    (dict(n=1, radius=0.0), "radius"),
    (dict(n=1, radius=-0.1), "radius"),
    (dict(n=1, radius=np.nan), "radius"),
    (dict(n=1, radius_range=(0.0, 0.2)), "r_min"),
    (dict(n=1, radius_range=(0.3, 0.2)), "r_min <= r_max"),
    (dict(n=1, radius_range=(0.1, np.inf)), "r_max"),
    (dict(n=1, radius_range=0.1), "pair"),
    (dict(n=1, radius=0.1, radius_range=(0.1, 0.2)), "exactly one of radius"),
    (dict(n=1), "exactly one of radius"),
    (dict(n=1, porosity=0.8, radius=0.1), "exactly one of n and porosity"),
    (dict(radius=0.1), "exactly one of n and porosity"),
    (dict(porosity=0.0, radius=0.1), "porosity"),
    (dict(porosity=1.0, radius=0.1), "porosity"),
    (dict(porosity=1.5, radius=0.1), "porosity"),
    (dict(porosity=np.nan, radius=0.1), "porosity"),
    (dict(n=-1, radius=0.1), "n must be >= 0"),
    (dict(n=2.5, radius=0.1), "n must be an integer"),
    (dict(n=1, radius=4.5), "does not fit"),
    (dict(n=1, radius_range=(0.1, 4.1)), "does not fit"),
    (dict(n=1, radius_range=(0.1, 0.2), distribution="lognormal"), "distribution"),
    (dict(n=1, radius=0.1, max_attempts=0), "max_attempts"),
])
def test_cloud_bad_input_raises(kwargs, match):
    kwargs = dict(kwargs)
    lo, hi = kwargs.pop("lo", LO), kwargs.pop("hi", HI)
    with pytest.raises(ValueError, match=match):
        random_cloud(lo, hi, **kwargs)


# --------------------------------------------------------------------------- regular_lattice
def test_cubic_lattice_fills_exact_multiple():
    centers, radii = regular_lattice([1.0, 2.0, 3.0], [1.0 + 6 * 0.4, 2.0 + 5 * 0.4, 3.0 + 4 * 0.4], 0.2)
    assert radii.size == 6 * 5 * 4
    assert_valid_packing(centers, radii, [1.0, 2.0, 3.0], [3.4, 4.0, 4.6])
    # z-y-x lexicographic order
    key = np.lexsort((centers[:, 0], centers[:, 1], centers[:, 2]))
    np.testing.assert_array_equal(key, np.arange(radii.size))


def test_cubic_lattice_spacing_and_partial_box():
    centers, radii = regular_lattice(LO, [3.1, 3.1, 3.1], 0.5, spacing=1.5)
    assert radii.size == 8        # centres at 0.5 and 2.0 on each axis; 3.5 does not fit
    distance = cKDTree(centers).query(centers, k=2)[0][:, 1]
    np.testing.assert_allclose(distance, 1.5, rtol=1e-14)


def test_hcp_lattice_neighbours_and_density():
    a = 0.5
    centers, radii = regular_lattice(LO, HI, a / 2, kind="hcp")
    assert_valid_packing(centers, radii, LO, HI)
    distance, _ = cKDTree(centers).query(centers, k=13)
    np.testing.assert_allclose(distance[:, 1], a, rtol=1e-12)
    # interior spheres of HCP have 12 neighbours at distance a
    interior = np.all((centers > LO + 1.5) & (centers < HI - 1.5), axis=1)
    np.testing.assert_allclose(distance[interior, 1:13], a, rtol=1e-12)
    # the solid fraction tends to pi / sqrt(18) in the bulk: count in an inner box
    inner_lo, inner_hi = LO + 2.0, HI - 2.0
    solid = 1.0 - porosity_in_box(centers, radii, inner_lo, inner_hi)
    assert solid == pytest.approx(math.pi / math.sqrt(18.0), rel=0.05)


@pytest.mark.parametrize("kwargs, match", [
    (dict(radius=0.0), "radius"),
    (dict(radius=0.5, spacing=0.9), "spacing"),
    (dict(radius=0.5, spacing=np.nan), "spacing"),
    (dict(radius=0.5, kind="fcc"), "kind"),
    (dict(radius=5.0), "does not fit"),
])
def test_lattice_bad_input_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        regular_lattice(LO, HI, **kwargs)


def test_lattice_bad_box_raises():
    with pytest.raises(ValueError, match="lo must be < hi"):
        regular_lattice(HI, LO, 0.1)


# --------------------------------------------------------------------------- measures
def test_volume_sphere_fully_inside():
    r = np.array([0.5, 1.0, 2.0])
    centers = np.array([[5.0, 5.0, 4.0], [3.0, 4.0, 5.0], [6.0, 5.0, 4.0]])
    np.testing.assert_allclose(sphere_volume_in_box(centers, r, LO, HI), sphere_volume(r), rtol=1e-15)


def test_volume_half_space_through_centre_is_half():
    r = 1.5
    for axis in range(3):
        for face in (LO, HI):
            center = 0.5 * (LO + HI)
            center[axis] = face[axis]
            v = sphere_volume_in_box(center[None], r, LO, HI)
            assert v[0] == pytest.approx(0.5 * sphere_volume(r), rel=1e-15)


def test_volume_single_cap_exact():
    r, d = 1.0, 0.3                       # centre 0.3 inside the face x = 0
    v = sphere_volume_in_box([[d, 5.0, 4.0]], r, LO, HI)
    assert v[0] == pytest.approx(sphere_volume(r) - cap_volume(r - d, r), rel=1e-15)
    v = sphere_volume_in_box([[-d, 5.0, 4.0]], r, LO, HI)   # centre outside
    assert v[0] == pytest.approx(cap_volume(r - d, r), rel=1e-14)


def test_volume_sphere_at_corner_is_one_eighth():
    r = 1.0
    for corner in ([0.0, 0.0, 0.0], [12.0, 10.0, 8.0], [0.0, 10.0, 8.0]):
        v = sphere_volume_in_box([corner], r, LO, HI)
        assert v[0] == pytest.approx(sphere_volume(r) / 8.0, rel=QUADRATURE_RTOL)


def test_volume_sphere_on_edge_is_one_quarter():
    r = 1.3
    v = sphere_volume_in_box([[0.0, 10.0, 4.0], [6.0, 0.0, 8.0]], r, LO, HI)
    np.testing.assert_allclose(v, sphere_volume(r) / 4.0, rtol=QUADRATURE_RTOL)


def test_volume_two_faces_disjoint_caps_inclusion_exclusion():
    # two perpendicular faces at distances d1, d2 with d1^2 + d2^2 >= r^2: the
    # edge misses the sphere, the caps are disjoint, V = V_s - cap1 - cap2 exactly
    r, d1, d2 = 1.0, 0.7, 0.8
    v = sphere_volume_in_box([[d1, d2, 4.0]], r, LO, HI)
    expected = sphere_volume(r) - cap_volume(r - d1, r) - cap_volume(r - d2, r)
    assert v[0] == pytest.approx(expected, rel=QUADRATURE_RTOL)


def test_volume_slab_thinner_than_sphere():
    # two opposite faces cut: the caps are disjoint, V = V_s - cap_lo - cap_hi
    r = 1.0
    v = sphere_volume_in_box([[0.6, 5.0, 4.0]], r, LO, [1.5, 10.0, 8.0])
    expected = sphere_volume(r) - cap_volume(0.4, r) - cap_volume(0.1, r)
    assert v[0] == pytest.approx(expected, rel=QUADRATURE_RTOL)


def test_volume_additive_over_a_partition():
    # a sphere cut into 4 x 4 x 4 boxes by arbitrary planes: the pieces (edge and
    # corner cuts everywhere) add up to the whole sphere
    rng = np.random.default_rng(11)
    center, r = np.array([0.1, -0.2, 0.05]), 1.0
    planes = [np.concatenate([[-2.0], np.sort(rng.uniform(-0.9, 0.9, 3)), [2.0]]) for _ in range(3)]
    total = 0.0
    for i in range(4):
        for j in range(4):
            for k in range(4):
                lo = [planes[0][i], planes[1][j], planes[2][k]]
                hi = [planes[0][i + 1], planes[1][j + 1], planes[2][k + 1]]
                total += sphere_volume_in_box(center[None], r, lo, hi)[0]
    assert total == pytest.approx(sphere_volume(r), rel=QUADRATURE_RTOL)


def test_volume_outside_and_box_inside_sphere():
    v = sphere_volume_in_box([[-2.0, 5.0, 4.0], [6.0, 5.0, 4.0]], [1.0, 20.0], LO, HI)
    assert v[0] == 0.0
    assert v[1] == pytest.approx(BOX_VOLUME, rel=QUADRATURE_RTOL)


def test_porosity_simple_cubic_is_one_minus_pi_over_six():
    # box of exactly 6 x 5 x 4 cells of edge 2 r: every sphere touches its cell
    r = 0.75
    lo = np.array([-1.0, 0.5, 2.0])
    hi = lo + 2 * r * np.array([6, 5, 4])
    centers, radii = regular_lattice(lo, hi, r)
    assert porosity_in_box(centers, radii, lo, hi) == pytest.approx(1.0 - math.pi / 6.0, rel=1e-12)


@pytest.mark.parametrize("args, match", [
    (([[0.0, 0.0, 0.0]], 0.0, LO, HI), "radius"),
    (([[0.0, 0.0, 0.0]], -1.0, LO, HI), "radius"),
    (([[0.0, np.nan, 0.0]], 1.0, LO, HI), "center"),
    (([0.0, 0.0, 0.0], 1.0, LO, HI), "shape"),
    (([[0.0, 0.0, 0.0]], 1.0, HI, LO), "lo must be < hi"),
])
def test_measures_bad_input_raises(args, match):
    with pytest.raises(ValueError, match=match):
        sphere_volume_in_box(*args)
    with pytest.raises(ValueError, match=match):
        porosity_in_box(*args)
