r"""Validation of the contact laws of :mod:`dem_core.kernels.contact_laws`.

Each test compares one binary collision or one rolling sphere with a closed-form
reference computed *in the test* (never with the engine's own helpers):

* Hertz impact duration (Johnson 1985, ch. 11) and the velocity-independent
  restitution of the Tsuji et al. (1992) damping;
* the linear spring–dashpot, a damped harmonic oscillator (Schäfer, Dippel &
  Wolf 1996; Pöschel & Schwager 2005);
* the stopping distance of a sphere under the elastic–plastic rolling moment
  :math:`|M_r| \le \eta_r F_n R^*` (Ai, Chen, Rotter & Ooi 2011).

How a collision is measured
---------------------------
With gravity off the bodies move freely before and after the contact, so the
leapfrog positions are exactly linear in time there. The contact starts when
the linear free-flight gap closes, ``t_in = gap / v`` (exact), and ends at the
zero crossing of the gap extrapolated back from the free flight after the
contact, ``t_out = T - gap(T) / v_out`` (the same as interpolating the gap
between the last overlapping and the first free step). The duration is
``t_out - t_in``; the restitution is ``v_out / v`` with the relative normal
velocities after and before the collision. Both come out of one
:meth:`Scene.run` call.

Mixing rules are those documented in :mod:`dem_core.materials`; a wall counts
with ``R* = r`` and ``m* = m``.

References
----------
.. [1] Johnson, K. L. (1985). Contact Mechanics. CUP.
.. [2] Tsuji, Tanaka, Ishida (1992), Powder Technol. 71:239.
.. [3] Schäfer, Dippel, Wolf (1996), J. Phys. I France 6:5.
.. [4] Pöschel, Schwager (2005). Computational Granular Dynamics. Springer.
.. [5] Ai, Chen, Rotter, Ooi (2011), Powder Technol. 206:269.
"""
import math

import numpy as np
import pytest
from scipy.integrate import quad

from dem_core import Material, Scene
from multigrain.validation.contact import collide


RADIUS = 1e-3           # [m]
SPEEDS = (0.1, 1.0, 10.0)   # relative normal impact speed [m/s]

#: time step as a fraction of Scene.critical_dt(); the leapfrog dashpot uses the
#: velocity half a step back, a first-order error of order c dt / m* (~2e-3 here)
DT_FRACTION = 0.01

#: tolerances of the validation against the analytical solutions
DURATION_RTOL = 0.02
RESTITUTION_RTOL = 0.01


def _sphere_mass(material, radius=RADIUS):
    return material.density * 4.0 / 3.0 * math.pi * radius ** 3


def _collide(material, v, t_ref, wall_material=None, dt_fraction=DT_FRACTION):
    """Normal impact at relative speed ``v`` [m/s]; returns ``(duration [s], v_out / v)``.

    :func:`multigrain.validation.contact.collide` (the measurement of the module
    docstring): two equal spheres along an oblique line of centres, or one sphere
    on an oblique wall, so that every vector component of the kernels is used.
    """
    out = collide(material, v, t_ref, wall_material, dt_fraction=dt_fraction)
    return out["duration"], out["restitution"]


# --------------------------------------------------------------------- Hertz
HERTZ_SPHERE = dict(young=7e10, poisson=0.3, density=2700.0, friction=0.3)   # aluminium
HERTZ_WALL = dict(young=2e11, poisson=0.25, density=7800.0, friction=0.3)    # steel


def _hertz_duration(v, geometry):
    r"""Hertz contact time of an elastic impact at relative speed ``v`` (Johnson 1985, ch. 11).

    .. math::
        t_c = 2\frac{\delta_{max}}{v}\int_0^1\frac{du}{\sqrt{1-u^{5/2}}},\qquad
        \delta_{max} = \Big(\frac{15\,m^* v^2}{16\,E^*\sqrt{R^*}}\Big)^{2/5}
    """
    a, b = HERTZ_SPHERE, (HERTZ_SPHERE if geometry == "sphere" else HERTZ_WALL)
    e_star = 1.0 / ((1.0 - a["poisson"] ** 2) / a["young"] + (1.0 - b["poisson"] ** 2) / b["young"])
    m = a["density"] * 4.0 / 3.0 * math.pi * RADIUS ** 3
    r_star, m_star = (RADIUS / 2.0, m / 2.0) if geometry == "sphere" else (RADIUS, m)
    delta_max = (15.0 * m_star * v ** 2 / (16.0 * e_star * math.sqrt(r_star))) ** 0.4
    integral, _ = quad(lambda u: 1.0 / math.sqrt(1.0 - u ** 2.5), 0.0, 1.0)
    return 2.0 * delta_max / v * integral


def _hertz_materials(geometry, restitution=None, wall_restitution=None):
    sphere = Material(**HERTZ_SPHERE, law="hertz_mindlin", restitution=restitution)
    wall = None
    if geometry == "wall":
        wall = Material(**HERTZ_WALL, law="hertz_mindlin", restitution=wall_restitution)
    return sphere, wall


@pytest.mark.parametrize("geometry", ["sphere", "wall"])
@pytest.mark.parametrize("v", SPEEDS)
def test_hertz_duration_vs_hertz_theory(geometry, v):
    r"""Elastic Hertz impact lasts :math:`t_c = 2.943\,\delta_{max}/v` (Johnson 1985, ch. 11).

    Reference: :func:`_hertz_duration`, with ``E*`` from
    ``1/E* = (1-nu_a^2)/E_a + (1-nu_b^2)/E_b`` (aluminium sphere; the wall is
    steel, so the wall case checks the mixing of two materials), ``R* = r/2,
    m* = m/2`` for two equal spheres and ``R* = r, m* = m`` for a wall.
    Overlaps stay below 1.3 % of the radius (10 m/s), where Hertz holds.

    Tolerance 2 %; the scheme gives ~1e-5 at
    ``dt = 0.01 critical_dt`` (several hundred steps per contact).
    """
    sphere, wall = _hertz_materials(geometry)
    t_ref = _hertz_duration(v, geometry)
    duration, ratio = _collide(sphere, v, t_ref, wall)
    assert duration == pytest.approx(t_ref, rel=DURATION_RTOL)
    assert ratio == pytest.approx(1.0, rel=RESTITUTION_RTOL)   # elastic: no loss


@pytest.mark.parametrize("restitution", [0.5, 0.8])
@pytest.mark.parametrize("geometry", ["sphere", "wall"])
@pytest.mark.parametrize("v", SPEEDS)
def test_hertz_restitution_vs_tsuji_damping(geometry, v, restitution):
    r"""Damped Hertz impact rebounds with the set restitution at every speed (Tsuji et al. 1992).

    Reference: the damping :math:`\gamma\sqrt{m^* S_n}\,\dot\delta` with
    :math:`S_n \propto \delta^{1/2}` makes the restitution independent of the
    impact velocity, so ``v_out / v`` must equal the set ``e`` at 0.1, 1 and
    10 m/s. The wall material is elastic (no restitution, i.e. 1), so the wall
    case also checks the mixing rule ``e = min(e_a, e_b)``.

    Tolerance 1 %; the lagged half-step velocity of the
    dashpot gives errors of a few 1e-4 at ``dt = 0.01 critical_dt``.
    """
    sphere, wall = _hertz_materials(geometry, restitution)
    _, ratio = _collide(sphere, v, _hertz_duration(v, geometry), wall)
    assert ratio == pytest.approx(restitution, rel=RESTITUTION_RTOL)


# -------------------------------------------------------------- viscoelastic
VISCOELASTIC = dict(young=1e9, poisson=0.3, density=2500.0, friction=0.3, law="viscoelastic")


@pytest.mark.parametrize("restitution", [0.5, 0.8])
@pytest.mark.parametrize("geometry", ["sphere", "wall"])
@pytest.mark.parametrize("v", SPEEDS)
def test_viscoelastic_contact_time_vs_damped_oscillator(geometry, v, restitution):
    r"""Spring–dashpot set by ``contact_time`` and ``restitution`` reproduces both exactly.

    Reference: the normal motion is a damped oscillator
    :math:`m^*\ddot\delta + c_n\dot\delta + k_n\delta = 0` released at
    :math:`\delta = 0`; it leaves at :math:`t = \pi/\omega_d` with
    :math:`\dot\delta` scaled by :math:`\exp(-c_n\pi/(2m^*\omega_d))`
    (Schäfer et al. 1996). With :math:`k_n = m^*(\pi^2+\ln^2e)/t_c^2`,
    :math:`c_n = -2m^*\ln e/t_c` this is exactly ``t_c`` and ``e`` for every
    ``m*``, both for two spheres and for a wall. The wall material has
    ``t_c' = 2 t_c`` and ``e' = e + 0.1``: the pair uses the documented means
    ``(t_c + t_c')/2`` and ``(e + e')/2``.

    Tolerances 2 % (duration) and 1 % (restitution);
    the first-order error of the lagged dashpot velocity is ~2e-3 here.
    """
    t_c = 1e-5
    sphere = Material(**VISCOELASTIC, contact_time=t_c, restitution=restitution)
    wall = None
    if geometry == "wall":
        wall = Material(**VISCOELASTIC, contact_time=2.0 * t_c, restitution=restitution + 0.1)
        t_c, restitution = 1.5 * t_c, restitution + 0.05
    duration, ratio = _collide(sphere, v, t_c, wall)
    assert duration == pytest.approx(t_c, rel=DURATION_RTOL)
    assert ratio == pytest.approx(restitution, rel=RESTITUTION_RTOL)


@pytest.mark.parametrize("geometry", ["sphere", "wall"])
@pytest.mark.parametrize("cn", [0.0, 0.3, 1.0])
def test_viscoelastic_direct_coefficients_vs_damped_oscillator(geometry, cn):
    r"""Spring–dashpot with ``kn, cn`` given directly: duration and restitution of the oscillator.

    Reference (Schäfer et al. 1996; Pöschel & Schwager 2005):

    .. math::
        t_c = \frac{\pi}{\sqrt{k_n/m^* - (c_n/2m^*)^2}},\qquad
        e = \exp\Big(-\frac{c_n t_c}{2m^*}\Big)

    with ``m* = m/2`` (two equal spheres) or ``m`` (wall). The wall material
    has ``3 kn`` and ``2 cn``: the pair coefficients are the documented
    harmonic means ``2 k_a k_b / (k_a + k_b)``. ``cn = 1`` gives ``e ~ 0.4``
    for two spheres.

    Tolerances 2 % (duration) and 1 % (restitution); the
    lagged dashpot velocity errs by ~c_n dt / m* (< 3e-3 here).
    """
    kn = 1e6
    sphere = Material(**VISCOELASTIC, kn=kn, cn=cn)
    m = _sphere_mass(sphere)
    wall = None
    m_star, kn_pair, cn_pair = m / 2.0, kn, cn
    if geometry == "wall":
        wall = Material(**VISCOELASTIC, kn=3.0 * kn, cn=2.0 * cn)
        m_star, kn_pair = m, 2.0 * kn * 3.0 * kn / (4.0 * kn)
        cn_pair = 0.0 if cn == 0.0 else 2.0 * cn * 2.0 * cn / (3.0 * cn)
    t_c = math.pi / math.sqrt(kn_pair / m_star - (cn_pair / (2.0 * m_star)) ** 2)
    e = math.exp(-cn_pair * t_c / (2.0 * m_star))
    duration, ratio = _collide(sphere, 1.0, t_c, wall)
    assert duration == pytest.approx(t_c, rel=DURATION_RTOL)
    assert ratio == pytest.approx(e, rel=RESTITUTION_RTOL)


# ----------------------------------------------------------- rolling moment
G = 9.81                    # [m/s^2]
ROLL_RADIUS = 0.01          # [m]
SOFT = dict(young=1e7, poisson=0.3, density=2500.0)


def _soft_material(law, friction, **kwargs):
    """A soft material (large critical step, overlaps ~1e-3 r) of each contact law."""
    if law == "viscoelastic":
        return Material(**SOFT, friction=friction, law=law, contact_time=1e-3, restitution=0.5, **kwargs)
    if law == "hertz_mindlin":
        return Material(**SOFT, friction=friction, law=law, restitution=0.5, **kwargs)
    return Material(**SOFT, friction=friction, law=law, **kwargs)


def _static_overlap(material, radius, normal_force):
    """Overlap [m] of a sphere pressed on a wall of the same material by ``normal_force`` [N]."""
    if material.law == "hertz_mindlin":
        e_star = material.young / (2.0 * (1.0 - material.poisson ** 2))
        return (normal_force / (4.0 / 3.0 * e_star * math.sqrt(radius))) ** (2.0 / 3.0)
    if material.law == "linear":
        return normal_force / (material.young * radius)          # k_n = E r for a wall
    e = material.restitution
    kn = _sphere_mass(material, radius) * (math.pi ** 2 + math.log(e) ** 2) / material.contact_time ** 2
    return normal_force / kn


def _roll_on_floor(material, v0, duration, n_samples=400, dt_fraction=0.1):
    """Sphere rolling without slip (``omega0 = v0 / r``) on a floor; samples of ``x`` [m], ``v_x`` [m/s]."""
    r = ROLL_RADIUS
    delta0 = _static_overlap(material, r, _sphere_mass(material, r) * G)
    scene = Scene(gravity=(0.0, 0.0, -G))
    scene.add_spheres([[0.0, 0.0, r - delta0]], r, material, velocity=(v0, 0.0, 0.0))
    # contact point velocity v - omega_y (r - delta/2) = 0 (the kernel's lever arm)
    scene.particles.angular_velocity[0] = (0.0, v0 / (r - 0.5 * delta0), 0.0)
    scene.add_wall((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), material)
    dt = dt_fraction * scene.critical_dt()
    chunk = max(1, int(duration / dt / n_samples))
    x, v = np.empty(n_samples), np.empty(n_samples)
    for k in range(n_samples):
        scene.run(chunk, dt, progress=False)
        x[k] = scene.particles.position[0, 0]
        v[k] = scene.particles.velocity[0, 0]
    return x, v


LAWS = ["linear", "hertz_mindlin", "viscoelastic"]


@pytest.mark.parametrize("law", LAWS)
def test_rolling_resistance_stop_distance_vs_ai_2011(law):
    r"""Constant plastic rolling moment stops a rolling sphere at :math:`d = 7v_0^2/(10\eta_r g)`.

    Reference (Ai et al. 2011, rolling on a flat surface, their elastic–plastic
    spring–dashpot model): once the rolling spring is saturated,
    :math:`M_r = \eta_r F_n R^* = \eta_r m g r` opposes the rolling. With rolling
    without slip, :math:`m\dot v = f`, :math:`I\dot\omega = -f r - M_r`,
    :math:`v = \omega r`, :math:`I = \tfrac25 m r^2` give
    :math:`\dot v = -\tfrac57\eta_r g`, so the sphere stops after
    :math:`d = v_0^2/(2\cdot\tfrac57\eta_r g)`. The friction this needs,
    :math:`\tfrac57\eta_r m g`, is below :math:`\mu m g` (``eta_r = 0.1``,
    ``mu = 0.5``).

    Tolerance 1 %: the elastic rolling stage lasts a rolling angle
    ``eta_r F_n / (alpha_r k_s r) ~ eta_r delta / r``, a distance
    ``~ eta_r delta < 1e-3 d``; the kernel's lever arm ``r - delta/2`` changes
    ``a`` by ~``delta/r`` (1e-3 for Hertz); sampling the maximum of ``x`` at
    400 points over 1.3 stopping times errs by ``(dt_sample / T)^2 ~ 1e-5``.
    """
    eta, v0 = 0.1, 0.1
    material = _soft_material(law, 0.5, rolling_stiffness=1.0, rolling_friction=eta)
    d = 7.0 * v0 ** 2 / (10.0 * eta * G)
    t_stop = v0 / (5.0 / 7.0 * eta * G)
    x, v = _roll_on_floor(material, v0, 1.3 * t_stop)
    assert x.max() == pytest.approx(d, rel=0.01)
    assert abs(v[-1]) < 0.02 * v0          # at rest, up to the elastic rocking of the spring


@pytest.mark.parametrize("law", LAWS)
def test_without_rolling_stiffness_sphere_rolls_on_vs_ai_2011(law):
    r"""``rolling_stiffness = 0`` disables the rolling moment: the sphere keeps rolling at ``v0``.

    Reference: without rolling resistance a sphere rolling without slip on a
    level floor keeps its speed (no friction force is needed). After 1.3
    stopping times of :func:`test_rolling_resistance_stop_distance_vs_ai_2011`
    it has rolled :math:`1.3\,v_0 t_{stop} = 2.6\,d`, far beyond ``d``.

    Tolerance 1 % on the speed: the contact carries only the
    tiny elastic transient of the static overlap.
    """
    eta, v0 = 0.1, 0.1
    material = _soft_material(law, 0.5, rolling_stiffness=0.0, rolling_friction=eta)
    d = 7.0 * v0 ** 2 / (10.0 * eta * G)
    t_stop = v0 / (5.0 / 7.0 * eta * G)
    x, v = _roll_on_floor(material, v0, 1.3 * t_stop, n_samples=10)
    assert x[-1] > 2.5 * d
    assert v[-1] == pytest.approx(v0, rel=0.01)
