r"""Validation cases of the contact laws (``dem_core``): binary normal impacts.

How a collision is measured (:func:`collide`)
---------------------------------------------
With gravity off the bodies fly freely before and after the contact, so the
leapfrog positions are exactly linear in time there. The contact starts when
the free-flight gap closes, ``t_in = gap / v``, and ends at the zero crossing
of the gap extrapolated back from the free flight after it,
``t_out = T - gap(T) / v_out``; the duration is ``t_out - t_in`` and the
restitution ``v_out / v`` (relative normal velocities after and before).

References
----------
.. [1] Johnson, K. L. (1985). Contact Mechanics. CUP, ch. 11 (Hertz impact).
.. [2] Schäfer, J., Dippel, S., Wolf, D. E. (1996). Force schemes in simulations
       of granular materials. J. Phys. I France 6:5-20.
.. [3] Pöschel, T., Schwager, T. (2005). Computational Granular Dynamics. Springer.
"""
from __future__ import annotations

import math

import numpy as np

from . import Case, Curve, Result, register

#: direction of the line of centres (oblique: every vector component is used)
AXIS = np.array([1.0, 2.0, 2.0]) / 3.0
#: wall normal of the sphere-wall impacts
WALL_NORMAL = np.array([2.0, -1.0, 2.0]) / 3.0
RADIUS = 1e-3                     # [m]
SPEED = 1.0                       # relative normal impact speed [m/s]


def collide(material, v, t_ref, wall_material=None, dt_fraction=0.01, radius=RADIUS, record=False):
    """One normal impact at relative speed ``v`` [m/s], measured as the module docstring says.

    Two equal spheres of ``material`` approach along :data:`AXIS` at ``±v/2``,
    or (``wall_material`` given) one sphere hits a wall of normal
    :data:`WALL_NORMAL` at ``v``. ``t_ref`` [s] (the expected duration) sets the
    initial gap (5 % of the contact) and the simulated time (1.5 contacts); the
    time step is ``dt_fraction`` of :meth:`Scene.critical_dt`.

    Returns
    -------
    dict
        ``duration`` [s], ``restitution`` (``v_out / v``), ``dt`` [s]; with
        ``record`` (two spheres only) also ``time`` [s] since the first touch,
        ``force`` [N] and ``overlap`` [m] of the contact at every step.

    Raises
    ------
    RuntimeError
        If the bodies still touch or do not fly apart at the end (``t_ref`` too short).
    """
    from dem_core import Scene

    scene = Scene(gravity=(0.0, 0.0, 0.0))
    gap = 0.05 * t_ref * v
    if wall_material is None:
        n = AXIS
        scene.add_spheres([np.zeros(3), -(2.0 * radius + gap) * n], radius, material,
                          velocity=[-0.5 * v * n, 0.5 * v * n])
    else:
        n = WALL_NORMAL
        scene.add_spheres([(radius + gap) * n], radius, material, velocity=-v * n)
        scene.add_wall((0.0, 0.0, 0.0), n, wall_material)
    dt = dt_fraction * scene.critical_dt()
    n_steps = int(math.ceil((gap / v + 1.5 * t_ref) / dt))
    samples = []

    def sample(s):
        force = s.exchange.read("contact_normal_force")
        overlap = s.exchange.read("contact_overlap")
        samples.append((s.time, force.max() if force.size else 0.0,
                        overlap.max() if overlap.size else 0.0))

    scene.run(n_steps, dt, progress=False, callback=sample if record and wall_material is None else None)
    p = scene.particles
    if wall_material is None:
        gap_end = (p.position[0] - p.position[1]) @ n - 2.0 * radius
        v_out = (p.velocity[0] - p.velocity[1]) @ n
    else:
        gap_end = p.position[0] @ n - radius
        v_out = p.velocity[0] @ n
    if not (v_out > 0.0 and gap_end > v_out * dt):
        raise RuntimeError(f"the contact is not over after {n_steps} steps (gap {gap_end:.3g} m, "
                           f"separation speed {v_out:.3g} m/s): t_ref too short")
    t_out = n_steps * dt - gap_end / v_out
    out = {"duration": t_out - gap / v, "restitution": v_out / v, "dt": dt}
    if samples:
        data = np.array(samples)
        out.update(time=data[:, 0] - gap / v, force=data[:, 1], overlap=data[:, 2])
    return out


# --------------------------------------------------------------------- Hertz
ALUMINIUM = dict(young=7e10, poisson=0.3, density=2700.0, friction=0.3)


def hertz_impact_reference(young, poisson, density, v, radius=RADIUS, n_points=201):
    r"""Hertz's elastic impact of two equal spheres (Johnson 1985, ch. 11).

    .. math::
        \delta_{max} = \Big(\frac{15\,m^* v^2}{16\,E^*\sqrt{R^*}}\Big)^{2/5},\quad
        t(\delta) = \frac{\delta_{max}}{v}\int_0^{\delta/\delta_{max}}\frac{du}{\sqrt{1-u^{5/2}}},\quad
        F = \tfrac43 E^*\sqrt{R^*}\,\delta^{3/2}

    with :math:`E^* = E/(2(1-\nu^2))`, :math:`R^* = r/2`, :math:`m^* = m/2`;
    the contact lasts :math:`t_c = 2\,t(\delta_{max}) = 2.943\,\delta_{max}/v`.

    Returns
    -------
    dict
        ``duration`` [s], ``peak_force`` [N], ``time`` [s] and ``force`` [N]
        (the force history over the contact, ``n_points`` points).
    """
    from scipy.integrate import quad

    e_star = young / (2.0 * (1.0 - poisson ** 2))
    r_star = radius / 2.0
    m_star = density * 4.0 / 3.0 * math.pi * radius ** 3 / 2.0
    delta_max = (15.0 * m_star * v ** 2 / (16.0 * e_star * math.sqrt(r_star))) ** 0.4
    integrand = lambda u: 1.0 / math.sqrt(1.0 - u ** 2.5)        # noqa: E731
    half = delta_max / v * quad(integrand, 0.0, 1.0)[0]
    u = np.linspace(0.0, 1.0, n_points // 2 + 1)
    t_rise = np.array([delta_max / v * quad(integrand, 0.0, x)[0] for x in u])
    force_rise = 4.0 / 3.0 * e_star * math.sqrt(r_star) * (u * delta_max) ** 1.5
    time = np.concatenate([t_rise, 2.0 * half - t_rise[-2::-1]])
    force = np.concatenate([force_rise, force_rise[-2::-1]])
    return {"duration": 2.0 * half, "peak_force": float(force_rise[-1]), "time": time, "force": force}


def _hertz_impact(quick: bool) -> Result:
    from dem_core import Material

    material = Material(**ALUMINIUM, law="hertz_mindlin")
    ref = hertz_impact_reference(ALUMINIUM["young"], ALUMINIUM["poisson"], ALUMINIUM["density"], SPEED)
    fractions = [0.2, 0.1, 0.05, 0.02] + ([] if quick else [0.01, 0.005])
    errors, last = [], None
    for fraction in fractions:
        run = collide(material, SPEED, ref["duration"], dt_fraction=fraction, record=True)
        errors.append(max(abs(run["duration"] / ref["duration"] - 1.0), abs(run["restitution"] - 1.0),
                          abs(run["force"].max() / ref["peak_force"] - 1.0)))
        last = run
    inside = (last["time"] >= 0.0) & (last["time"] <= ref["duration"])
    curves = [Curve(ref["time"] * 1e6, ref["force"], "Hertz (Johnson 1985)", reference=True),
              Curve(last["time"][inside][::4] * 1e6, last["force"][inside][::4],
                    f"multigrain, dt = {fractions[-1]} critical")]
    return Result(errors[-1], fractions, errors, "time step / critical step", curves,
                  "time since first touch [us]", "normal force [N]",
                  f"two aluminium spheres, r = 1 mm, 1 m/s: contact time {last['duration']:.5g} s "
                  f"(Hertz {ref['duration']:.5g} s), restitution {last['restitution']:.6f} (elastic: 1), "
                  f"peak force {last['force'].max():.5g} N (Hertz {ref['peak_force']:.5g} N)")


register(Case(
    name="hertz_impact", package="dem_core",
    model="Hertz-Mindlin law, elastic impact of two spheres (Scene.run)",
    reference="Hertz impact: contact time, restitution 1, peak force",
    citation="Johnson, K. L. (1985). Contact Mechanics. CUP, ch. 11.",
    compared="max rel. error of contact time, restitution, peak force",
    tolerance=1e-2, run=_hertz_impact))


# ------------------------------------------------------------ spring-dashpot
LINEAR = dict(young=1e9, poisson=0.3, density=2500.0, friction=0.3, law="viscoelastic")
KN, CN = 1e6, 0.3                 # normal stiffness [N/m] and damping [N s/m]


def damped_oscillator(kn, cn, m_star, v, n_points=201):
    r"""Normal impact of a linear spring-dashpot (Schäfer et al. 1996; Pöschel & Schwager 2005).

    .. math::
        m^*\ddot\delta + c_n\dot\delta + k_n\delta = 0,\ \delta(0) = 0,\ \dot\delta(0) = v:\quad
        \delta(t) = \frac{v}{\omega_d} e^{-\beta t}\sin\omega_d t,\quad
        t_c = \frac{\pi}{\omega_d},\quad e = e^{-\beta t_c}

    with :math:`\beta = c_n/(2m^*)`, :math:`\omega_d = \sqrt{k_n/m^* - \beta^2}`.

    Returns
    -------
    dict
        ``duration`` [s], ``restitution``, ``time`` [s], ``overlap`` [m].
    """
    beta = cn / (2.0 * m_star)
    omega = math.sqrt(kn / m_star - beta ** 2)
    t_c = math.pi / omega
    t = np.linspace(0.0, t_c, n_points)
    return {"duration": t_c, "restitution": math.exp(-beta * t_c), "time": t,
            "overlap": v / omega * np.exp(-beta * t) * np.sin(omega * t)}


def _linear_restitution(quick: bool) -> Result:
    from dem_core import Material

    material = Material(**LINEAR, kn=KN, cn=CN)
    m_star = LINEAR["density"] * 4.0 / 3.0 * math.pi * RADIUS ** 3 / 2.0
    ref = damped_oscillator(KN, CN, m_star, SPEED)
    fractions = [0.2, 0.1, 0.05, 0.02] + ([] if quick else [0.01, 0.005])
    errors, last = [], None
    for fraction in fractions:
        run = collide(material, SPEED, ref["duration"], dt_fraction=fraction, record=True)
        errors.append(max(abs(run["duration"] / ref["duration"] - 1.0),
                          abs(run["restitution"] / ref["restitution"] - 1.0)))
        last = run
    inside = (last["time"] >= 0.0) & (last["time"] <= ref["duration"])
    curves = [Curve(ref["time"] * 1e6, ref["overlap"] * 1e6, "damped oscillator", reference=True),
              Curve(last["time"][inside][::4] * 1e6, last["overlap"][inside][::4] * 1e6,
                    f"multigrain, dt = {fractions[-1]} critical")]
    return Result(errors[-1], fractions, errors, "time step / critical step", curves,
                  "time since first touch [us]", "overlap [um]",
                  f"two spheres, kn = {KN:g} N/m, cn = {CN:g} N s/m, 1 m/s: restitution "
                  f"{last['restitution']:.5f} (analytical {ref['restitution']:.5f}), contact time "
                  f"{last['duration']:.5g} s (analytical {ref['duration']:.5g} s); the dashpot's "
                  "half-step lag bounds the error by c dt / m* (first order in dt); within that bound it "
                  "varies with the fraction of a step at which the contact ends")


register(Case(
    name="linear_restitution", package="dem_core",
    model="linear spring-dashpot (viscoelastic law, kn and cn given), two spheres",
    reference="damped harmonic oscillator: restitution and contact time",
    citation=("Schäfer, Dippel, Wolf (1996), J. Phys. I France 6:5; Pöschel, Schwager (2005). "
              "Computational Granular Dynamics. Springer."),
    compared="max rel. error of restitution and contact time",
    tolerance=1e-2, run=_linear_restitution))
