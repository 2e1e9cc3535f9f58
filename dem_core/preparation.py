r"""Sample preparation: gravity deposition and servo-controlled isotropic compression.

Contract
--------
Plain functions over the public :class:`~dem_core.scene.Scene` API (``run``,
``step``, ``set_wall_velocity``, ``box_bounds``, ``unbalanced_force``,
``porosity``, ``coordination_number``, the ``walls``/``particles``/``contacts``
arrays); nothing here is jitted. Each function advances the scene in place and
returns a summary ``dict`` of plain Python numbers and lists (JSON-ready).

* When a run converges the summary has ``converged = True``.
* When ``max_steps`` is reached first, :class:`ConvergenceError` (a
  ``RuntimeError``) is raised; the scene keeps the state reached (walls
  stopped) and the error's ``summary`` attribute holds the same summary, with
  ``converged = False``, so a caller may accept an approximate state.
* Invalid arguments raise ``ValueError`` / ``TypeError`` naming the value,
  before any step is taken.

Sign convention (the toolkit's): stresses are **tension positive**, pressures
**compression positive**. :func:`wall_pressures` and the ``pressure`` of
:func:`isotropic_compression` are pressures (a ``pressure`` of ``1e5`` Pa
squeezes the sample), while :meth:`Scene.stress <dem_core.scene.Scene.stress>`
(Love–Weber) is a stress, so an isotropically compressed sample has
``-trace(scene.stress()) / 3 ~ +pressure``.

Box walls: :meth:`Scene.add_box <dem_core.scene.Scene.add_box>` and
:func:`box_walls` give the six wall ids as a :class:`~coupling.box.FaceList`,
indexed by face name (``"x_lo"`` ... ``"z_hi"``) or position 0..5.

Units: SI (m, s, N, Pa).
"""
from __future__ import annotations

import math
import numbers

import numpy as np

from coupling.box import FACES, FaceList
from coupling.progress import bar as progress_bar

from . import _checks as chk

__all__ = [
    "ConvergenceError",
    "DEFAULT_INERTIAL_NUMBER",
    "box_walls",
    "gravity_deposition",
    "isotropic_compression",
    "kinetic_energy",
    "wall_pressures",
]

#: inertial number that sets the default maximum strain rate of
#: :func:`isotropic_compression` (see its Notes)
DEFAULT_INERTIAL_NUMBER = 1e-2


class ConvergenceError(RuntimeError):
    """A preparation stage reached ``max_steps`` before its criteria were met.

    Attributes
    ----------
    summary : dict
        The summary the function would have returned, with ``converged=False``.
    """

    def __init__(self, message: str, summary: dict):
        super().__init__(message)
        self.summary = summary


# --------------------------------------------------------------------------- validation
def _positive(name: str, value, unit: str = "") -> float:
    return chk.real_scalar(name, value, lo=0.0, lo_open=True, unit=unit)


def _count(name: str, value, minimum: int = 1) -> int:
    return chk.integer(name, value, lo=minimum)


def _check_particles(scene) -> None:
    if scene.particles.n == 0:
        raise ValueError("the scene has no spheres; add some with Scene.add_spheres")


def _time_step(scene, dt) -> float:
    """``dt`` validated against the critical step; default: ``scene.dt``, else half the critical
    step, or the step of the scene's ``time_stepper`` if it has one."""
    if dt is None and getattr(scene, "time_stepper", None) is not None:
        dt = scene._default_dt()      # the time stepper's current step
    elif dt is None:
        dt = scene.dt if scene.dt is not None else 0.5 * scene.critical_dt()
    dt = _positive("dt", dt, "s")
    crit = scene.critical_dt()
    if dt > crit:
        raise ValueError(f"dt = {dt:.4g} s is above the critical time step {crit:.4g} s")
    return dt


def box_walls(scene, box: int = 0) -> FaceList:
    """The six wall ids of box ``box`` (order of :meth:`Scene.add_box` calls) as a
    :class:`~coupling.box.FaceList`: by face name or position, ``walls["z_hi"]`` is
    ``walls[5]``; checked axis-aligned and inward (``ValueError``/``TypeError`` for no
    box, a bad index or walls that are no longer the box's faces)."""
    return _box_walls(scene, box)


def _box_walls(scene, box) -> FaceList:
    """Wall ids ``x_lo .. z_hi`` of box ``box``, checked axis-aligned and inward."""
    if not scene.boxes:
        raise ValueError("the scene has no box; isotropic compression moves the walls of a "
                         "box made with Scene.add_box")
    if isinstance(box, bool) or not isinstance(box, numbers.Integral):
        raise TypeError(f"box must be an int index, got {box!r}")
    if not 0 <= box < len(scene.boxes):
        raise ValueError(f"no box {box!r}; the scene has {len(scene.boxes)} box(es)")
    ids = [int(w) for w in scene.boxes[box]]
    for k, w in enumerate(ids):
        expected = np.zeros(3)
        expected[k // 2] = 1.0 if k % 2 == 0 else -1.0
        if not np.allclose(scene.walls.normal[w], expected, atol=1e-12):
            raise ValueError(f"wall {w} of box {box} is not the axis-aligned inward face {FACES[k]} "
                             f"(normal {scene.walls.normal[w]})")
    return FaceList(ids)


def _progress_bar(progress: bool, total: int, desc: str):
    """The bar of a preparation loop (:func:`coupling.progress.bar`), or None."""
    return progress_bar(total, desc, progress=progress)


# --------------------------------------------------------------------------- measures
def kinetic_energy(scene) -> float:
    r"""Translational plus rotational kinetic energy of the spheres [J].

    .. math:: E_k = \sum_p \tfrac12 m_p |v_p|^2 + \tfrac12 I_p |\omega_p|^2

    Velocities are the leapfrog half-step values ``v(t - dt/2)``.
    """
    ps = scene.particles
    v2 = np.einsum("ij,ij->i", ps.velocity, ps.velocity)
    w2 = np.einsum("ij,ij->i", ps.angular_velocity, ps.angular_velocity)
    return float(0.5 * (ps.mass @ v2 + ps.inertia @ w2))


def wall_pressures(scene, box: int = 0) -> np.ndarray:
    r"""Mean normal pressure on each pair of opposite walls of a box [Pa], **compression positive**.

    Parameters
    ----------
    scene : Scene
    box : int
        Index of the box (order of :meth:`Scene.add_box` calls).

    Returns
    -------
    ndarray, shape (3,)
        :math:`p_a` for the x, y and z axes (minus the axis normal stresses).

    Notes
    -----
    With :math:`F_w` the force the spheres exert on wall :math:`w`
    (``scene.walls.force``, from the last step), :math:`n_w` its inward normal
    and :math:`A_a` the current area of a face normal to axis :math:`a`,

    .. math:: p_a = \frac{-F_{a^-}\cdot n_{a^-} - F_{a^+}\cdot n_{a^+}}{2 A_a}

    i.e. the mean of the two opposite faces (they differ by the weight of the
    sample under gravity, and transiently by inertia).
    """
    return _axis_pressures(scene, _box_walls(scene, box), box)


def _axis_pressures(scene, ids, box):
    """:func:`wall_pressures` without the checks (``ids`` from :func:`_box_walls`)."""
    lo, hi = scene.box_bounds(box)
    span = hi - lo
    area = np.array([span[1] * span[2], span[0] * span[2], span[0] * span[1]])
    f = scene.walls.force
    nrm = scene.walls.normal
    push = np.array([-float(f[w] @ nrm[w]) for w in ids])
    return 0.5 * (push[0::2] + push[1::2]) / area


def wall_stiffness(scene) -> np.ndarray:
    r"""Secant normal stiffness of the contacts on every wall [N/m], shape (n_walls,)
    (:math:`K_w = \sum_c F_n^c/\delta^c`; what the wall servos divide by)."""
    return _wall_stiffness(scene)


def _wall_stiffness(scene) -> np.ndarray:
    r"""Secant normal stiffness summed over the touching contacts of every wall [N/m].

    :math:`K_w = \sum_{c \in w} F_n^c / \delta^c` with the normal force and the
    overlap of each sphere–wall contact; exact :math:`k_n` for the linear law,
    2/3 of the tangent stiffness for Hertz–Mindlin.
    """
    ps, ws, cs = scene.particles, scene.walls, scene.contacts
    k = np.zeros(ws.n)
    if cs.wall_index.size == 0:
        return k
    p = cs.wall_particle
    w = cs.wall_index
    nrm = ws.normal[w]
    delta = ps.radius[p] - np.einsum("ij,ij->i", ps.position[p] - ws.point[w], nrm)
    fn = np.einsum("ij,ij->i", cs.wall_force, nrm)   # force on the sphere, along the inward normal
    touch = (delta > 0.0) & (fn > 0.0)
    if touch.any():
        k += np.bincount(w[touch], weights=fn[touch] / delta[touch], minlength=ws.n)
    return k


def _summary_common(scene, steps: int, time0: float) -> dict:
    out = {
        "steps": int(steps),
        "time": float(scene.time - time0),
        "unbalanced_force": float(scene.unbalanced_force()),
        "coordination_number": float(scene.coordination_number()),
        "n_particles": int(scene.particles.n),
    }
    return out


# --------------------------------------------------------------------------- deposition
def gravity_deposition(scene, *, max_steps, dt=None, unbalanced=0.01, kinetic=1e-4,
                       check_every=100, progress=True) -> dict:
    r"""Let the spheres settle under gravity until they are in static equilibrium.

    Parameters
    ----------
    scene : Scene
        A scene with spheres, non-zero gravity and something to settle on
        (walls or a box). Its damping is used as is (local damping 0.2–0.7
        settles much faster than none).
    max_steps : int
        Most steps to take, >= 1.
    dt : float, optional
        Time step [s]; default the scene's default (``scene.dt`` or half the
        critical step).
    unbalanced : float
        Threshold of :meth:`Scene.unbalanced_force` [-], > 0 (YADE's usual 0.01).
    kinetic : float
        Threshold of the kinetic energy ratio :math:`\kappa` below, > 0.
    check_every : int
        Steps between two checks of the criteria (each costs about one step).
    progress : bool
        Show a progress bar where :mod:`coupling.progress` allows it (stderr a
        terminal, ``MULTIGRAIN_PROGRESS`` not 0).

    Returns
    -------
    dict
        ``converged`` (True), ``steps``, ``time`` [s] (simulated time of this
        call), ``unbalanced_force``, ``kinetic_ratio`` (:math:`\kappa`),
        ``coordination_number``, ``n_particles``, and when the scene has a box:
        ``bed_height`` [m] (top of the highest sphere above the box floor,
        along ``-g``) and ``porosity`` of the box cut at that height (``None``
        when gravity is not along a box axis, then ``box_porosity`` only).

    Raises
    ------
    ValueError, TypeError
        Invalid arguments, no spheres, zero gravity, ``dt`` above critical.
    ConvergenceError
        ``max_steps`` reached first; ``err.summary`` has ``converged=False``.

    Notes
    -----
    Converged when, at a check, both

    .. math::
        \frac{\langle |F_p + F^{ext}_p + m_p g| \rangle}{\langle |F_c| \rangle} < \text{unbalanced}
        \quad\text{and}\quad
        \kappa = \frac{E_k}{M\,|g|\,\bar d} < \text{kinetic},

    with the unbalanced force ratio of YADE [2]_ (mean resultant force on the
    spheres over mean sphere–sphere contact force), :math:`E_k` the kinetic
    energy (:func:`kinetic_energy`), :math:`M` the total mass and
    :math:`\bar d` the mean diameter: :math:`\kappa` is the kinetic energy in
    units of the work needed to lift the whole sample by one grain diameter,
    :math:`\kappa = v_{rms}^2 / (2 |g| \bar d)` for pure translation. The
    force criterion alone can be met by a sample still in free fall with a few
    balanced contacts; the energy criterion alone by a sample momentarily at
    rest at a bounce. The default :math:`10^{-4}` means
    :math:`v_{rms} \approx 2.8` mm/s for 2 mm grains.

    References
    ----------
    .. [1] Cundall, P. A., Strack, O. D. L. (1979). A discrete numerical model
       for granular assemblies. Géotechnique 29(1), 47–65.
    .. [2] Šmilauer, V. et al. (2021). Yade documentation, 3rd ed.,
       ``yade.utils.unbalancedForce``. doi:10.5281/zenodo.5705394
    """
    _check_particles(scene)
    max_steps = _count("max_steps", max_steps)
    check_every = _count("check_every", check_every)
    unbalanced = _positive("unbalanced", unbalanced)
    kinetic = _positive("kinetic", kinetic)
    g = float(np.linalg.norm(scene.gravity))
    if g == 0.0:
        raise ValueError("gravity deposition needs non-zero scene.gravity, got (0, 0, 0) m/s^2")
    dt = _time_step(scene, dt)
    ps = scene.particles
    weight_scale = float(ps.mass.sum()) * g * 2.0 * float(ps.radius.mean())

    time0 = scene.time
    steps = 0
    converged = False
    ratio = math.inf
    bar = _progress_bar(progress, max_steps, "deposition")
    try:
        while steps < max_steps:
            n = min(check_every, max_steps - steps)
            scene.run(n, dt, progress=False)
            steps += n
            ratio = kinetic_energy(scene) / weight_scale
            ub = scene.unbalanced_force()
            if bar is not None:
                bar.update(n)
                bar.set_postfix(unbalanced=f"{ub:.3g}", kinetic=f"{ratio:.3g}", refresh=False)
            if ub < unbalanced and ratio < kinetic:
                converged = True
                break
    finally:
        if bar is not None:
            bar.close()

    out = {"converged": converged}
    out.update(_summary_common(scene, steps, time0))
    out["kinetic_ratio"] = float(ratio)
    out["dt"] = dt
    if scene.boxes:
        lo, hi = scene.box_bounds()
        out["box_porosity"] = float(scene.porosity(lo, hi))
        down = scene.gravity / g
        axis = int(np.argmax(np.abs(down)))
        if abs(abs(down[axis]) - 1.0) < 1e-12:
            top_lo, top_hi = lo.copy(), hi.copy()
            if down[axis] < 0:   # floor at lo, bed grows towards hi
                top = float(np.max(ps.position[:, axis] + ps.radius))
                top_hi[axis] = min(hi[axis], top)
                out["bed_height"] = float(top_hi[axis] - lo[axis])
            else:
                top = float(np.min(ps.position[:, axis] - ps.radius))
                top_lo[axis] = max(lo[axis], top)
                out["bed_height"] = float(hi[axis] - top_lo[axis])
            out["porosity"] = float(scene.porosity(top_lo, top_hi))
        else:
            out["porosity"] = None
    if not converged:
        raise ConvergenceError(
            f"gravity deposition did not settle in {max_steps} steps: unbalanced force "
            f"{out['unbalanced_force']:.3g} (threshold {unbalanced:g}), kinetic ratio "
            f"{ratio:.3g} (threshold {kinetic:g}); raise max_steps or the scene damping", out)
    return out


# --------------------------------------------------------------------------- compression
def isotropic_compression(scene, pressure, *, box=0, rate=None, tolerance=0.01,
                          unbalanced=0.01, max_steps, dt=None, gain=0.25, check_every=10,
                          progress=True) -> dict:
    r"""Compress a box of spheres isotropically to ``pressure`` with servo-controlled walls.

    The six walls of box ``box`` move along their normals, one velocity per
    axis (both walls of a pair move symmetrically), set before every step from
    the pressure error on that axis, as the isotropic stage of YADE's
    ``TriaxialStressController`` [2]_.

    Parameters
    ----------
    scene : Scene
        A scene with spheres inside box ``box`` (made by :meth:`Scene.add_box`).
        Gravity is allowed (then the axis pressure is the mean of floor and
        ceiling) but usually zero for isotropic states.
    pressure : float
        Target wall pressure on every axis [Pa], **compression positive**, > 0
        (the axis normal stresses reach ``-pressure``).
    box : int
        Index of the box whose walls are servo-controlled.
    rate : float, optional
        Maximum strain rate of each axis [1/s], > 0: each wall moves at most at
        ``rate * L_a / 2`` [m/s]. Default from the inertial number (Notes).
    tolerance : float
        Relative pressure tolerance, in (0, 1): converged needs
        :math:`|p_a - p^*| \le` ``tolerance`` :math:`p^*` on all axes.
    unbalanced : float
        Threshold of :meth:`Scene.unbalanced_force` [-], > 0.
    max_steps : int
        Most steps to take, >= 1.
    dt : float, optional
        Time step [s]; default ``scene.dt`` or half the critical step.
    gain : float
        Servo gain :math:`g` in (0, 1], default 0.25: ``1 - stressDamping`` of YADE's
        ``TriaxialStressController`` (whose default ``stressDamping = 0.25`` is ``gain = 0.75``;
        see :mod:`dem_core.servo`).
    check_every : int
        While all pressures are within tolerance, the unbalanced force is
        computed every ``check_every`` steps.
    progress : bool
        Show a progress bar where :mod:`coupling.progress` allows it (stderr a
        terminal, ``MULTIGRAIN_PROGRESS`` not 0).

    Returns
    -------
    dict
        ``converged`` (True), ``steps``, ``time`` [s], ``dt`` [s],
        ``pressure`` [Pa] (the target), ``wall_pressures`` (three axis pressures
        [Pa], compression positive, :func:`wall_pressures`), ``mean_pressure`` [Pa],
        ``max_relative_error``, ``unbalanced_force``, ``coordination_number``,
        ``porosity`` (of the final box), ``box_lo``, ``box_hi`` [m],
        ``max_wall_speed`` (three values [m/s]), ``n_particles``.

    Raises
    ------
    ValueError, TypeError
        ``pressure <= 0``, no box / no spheres, bad tolerances or counts,
        ``dt`` above critical.
    ConvergenceError
        ``max_steps`` reached first (the walls are stopped, ``err.summary``
        has ``converged=False``).

    Notes
    -----
    Servo law, per axis :math:`a` (walls :math:`a^-`, :math:`a^+`), evaluated
    from the wall forces of the previous step:

    .. math::
        \dot u_a = \operatorname{clip}\Big(
            g\,\frac{(p^* - p_a) A_a}{K_a\,\Delta t},\;
            -\dot u_{max,a},\; \dot u_{max,a}\Big),
        \qquad K_a = \tfrac12 (K_{a^-} + K_{a^+}),

    with :math:`p_a` from :func:`wall_pressures`, :math:`A_a` the face
    area and :math:`K_w = \sum_c F_n^c/\delta^c` the normal stiffness of the
    contacts touching wall :math:`w` (the contact stiffness :math:`k_n` for the
    linear law). :math:`\dot u_a > 0` moves both walls inwards. A wall
    displacement :math:`\Delta u` changes the wall force by *at most*
    :math:`K_w \Delta u` (the wall contacts are in series with the softer
    packing), so :math:`g \le 1` never overshoots through the stiffness
    estimate, and the error decays geometrically once the packing is
    stressed. A wall without contacts moves at the speed limit.

    Speed limit: :math:`\dot u_{max,a} = \dot\varepsilon_{max} L_a / 2`. By
    default :math:`\dot\varepsilon_{max}` keeps the inertial number [3]_ [4]_

    .. math:: I = \dot\varepsilon\, \bar d \sqrt{\rho / p^*}

    at :data:`DEFAULT_INERTIAL_NUMBER` (``1e-2``), with :math:`\bar d` the mean
    diameter and :math:`\rho` the mean grain density; the final approach is
    slower still (the servo speed drops with the error), and the sample is
    relaxed to the ``unbalanced`` threshold before returning, so the end state
    is static even if the early, loose stage was faster than quasi-static
    (:math:`I < 10^{-3}` [4]_). Pass a smaller ``rate`` for a more
    quasi-static path.

    Converged when every :math:`|p_a - p^*| \le` ``tolerance``
    :math:`p^*` and the unbalanced force is below ``unbalanced``; then
    all six walls are stopped (velocity 0). They are stopped too when
    ``max_steps`` is reached. The unbalanced force does not see *rattlers*
    (spheres without contacts carry no force, and local damping acts on
    forces only), which may keep flying through their cages at the speed the
    compression gave them; zero ``scene.particles.velocity`` afterwards if
    they matter (e.g. they trigger Verlet-list rebuilds).

    References
    ----------
    .. [1] Cundall, P. A., Strack, O. D. L. (1979). A discrete numerical model
       for granular assemblies. Géotechnique 29(1), 47–65.
    .. [2] Šmilauer, V. et al. (2021). Yade documentation, 3rd ed.,
       ``TriaxialStressController`` (``stressDamping``, ``max_vel``).
       doi:10.5281/zenodo.5705394
    .. [3] GDR MiDi (2004). On dense granular flows. Eur. Phys. J. E 14, 341–365.
    .. [4] da Cruz, F., Emam, S., Prochnow, M., Roux, J.-N., Chevoir, F.
       (2005). Rheophysics of dense granular materials: discrete simulation of
       plane shear flows. Phys. Rev. E 72, 021309.
    """
    target = _positive("pressure", pressure, "Pa (compression positive)")
    ids = _box_walls(scene, box)
    _check_particles(scene)
    tolerance = _positive("tolerance", tolerance)
    if tolerance >= 1.0:
        raise ValueError(f"tolerance is relative and must lie in (0, 1), got {tolerance!r}")
    unbalanced = _positive("unbalanced", unbalanced)
    gain = _positive("gain", gain)
    if gain > 1.0:
        raise ValueError(f"gain must lie in (0, 1], got {gain!r}")
    max_steps = _count("max_steps", max_steps)
    check_every = _count("check_every", check_every)
    dt = _time_step(scene, dt)
    ps = scene.particles
    if rate is None:
        diameter = 2.0 * float(ps.radius.mean())
        density = float(ps.mass.sum() / np.sum(4.0 / 3.0 * math.pi * ps.radius ** 3))
        rate = DEFAULT_INERTIAL_NUMBER / (diameter * math.sqrt(density / target))
    else:
        rate = _positive("rate", rate, "1/s")
    from .servo import BoxServo

    servo = BoxServo(scene, box, gain=gain, max_strain_rate=rate, stiffness_every=1)
    for a in range(3):
        servo.set_pressure("xyz"[a], target)

    time0 = scene.time
    steps = 0
    converged = False
    sigma = _axis_pressures(scene, ids, box)
    ub = math.inf
    vmax_used = np.zeros(3)
    bar = _progress_bar(progress, max_steps, "isotropic compression")
    try:
        while steps < max_steps:
            # servo: velocities from the forces of the previous step
            v = servo.update(dt, rate)[0::2]
            vmax_used = np.maximum(vmax_used, np.abs(v))
            scene.step(dt)
            steps += 1
            sigma = _axis_pressures(scene, ids, box)
            rel = np.abs(sigma - target) / target
            if bar is not None and steps % 100 == 0:
                bar.update(100)
                bar.set_postfix(pressure=f"{sigma.mean() / target:.3f}", refresh=False)
            if rel.max() <= tolerance and steps % check_every == 0:
                ub = scene.unbalanced_force()
                if ub < unbalanced:
                    converged = True
                    break
    finally:
        servo.stop()
        if bar is not None:
            bar.close()

    lo, hi = scene.box_bounds(box)
    out = {"converged": converged}
    out.update(_summary_common(scene, steps, time0))
    out.update({
        "dt": dt,
        "pressure": target,
        "wall_pressures": [float(s) for s in sigma],
        "mean_pressure": float(sigma.mean()),
        "max_relative_error": float(np.max(np.abs(sigma - target)) / target),
        "porosity": float(scene.porosity(lo, hi)),
        "box_lo": [float(x) for x in lo],
        "box_hi": [float(x) for x in hi],
        "max_strain_rate": float(rate),
        "max_wall_speed": [float(x) for x in vmax_used],
    })
    if not converged:
        raise ConvergenceError(
            f"isotropic compression did not converge in {max_steps} steps: axis pressures "
            f"{np.array2string(sigma, precision=4)} Pa vs target {target:g} Pa (tolerance "
            f"{tolerance:g}), unbalanced force {out['unbalanced_force']:.3g} (threshold "
            f"{unbalanced:g}); raise max_steps, the scene damping or rate", out)
    return out
