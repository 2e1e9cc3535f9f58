r"""Stress/strain control of a periodic cell (YADE's ``PeriTriaxController`` and
``PeriIsoCompressor``).

Contract
--------
Plain functions over a :class:`~dem_core.cell.PeriodicScene`; they advance it
in place and return a JSON-ready summary ``dict``. The servo itself runs inside
the compiled stepper every step (:mod:`dem_core.kernels.periodic`, servo law
there); these functions set it up, check the stop criterion every
``check_every`` steps and stop the cell on return (``L = 0``, servo off).

* Converged: every stress-controlled component within ``tolerance`` of its
  target (relative to the largest target magnitude) and the unbalanced force
  below ``unbalanced``; then ``converged = True``.
* ``max_steps`` reached first: :class:`~dem_core.preparation.ConvergenceError`
  with the summary (``converged = False``) in ``err.summary``.
* Bad input raises ``ValueError``/``TypeError`` before any step.

Sign convention: stresses are **tension positive** (see :mod:`dem_core.cell`);
``pressure`` is compression positive.
"""
from __future__ import annotations

import math

import numpy as np

from . import _checks as chk
from .cell import PeriodicScene, _matrix3
from .preparation import DEFAULT_INERTIAL_NUMBER, ConvergenceError, _count, _positive, _progress_bar

__all__ = ["periodic_isotropic_compression", "stress_strain_control"]


def _default_rate(scene, pressure):
    ps = scene.particles
    d = 2.0 * float(ps.radius.mean())
    rho = float(ps.mass.sum() / np.sum(4.0 / 3.0 * math.pi * ps.radius ** 3))
    return DEFAULT_INERTIAL_NUMBER / (d * math.sqrt(rho / pressure))


def stress_strain_control(scene, target_stress, stress_mask, *, velocity_gradient=None, tolerance=0.01,
                          unbalanced=0.01, max_steps, dt=None, gain=0.3, max_strain_rate=None,
                          check_every=20, keep_running=False, progress=True) -> dict:
    r"""Drive a periodic cell with any mix of prescribed ``L_ab`` and target stresses ``sigma_ab``.

    Parameters
    ----------
    scene : PeriodicScene
    target_stress : (3, 3) array_like
        Target stress [Pa], **tension positive** (compression negative); only the
        components of ``stress_mask`` are used.
    stress_mask : (3, 3) array_like of bool
        True: the component is stress-controlled; False: ``L_ab`` is prescribed.
    velocity_gradient : (3, 3) array_like, optional
        Prescribed ``L`` [1/s] for the other components (default zero).
    tolerance : float
        Relative stress error of the stop criterion, in (0, 1).
    unbalanced : float
        Threshold of the unbalanced force ratio [-] of the stop criterion, > 0.
    max_steps : int
        Most steps (>= 1).
    dt : float, optional
        Time step [s]; default the scene's.
    gain : float
        Servo gain in (0, 1].
    max_strain_rate : float, optional
        Bound of the servo's ``|L_ab|`` [1/s]; default from the inertial number
        :data:`~dem_core.preparation.DEFAULT_INERTIAL_NUMBER` at the largest target.
    check_every : int
        Steps between two checks of the stop criterion.
    keep_running : bool
        False: stop the cell (``L = 0``, servo off) on return. True: leave the
        servo and ``L`` on (e.g. to shear at constant lateral stress afterwards).
    progress : bool
        Show a progress bar (tqdm) over ``max_steps``, with the current relative
        stress error, where :mod:`coupling.progress` allows it (stderr a terminal).

    Returns
    -------
    dict
        ``converged``, ``steps``, ``time`` [s], ``stress`` (3x3 list [Pa]),
        ``max_relative_error``, ``unbalanced_force``, ``porosity``,
        ``coordination_number``, ``strain`` (Green–Lagrange, 3x3 list), ``volume`` [m^3].

    Raises
    ------
    ValueError, TypeError
        Bad shapes, a tensile controlled normal target, no controlled component
        and no prescribed ``L``, bad tolerances or counts.
    ConvergenceError
        ``max_steps`` reached first.
    """
    if not isinstance(scene, PeriodicScene):
        raise TypeError(f"scene must be a dem_core.cell.PeriodicScene, got {type(scene).__name__}")
    if scene.particles.n == 0:
        raise ValueError("the scene has no spheres")
    target = _matrix3("target_stress", target_stress)
    mask = chk.bool_array("stress_mask", stress_mask, (3, 3))
    lgrad = np.zeros((3, 3)) if velocity_gradient is None else _matrix3("velocity_gradient", velocity_gradient)
    if not mask.any():
        raise ValueError("stress_mask selects no component: nothing to servo (prescribe L with "
                         "scene.velocity_gradient and Scene.run instead)")
    tolerance = _positive("tolerance", tolerance)
    if tolerance >= 1.0:
        raise ValueError(f"tolerance is relative and must lie in (0, 1), got {tolerance!r}")
    unbalanced = _positive("unbalanced", unbalanced)
    max_steps = _count("max_steps", max_steps)
    check_every = _count("check_every", check_every)
    keep_running = chk.flag("keep_running", keep_running)
    progress = chk.flag("progress", progress)
    gain = chk.real_scalar("gain", gain, lo=0.0, hi=1.0, lo_open=True)
    scale = float(np.abs(target[mask]).max())
    if scale == 0.0:
        raise ValueError("every controlled target stress is zero; give a non-zero confining stress")
    rate = _default_rate(scene, scale) if max_strain_rate is None else _positive("max_strain_rate",
                                                                                 max_strain_rate, "1/s")
    scene.set_stress_control(target, mask, gain=gain, max_strain_rate=rate)   # validates signs, gain
    dt = scene._check_dt(scene._default_dt() if dt is None else dt)
    scene.velocity_gradient = np.where(mask, 0.0, lgrad)
    time0 = scene.time
    steps = 0
    converged = False
    err = math.inf
    ub = math.inf
    sigma = scene.stress()
    bar = _progress_bar(progress, max_steps, "periodic stress control")
    try:
        while steps < max_steps:
            k = min(check_every, max_steps - steps)
            scene.run(k, dt, progress=False)
            steps += k
            sigma = scene.stress()
            err = float(np.abs(sigma - target)[mask].max() / scale)
            if bar is not None:
                bar.update(k)
                bar.set_postfix(stress_error=f"{err:.3g}", refresh=False)
            if err <= tolerance:
                ub = scene.unbalanced_force()
                if ub < unbalanced:
                    converged = True
                    break
    finally:
        if bar is not None:
            bar.close()
        if not keep_running:
            scene.clear_stress_control()
            scene.velocity_gradient = np.zeros((3, 3))
    out = {
        "converged": converged, "steps": int(steps), "time": float(scene.time - time0), "dt": float(dt),
        "stress": sigma.tolist(), "target_stress": target.tolist(), "max_relative_error": err,
        "unbalanced_force": float(scene.unbalanced_force()), "porosity": float(scene.porosity()),
        "coordination_number": float(scene.coordination_number()),
        "strain": scene.cell.strain().tolist(), "volume": float(scene.volume),
        "max_strain_rate": float(rate),
    }
    if not converged:
        raise ConvergenceError(
            f"periodic stress control did not converge in {max_steps} steps: stress error "
            f"{err:.3g} (tolerance {tolerance:g}), unbalanced force {out['unbalanced_force']:.3g} "
            f"(threshold {unbalanced:g}); raise max_steps or the damping", out)
    return out


def periodic_isotropic_compression(scene, pressure, *, tolerance=0.01, unbalanced=0.01, max_steps,
                                   dt=None, gain=0.3, max_strain_rate=None, check_every=20,
                                   progress=True) -> dict:
    r"""Compress a periodic cell isotropically to the mean pressure ``pressure`` (PeriIsoCompressor).

    The three normal components are servo-controlled to :math:`\sigma = -p\,I`
    (tension positive stress), the shear components of ``L`` are held at zero.
    Stop criterion and return value as :func:`stress_strain_control`.

    Parameters
    ----------
    pressure : float
        Target pressure :math:`p = -\operatorname{tr}\sigma/3` [Pa], **compression positive**, > 0.

    Raises
    ------
    ValueError
        ``pressure <= 0`` (the message recalls the sign convention), and as
        :func:`stress_strain_control`.
    """
    pressure = chk.real_scalar("pressure", pressure, finite=False)
    if not (math.isfinite(pressure) and pressure > 0.0):
        raise ValueError(f"pressure must be finite and > 0 Pa (compression positive: p = -trace(sigma)/3), "
                         f"got {pressure!r}")
    p = float(pressure)
    return stress_strain_control(scene, -p * np.eye(3), np.eye(3, dtype=bool), tolerance=tolerance,
                                 unbalanced=unbalanced, max_steps=max_steps, dt=dt, gain=gain,
                                 max_strain_rate=max_strain_rate, check_every=check_every,
                                 progress=progress)
