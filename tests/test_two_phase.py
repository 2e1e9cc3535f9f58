r"""Quasi-static drainage and imbibition on the pore network (:mod:`flow.two_phase`).

Simple cubic lattice
--------------------
Equal touching spheres of radius :math:`R` on a cubic lattice of spacing
:math:`2R` in a box touching them: every throat is the square section of four
touching spheres (the walls are mirror planes, so a wall throat is half of
one). Mayer--Stowe--Princen for that square, with the meniscus radius
:math:`r` (:math:`P_c = \gamma/r`) and contact angle :math:`\theta`: each corner
meniscus is centred at :math:`M`, at :math:`d = \sqrt{R^2 + r^2 + 2Rr\cos\theta}`
from both sphere centres, at height :math:`h = \sqrt{d^2 - R^2}` above the edge;
with :math:`\varepsilon = \arccos(R/d)`, :math:`\delta` the angle at a centre
between :math:`M` and the contact point (triangle of sides :math:`R, d, r`),
:math:`\eta` the angle at :math:`M` (same triangle), :math:`\beta = \varepsilon - \delta`
and :math:`\psi = \pi - 2\varepsilon - 2\eta`, the corner's wetting area is

.. math:: W = R h - R d \sin\delta - R^2\beta - \tfrac12 \psi r^2 ,

and the force balance on the non-wetting region

.. math:: (4 - \pi) R^2 - 4W = r\,\big(4 r \psi + 4 R (\pi/2 - 2\beta)\cos\theta\big)

gives :math:`r/R = 0.222596` (:math:`P_e R/\gamma = 4.4924`) at :math:`\theta = 0` and
:math:`r/R = 0.361312` (:math:`P_e R/\gamma = 2.7677`) at :math:`\theta = \pi/3`,
solved below with ``scipy.optimize.brentq`` independently of the production
code. The whole lattice then drains at :math:`P_e`: none of its interior pores at
:math:`0.99 P_e` (the pores touching the inlet face are entered from the reservoir
earlier, at their imbibition threshold), all of it at :math:`1.01 P_e`.

Random packing
--------------
About 1 100 spheres of a random loose cloud (radii 0.4-0.6 mm), frozen.
"""
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from dem_core.packing import random_cloud
from flow import CapillaryCurve, PoreNetwork, TwoPhaseState, drainage_curve
from flow.two_phase import (NON_WETTING, WETTING, entry_pressures, imbibition_pressures,
                            pore_groups)

GAMMA = 0.072          # water-air [N/m]
R = 1e-3


def square_msp_radius(theta, radius=1.0):
    """MSP meniscus radius of the square throat of four touching spheres (docstring)."""
    def ac(x):
        return math.acos(max(-1.0, min(1.0, x)))

    def force(r):
        d = math.sqrt(radius ** 2 + r * r + 2 * radius * r * math.cos(theta))
        h = math.sqrt(d * d - radius ** 2)
        eps = ac(radius / d)
        delta = ac((radius ** 2 + d * d - r * r) / (2 * radius * d))
        eta = ac((r * r + d * d - radius ** 2) / (2 * r * d))
        beta = eps - delta
        psi = math.pi - 2 * eps - 2 * eta
        w = radius * h - radius * d * math.sin(delta) - radius ** 2 * beta - 0.5 * psi * r * r
        area = (4 - math.pi) * radius ** 2 - 4 * w
        return area - r * (4 * r * psi + 4 * radius * (math.pi / 2 - 2 * beta) * math.cos(theta))

    return brentq(force, 1e-6 * radius, (math.sqrt(2) - 1) * radius, xtol=1e-14)


@pytest.fixture(scope="module")
def lattice():
    n = 6
    g = (np.arange(n) + 0.5) * 2 * R
    c = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    return PoreNetwork.from_packing(c, np.full(len(c), R), (0, 0, 0), (2 * R * n,) * 3)


@pytest.fixture(scope="module")
def packing():
    side = 0.012
    c, r = random_cloud((0, 0, 0), (side,) * 3, porosity=0.64, radius_range=(0.4e-3, 0.6e-3),
                        seed=3)
    return c, r, side


@pytest.fixture(scope="module")
def network(packing):
    c, r, side = packing
    return PoreNetwork.from_packing(c, r, (0, 0, 0), (side,) * 3)


@pytest.fixture(scope="module")
def curve(network):
    return drainage_curve(network, GAMMA, levels=30)


@pytest.mark.parametrize("theta", [0.0, math.pi / 3])
def test_lattice_entry_pressure_vs_square_msp(lattice, theta):
    """Every throat joining two lattice pores has the MSP entry pressure of the square
    of four touching spheres (1e-7: the root of the reference is resolved to 1e-14, the
    arccos of its tangent contacts to ~1e-8)."""
    pe = entry_pressures(lattice, GAMMA, theta)
    groups = pore_groups(lattice)
    external = groups[lattice.throats[:, 0]] != groups[lattice.throats[:, 1]]
    expected = GAMMA / square_msp_radius(theta, R)
    np.testing.assert_allclose(pe[external], expected, rtol=1e-7)
    assert np.all(pe[~external] == 0.0)
    # the degenerate cubes are single pores: 5x5x5 interior cubes of 6 cells each
    assert np.bincount(np.bincount(groups)).tolist()[6] == 125


@pytest.mark.parametrize("theta", [0.0, math.pi / 3])
def test_lattice_drains_at_entry_pressure(lattice, theta):
    """Sw of the interior pores is 1 at 0.99 Pe; the whole lattice is drained at 1.01 Pe
    (Sw <= 1 %) with trapping on, the outlet layer too when it is not the reservoir's
    (``reservoir_layer=False``); by default every pore but that layer drains."""
    pe = GAMMA / square_msp_radius(theta, R)
    default = TwoPhaseState(lattice, GAMMA, theta)
    default.drain(1.01 * pe)
    outlet = lattice.boundary[:, default.outlet]
    assert np.all(default.phase[outlet] == WETTING)
    assert np.all(default.phase[~outlet] == NON_WETTING)
    state = TwoPhaseState(lattice, GAMMA, theta, reservoir_layer=False)
    state.drain(0.99 * pe)
    assert state.saturation(boundary=False) == 1.0
    state.drain(1.01 * pe)
    assert state.saturation() <= 0.01
    assert not state.trapped.any()
    # imbibition at the common threshold 2 gamma cos(theta) / ((sqrt 3 - 1) R)
    pi = 2 * GAMMA * math.cos(theta) / ((math.sqrt(3) - 1) * R)
    state.imbibe(1.01 * pi)
    assert state.saturation() <= 0.01
    state.imbibe(0.99 * pi)
    assert state.saturation() >= 0.99


def test_curve_monotonic_with_hysteresis(curve):
    """Sw falls on the drainage branch, rises on the imbibition branch, and lies at or
    below the drainage branch at every pressure (capillary hysteresis), strictly
    somewhere."""
    d = curve.branch == 0
    i = curve.branch == 1
    sd, si = curve.saturation[d], curve.saturation[i]
    assert np.all(np.diff(sd) <= 0.0)
    assert np.all(np.diff(si) >= 0.0)               # imbibition levels decrease
    assert sd[0] == 1.0 and sd[-1] < 0.5
    drainage_at = dict(zip(curve.capillary_pressure[d], sd))
    below = [s <= drainage_at[p] for p, s in zip(curve.capillary_pressure[i], si)]
    assert all(below)
    assert any(s < drainage_at[p] - 0.05 for p, s in zip(curve.capillary_pressure[i], si))
    assert curve.phase.shape == (len(curve), curve.network.n_pores)


def test_volume_conserved(network, curve):
    """Wetting + non-wetting void volume equals the void volume at every level (round-off)."""
    total = network.void_volume.sum()
    for phase in curve.phase:
        w = network.void_volume[phase == WETTING].sum()
        nw = network.void_volume[phase == NON_WETTING].sum()
        assert abs(w + nw - total) <= 1e-12 * total


def air_entry(network, gamma, levels):
    curve = drainage_curve(network, gamma, levels=levels, imbibition=False)
    return curve.capillary_pressure[np.argmax(curve.saturation < 0.5)]


def test_air_entry_scales_as_surface_tension_over_size(packing, network):
    """Pc scales as gamma / r: doubling gamma doubles every entry pressure and the
    air-entry value; a packing three times larger has a third of them (exact, 1e-9)."""
    c, r, side = packing
    pe = entry_pressures(network, GAMMA)
    np.testing.assert_allclose(entry_pressures(network, 2 * GAMMA), 2 * pe, rtol=1e-12)
    big = PoreNetwork.from_packing(3 * c, 3 * r, (0, 0, 0), (3 * side,) * 3)
    np.testing.assert_allclose(entry_pressures(big, GAMMA), pe / 3, rtol=1e-9)
    np.testing.assert_allclose(imbibition_pressures(big, GAMMA),
                               imbibition_pressures(network, GAMMA) / 3, rtol=1e-9)
    levels = np.linspace(0.0, 2000.0, 81)
    base = air_entry(network, GAMMA, levels)
    assert air_entry(network, 2 * GAMMA, 2 * levels) == pytest.approx(2 * base, rel=1e-12)
    assert air_entry(big, GAMMA, levels / 3) == pytest.approx(base / 3, rel=1e-12)
    # and it is of the order of gamma over the mean throat radius
    finite = pe[np.isfinite(pe) & (pe > 0)]
    mean_radius = np.mean(GAMMA / finite)
    assert 0.3 < base * mean_radius / GAMMA < 3.0


def test_trapping_leaves_residual_saturation(network, curve):
    """With trapping the drainage ends at a residual wetting saturation > 0; without it
    the non-wetting phase drains further."""
    free = drainage_curve(network, GAMMA, levels=curve.capillary_pressure[curve.branch == 0],
                          trapping=False, imbibition=False)
    s_trap = curve.saturation[curve.branch == 0][-1]
    assert s_trap > 0.02
    assert free.saturation[-1] < 0.5 * s_trap


def test_interfaces_join_two_phases(network):
    state = TwoPhaseState(network, GAMMA)
    assert state.interfaces().size == 0
    state.drain(300.0)
    menisci = state.interfaces()
    assert menisci.size > 0
    phase = state.phase
    t = network.throats[menisci]
    assert np.all(phase[t[:, 0]] != phase[t[:, 1]])


def test_state_roundtrip_and_carry_over(packing, network):
    """save_state/load_state restore the phases; carry_over onto a new triangulation of
    the same packing keeps every pore's phase (same power centres)."""
    state = TwoPhaseState(network, GAMMA)
    state.drain(300.0)
    tree = state.save_state()
    other = TwoPhaseState(network, GAMMA)
    other.load_state(tree)
    assert np.array_equal(other.phase, state.phase)
    assert other.capillary_pressure == 300.0
    c, r, side = packing
    again = PoreNetwork.from_packing(c, r, (0, 0, 0), (side,) * 3)
    moved = state.carry_over(again)
    assert np.array_equal(moved.phase, state.phase)
    assert moved.capillary_pressure == 300.0
    assert moved.saturation() == pytest.approx(state.saturation(), rel=1e-12)
    from coupling.io import check_tree
    check_tree(tree)


def test_curve_files(network, tmp_path):
    import h5py

    curve = drainage_curve(network, GAMMA, levels=3)

    h5 = curve.write_hdf5(tmp_path / "curve.h5")
    with h5py.File(h5) as f:
        np.testing.assert_array_equal(f["saturation"][()], curve.saturation)
        np.testing.assert_array_equal(f["phase"][()], curve.phase)
    png = curve.plot(tmp_path / "curve.png")
    assert open(png, "rb").read(4) == b"\x89PNG"
    pvd = curve.write_vtk(tmp_path / "vtk")
    assert pvd.endswith("phase.pvd")
    assert len(list((tmp_path / "vtk").glob("phase_*.vtu"))) == len(curve)
    assert isinstance(curve, CapillaryCurve)
    # the menisci: one file per level, the interface throats of that level's phases
    import meshio
    with h5py.File(h5) as f:
        counts = f["interface_count"][()]
    assert counts.max() > 0
    for level in range(len(curve)):
        path = tmp_path / "vtk" / f"interfaces_{level:06d}.vtu"
        assert path.exists()
        if counts[level] == 0:
            continue            # an empty grid (meshio does not read those back)
        mesh = meshio.read(path)
        throats = np.concatenate(mesh.cell_data["throat"])
        assert sorted(throats.tolist()) == sorted(curve.interfaces(level).tolist())
        assert throats.size == counts[level]
    assert (tmp_path / "vtk" / "interfaces.pvd").exists()


def test_msp_radius_vs_yade():
    """The MSP radius of 40 random three-sphere sections equals YADE's
    ``getMSPRcByPosRadius`` (tests/data/yade/msp_throat_radius/) to YADE's bisection
    tolerance, 1e-6 of the inscribed radius (2e-6 of it allowed)."""
    import json
    import pathlib

    from flow.two_phase import msp_radius

    rows = json.loads((pathlib.Path(__file__).parent / "data" / "yade" / "msp_throat_radius"
                       / "results.json").read_text())
    pos = np.array([[r["a"], r["b"], r["c"]] for r in rows])
    rad = np.array([r["radii"] for r in rows])
    yade = np.array([r["msp_radius"] for r in rows])
    inscribed = np.array([r["inscribed_radius"] for r in rows])
    ours = msp_radius(pos, rad)
    assert np.all(np.abs(ours - yade) <= 2e-6 * inscribed)
    # a rotated copy of the sections gives the same radii
    q, _ = np.linalg.qr(np.random.default_rng(5).normal(size=(3, 3)))
    np.testing.assert_allclose(msp_radius(pos @ q.T + 0.01, rad), ours, rtol=1e-9)


def test_contact_angle_lowers_entry_and_imbibition_pressures(network):
    """A larger contact angle lowers every MSP entry pressure (wider menisci, weaker
    wetting films) and scales the imbibition thresholds by cos(theta) exactly."""
    pe0 = entry_pressures(network, GAMMA, 0.0)
    pe1 = entry_pressures(network, GAMMA, math.pi / 4)
    finite = np.isfinite(pe0) & (pe0 > 0)
    assert np.all(pe1[finite] <= pe0[finite] * (1 + 1e-12))
    assert np.mean(pe1[finite] / pe0[finite]) < 0.95
    np.testing.assert_allclose(imbibition_pressures(network, GAMMA, math.pi / 4),
                               imbibition_pressures(network, GAMMA) * math.cos(math.pi / 4),
                               rtol=1e-12)


def test_trapped_flags_and_carry_over_to_moved_packing(packing, network):
    """After a full drainage the wetting pores left are cut off from the outlet (flagged
    trapped) unless they are too tight to enter; moving the spheres by 1 % of a radius and
    re-triangulating carries the phases over with Sw within 0.02 (pores are re-cut where
    the triangulation changes)."""
    state = TwoPhaseState(network, GAMMA)
    state.drain(2000.0)
    phase, trapped = state.phase, state.trapped
    assert trapped.any()
    assert np.all(phase[trapped] == WETTING)
    free = TwoPhaseState(network, GAMMA, trapping=False)
    free.drain(2000.0)
    assert free.saturation() < state.saturation()
    c, r, side = packing
    shift = np.random.default_rng(2).normal(scale=0.005e-3, size=c.shape)
    moved = PoreNetwork.from_packing(c + shift, r, (0, 0, 0), (side,) * 3)
    carried = state.carry_over(moved)
    assert carried.network is moved and carried.capillary_pressure == 2000.0
    assert abs(carried.saturation() - state.saturation()) < 0.02


def test_state_at_a_level_is_reached_in_one_call(network):
    """Drain, imbibe and drain again with trapping: a second call at the same pressure moves
    no pore, on every branch. A wetting cluster that the drainage trapped is joined to the
    reservoir when the imbibition reaches it (and a trapped non-wetting one on the
    secondary drainage), so the pores behind it are invaded in the same call."""
    state = TwoPhaseState(network, GAMMA)
    curve_levels = np.linspace(0.0, 1.0, 25)[1:]
    top = 1.5 * float(np.max(state.imbibition_pressure[np.isfinite(state.imbibition_pressure)]))
    moved = []
    for pc in top * curve_levels:
        state.drain(pc)
        moved.append(state.drain(pc))
    for pc in top * curve_levels[::-1]:
        state.imbibe(pc)
        moved.append(state.imbibe(pc))
    assert state.trapped.any()                      # trapping took part
    for pc in top * curve_levels:
        state.drain(pc)
        moved.append(state.drain(pc))
    assert moved == [0] * len(moved)
