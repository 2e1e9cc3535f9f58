"""DEM x PFV coupling through the coupling manager (flow/engine.py).

References
----------
* Forces: the force the DEM receives is the standalone
  :func:`flow.forces.fluid_forces` of the same frozen packing; the
  coupling copies arrays, so the tolerance is round-off (1e-12 relative).
* Bed under a pressure drop: the fluid takes dp * A from the reservoirs and
  passes it to the spheres (momentum balance, Chareyre et al. 2012), the
  settled packing passes it to the bottom wall (frictionless side walls carry
  no vertical load). Tolerance 3 %: the residual motion of a packing settled
  to an unbalanced force of ~1e-3 and the averaging over 200 steps.
* Re-triangulation: counting rule of the module docstring (exact integers).
"""
import math
import os
import pickle

import numpy as np
import pytest

from coupling import CouplingManager
from coupling.io import check_tree, read_checkpoint, write_checkpoint
from dem_core import Material, Scene
from dem_core.packing import random_cloud
from flow import PoreNetwork, StokesSolver
from flow.engine import FlowParticipant
from flow.forces import fluid_forces

R = 1e-3
D = 2 * R
COUPLINGS = [("dem", "position", "flow", "position"), ("dem", "radius", "flow", "radius"),
             ("flow", "fluid_force", "dem", "external_force")]


def scene_of(centers, radii, lo, hi, gravity=(0.0, 0.0, 0.0), damping=0.0, box=True):
    spheres = Material(young=1e6, poisson=0.3, density=2500.0, friction=0.5, name="glass")
    walls = Material(young=1e6, poisson=0.3, density=2500.0, friction=0.0, name="wall")
    s = Scene(gravity=gravity, damping=damping)
    s.add_spheres(centers, radii, spheres)
    ids = s.add_box(lo, hi, walls) if box else None
    return s, ids


def cloud(n=80, width=6, seed=2, porosity=0.75):
    volume = n * 4.0 / 3.0 * np.pi * R ** 3
    lo = np.zeros(3)
    hi = np.array([width * D, width * D, volume / (1 - porosity) / (width * D) ** 2])
    centers, radii = random_cloud(lo, hi, n=n, radius_range=(0.9 * R, 1.1 * R), seed=seed)
    return centers, radii, lo, hi


def test_coupled_force_equals_standalone_fluid_forces():
    centers, radii, lo, hi = cloud()
    scene, _ = scene_of(centers, radii, lo, hi)
    flow = FlowParticipant(centers, radii, lo, hi, viscosity=1e-3)
    flow.set_face_pressure("z_lo", 30.0)
    flow.set_face_pressure("z_hi", 0.0)
    window = 20 * scene.max_dt()
    m = CouplingManager([flow, scene], COUPLINGS, window=window, scheme="serial")
    assert flow.max_dt() == math.inf
    m.run(n_windows=1, progress=False)
    net = PoreNetwork.from_packing(centers, radii, lo, hi, 1e-3)
    s = StokesSolver(net)
    s.set_face_pressure("z_lo", 30.0)
    s.set_face_pressure("z_hi", 0.0)
    expected = fluid_forces(net, s.solve())
    got = scene.exchange.read("external_force")
    assert np.allclose(got, expected, rtol=0, atol=1e-12 * np.abs(expected).max())
    area = (hi[0] - lo[0]) * (hi[1] - lo[1])
    assert got.sum(axis=0)[2] == pytest.approx(30.0 * area, rel=1e-9)
    assert flow.n_triangulations == flow.n_factorizations == flow.n_solves == 1


def settle(scene, max_blocks, manager=None, block=400):
    dt = scene.max_dt()
    for k in range(max_blocks):
        if manager is None:
            scene.run(block, dt, progress=False)
        else:
            manager.run(n_windows=block // 40, progress=False)
        if k > 3 and scene.unbalanced_force() < 1e-3:
            return True
    return False


def bottom_force(scene, ids, manager=None, n_steps=200):
    total = 0.0
    dt = scene.max_dt()
    if manager is None:
        for _ in range(n_steps):
            scene.step(dt)
            total += scene.walls.force[ids[4], 2]
    else:
        for _ in range(n_steps // 40):      # windows of 40 steps: sample once per window
            manager.run(n_windows=1, progress=False)
            total += 40 * scene.walls.force[ids[4], 2]
    return abs(total / n_steps)


def flow_free_of_dem():
    """flow/ imports neither dem_core nor the coupling manager (packages pass arrays; the
    coupling protocol, ``coupling.field`` and ``coupling.exchange``, is allowed)."""
    import pathlib
    import re
    root = pathlib.Path(__file__).resolve().parents[1] / "flow"
    text = "".join(p.read_text() for p in (root / "engine.py", root / "forces.py"))
    return not re.search(r"^\s*(from|import)\s+(dem_core|coupling(?!\.(field|exchange)\b))", text, re.M)


def test_bed_under_pressure_drop_bottom_wall_takes_dp_times_area():
    centers, radii, lo, hi = cloud(n=80, seed=4)
    dry, ids = scene_of(centers, radii, lo, hi, gravity=(0.0, 0.0, -9.81), damping=0.4)
    assert settle(dry, 60)
    state = dry.save_state()
    f_dry = bottom_force(dry, ids)
    weight = float(dry.particles.mass.sum() * 9.81)
    assert f_dry == pytest.approx(weight, rel=0.01)

    dry.load_state(state)                      # the settled dry bed, now flooded
    wet = dry
    assert flow_free_of_dem()
    area = (hi[0] - lo[0]) * (hi[1] - lo[1])
    dp = 0.5 * weight / area                   # downward flow pushing with half the weight
    flow = FlowParticipant(wet.particles.position, wet.particles.radius, lo, hi,
                           viscosity=1e-3, displacement_tolerance=0.05 * R)
    flow.set_face_pressure("z_hi", dp)
    flow.set_face_pressure("z_lo", 0.0)
    m = CouplingManager([flow, wet], COUPLINGS, window=40 * wet.max_dt(), scheme="serial")
    assert settle(wet, 60, manager=m)
    f_wet = bottom_force(wet, ids, manager=m)
    assert f_wet - f_dry == pytest.approx(dp * area, rel=0.03)
    assert flow.exchange.read("fluid_force").sum(axis=0)[2] == pytest.approx(-dp * area, rel=1e-9)


def free_spheres(velocity):
    centers, radii, lo, hi = cloud(n=40, seed=5, porosity=0.8)
    scene, _ = scene_of(centers, radii, lo, hi, box=False)
    scene.exchange.write("velocity", velocity)
    return scene, centers, radii, lo, hi


def test_retriangulation_on_displacement_tolerance_only():
    """Uniform drift of 0.3 tol per window, no forces (zero pressure everywhere):
    triangulations at windows 0, 4, 8 (drift 1.2 tol > tol), solves reuse the factor."""
    tol = 0.1 * R
    scene, centers, radii, lo, hi = free_spheres((0.0, 0.0, 0.0))
    window = 25 * scene.max_dt()
    scene.exchange.write("velocity", (0.3 * tol / window, 0.0, 0.0))
    flow = FlowParticipant(centers, radii, lo, hi, displacement_tolerance=tol)
    flow.set_face_pressure("x_lo", 0.0)
    flow.set_face_pressure("x_hi", 0.0)
    m = CouplingManager([flow, scene], COUPLINGS, window=window, scheme="serial")
    m.run(n_windows=10, progress=False)
    assert flow.n_solves == 10
    assert flow.n_triangulations == 3
    assert flow.n_factorizations == 3
    assert np.all(scene.exchange.read("external_force") == 0.0)


def test_no_retriangulation_when_static_unless_every_n():
    scene, centers, radii, lo, hi = free_spheres((0.0, 0.0, 0.0))
    window = 25 * scene.max_dt()
    flow = FlowParticipant(centers, radii, lo, hi)
    flow.set_face_pressure("y_lo", 0.0)
    flow.set_face_pressure("y_hi", 0.0)
    m = CouplingManager([flow, scene], COUPLINGS, window=window, scheme="serial")
    m.run(n_windows=6, progress=False)
    assert (flow.n_solves, flow.n_triangulations, flow.n_factorizations) == (6, 1, 1)

    scene2, centers, radii, lo, hi = free_spheres((0.0, 0.0, 0.0))
    flow2 = FlowParticipant(centers, radii, lo, hi, retriangulate_every=3)
    flow2.set_face_pressure("y_lo", 0.0)
    m2 = CouplingManager([flow2, scene2], COUPLINGS, window=window, scheme="serial")
    m2.run(n_windows=10, progress=False)
    assert flow2.n_triangulations == 4          # windows 0, 3, 6, 9


def test_pressure_carried_over_and_state_round_trip(tmp_path):
    """After a re-triangulation the carried pressure lies within the old range; a
    saved state reloads bit for bit and pickles; the manager's VTK writer calls
    ``write_vtk``."""
    centers, radii, lo, hi = cloud(n=60, seed=6)
    flow = FlowParticipant(centers, radii, lo, hi)
    flow.set_face_pressure("z_lo", 10.0)
    flow.set_face_pressure("z_hi", 0.0)
    flow.step(1.0)
    p_old = flow.pressure.copy()
    assert p_old.min() >= 0.0 and p_old.max() <= 10.0
    s = flow.save_state()
    pickle.loads(pickle.dumps(s))
    moved = centers + np.array([0.2 * R, 0.0, 0.0]) * (centers[:, :1] / hi[0])
    flow.exchange.write("position", moved)
    assert flow.needs_triangulation()
    flow.triangulate()
    assert flow.pressure.shape == (flow.network.n_pores,)
    assert p_old.min() - 1e-12 <= flow.pressure.min() and flow.pressure.max() <= p_old.max() + 1e-12
    flow.step(1.0)
    f_moved = flow.exchange.read("fluid_force")
    flow.load_state(s)
    assert flow.n_triangulations == 1 and np.array_equal(flow.pressure, p_old)
    assert np.array_equal(flow.exchange.read("position"), centers)
    flow.step(1.0)
    state_force = flow.exchange.read("fluid_force")
    flow.load_state(s)
    flow.step(1.0)
    assert np.array_equal(flow.exchange.read("fluid_force"), state_force)
    assert not np.array_equal(f_moved, state_force)
    # a fresh participant loading the pickled state rebuilds the network
    fresh = FlowParticipant(centers, radii, lo, hi)
    fresh.load_state(pickle.loads(pickle.dumps(s)))
    fresh.step(1.0)
    assert np.allclose(fresh.exchange.read("fluid_force"), state_force, rtol=0,
                       atol=1e-12 * np.abs(state_force).max())
    first = flow.write_vtk(tmp_path / "vtk")
    flow.step(1.0)
    second = flow.write_vtk(tmp_path / "vtk")
    assert os.path.exists(first) and os.path.exists(second) and first != second
    pvd = (tmp_path / "vtk" / "network.pvd").read_text()
    assert pvd.count("<DataSet") == 2 and os.path.basename(second) in pvd


def test_exchange_and_constructor_validation():
    centers, radii, lo, hi = cloud(n=30, seed=7, porosity=0.85)
    flow = FlowParticipant(centers, radii, lo, hi)
    with pytest.raises(ValueError, match="read-only"):
        flow.exchange.write("fluid_force", np.zeros((30, 3)))
    with pytest.raises(ValueError, match="expects shape"):
        flow.exchange.write("position", np.zeros((29, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        flow.exchange.write("velocity", np.full((30, 3), np.nan))
    with pytest.raises(ValueError, match="radius must be > 0"):
        flow.exchange.write("radius", np.zeros(30))
    with pytest.raises(ValueError, match="unknown field"):
        flow.exchange.read("pressure")
    with pytest.raises(ValueError, match="viscosity"):
        FlowParticipant(centers, radii, lo, hi, viscosity=-1.0)
    with pytest.raises(ValueError, match="retriangulate_every"):
        FlowParticipant(centers, radii, lo, hi, retriangulate_every=0)
    with pytest.raises(ValueError, match="no pressure imposed"):
        flow.step(1.0)
    with pytest.raises(ValueError, match="face must be one of"):
        flow.set_face_pressure("top", 1.0)


def test_set_box_retriangulates_and_manager_checkpoint_vtk(tmp_path):
    """Moving the flow box re-triangulates; the coupled DEM+flow checkpoint restores and
    continues bit for bit; the manager's VTK writer reaches ``FlowParticipant.write_vtk``."""
    def build():
        centers, radii, lo, hi = cloud(n=50, seed=8)
        scene, _ = scene_of(centers, radii, lo, hi, gravity=(0.0, 0.0, -9.81), damping=0.3)
        flow = FlowParticipant(centers, radii, lo, hi)
        flow.set_face_pressure("z_lo", 20.0)
        flow.set_face_pressure("z_hi", 0.0)
        m = CouplingManager([flow, scene], COUPLINGS, window=30 * scene.max_dt(), scheme="serial")
        return m, scene, flow, hi

    m, scene, flow, hi = build()
    m.write_vtk(tmp_path / "vtk", every=2)
    m.run(n_windows=2, progress=False)
    m.checkpoint(tmp_path / "coupled.h5")
    m.run(n_windows=3, progress=False)
    m2, scene2, flow2, _ = build()
    m2.restore(tmp_path / "coupled.h5")
    m2.run(n_windows=3, progress=False)
    for k, v in scene.particles.arrays().items():
        assert np.array_equal(v, scene2.particles.arrays()[k]), k
    assert np.array_equal(flow.exchange.read("fluid_force"), flow2.exchange.read("fluid_force"))
    assert (tmp_path / "vtk" / "flow" / "network.pvd").exists()

    n = flow.n_triangulations
    flow.set_box(np.zeros(3), hi * np.array([1.0, 1.0, 1.2]))
    assert flow.needs_triangulation()
    flow.step(1.0)
    assert flow.n_triangulations == n + 1 and not flow.needs_triangulation()
    with pytest.raises(ValueError, match="lo < hi"):
        flow.set_box(hi, np.zeros(3))


def test_pressure_carry_over_is_exact_for_a_linear_field():
    """The local least-squares fit reproduces a linear pressure field at new points
    among the old centres (1e-10: round-off of the 4x4 normal equations, condition
    ~1e4), never creates new extrema (a far point gets a value within the old range),
    and falls back to the nearest old pore for coplanar old centres."""
    from flow.engine import carry_over_pressure

    rng = np.random.default_rng(3)
    old = rng.uniform(0.0, 1.0, size=(200, 3))
    grad = np.array([2.0, -1.0, 0.5])
    new = rng.uniform(0.2, 0.8, size=(50, 3))
    p = carry_over_pressure(old, old @ grad + 3.0, new)
    assert np.allclose(p, new @ grad + 3.0, rtol=0, atol=1e-10)
    far = carry_over_pressure(old, old @ grad, np.array([[5.0, 5.0, 5.0]]))[0]
    assert (old @ grad).min() <= far <= (old @ grad).max()
    flat = old.copy()
    flat[:, 2] = 0.5                                   # coplanar: the fit is singular
    q = carry_over_pressure(flat, flat[:, 0], new)
    nearest = np.argmin(((flat[None] - new[:, None]) ** 2).sum(axis=2), axis=1)
    assert np.array_equal(q, flat[nearest, 0])


def test_transient_participant_sealed_affine_compression():
    r"""Transient mode through the exchange: spheres and box corners contract affinely
    (:math:`v = -\dot\epsilon (x - x_0)`), written as ``velocity`` and ``box_velocity``;
    the box is sealed. Summing the backward-Euler balance over the pores gives the
    exact law :math:`\Delta\bar p/\Delta t = K_f(-\sum\dot V)/\sum V` with
    :math:`\sum\dot V = \dot V_{box} = -3\dot\epsilon V_{box}` (rigid spheres); the
    linearised volume rates are O(h²)-exact, so 1e-6 relative (the round-off of the
    stiff solve is ~1e-8). The fluid force is the operator applied to the pressure
    (1e-12) and, the pressure being nearly uniform, small against p A_sphere."""
    centers, radii, lo, hi = cloud(n=60, seed=8)
    kf, rate_e, dt = 2.2e9, 1e-3, 1e-6
    flow = FlowParticipant(centers, radii, lo, hi, bulk_modulus=kf,
                           displacement_tolerance=math.inf)
    x0 = 0.5 * (lo + hi)
    flow.exchange.write("velocity", -rate_e * (centers - x0))
    flow.exchange.write("box_velocity", -rate_e * (np.stack([lo, hi]) - x0))
    flow.step(dt)
    net = flow.network
    expected = kf * 3.0 * rate_e * np.prod(hi - lo) / net.void_volume.sum()
    mean = net.void_volume @ flow.pressure / net.void_volume.sum()
    assert mean / dt == pytest.approx(expected, rel=1e-6)
    flow.step(dt)
    mean2 = net.void_volume @ flow.pressure / net.void_volume.sum()
    assert (mean2 - mean) / dt == pytest.approx(expected, rel=1e-6)
    assert flow.n_triangulations == 1 and flow.solver.n_factorizations == 1
    scale = mean2 * np.pi * R ** 2                      # p A_sphere [N]
    force = flow.exchange.read("fluid_force")
    np.testing.assert_allclose(force, fluid_forces(net, flow.pressure), rtol=0, atol=1e-12 * scale)
    assert np.abs(force).max() < 1e-3 * scale
    fluxes = flow.face_fluxes()
    assert all(v == 0.0 for v in fluxes.values())      # sealed: no Dirichlet pore
    with pytest.raises(ValueError, match="bulk_modulus"):
        FlowParticipant(centers, radii, lo, hi, bulk_modulus=-1.0)
    with pytest.raises(ValueError, match="lo < hi"):
        flow.exchange.write("box_corner", np.stack([hi, lo]))


@pytest.mark.parametrize("bulk_modulus", [2.2e9, None], ids=["transient", "steady"])
def test_restored_participant_continues_bit_for_bit_on_two_threads(bulk_modulus, restore_threads,
                                                                   tmp_path, monkeypatch):
    """On two Numba threads a METIS factor (CHOLMOD) is re-solved by its threaded copy
    from its ``THREADED_SOLVE_AFTER + 1``-th solve on, with a different rounding. A
    participant saved after a few steps continues bit for bit over more than
    ``THREADED_SOLVE_AFTER`` further steps when the state (through an HDF5 checkpoint)
    is loaded into a fresh one (its factor rebuilt from the same matrix), and when it
    is loaded back into the same participant (factor kept, already past the switch):
    the state holds the solve count of the current factor."""
    import numba

    import flow.solver
    from flow.solver import THREADED_SOLVE_AFTER, cholmod_available

    monkeypatch.setattr(flow.solver, "THREADED_SOLVE", True)   # the default, whatever set
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 Numba threads")
    if not cholmod_available():
        pytest.skip("needs CHOLMOD (scikit-sparse) for the METIS factor")
    numba.set_num_threads(2)
    centers, radii, lo, hi = cloud(n=400, width=8, seed=3)
    x0 = 0.5 * (lo + hi)

    def build():
        flow = FlowParticipant(centers, radii, lo, hi, bulk_modulus=bulk_modulus,
                               displacement_tolerance=math.inf)
        flow.set_face_pressure("z_lo", 1e3)
        flow.set_face_pressure("z_hi", 0.0)
        flow.exchange.write("velocity", -1e-3 * (centers - x0))
        return flow

    def run(flow, n, dt=1e-6):
        out = []
        for k in range(n):
            if bulk_modulus is None:                 # steady: a varying imposed pressure
                flow.set_face_pressure("z_lo", 1e3 * (1.0 + 0.1 * k))
            flow.step(dt)
            out.append(flow.pressure.copy())
        return out

    flow = build()
    run(flow, 4)
    state = flow.save_state()
    check_tree(state)
    reference = run(flow, THREADED_SOLVE_AFTER + 6)
    assert flow.solver._factor.state["threaded"] is not None   # the threaded copy was used
    write_checkpoint(tmp_path / "flow.h5", state, kind="flow")
    fresh = build()
    fresh.load_state(read_checkpoint(tmp_path / "flow.h5", kind="flow"))
    again = run(fresh, THREADED_SOLVE_AFTER + 6)
    for k, (a, b) in enumerate(zip(again, reference)):
        assert np.array_equal(a, b), f"fresh participant, step {k} after the restore"
    flow.load_state(state)
    again = run(flow, THREADED_SOLVE_AFTER + 6)
    assert flow.n_factorizations == 1                 # the same factor, kept
    for k, (a, b) in enumerate(zip(again, reference)):
        assert np.array_equal(a, b), f"same participant, step {k} after the restore"
