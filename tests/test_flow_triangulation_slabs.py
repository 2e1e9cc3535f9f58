"""The parallel slab triangulation and the threaded geometry kernels give exactly the
one-shot results.

The regular triangulation of weighted points in general position is unique
(Edelsbrunner & Shah 1996, Algorithmica 15, 223-241), so the stitched slabs must
give the same set of tetrahedra as Qhull's one-shot lower hull; in canonical order
(vertices ascending, rows sorted) the arrays are then equal, neighbours included.
Co-spherical input (cubic lattices) has no unique triangulation: the slab path must
then either reproduce the one-shot cells or hand over to the one-shot hull. The
geometry kernels treat each cell and facet on its own, so one and two threads must
agree bit for bit.
"""
import numba
import numpy as np
import pytest

from flow import triangulation as T
from flow.geometry import pore_geometry
from flow.triangulation import regular_triangulation

FIELDS = ("tetra", "neighbours", "n_fictitious", "active", "boundary", "facets",
          "facet_cells", "hidden")


def cloud(n, seed, box=(1e-2, 1e-2, 1e-2), spread=0.6):
    """``n`` random spheres (radii 1 +- spread/2 times a mean fitting the box) in ``[0, box]``."""
    rng = np.random.default_rng(seed)
    hi = np.asarray(box, dtype=float)
    mean = 0.4 * (np.prod(hi) / n) ** (1 / 3)
    radii = mean * (1.0 + spread * (rng.random(n) - 0.5))
    centers = 0.01 * hi + rng.random((n, 3)) * 0.98 * hi
    return centers, radii, np.zeros(3), hi


def lifted(centers, radii, lo, hi):
    return T._lifted_points(centers, radii, lo, hi, 1e3)


@pytest.mark.parametrize("n, seed, slabs, box", [
    (600, 0, 2, (1e-2, 1e-2, 1e-2)),
    (900, 1, 3, (1e-2, 1e-2, 1e-2)),
    (1500, 2, 5, (2e-2, 1e-2, 0.5e-2)),       # flat box, slabs across the long side
    (800, 3, 4, (0.5e-2, 1e-2, 1e-2)),        # slabs across the short side
])
def test_stitched_slabs_equal_the_one_shot_hull(n, seed, slabs, box):
    centers, radii, lo, hi = cloud(n, seed, box)
    points, rmax = lifted(centers, radii, lo, hi)
    ref = T._canonical(*T._lower_hull(points, n))
    tetra, neighbours = T._slab_triangulation(points, n, 2, rmax, n_slabs=slabs)
    assert tetra is not None, "the stitched slabs must close on a random packing"
    assert np.array_equal(tetra, ref[0])
    assert np.array_equal(neighbours, ref[1])


def test_canonical_order_keeps_the_cells_and_their_neighbours():
    centers, radii, lo, hi = cloud(500, 4)
    points, _ = lifted(centers, radii, lo, hi)
    tetra, neighbours = T._lower_hull(points, 500)
    ct, cn = T._canonical(tetra.copy(), neighbours.copy())
    assert sorted(map(tuple, np.sort(tetra, axis=1))) == list(map(tuple, ct))
    assert np.all(np.diff(ct, axis=1) > 0)
    for c in range(ct.shape[0]):
        for j in range(4):
            o = cn[c, j]
            if o >= 0:      # the neighbour shares the facet opposite vertex j
                assert set(ct[c]) - {ct[c, j]} <= set(ct[o]) and ct[c, j] not in ct[o]
    assert np.count_nonzero(cn < 0) == np.count_nonzero(neighbours < 0)


def _regular(monkeypatch, centers, radii, lo, hi, threads):
    with monkeypatch.context() as m:
        m.setattr(T, "CANONICAL_MIN_SPHERES", 0)
        m.setattr(T, "SLAB_MIN_SPHERES", 200)
        m.setattr(T, "get_num_threads", lambda: threads)
        return regular_triangulation(centers, radii, lo, hi)


def test_regular_triangulation_is_the_same_on_one_and_two_threads(monkeypatch):
    centers, radii, lo, hi = cloud(700, 5)
    one = _regular(monkeypatch, centers, radii, lo, hi, 1)
    two = _regular(monkeypatch, centers, radii, lo, hi, 2)
    plain = regular_triangulation(centers, radii, lo, hi)
    for f in FIELDS:
        assert np.array_equal(getattr(one, f), getattr(two, f)), f
    assert (sorted(map(tuple, np.sort(plain.tetra, axis=1)))
            == sorted(map(tuple, np.sort(two.tetra, axis=1))))


@pytest.mark.parametrize("equal_radii", [True, False])
def test_cubic_lattice_slabs_fall_back_or_agree(monkeypatch, equal_radii):
    """Co-spherical lattice centres: the slabs see adjacent cells sharing their
    orthosphere and hand over to the one-shot hull; the triangulation still tiles the
    box."""
    from dem_core.packing import regular_lattice
    lo, hi = np.zeros(3), np.full(3, 1e-2)
    centers, radii = regular_lattice(lo, hi, 1e-3)
    radii = np.broadcast_to(radii, (centers.shape[0],)).copy()
    if not equal_radii:     # the checkerboard of tests/test_flow_cubic_lattice.py
        idx = np.rint(centers / 1e-3 - 0.5).astype(int)
        radii = np.where(idx.sum(axis=1) % 2 == 0, 0.48e-3, 0.36e-3)
    n = centers.shape[0]
    points, rmax = lifted(centers, radii, lo, hi)
    ref = T._canonical(*T._lower_hull(points, n))
    tetra, neighbours = T._slab_triangulation(points, n, 2, rmax, n_slabs=3)
    assert tetra is None and neighbours is None
    assert ref[0].shape[0] > 0
    one = _regular(monkeypatch, centers, radii, lo, hi, 1)
    two = _regular(monkeypatch, centers, radii, lo, hi, 2)
    for f in FIELDS:
        assert np.array_equal(getattr(one, f), getattr(two, f)), f
    g = pore_geometry(two)
    assert g["volume"].sum() == pytest.approx(1e-6, rel=1e-12)


@pytest.mark.parametrize("edge_region", [False, True])
def test_geometry_is_bit_for_bit_on_one_and_two_threads(edge_region, restore_threads):
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 Numba threads")
    centers, radii, lo, hi = cloud(3000, 6)
    tri = regular_triangulation(centers, radii, lo, hi)
    out = {}
    for threads in (1, 2):
        numba.set_num_threads(threads)
        out[threads] = pore_geometry(tri, edge_region=edge_region)
    assert sorted(out[1]) == sorted(out[2])
    for key in out[1]:
        assert np.array_equal(out[1][key], out[2][key]), key
