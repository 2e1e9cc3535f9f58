"""The box servo (dem_core.servo.BoxServo) and compaction by radius growth.

Packing: YADE's 100-sphere wall-bounded packing of tests/data/yade/permeability_walls/
(radius growth to 1e4 Pa, FrictMat E = 5e7 Pa, ks/kn = 0.5, frictionless), read
into our scene with the same material (our linear law mixes kn as YADE's
``Ip2_FrictMat_FrictMat_FrictPhys``). The servo tests decide on what holds for
any run: the measured pressure reaches the goal within the servo tolerance, a
fixed wall has exactly its initial position, no wall is faster than its bound.
"""
import math
from pathlib import Path

import numpy as np
import pytest

from dem_core import Material, Scene
from dem_core.packing import random_cloud
from dem_core.servo import BoxServo, face_pressures, radius_growth_compaction

DATA = Path(__file__).resolve().parent / "data" / "yade" / "permeability_walls"
YOUNG, POISSON, DENSITY = 5e7, 0.5, 2600.0


def yade_packing(n=100, friction=0.3, damping=0.4):
    """Scene of the stored YADE packing ``packing_N<n>.txt`` in its box."""
    path = DATA / f"packing_N{n}.txt"
    with open(path) as f:
        box = [line for line in f if line.startswith("# box")][0]
    bounds = np.array([float(x) for x in box.split("=")[1].split()])
    data = np.loadtxt(path)
    s = Scene(gravity=(0, 0, 0), damping=damping)
    s.add_spheres(data[:, :3], data[:, 3], Material(YOUNG, POISSON, DENSITY, friction, name="grain"))
    # the YADE spheres press into the walls by up to 6e-6 m (its equilibrium at 1e4 Pa)
    s.add_box(bounds[:3], bounds[3:], Material(YOUNG, POISSON, DENSITY, 0.0, name="wall"))
    return s


def run_until(servo, goal_check, max_chunks=60, chunk=200):
    for _ in range(max_chunks):
        servo.step(chunk)
        p = servo.mean_pressure()
        if goal_check(p):
            return p
    return p


def test_axis_goals_reach_pressure_within_one_percent():
    """Per-axis goals 1.5e4, 2e4, 2.5e4 Pa on the YADE packing: every wall pressure (mean over
    200 steps) within 1 % of its axis goal (the servo tolerance; walls of an axis differ by the
    sample's inertia only), and held for 1000 more steps."""
    s = yade_packing()
    servo = BoxServo(s, gain=0.5, integral_gain=0.02)
    goals = np.array([1.5e4, 2.0e4, 2.5e4])
    for a, g in zip("xyz", goals):
        servo.set_pressure(a, g)
    p = run_until(servo, lambda p: np.abs(p / goals - 1).max() < 0.005)
    assert np.abs(p / goals - 1).max() < 0.01, p
    for _ in range(5):
        servo.step(200)
        assert np.abs(servo.mean_pressure() / goals - 1).max() < 0.01
    walls = servo.wall_pressures()
    np.testing.assert_allclose(walls, np.repeat(goals, 2), rtol=0.05)   # one step, not a mean
    assert servo.pressure("z_hi") == walls[5] and np.all(s.walls.velocity == 0.0)


def test_oedometer_fixed_walls_do_not_move_and_piston_reaches_goal():
    """YADE's oedometer: bottom and lateral walls fixed, the top wall servoed on its own
    pressure to 2e4 Pa. Fixed walls keep their positions exactly; the top pressure (mean over
    200 steps) ends within 1 % of the goal."""
    s = yade_packing()
    servo = BoxServo(s, gain=0.5, integral_gain=0.02)
    servo.fix("x")
    servo.fix("y")
    servo.fix("z_lo")
    servo.set_pressure("z_hi", 2e4)
    fixed = [s.boxes[0][k] for k in range(5)]
    before = s.walls.point[fixed].copy()
    top0 = s.walls.point[s.boxes[0][5], 2]
    for _ in range(40):
        servo.step(200)
        if abs(servo.pressure("z_hi") / 2e4 - 1) < 0.005:
            break
    acc = []
    for _ in range(200):                    # mean over 200 steps of the piston pressure
        servo.step(1)
        acc.append(servo.pressure("z_hi"))
        assert s.walls.point[s.boxes[0][4], 2] == before[4, 2]
    assert abs(np.mean(acc) / 2e4 - 1) < 0.01, np.mean(acc)
    np.testing.assert_array_equal(s.walls.point[fixed], before)
    assert s.walls.point[s.boxes[0][5], 2] < top0        # the piston went down
    assert servo.pressure("z_lo") > 0.5 * 2e4               # the load goes through the sample


@pytest.mark.parametrize("bound", ["max_wall_speed", "max_strain_rate"])
def test_wall_speed_bound_is_honoured(bound):
    """A goal far above the current pressure: every wall runs at its bound, not faster. The
    walls of an axis then close by exactly 2 v_max dt per step (rel 1e-9: one rounding per step)."""
    s = yade_packing()
    dt = s._default_dt()
    if bound == "max_wall_speed":
        servo = BoxServo(s, max_wall_speed=1e-3)
        vmax = np.full(3, 1e-3)
    else:
        servo = BoxServo(s, max_strain_rate=0.05)
        vmax = 0.5 * 0.05 * servo.size()
    for a in "xyz":
        servo.set_pressure(a, 1e7)            # unreachable in 20 steps
    size0 = servo.size()
    speeds = []
    for _ in range(20):
        speeds.append(servo.update(dt))
        s.step(dt)
    speeds = np.array(speeds)
    assert np.all(speeds <= np.repeat(vmax, 2)[None, :] * (1 + 1e-12))
    if bound == "max_wall_speed":
        np.testing.assert_allclose(size0 - servo.size(), 2 * 20 * dt * vmax, rtol=1e-9)
    else:
        assert np.all(speeds[-1] > 0.99 * np.repeat(vmax, 2))


def test_strain_rate_ramp_is_linear_in_time():
    """A ramp over time T: the wall speed at time t is rate * L / 2 * t / T, then rate * L / 2."""
    s = yade_packing()
    dt = s._default_dt()
    servo = BoxServo(s)
    servo.set_strain_rate("z", -0.2)
    servo.set_rate_ramp("z", time=100 * dt)
    t0 = s.time
    for k in range(150):
        v = servo.update(dt)
        f = min(1.0, (s.time - t0) / (100 * dt))
        assert v[5] == pytest.approx(0.5 * 0.2 * servo.size()[2] * f, rel=1e-12, abs=1e-18)
        s.step(dt)
    assert servo.update(dt)[4] == pytest.approx(0.1 * servo.size()[2], rel=1e-12)
    # a ramp given as a strain lasts 2 * strain / |rate|
    servo.set_rate_ramp("z", strain=0.01)
    assert servo._rate_ramp[2] == pytest.approx(0.1)


def test_one_fixed_wall_strain_rate_is_the_axis_rate():
    """With z_lo fixed, the axis still strains at the given rate: z_hi moves at rate * L."""
    s = yade_packing()
    dt = s._default_dt()
    servo = BoxServo(s)
    servo.set_strain_rate("z", -0.5)
    servo.fix("z_lo")
    length0 = servo.size()[2]
    z_lo = s.walls.point[s.boxes[0][4], 2]
    servo.step(10, dt)
    assert servo.size()[2] == pytest.approx(length0 * (1 - 0.5 * 10 * dt), rel=1e-9)
    assert s.walls.point[s.boxes[0][4], 2] == z_lo


def test_stress_mask_matches_the_explicit_calls():
    """set_mask(5, ...) (x and z stress-controlled, YADE's stressMask) = set_pressure x, z and
    set_strain_rate y; the three-bool form is the same."""
    s = yade_packing()
    a, b, c = BoxServo(s), BoxServo(s), BoxServo(s)
    a.set_mask(5, [1e4, -0.1, 2e4])
    b.set_pressure("x", 1e4)
    b.set_strain_rate("y", -0.1)
    b.set_pressure("z", 2e4)
    c.set_mask([True, False, True], [1e4, -0.1, 2e4])
    for o in (a, c):
        assert o.mode == b.mode == ["stress", "rate", "stress"]
        np.testing.assert_array_equal(o._goal, b._goal)
        np.testing.assert_array_equal(o.rate, b.rate)


def test_face_pressures_mean_is_wall_pressures():
    from dem_core.preparation import wall_pressures

    s = yade_packing()
    s.run(5)
    p = face_pressures(s)
    np.testing.assert_allclose(0.5 * (p[0::2] + p[1::2]), wall_pressures(s), rtol=1e-12)
    assert np.all(p > 0)


def test_radius_growth_compaction_to_yade_pressure_walls_fixed():
    r"""YADE's ``internalCompaction`` case of tests/data/yade/permeability_walls (README there):
    100 spheres, r = 1 mm ± 30 %, cloud at porosity 0.7 in a cube, E = 5e7 Pa, ks/kn = 0.5,
    frictionless, damping 0.4, maxMultiplier = 1.002, finalMaxMultiplier = 1.00004, to 1e4 Pa.

    Decided on: the final mean wall pressure within the 2 % tolerance asked, unbalanced force
    below 0.01, the walls exactly where they were. Sanity: the porosity within 0.03 of YADE's
    0.4641 (another random cloud of the same law: not the same packing).
    """
    n, r0, fuzz = 100, 1e-3, 0.3
    side = (n * 4 / 3 * math.pi * r0 ** 3 * (1 + fuzz ** 2) / 0.3) ** (1 / 3)
    c, r = random_cloud((0, 0, 0), (side,) * 3, n=n, radius_range=(r0 * (1 - fuzz), r0 * (1 + fuzz)), seed=11)
    s = Scene(gravity=(0, 0, 0), damping=0.4)
    s.add_spheres(c, r, Material(YOUNG, POISSON, DENSITY, 0.0, name="grain"))
    s.add_box((0, 0, 0), (side,) * 3, Material(YOUNG, POISSON, DENSITY, 0.0, name="wall"))
    walls = s.walls.point.copy()
    out = radius_growth_compaction(s, 1e4, max_multiplier=1.002, final_max_multiplier=1.00004,
                                   tolerance=0.02, max_steps=60_000)
    assert out["converged"] and abs(out["mean_pressure"] / 1e4 - 1) <= 0.02
    assert out["unbalanced_force"] < 0.01
    np.testing.assert_array_equal(s.walls.point, walls)
    assert abs(out["porosity"] - 0.4641) < 0.03, out["porosity"]
    assert out["radius_factor"] > 1.1
    np.testing.assert_allclose(s.particles.mass, DENSITY * 4 / 3 * math.pi * s.particles.radius ** 3, rtol=1e-9)


def test_radius_growth_of_yade_cloud_matches_yade_porosity():
    """The 300-sphere cloud YADE compacted in tests/data/yade/triaxial (README there: radius
    growth, maxMultiplier 1.002, finalMaxMultiplier 1.00004, frictionless, damping 0.2, to
    1e4 Pa, GlobalStiffnessTimeStepper 0.8): here with the stiffness time step as well. YADE:
    porosity 0.4347 (sphere volumes over the box). Ours within 0.01 of it (same cloud and law,
    but another wall-contact stiffness and chaotic paths: not the same packing), mean wall
    pressure within the 1 % tolerance, walls unmoved."""
    import json

    from dem_core.timestep import StiffnessTimeStep

    folder = DATA.parent / "triaxial"
    ref = json.loads((folder / "results.json").read_text())["compaction"]
    path = folder / "cloud_N300.txt"
    box = [line for line in open(path) if line.startswith("# box")][0]
    b = np.array([float(x) for x in box.split("=")[1].split()])
    data = np.loadtxt(path)
    s = Scene(gravity=(0, 0, 0), damping=0.2)
    s.add_spheres(data[:, :3], data[:, 3], Material(YOUNG, POISSON, DENSITY, 0.0, name="grain"))
    s.add_box(b[:3], b[3:], Material(YOUNG, POISSON, DENSITY, 0.0, name="wall"))
    s.time_stepper = StiffnessTimeStep(safety=0.8, interval=100)
    walls = s.walls.point.copy()
    out = radius_growth_compaction(s, 1e4, max_multiplier=1.002, final_max_multiplier=1.00004,
                                   tolerance=0.01, max_steps=100_000)
    solid = np.sum(4 / 3 * math.pi * s.particles.radius ** 3) / np.prod(b[3:] - b[:3])
    print(f"porosity {1 - solid:.4f} (YADE {ref['porosity']:.4f}), {out['steps']} steps "
          f"(YADE {ref['iterations']}), dt {s.dt:.4g} s (YADE {ref['dt']:.4g} s)")
    assert abs((1 - solid) - ref["porosity"]) < 0.01, (1 - solid, ref["porosity"])
    assert abs(out["mean_pressure"] / 1e4 - 1) <= 0.01
    np.testing.assert_array_equal(s.walls.point, walls)
