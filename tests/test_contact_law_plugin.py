r"""A contact law defined in this file alone, registered and run (plain, periodic, walls).

The law ``"test_constant_stiffness"`` has a constant normal and tangential
stiffness taken from the material (``law_parameters={"kn": ..., "ks": ...}``,
mixed as springs in series, ``2 k_a k_b / (k_a + k_b)``), Coulomb friction
and no dashpots. A binary collision is then an undamped harmonic half-period
(Pöschel & Schwager 2005, ch. 3):

.. math:: t_c = \pi\sqrt{m^*/k_n},\qquad e = 1,

with :math:`m^* = m/2` for two equal spheres and :math:`m^* = m` against a
wall. Dropped on a wall under gravity the sphere oscillates about the
equilibrium overlap :math:`\delta_g = m g/k_n` with amplitude
:math:`A = \sqrt{\delta_g^2 + (v/\omega)^2}` (:math:`v` the impact speed,
:math:`\omega = \sqrt{k_n/m}`), so it stays in contact for

.. math:: t_c = \big(\pi + 2\arcsin(\delta_g/A)\big)/\omega .

Measurement: the gap is recorded at every step and its zero crossings are
interpolated linearly between steps; the restitution is the ratio of the
free-flight relative normal velocities after and before the contact.
Tolerance 1 %: the leapfrog at ``dt = t_c/50`` shifts the period of a linear
oscillator by :math:`(\omega\,dt)^2/24 \approx 2\cdot10^{-4}` relative, and
the linear interpolation of a crossing errs by less than that.

References
----------
.. [1] Pöschel, T., Schwager, T. (2005). Computational Granular Dynamics. Springer.
"""
import math

import numpy as np
import pytest

from coupling._jit import JIT_VECTOR, njit
from dem_core import Material, Scene, laws
from dem_core.cell import PeriodicScene
from dem_core.kernels.contact_laws import coulomb_contact

RADIUS = 1e-3          # [m]
DENSITY = 2600.0       # [kg/m^3]
KN, KS = 1e3, 5e2      # [N/m]
SPEED = 0.1            # relative impact speed [m/s]
STEPS_PER_CONTACT = 50
RTOL = 0.01


@njit(**JIT_VECTOR)
def _stiffness(P, base, stride, delta, r1, r2, r_eff, m_eff):
    kn = P[base + 2 * stride]
    return kn, P[base + 3 * stride], kn * delta


@njit(**JIT_VECTOR)
def _dashpots(P, base, stride, delta, kn, ks, r_eff, m_eff):
    return 0.0, 0.0


@njit(**JIT_VECTOR)
def _force(P, base, stride, delta, vtx, vty, vtz, vn, wtx, wty, wtz, r1, r2, r_eff, m_eff, sx, sy, sz, dt,
          energy):
    kn, ks, fel = _stiffness(P, base, stride, delta, r1, r2, r_eff, m_eff)
    return coulomb_contact(P[base + stride], fel, 0.5 * kn * delta * delta, 0.0, 0.0, True, ks, vn,
                           vtx, vty, vtz, wtx, wty, wtz, sx, sy, sz, dt, energy, False)


def _mix(a, b):
    return (laws.harmonic(a.law_parameter("kn"), b.law_parameter("kn")),
            laws.harmonic(a.law_parameter("ks"), b.law_parameter("ks")))


def _critical_dt(m, radius, mass):
    return 0.5 * math.sqrt(float(mass.min()) / m.law_parameter("kn"))


def _check(m):
    if m.law_parameter("kn") is None or m.law_parameter("kn") <= 0:
        raise ValueError(f"test_constant_stiffness needs law_parameters kn > 0, got {m.law_parameters!r}")


CONSTANT_STIFFNESS = laws.register(laws.ContactLaw(
    name="test_constant_stiffness", columns=("kn", "ks"), mix=_mix, critical_dt=_critical_dt,
    kernels=laws.LawKernels(_force, _stiffness, _dashpots), law_parameters=frozenset({"kn", "ks"}),
    check=_check, rolling=False, energy=False, block=True))


def _material(friction=0.5):
    return Material(young=1e7, poisson=0.3, density=DENSITY, friction=friction,
                    law="test_constant_stiffness", law_parameters={"kn": KN, "ks": KS})


def _mass():
    return DENSITY * 4.0 / 3.0 * math.pi * RADIUS ** 3


def _crossings(gap, dt):
    """Times [s] of the sign changes of the sampled ``gap`` (linear interpolation)."""
    g = np.asarray(gap)
    k = np.flatnonzero(np.sign(g[1:]) != np.sign(g[:-1]))
    return (k + g[k] / (g[k] - g[k + 1])) * dt


def _run(scene, gap_and_speed, t_c):
    """Step ``scene`` through one contact; returns ``(duration, v_out / v_in)``."""
    dt = t_c / STEPS_PER_CONTACT
    gaps, speeds = [], []
    g, v = gap_and_speed(scene)
    gaps.append(g)
    speeds.append(v)
    for _ in range(int(3 * STEPS_PER_CONTACT)):
        scene.step(dt)
        g, v = gap_and_speed(scene)
        gaps.append(g)
        speeds.append(v)
    t = _crossings(gaps, dt)
    assert t.size == 2, f"one contact expected, gap crossings at {t}"
    return t[1] - t[0], -speeds[-1] / speeds[0]


AXIS = np.array([1.0, 2.0, 2.0]) / 3.0


def test_two_spheres_head_on_duration_and_restitution_vs_harmonic_oscillator():
    t_c = math.pi * math.sqrt(0.5 * _mass() / KN)
    scene = Scene(gravity=(0.0, 0.0, 0.0))
    gap = 0.5 * t_c * SPEED
    scene.add_spheres([np.zeros(3), (2.0 * RADIUS + gap) * AXIS], RADIUS, _material(),
                      velocity=[0.5 * SPEED * AXIS, -0.5 * SPEED * AXIS])
    assert scene._fast_path(False, False), "a block law runs the fast path"

    def gap_and_speed(s):
        p = s.particles
        return (p.position[1] - p.position[0]) @ AXIS - 2.0 * RADIUS, (p.velocity[1] - p.velocity[0]) @ AXIS

    duration, restitution = _run(scene, gap_and_speed, t_c)
    assert duration == pytest.approx(t_c, rel=RTOL)
    assert restitution == pytest.approx(1.0, rel=RTOL)


def test_periodic_image_contact_duration_vs_harmonic_oscillator():
    """The same pair, touching across the boundary of a periodic cell."""
    t_c = math.pi * math.sqrt(0.5 * _mass() / KN)
    size = 10.0 * RADIUS
    gap = 0.5 * t_c * SPEED
    scene = PeriodicScene(np.eye(3) * size)
    x_a = 0.5 * RADIUS
    x_b = size + x_a - 2.0 * RADIUS - gap
    scene.add_spheres([[x_a, 0.5 * size, 0.5 * size], [x_b, 0.5 * size, 0.5 * size]], RADIUS, _material(),
                      velocity=[[-0.5 * SPEED, 0.0, 0.0], [0.5 * SPEED, 0.0, 0.0]])

    def gap_and_speed(s):
        p = s.particles
        return p.position[0, 0] + size - p.position[1, 0] - 2.0 * RADIUS, p.velocity[0, 0] - p.velocity[1, 0]

    duration, restitution = _run(scene, gap_and_speed, t_c)
    assert duration == pytest.approx(t_c, rel=RTOL)
    assert restitution == pytest.approx(1.0, rel=RTOL)


def test_sphere_dropped_on_wall_duration_vs_harmonic_oscillator():
    """Frictionless sphere dropped on a wall of the same material (gravity on)."""
    g = 9.81
    m = _mass()
    omega = math.sqrt(KN / m)
    scene = Scene(gravity=(0.0, 0.0, -g))
    gap = 0.5 * math.pi / omega * SPEED
    scene.add_spheres([[0.0, 0.0, RADIUS + gap]], RADIUS, _material(friction=0.0), velocity=[[0.0, 0.0, -SPEED]])
    scene.add_wall((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), _material(friction=0.0))
    v_impact = math.sqrt(SPEED ** 2 + 2.0 * g * gap)
    delta_g = m * g / KN
    amplitude = math.hypot(delta_g, v_impact / omega)
    t_c = (math.pi + 2.0 * math.asin(delta_g / amplitude)) / omega

    def gap_and_speed(s):
        p = s.particles
        return p.position[0, 2] - RADIUS, p.velocity[0, 2]

    duration, _ = _run(scene, gap_and_speed, math.pi / omega)
    assert duration == pytest.approx(t_c, rel=RTOL)


def test_rolling_resistance_is_refused_for_a_law_without_it():
    message = r"test_constant_stiffness law has no rolling resistance.*rolling_stiffness=0.2"
    with pytest.raises(ValueError, match=message):
        Material(young=1e7, poisson=0.3, density=DENSITY, friction=0.5, law="test_constant_stiffness",
                 law_parameters={"kn": KN, "ks": KS}, rolling_stiffness=0.2)


def test_energy_tracking_is_refused_for_a_law_without_energy_terms():
    scene = Scene(track_energy=True)
    scene.add_spheres([np.zeros(3)], RADIUS, _material())
    with pytest.raises(ValueError, match=r"track_energy=True, but the test_constant_stiffness contact law"):
        scene.step(1e-6)
