"""Pressure at a point, cell barycentres and slab-mean pressures (flow.probes).

References
----------
* Point location: the cell regions of :mod:`flow.geometry` tile the box, so the pore a
  uniformly random point falls in has probability (cell volume / box volume); the counts
  of 5e4 points are checked per cell against that binomial law (5 standard deviations).
* Linear field :math:`p = a + g\\cdot x` sampled at the barycentres: the pressure at a
  barycentre is its pore's value and the void-weighted slab mean is
  :math:`a + g\\cdot\\bar b` exactly (round-off, 1e-12 of the field's span).
* Darcy: a steady flow with a uniform mean gradient has interior slab means on a straight
  line within 2 % of the pressure drop (the fluctuation of a random 300-sphere packing
  about its mean gradient).
"""
import pathlib

import numpy as np
import pytest

from flow import FlowParticipant, PoreNetwork, StokesSolver
from flow.probes import (cell_barycentres, pore_at, pores_in_box, pressure_at, slab_pores,
                         slice_mean_pressure)

#: YADE's 300-sphere packing (tests/data/yade/permeability_walls)
PACKING = (pathlib.Path(__file__).parent / "data" / "yade" / "permeability_walls"
           / "packing_N300.txt")


def load_packing(path):
    """Centres, radii and box (lo, hi) of a stored packing [m]."""
    box = [line for line in open(path) if line.startswith("# box")][0]
    box = np.array(box.split("=")[1].split(), dtype=np.float64)
    data = np.loadtxt(path)
    return data[:, :3], data[:, 3], box[:3], box[3:]


@pytest.fixture(scope="module")
def packing():
    return load_packing(PACKING)


@pytest.fixture(scope="module")
def net(packing):
    centers, radii, lo, hi = packing
    return PoreNetwork.from_packing(centers, radii, lo, hi)


def test_located_pores_tile_the_box_by_cell_volume(net):
    """5e4 uniform points: each cell gets N V_c / V_box of them within 5 binomial standard
    deviations (+1), every point finds a pore, and the nearest-candidate search agrees with
    a search over every cell on 300 points."""
    tri = net.triangulation
    rng = np.random.default_rng(4)
    n = 50_000
    pores = pore_at(net, rng.uniform(tri.lo, tri.hi, (n, 3)))
    counts = np.bincount(pores, minlength=net.n_pores)
    share = net.geometry["volume"][net.cells] / np.prod(tri.hi - tri.lo)
    assert share.sum() == pytest.approx(1.0, rel=1e-9)
    sigma = np.sqrt(n * share * (1 - share))
    assert np.all(np.abs(counts - n * share) <= 5 * sigma + 1)
    from flow import probes
    points = rng.uniform(tri.lo, tri.hi, (300, 3))
    fast = pore_at(net, points)
    saved = probes.CANDIDATES
    try:
        probes.CANDIDATES = net.n_pores                  # every cell is a candidate
        net._probe_inverse = None
        slow = pore_at(net, points)
    finally:
        probes.CANDIDATES = saved
    assert np.array_equal(fast, slow)


def test_barycentres_lie_in_their_cells_and_match_yade_inside(net):
    """YADE's cell barycentre (mean of the four vertices) for the cells of four spheres,
    exactly; every barycentre is located in its own cell."""
    b = cell_barycentres(net)
    tri = net.triangulation
    vert = tri.tetra[net.cells]
    inner = np.all(vert < tri.n_spheres, axis=1)
    assert inner.any() and not inner.all()
    np.testing.assert_array_equal(b[inner], tri.centers[vert[inner]].mean(axis=1))
    assert np.array_equal(pore_at(net, b), np.arange(net.n_pores))
    assert np.all((b > tri.lo) & (b < tri.hi))


def test_probes_of_a_linear_field_are_exact(net):
    """p = a + g . b at the barycentres b: the pressure at b_i is p_i; a slab mean is
    a + g . (void-weighted mean barycentre of the slab), to 1e-12 of the span."""
    b = cell_barycentres(net)
    a, g = 3.0e3, np.array([2.0e5, -1.0e5, 4.0e5])
    p = a + b @ g
    span = np.ptp(p)
    assert np.array_equal(pressure_at(net, p, b), p)
    assert pressure_at(net, p, b[7]) == p[7]
    tri = net.triangulation
    edges = np.linspace(tri.lo[2], tri.hi[2], 6)
    for z0, z1 in zip(edges[:-1], edges[1:]):
        inside = slab_pores(net, "z", z0, z1)
        v = net.void_volume[inside]
        expected = a + (v @ b[inside] / v.sum()) @ g
        assert abs(slice_mean_pressure(net, p, "z", z0, z1) - expected) <= 1e-12 * span
        assert slice_mean_pressure(net, p, 2, z0, z1) == slice_mean_pressure(net, p, "z", z0, z1)
    # the slabs partition the pores; a box of everything holds them all
    masks = [slab_pores(net, "z", z0, z1) for z0, z1 in zip(edges[:-1], edges[1:] + 1e-9)]
    assert np.array_equal(np.sum(masks, axis=0), np.ones(net.n_pores))
    assert pores_in_box(net).all() and not pores_in_box(net, hi=(np.inf, np.inf, edges[1])).all()


def test_slab_means_of_a_permeability_run_follow_darcy(net):
    """Steady flow along z (1 Pa over the box): the slab means of the 6 interior slabs of
    8 lie on a straight line within 0.02 Pa, of slope within 15 % of 1 Pa / L (module notes;
    the imposed pores of the two boundary slabs sit about half a pore inside the walls, so
    the interior gradient is a little steeper)."""
    solver = StokesSolver(net)
    solver.set_face_pressure("z_lo", 1.0)
    solver.set_face_pressure("z_hi", 0.0)
    p = solver.solve()
    tri = net.triangulation
    length = tri.hi[2] - tri.lo[2]
    b = cell_barycentres(net)
    edges = np.linspace(tri.lo[2], tri.hi[2], 9)[1:-1]
    z, mean = [], []
    for z0, z1 in zip(edges[:-1], edges[1:]):
        inside = slab_pores(net, "z", z0, z1)
        z.append(net.void_volume[inside] @ b[inside, 2] / net.void_volume[inside].sum())
        mean.append(slice_mean_pressure(net, p, "z", z0, z1))
    line = np.polyfit(z, mean, 1)
    assert np.abs(np.polyval(line, z) - mean).max() < 0.02
    assert -line[0] * length == pytest.approx(1.0, rel=0.15)


def test_participant_probes(packing):
    """The participant's probes are those of flow.probes on its network and pressure."""
    centers, radii, lo, hi = packing
    flow = FlowParticipant(centers, radii, lo, hi)
    with pytest.raises(RuntimeError, match="call step"):
        flow.pressure_at(0.5 * (lo + hi))
    flow.set_face_pressure("x_lo", 2.0)
    flow.set_face_pressure("x_hi", 0.0)
    flow.step(1.0)
    point = 0.5 * (lo + hi)
    assert flow.pressure_at(point) == pressure_at(flow.network, flow.pressure, point)
    assert np.array_equal(flow.cell_barycentres(), cell_barycentres(flow.network))
    assert flow.slice_mean_pressure("x", lo[0], 0.5 * (lo[0] + hi[0])) \
        == slice_mean_pressure(flow.network, flow.pressure, "x", lo[0], 0.5 * (lo[0] + hi[0]))
    assert 1.0 < flow.slice_mean_pressure("x", lo[0], 0.5 * (lo[0] + hi[0])) < 2.0
