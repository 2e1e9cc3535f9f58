r"""The stiffness-based time step (dem_core.timestep, YADE's ``GlobalStiffnessTimeStepper``).

References: the leapfrog (Störmer–Verlet) scheme is stable for :math:`\omega\,\Delta t < 2`
(Hairer, Lubich & Wanner 2003, Geometric Numerical Integration, ch. I); a two-body
oscillator of masses m on a spring k has :math:`\omega^2 = 2k/m`; a simple cubic
lattice of masses m with nearest-neighbour springs has its highest mode at the zone
boundary, :math:`\omega^2 = 2 K_a/m` with :math:`K_a` the stiffness a sphere sees
along axis a (Kittel, Introduction to Solid State Physics, ch. 4).
"""
import math

import numpy as np
import pytest

from dem_core import Material, Scene
from dem_core.timestep import StiffnessTimeStep, body_stiffness, stiffness_critical_dt

R, E, RHO = 1e-3, 1e8, 2600.0
MASS = RHO * 4 / 3 * math.pi * R ** 3


def lattice(nu, n=5, law="linear"):
    a = 2 * R * (1 - 1e-4)                 # overlap 2e-7 m: every neighbour touches
    g = np.arange(n) * a
    c = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    s = Scene(gravity=(0, 0, 0))
    s.add_spheres(c, R, Material(E, nu, RHO, 0.3, law=law))
    return s


@pytest.mark.parametrize("nu", [0.0, 0.3])
def test_lattice_estimate_is_the_analytical_formula(nu):
    """Simple cubic lattice, linear law kn = E r, ks = nu kn: an interior sphere sees
    K_a = 2 kn + 4 ks and K^r_a = 4 ks r^2, so the estimate is
    min(sqrt(2 m / (2 kn + 4 ks)), sqrt(2 I / (4 ks r^2))); with ks = 0 it is sqrt(m / kn).
    Equal to 1e-12 (the same few operations)."""
    s = lattice(nu)
    kn, ks = E * R, nu * E * R
    expected = math.sqrt(2 * MASS / (2 * kn + 4 * ks))
    if nu:
        expected = min(expected, math.sqrt(2 * 0.4 * MASS * R ** 2 / (4 * ks * R ** 2)))
    else:
        assert expected == pytest.approx(math.sqrt(MASS / kn), rel=1e-14)
    assert stiffness_critical_dt(s) == pytest.approx(expected, rel=1e-12)
    kt, _ = body_stiffness(s)
    np.testing.assert_allclose(kt.max(axis=0), 2 * kn + 4 * ks, rtol=1e-12)


def test_hertz_uses_the_law_stiffness():
    """Hertz–Mindlin: the tangent kn = 2 E* sqrt(R* delta) of the law at the current overlap."""
    s = Scene(gravity=(0, 0, 0))
    delta = 2e-6
    s.add_spheres([[0, 0, 0], [2 * R - delta, 0, 0]], R, Material(E, 0.3, RHO, 0.0, law="hertz_mindlin"))
    kt, _ = body_stiffness(s)
    e_star = E / (2 * (1 - 0.3 ** 2))
    assert kt[0, 0] == pytest.approx(2 * e_star * math.sqrt(R / 2 * delta), rel=1e-9)


def test_two_sphere_oscillator_critical_step():
    """Two spheres on one linear contact: the estimate is sqrt(2 m / kn) = 2 / omega, the exact
    leapfrog limit; the default step of the stepper (safety 0.8) lies below it."""
    s = Scene(gravity=(0, 0, 0))
    s.add_spheres([[0, 0, 0], [2 * R - 1e-7, 0, 0]], R, Material(E, 0.3, RHO, 0.0))
    omega = math.sqrt(2 * E * R / MASS)
    assert stiffness_critical_dt(s) == pytest.approx(2 / omega, rel=1e-12)
    s.time_stepper = StiffnessTimeStep()
    assert s.critical_dt() == pytest.approx(2 / omega, rel=1e-12)
    assert s._default_dt() == pytest.approx(0.8 * 2 / omega, rel=1e-12) and s.dt <= 2 / omega


def test_run_with_the_stepper_stays_stable_and_refuses_larger_steps():
    """Two spheres squeezed between two walls (wall-A-B-wall, every overlap g, every contact
    kn = E r: a static state), A set moving at 1 mm/s, no damping: the estimate sqrt(m / kn) is
    below the exact limit 2 / sqrt(3 kn / m); 5000 steps at safety 1 keep the vibration bounded
    (largest speed below 1.2 mm/s: the two modes add up to at most the initial 1 mm/s, and
    leapfrog conserves a shadow energy; an unstable step grows it geometrically). A step above
    the estimate is refused."""
    s = Scene(gravity=(0, 0, 0))
    g = 1e-6
    s.add_spheres([[R - g, 0, 0], [3 * R - 2 * g, 0, 0]], R, Material(E, 0.0, RHO, 0.0))
    s.add_wall((0, 0, 0), (1, 0, 0), Material(E, 0.0, RHO, 0.0))
    s.add_wall((4 * R - 3 * g, 0, 0), (-1, 0, 0), Material(E, 0.0, RHO, 0.0))
    s.particles.velocity[0, 0] = 1e-3
    s.time_stepper = StiffnessTimeStep(safety=1.0)
    crit = s.critical_dt()
    assert crit == pytest.approx(math.sqrt(MASS / (E * R)), rel=1e-9)
    assert crit < 2 / math.sqrt(3 * E * R / MASS)
    vmax = []
    for _ in range(50):
        s.run(100, progress=False)
        vmax.append(np.abs(s.particles.velocity).max())
    assert max(vmax) < 1.2e-3 and s.dt == pytest.approx(crit, rel=1e-6)
    with pytest.raises(ValueError, match="above the critical time step"):
        s.run(1, dt=1.01 * s.critical_dt())


def test_adaptive_step_follows_the_contacts_with_bounded_growth():
    """A loose cloud settling under gravity in a box: the step starts at the law's default
    (no contacts), then follows safety * estimate, growing by at most 5 % per update; the run
    ends finite."""
    from dem_core.packing import random_cloud

    c, r = random_cloud((0, 0, 0), (0.01, 0.01, 0.01), n=60, radius_range=(0.8e-3, 1.2e-3), seed=3)
    s = Scene(damping=0.3)
    s.add_spheres(c, r, Material(1e7, 0.3, RHO, 0.3))
    s.add_box((0, 0, 0), (0.01, 0.01, 0.01), Material(1e7, 0.3, RHO, 0.3))
    s.time_stepper = StiffnessTimeStep(interval=10)
    law_default = 0.5 * s._law_critical_dt()
    steps = []
    for _ in range(60):
        s.run(50, progress=False)
        dt = s._default_dt()                 # the step chosen now (step count a multiple of 10)
        assert dt == s.dt and dt <= 0.8 * s.critical_dt() * (1 + 1e-12)
        steps.append(dt)
    ratios = np.array(steps[1:]) / np.array(steps[:-1])
    assert ratios.max() <= 1.05 ** 5 * (1 + 1e-12)
    assert np.isfinite(s.particles.position).all()
    assert s.time_stepper._evaluate(s)[1] and steps[-1] != law_default   # from the contacts


def _settling(n=40, seed=3):
    from dem_core.packing import random_cloud

    c, r = random_cloud((0, 0, 0), (0.008, 0.008, 0.008), n=n, radius_range=(0.8e-3, 1.2e-3), seed=seed)
    s = Scene(damping=0.3)
    s.add_spheres(c, r, Material(1e7, 0.3, RHO, 0.3))
    s.add_box((0, 0, 0), (0.008, 0.008, 0.008), Material(1e7, 0.3, RHO, 0.3))
    s.time_stepper = StiffnessTimeStep(interval=10)
    return s


def test_adaptive_run_to_t_end_and_restart_bit_for_bit():
    """run(t_end=...) with the stepper stops at the first step end at or after t_end; a state
    saved between two updates and loaded into a scene with the same stepper continues bit for
    bit (the chosen step is scene.dt, part of the state)."""
    s = _settling()
    s.run(1000, progress=False)
    t_end = s.time + 0.003
    s.run(t_end=t_end, progress=False)
    assert t_end <= s.time < t_end + s.dt * (1 + 1e-9)
    s.run(7, progress=False)                    # between two updates
    state = s.save_state()
    s.run(300, progress=False)
    b = _settling()
    b.load_state(state)
    b.run(300, progress=False)
    np.testing.assert_array_equal(b.particles.position, s.particles.position)
    assert b.dt == s.dt and b.time == s.time
