"""Forces of static two-phase fluids on a frozen packing (flow/unsaturated.py).

References
----------
* Momentum balance (Yuan & Chareyre 2017, CMAME 318:1066; the PFV cells of
  Chareyre et al. 2012 are closed polyhedra): the spheres and the six box faces
  (walls and reservoir boundaries) take forces summing to zero for any phase
  field and datum; tolerance 1e-9 of Pc x face area (round-off of sums over
  ~10^3 facets).
* Saturated sample at suction Pc (Terzaghi's effective stress): the menisci
  under the non-wetting inlet pull the grains inwards with exactly Pc x the
  inlet area (the wall areas tile the face; same round-off tolerance), and
  nothing acts elsewhere on the spheres.
"""
import numpy as np
import pytest

from dem_core.packing import random_cloud
from flow import PoreNetwork
from flow.unsaturated import capillary_forces, drained_spheres

LO = np.zeros(3)
HI = np.array([0.010, 0.012, 0.011])
PC = 1000.0                 # [Pa]


@pytest.fixture(scope="module")
def network():
    centers, radii = random_cloud(LO, HI, n=250, radius_range=(0.0005, 0.0008), seed=3)
    return PoreNetwork.from_packing(centers, radii, LO, HI)


def face_area(axis):
    return float(np.prod(np.delete(HI - LO, axis)))


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("inlet, outlet", [("z_hi", "z_lo"), ("x_lo", "y_hi")])
def test_momentum_balance_yuan_chareyre_2017(network, seed, inlet, outlet):
    rng = np.random.default_rng(seed)
    phase = rng.integers(0, 2, network.n_pores)
    force, parts = capillary_forces(network, phase, PC, inlet=inlet, outlet=outlet,
                                    nonwetting_pressure=300.0 * seed, full_output=True)
    scale = PC * face_area(0)
    assert np.allclose(force.sum(axis=0) + parts["wall"].sum(axis=0), 0.0, rtol=0,
                       atol=1e-9 * scale)
    assert np.allclose(parts["pressure"] + parts["meniscus"], force)
    # interfaces exist, so the spheres do take forces
    assert np.abs(force).max() > 1e-3 * scale / network.triangulation.n_spheres
    assert np.all(force[network.triangulation.hidden] == 0.0)


def test_saturated_sample_pulled_by_inlet_menisci_terzaghi(network):
    phase = np.zeros(network.n_pores, dtype=np.int8)
    for datum in (0.0, 1e5):
        force, parts = capillary_forces(network, phase, PC, nonwetting_pressure=datum,
                                        full_output=True)
        total = force.sum(axis=0)
        assert total[2] == pytest.approx(-PC * face_area(2), rel=1e-9)
        assert np.allclose(total[:2], 0.0, atol=1e-9 * PC * face_area(2))
        assert np.all(parts["pressure"] == 0.0)           # no interface facet
        # only spheres of the top pores are pulled
        top = np.zeros(network.triangulation.n_spheres, dtype=bool)
        vert = network.triangulation.tetra[network.cells[network.wall_area[:, 5] > 0]]
        top[vert[vert < network.triangulation.n_spheres]] = True
        assert np.all(force[~top] == 0.0) and np.all(force[top, 2] <= 0.0)


def test_forces_linear_in_pc_and_independent_of_datum(network):
    phase = np.random.default_rng(5).integers(0, 2, network.n_pores)
    f1 = capillary_forces(network, phase, PC)
    f2 = capillary_forces(network, phase, 2.0 * PC, nonwetting_pressure=-4e4)
    assert np.allclose(f2, 2.0 * f1, rtol=1e-12, atol=1e-12 * np.abs(f1).max())
    assert np.all(capillary_forces(network, phase, 0.0) == 0.0)


@pytest.mark.parametrize("inlet, outlet", [("z_hi", "z_lo"), ("y_lo", "x_hi")])
def test_force_operators_equal_capillary_forces(network, inlet, outlet):
    """The participant's products (capillary_force_operators) are capillary_forces, to
    round-off (another summation order): 1e-12 of the largest force."""
    from flow.unsaturated import capillary_force_operators

    phase = np.random.default_rng(7).integers(0, 2, network.n_pores)
    pn = 2e3
    force, parts = capillary_forces(network, phase, PC, inlet=inlet, outlet=outlet,
                                    nonwetting_pressure=pn, full_output=True)
    throat, r_in, r_out = capillary_force_operators(network, inlet, outlet)
    p = parts["pore_pressure"]
    t = network.throats
    wet = phase == 0
    product = (throat @ (p[t[:, 0]] - p[t[:, 1]]) + r_in @ np.where(wet, p - pn, 0.0)
               + r_out @ np.where(wet, 0.0, p - (pn - PC))).reshape(-1, 3)
    assert np.allclose(product, force, rtol=0, atol=1e-12 * np.abs(force).max())
    assert capillary_force_operators(network, inlet, outlet)[0] is throat      # cached


def test_drained_spheres_are_those_of_nonwetting_pores_only(network):
    n = network.triangulation.n_spheres
    assert not drained_spheres(network, np.zeros(network.n_pores, dtype=int)).any()
    visible = np.ones(n, dtype=bool)
    visible[network.triangulation.hidden] = False
    assert np.array_equal(drained_spheres(network, np.ones(network.n_pores, dtype=int)), visible)
    phase = np.ones(network.n_pores, dtype=int)
    phase[0] = 0
    dry = drained_spheres(network, phase)
    vert = network.triangulation.tetra[network.cells[0]]
    assert not dry[vert[vert < n]].any() and dry.sum() == visible.sum() - (vert < n).sum()


# -- the coupled participant ------------------------------------------------------------------
#
# * Oedometric drainage (Yuan & Chareyre 2017, sec. 5): the YADE-made 300-sphere packing of
#   tests/data/yade/permeability_walls, scaled to grains of 0.1 mm (Hertz equilibria are
#   scale-free), frictional, lateral and bottom walls fixed, the top wall servo-held at
#   SIGMA0. Below the air entry, the wetting region is pulled together by the inlet and
#   interface menisci: Bishop's effective stress sigma' = sigma + chi Pc with chi ~ S_w ~ 1,
#   so the vertical strain grows by about S_w dPc / M (M: the dry oedometric modulus, measured
#   on the same packing). Decided on: each suction step compresses by more than 20 times the
#   creep of the settled sample over the same number of steps (a margin any CPU keeps: the
#   creep is ~1e-9, the steps ~1e-4), and the first step within a factor 2 of S_w dPc / M
#   (measured: 0.84)
#   (an order-of-magnitude check: invaded boundary pores, rattlers and the frozen network
#   between re-triangulations move it by tens of percent).
# * Restart: a checkpointed coupled run continues bit for bit (same packing, same phases).
# * Carry-over: re-triangulating an unchanged packing keeps every phase and force, on the
#   drainage and on the imbibition branch.

import math
import os

from coupling import CouplingManager
from dem_core import Material, Scene
from dem_core.servo import BoxServo
from flow.routes import routes_with_dem
from flow.two_phase import TwoPhaseState
from flow.unsaturated import UnsaturatedFlowParticipant

PACKING = os.path.join(os.path.dirname(__file__), "data", "yade", "permeability_walls",
                       "packing_N300.txt")
SCALE = 0.1                 # grains of ~0.1 mm
SIDE = 0.016589693756499324 * SCALE
YOUNG, POISSON, DENSITY, FRICTION = 5e7, 0.3, 2600.0, 0.3
SIGMA0 = 1e4                # [Pa] on the top wall
GAMMA = 0.073               # [N/m]
SUBSTEPS = 5                # DEM steps per window
WINDOWS = 200               # windows per suction level
TOP, BOTTOM = 5, 4


def yade_packing():
    data = np.loadtxt(PACKING)
    return data[:, :3] * SCALE, data[:, 3] * SCALE


def scene_of(centers, radii):
    scene = Scene(gravity=(0.0, 0.0, 0.0), damping=0.4)
    scene.add_spheres(centers, radii, Material(YOUNG, POISSON, DENSITY, FRICTION))
    walls = scene.add_box((0, 0, 0), (SIDE,) * 3,
                          Material(YOUNG, POISSON, DENSITY, 0.0, name="walls"))
    scene.dt = scene.max_dt()
    return scene, walls


def coupled(scene, walls, **kw):
    lo, hi = scene.box_bounds()
    u = UnsaturatedFlowParticipant(scene.particles.position, scene.particles.radius, lo, hi,
                                   GAMMA, **kw)
    m = CouplingManager([scene, u], routes_with_dem("dem", "unsaturated", velocity=False,
                                                    walls=walls),
                        window=SUBSTEPS * scene.dt, scheme="serial", substeps={"dem": SUBSTEPS})
    return u, m


def height(scene):
    return scene.walls.point[TOP, 2] - scene.walls.point[BOTTOM, 2]


def air_entry(network):
    """Lowest of 40 levels at which the frozen network drains below S = 0.5 [Pa]."""
    state = TwoPhaseState(network, GAMMA)
    for pc in np.linspace(0.0, 2e4, 41)[1:]:
        state.drain(pc)
        if state.saturation() < 0.5:
            return pc
    raise AssertionError("the packing does not drain below 20 kPa")


@pytest.fixture(scope="module")
def oedometer():
    scene, walls = scene_of(*yade_packing())
    servo = BoxServo(scene, gain=0.3, stiffness_every=1)
    servo.fix("x")
    servo.fix("y")
    servo.fix("z_lo")
    servo.set_pressure("z_hi", SIGMA0)
    servo.attach(every=1)
    for _ in range(WINDOWS * SUBSTEPS):
        scene.step()
    return scene, walls, servo


def test_oedometric_drainage_shrinks_with_suction_yuan_chareyre_2017(oedometer):
    scene, walls, servo = oedometer
    state = scene.save_state()
    # dry oedometric modulus of the same packing: a load step of DSIGMA
    dsigma = 2e3
    h0 = height(scene)
    servo.set_pressure("z_hi", SIGMA0 + dsigma)
    for _ in range(WINDOWS * SUBSTEPS):
        scene.step()
    modulus = dsigma / ((h0 - height(scene)) / h0)
    servo.set_pressure("z_hi", SIGMA0)
    scene.load_state(state)
    u, m = coupled(scene, walls)
    m.run(n_windows=1, progress=False)
    entry = air_entry(u.network)
    h = []
    for _ in range(WINDOWS):                    # creep of the settled, saturated sample
        m.run(n_windows=1, progress=False)
        h.append(height(scene))
    creep = abs(h[-1] - h[0]) / h[0]
    strain, saturation = [0.0], [1.0]
    levels = entry * np.array([0.0, 0.25, 0.5, 0.75])
    for pc in levels[1:]:
        u.set_capillary_pressure(pc)
        m.run(n_windows=WINDOWS, progress=False)
        strain.append((h[-1] - height(scene)) / h[-1])
        saturation.append(u.saturation())
    steps = np.diff(strain)
    assert np.all(steps > 20.0 * creep + 1e-9), (strain, creep)
    assert min(saturation) > 0.5                 # below the air entry
    bishop = saturation[1] * levels[1] / modulus
    assert bishop / 2.0 < strain[1] < 2.0 * bishop, (strain[1], bishop, modulus)
    # the fluid forces on the spheres balance those on the box faces
    force = u.exchange.read("fluid_force")
    wall = u.exchange.read("wall_fluid_force")
    assert np.allclose(force.sum(axis=0) + wall.sum(axis=0), 0.0, rtol=0,
                       atol=1e-9 * levels[-1] * SIDE ** 2)
    servo.detach()


def test_carry_over_of_an_unchanged_packing_keeps_every_phase():
    centers, radii = yade_packing()
    u = UnsaturatedFlowParticipant(centers, radii, np.zeros(3), np.full(3, SIDE), GAMMA,
                                   retriangulate_every=1)
    u.step(1e-6)
    u.set_capillary_pressure(0.9 * air_entry(u.network))
    phase, force = u.state.phase, u.exchange.read("fluid_force")
    assert 0 < phase.sum() < phase.size                 # partly drained: interfaces
    u.step(1e-6)
    assert u.needs_triangulation()
    u.step(1e-6)
    assert u.n_triangulations == 3 and u.network_version == 3
    assert np.array_equal(u.state.phase, phase)
    assert np.array_equal(u.exchange.read("fluid_force"), force)
    # on the imbibition branch too (re-equilibrated by imbibe, not drain)
    entry = air_entry(u.network)
    u.set_capillary_pressure(1.5 * entry)
    drained = u.saturation()
    u.set_capillary_pressure(0.5 * entry)
    assert u.branch == "imbibition" and u.saturation() > drained
    phase = u.state.phase
    u.step(1e-6)
    assert u.n_triangulations == 4 and np.array_equal(u.state.phase, phase)


def test_checkpointed_coupled_drainage_continues_bit_for_bit(tmp_path):
    from coupling.io import check_tree

    def build():
        scene, walls = scene_of(*yade_packing())
        u, m = coupled(scene, walls, displacement_tolerance=1e-6)
        return scene, u, m

    scene, u, m = build()
    m.run(n_windows=1, progress=False)
    u.set_capillary_pressure(0.8 * air_entry(u.network))
    m.write_vtk(tmp_path / "series", every=5)
    m.run(n_windows=10, progress=False)
    assert (tmp_path / "series" / "unsaturated" / "network.pvd").exists()
    check_tree(u.save_state())
    m.checkpoint(tmp_path / "wet.h5")
    m.run(n_windows=20, progress=False)
    assert u.n_triangulations > 1                        # the carry-over path is replayed too
    scene2, u2, m2 = build()
    m2.restore(tmp_path / "wet.h5")
    m2.run(n_windows=20, progress=False)
    for k, v in scene.particles.arrays().items():
        assert np.array_equal(v, scene2.particles.arrays()[k]), k
    assert np.array_equal(u.state.phase, u2.state.phase)
    assert np.array_equal(u.exchange.read("fluid_force"), u2.exchange.read("fluid_force"))
    assert u2.n_triangulations == u.n_triangulations
    first = u.write_vtk(tmp_path / "vtk")
    assert os.path.exists(first) and "phase" in open(first).read()


@pytest.mark.slow
def test_drainage_past_the_air_entry_follows_bishop_chi_equal_saturation():
    """Past the air entry the drained region carries no suction in the network model (no
    pendular bridges), so the strain follows S_w Pc / M down again (Bishop, chi = S_w; Yuan
    & Chareyre 2017 relate the effective stress to S_w the same way). Decided on: at every
    level, the strain within a factor 2 of S_w Pc / M (the drained part unloads along a
    stiffer path than it loaded: the ratio rises to ~1.3 in the 1000-sphere example), and
    the strain falls by more than 10 % once S_w drops below 0.5 (measured: 24 %)."""
    scene, walls = scene_of(*yade_packing())
    servo = BoxServo(scene, gain=0.3, stiffness_every=1)
    servo.fix("x")
    servo.fix("y")
    servo.fix("z_lo")
    servo.set_pressure("z_hi", SIGMA0)
    servo.attach(every=1)
    for _ in range(WINDOWS * SUBSTEPS):
        scene.step()
    state = scene.save_state()
    h0 = height(scene)
    servo.set_pressure("z_hi", SIGMA0 + 2e3)
    for _ in range(WINDOWS * SUBSTEPS):
        scene.step()
    modulus = 2e3 * h0 / (h0 - height(scene))
    servo.set_pressure("z_hi", SIGMA0)
    scene.load_state(state)
    u, m = coupled(scene, walls)
    m.run(n_windows=1, progress=False)
    entry = air_entry(u.network)
    h0 = height(scene)
    rows = []
    for fraction in (0.4, 0.8, 1.0, 1.2, 1.5):
        u.set_capillary_pressure(fraction * entry)
        m.run(n_windows=WINDOWS, progress=False)
        rows.append((u.saturation(), (h0 - height(scene)) / h0,
                     u.saturation() * fraction * entry / modulus))
    servo.detach()
    rows = np.array(rows)
    ratio = rows[:, 1] / rows[:, 2]
    assert np.all((ratio > 0.5) & (ratio < 2.0)), rows
    first_dry = int(np.argmax(rows[:, 0] < 0.5))
    assert rows[first_dry, 0] < 0.5 and first_dry > 0, rows
    assert rows[first_dry, 1] < 0.9 * rows[:first_dry, 1].max(), rows
