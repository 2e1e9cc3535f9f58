r"""Rigid-wall triaxial cell (YADE's ``TriaxialStressController``) and the drained
triaxial compression test.

Contract
--------
:class:`TriaxialCell` drives the six walls of a box made by
:meth:`Scene.add_box <dem_core.scene.Scene.add_box>`: each axis takes either a
target stress or a strain rate; the two walls of an axis move symmetrically. It is
the :class:`~dem_core.servo.BoxServo` (per-wall goals, fixed walls, speed bounds,
ramps, YADE's stress mask) with the triaxial defaults and stress-convention readings.
:func:`triaxial_test` runs isotropic consolidation to :math:`\sigma_3`, then
drained axial compression at constant :math:`\sigma_3` (the axial strain rate
optionally ramped up), records the path and writes CSV, HDF5 and a PNG plot (each
file written atomically).

Sign conventions (see :mod:`dem_core.cell`): the axis stresses and strain rates
of :class:`TriaxialCell` are **tension / extension positive** (a confining
target is negative, ``-1e5`` Pa); the soil-mechanics output of
:func:`triaxial_test` is **compression positive**: ``confining_pressure``
:math:`\sigma_3 > 0`, axial stress :math:`\sigma_1`, :math:`q = \sigma_1 - \sigma_3`,
:math:`p = (\sigma_1 + 2\sigma_3)/3`, axial strain :math:`\varepsilon_a = 1 - L/L_0`
and volumetric strain :math:`\varepsilon_v = 1 - V/V_0` (contraction positive,
so a dilating sample has :math:`\varepsilon_v < 0`).

Units: SI (m, s, N, Pa).
"""
from __future__ import annotations

import csv
import dataclasses
import math
import os

import numpy as np

from coupling.box import AXES, axis_index

from . import _checks as chk
from .preparation import ConvergenceError, _box_walls, _count, _positive, _progress_bar, _time_step, isotropic_compression
from .servo import BoxServo

__all__ = ["TriaxialCell", "triaxial_test", "set_friction"]

#: servo updates between two evaluations of the boundary stiffness (it changes slowly)
STIFFNESS_EVERY = 10


class TriaxialCell(BoxServo):
    r"""Per-axis servo of the six walls of a box, in the stress convention (tension positive).

    A :class:`~dem_core.servo.BoxServo` with the defaults of the triaxial test
    (``gain = 0.5``, an integral term ``integral_gain = 0.02``, the boundary
    stiffness re-evaluated every :data:`STIFFNESS_EVERY` updates) and the
    stress-convention readings :meth:`stress` and :meth:`mean_stress`.

    Parameters
    ----------
    scene : Scene
        A scene with a box (:meth:`Scene.add_box`) around the spheres.
    box : int
        Box index.
    gain : float
        Servo gain in (0, 1]: ``1 - stressDamping`` of YADE (see :mod:`dem_core.servo`).
    max_strain_rate : float, optional
        Bound of the servo's axis strain rate [1/s], > 0; default from the inertial
        number ``1e-2`` at the largest target stress (as
        :func:`~dem_core.preparation.isotropic_compression`).
    servo_every : int
        Steps between two servo updates.
    integral_gain : float
        Integral gain in [0, 0.2].

    Notes
    -----
    Servo law: :class:`~dem_core.servo.BoxServo`. With the integral term the
    packing, softer than the wall contacts (:math:`\alpha = K_{sample}/K < 1`,
    about ``d / L``), behaves as :math:`s^2 + \alpha g s + \alpha h = 0`, damping
    ratio :math:`\zeta = g\sqrt{\alpha}/(2\sqrt h)`, 0.8 for the defaults
    (:math:`g = 0.5`, :math:`h = 0.02`) at :math:`\alpha = 0.1`.
    """

    def __init__(self, scene, box: int = 0, gain: float = 0.5, max_strain_rate=None, servo_every: int = 1,
                 integral_gain: float = 0.02):
        super().__init__(scene, box, gain=gain, max_strain_rate=max_strain_rate, integral_gain=integral_gain,
                         stiffness_every=STIFFNESS_EVERY, servo_every=servo_every)

    # ------------------------------------------------------------------ set-up
    def set_stress(self, axis, stress: float, ramp_time=None) -> None:
        """Servo axis ``axis`` (``"x"``, ``"y"``, ``"z"`` or 0, 1, 2) to the normal stress
        ``stress`` [Pa], **tension positive** (< 0)."""
        a = axis_index(axis)
        super().set_stress(AXES[a], stress, ramp_time)

    @property
    def value(self) -> np.ndarray:
        """Goal of each axis: normal stress [Pa] (tension positive) of a stress axis, strain
        rate [1/s] of a strain-rate axis."""
        return np.array([-self._goal[2 * a] if self.mode[a] == "stress" else self.rate[a] for a in range(3)])

    # ---------------------------------------------------------------- measures
    def stress(self) -> np.ndarray:
        """Axis stresses [Pa], tension positive (minus :func:`~dem_core.preparation.wall_pressures`)."""
        return -self.axis_pressures()

    def mean_stress(self, reset: bool = True) -> np.ndarray:
        """Mean of the axis stresses [Pa] (tension positive) seen by the servo updates since the last
        call (or :meth:`stress` if there was none): averages out the step-to-step wall-force noise."""
        return -self.mean_pressure(reset)

    def state(self) -> dict:
        """Stresses [Pa], strains, porosity, coordination number (plain numbers)."""
        return {"stress": self.stress().tolist(), "strain": self.strain().tolist(),
                "volumetric_strain": self.volumetric_strain(), "porosity": self.porosity(),
                "coordination_number": self.scene.coordination_number(), "time": self.scene.time}


def set_friction(scene, friction: float, particles_only: bool = True) -> None:
    """Set the friction coefficient of the sphere materials (and walls unless ``particles_only``).

    The classic preparation compacts with low friction, then shears with the
    real one: raising friction keeps every contact inside its Coulomb cone.
    """
    mu = chk.real_scalar("friction", friction, lo=0.0)
    particles_only = chk.flag("particles_only", particles_only)
    used = set(np.unique(scene.particles.material).tolist())
    for k, m in enumerate(list(scene.materials)):
        if k in used or not particles_only:
            scene.set_material(k, dataclasses.replace(m, friction=mu))


def _write_outputs(prefix: str, columns: dict, summary: dict) -> dict:
    """CSV, HDF5 and PNG next to ``prefix`` (each atomically); returns their paths."""
    from coupling.io.atomic import atomic_write

    folder = os.path.dirname(os.path.abspath(prefix))
    os.makedirs(folder, exist_ok=True)
    names = list(columns)
    rows = np.column_stack([columns[k] for k in names])
    paths = {"csv": prefix + ".csv", "hdf5": prefix + ".h5", "png": prefix + ".png"}
    with atomic_write(paths["csv"]) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(names)
            w.writerows(rows.tolist())
    import h5py
    import json

    with atomic_write(paths["hdf5"]) as tmp:
        with h5py.File(tmp, "w") as f:
            for k in names:
                f.create_dataset(k, data=np.asarray(columns[k]))
            f.attrs["summary"] = json.dumps(summary)
    # a Figure with its own Agg canvas: no pyplot, the process's backend is left alone
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.5, 6.5))
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ea = 100 * np.asarray(columns["axial_strain"])
    ax1.plot(ea, np.asarray(columns["q"]) / 1e3)
    ax1.set_ylabel("q = σ1 − σ3 [kPa]")
    ax1.set_title(f"drained triaxial, σ3 = {summary['confining_pressure'] / 1e3:g} kPa, "
                  f"φ_peak = {summary['peak_friction_angle_deg']:.1f}°")
    ax2.plot(ea, 100 * np.asarray(columns["volumetric_strain"]))
    ax2.set_ylabel("εv [%] (contraction +)")
    ax2.set_xlabel("εa [%]")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_write(paths["png"]) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    return paths


def triaxial_test(scene, confining_pressure, *, box=0, axis="z", axial_strain=0.15, strain_rate=None,
                  inertial_number=1e-3, friction=None, record_every=100, output=None,
                  consolidation_steps=200_000, max_steps=2_000_000, dt=None, gain=0.5,
                  tolerance=0.01, unbalanced=0.01, ramp_strain=None, ramp_time=None,
                  zero_velocities=False, progress=True) -> dict:
    r"""Drained triaxial compression: isotropic consolidation to :math:`\sigma_3`, then axial
    compression at constant lateral stress :math:`\sigma_3`.

    Parameters
    ----------
    scene : Scene
        Spheres in a box (:meth:`Scene.add_box`), no gravity.
    confining_pressure : float
        :math:`\sigma_3` [Pa], **compression positive**, > 0.
    box : int
        Box index.
    axis : {"x", "y", "z"} or int
        Loading axis (or its index 0, 1, 2).
    axial_strain : float
        Final axial strain :math:`\varepsilon_a` (compression positive), in (0, 0.5].
    strain_rate : float, optional
        Axial compression rate [1/s], > 0; default from ``inertial_number``
        :math:`I = \dot\varepsilon\,\bar d\sqrt{\rho/\sigma_3}` (quasi-static for
        :math:`I \lesssim 10^{-3}`, GDR MiDi 2004).
    friction : float, optional
        Friction coefficient set on the sphere materials after consolidation
        (:func:`set_friction`; e.g. compact at 0.1, shear at 0.5).
    record_every : int
        Steps between two records of the path.
    output : str, optional
        Path prefix: writes ``prefix.csv``, ``prefix.h5`` and ``prefix.png``
        (q–εa and εv–εa).
    consolidation_steps, max_steps : int
        Step budgets of the two stages.
    dt : float, optional
        Time step [s]; default the scene's.
    gain : float
        Servo gain of the walls, (0, 1], in the consolidation and of the lateral walls in
        the shear (``1 - stressDamping`` of YADE, see :mod:`dem_core.servo`).
    tolerance, unbalanced : float
        Stop criteria of the consolidation [-] (:func:`~dem_core.preparation.isotropic_compression`).
    ramp_strain, ramp_time : float, optional
        Ramp of the axial strain rate from 0 to its value over this axial strain (> 0) or this
        simulated time [s] (> 0), at most one of them
        (:meth:`~dem_core.servo.BoxServo.set_rate_ramp`); default none (the full rate at once).
    zero_velocities : bool
        Set every sphere velocity and spin to zero after the consolidation (default False:
        the state the consolidation reached is sheared as it is). Rattlers (spheres without
        contacts) keep the speed the compression gave them, which may trigger candidate-list
        rebuilds; zeroing them also stops the contact-carrying spheres, an artificial
        perturbation of a static packing.
    progress : bool
        Show progress bars of both stages where :mod:`coupling.progress` allows it
        (stderr a terminal, ``MULTIGRAIN_PROGRESS`` not 0).

    Returns
    -------
    dict
        ``confining_pressure``, ``consolidation`` (its summary), ``path``
        (columns ``step, time, axial_strain, volumetric_strain, sigma1,
        sigma3, q, p, porosity, coordination_number`` as lists, compression
        positive), ``peak_q`` [Pa], ``peak_p`` [Pa], ``peak_axial_strain``,
        ``peak_friction_angle_deg`` (:math:`\sin\varphi = (\sigma_1-\sigma_3)/(\sigma_1+\sigma_3)`
        at peak q), ``max_dilatancy_angle_deg`` (:math:`\sin\psi = -D/(2 - D)`,
        :math:`D = d\varepsilon_v/d\varepsilon_a`, least-squares slope over a
        window of 2 % axial strain, its largest value; Schanz & Vermeer 1996),
        ``final_porosity``; stresses of a record are means over the servo updates of its
        interval (:meth:`TriaxialCell.mean_stress`); ``sigma3_max_relative_error`` (largest
        :math:`|\sigma_3/\sigma_3^* - 1|` of the lateral axes over the records after
        :math:`\varepsilon_a = 0.5\,\%`), ``strain_rate``, ``files``.

    Raises
    ------
    ValueError, TypeError
        Bad arguments (e.g. ``confining_pressure <= 0``: it is compression positive).
    ConvergenceError
        A stage ran out of steps.

    References
    ----------
    .. [1] Šmilauer, V. et al. (2021). Yade documentation, ``TriaxialStressController``,
       ``TriaxialTest``. doi:10.5281/zenodo.5705394
    .. [2] Schanz, T., Vermeer, P. A. (1996). Angles of friction and dilatancy of sand.
       Géotechnique 46(1), 145–151.
    """
    sigma3 = chk.real_scalar("confining_pressure", confining_pressure, finite=False)
    if not (math.isfinite(sigma3) and sigma3 > 0.0):
        raise ValueError(f"confining_pressure must be finite and > 0 Pa (it is compression positive), "
                         f"got {confining_pressure!r}")
    axis = axis_index(axis)
    axial_strain = _positive("axial_strain", axial_strain)
    if axial_strain > 0.5:
        raise ValueError(f"axial_strain must lie in (0, 0.5], got {axial_strain!r}")
    record_every = _count("record_every", record_every)
    consolidation_steps = _count("consolidation_steps", consolidation_steps)
    max_steps = _count("max_steps", max_steps)
    _box_walls(scene, box)
    if np.any(scene.gravity != 0.0):
        raise ValueError(f"a triaxial test needs zero gravity, got {scene.gravity.tolist()} m/s^2")
    if friction is not None:
        friction = chk.real_scalar("friction", friction, lo=0.0)
    ps = scene.particles
    if ps.n == 0:
        raise ValueError("the scene has no spheres; add some with Scene.add_spheres")
    d = 2.0 * float(ps.radius.mean())
    rho = float(ps.mass.sum() / np.sum(4.0 / 3.0 * math.pi * ps.radius ** 3))
    if strain_rate is None:
        rate = _positive("inertial_number", inertial_number) / (d * math.sqrt(rho / sigma3))
    else:
        rate = _positive("strain_rate", strain_rate, "1/s")
    dt = _time_step(scene, dt)

    gain = _positive("gain", gain)
    if gain > 1.0:
        raise ValueError(f"gain must lie in (0, 1] (it is 1 - YADE's stressDamping), got {gain!r}")
    zero_velocities = chk.flag("zero_velocities", zero_velocities)
    if ramp_strain is not None and ramp_time is not None:
        raise ValueError(f"give at most one of ramp_strain and ramp_time, got ramp_strain={ramp_strain!r}, "
                         f"ramp_time={ramp_time!r}")
    if ramp_strain is not None:
        ramp_strain = _positive("ramp_strain", ramp_strain)
    if ramp_time is not None:
        ramp_time = _positive("ramp_time", ramp_time, "s")

    consolidation = isotropic_compression(scene, sigma3, box=box, tolerance=tolerance, unbalanced=unbalanced,
                                          max_steps=consolidation_steps, dt=dt, gain=gain, progress=progress)
    if friction is not None:
        set_friction(scene, friction)
    if zero_velocities:
        ps.velocity[:] = 0.0
        ps.angular_velocity[:] = 0.0
    cell = TriaxialCell(scene, box=box, gain=gain)
    lateral = [a for a in range(3) if a != axis]
    for a in lateral:
        cell.set_stress(a, -sigma3)
    cell.set_strain_rate(axis, -rate)
    if ramp_strain is not None or ramp_time is not None:
        cell.set_rate_ramp(axis, strain=ramp_strain, time=ramp_time)
    cell.max_strain_rate = max(rate, 1e-2 / (d * math.sqrt(rho / sigma3)))
    keys = ("step", "time", "axial_strain", "volumetric_strain", "sigma1", "sigma3", "q", "p", "porosity",
            "coordination_number")
    path = {k: [] for k in keys}

    def record(step):
        sig = -cell.mean_stress()                 # compression positive, mean over the interval
        s1 = float(sig[axis])
        s3 = float(np.mean(sig[lateral]))
        path["step"].append(step)
        path["time"].append(scene.time)
        path["axial_strain"].append(float(-cell.strain()[axis]))
        path["volumetric_strain"].append(float(-cell.volumetric_strain()))
        path["sigma1"].append(s1)
        path["sigma3"].append(s3)
        path["q"].append(s1 - s3)
        path["p"].append((s1 + 2.0 * s3) / 3.0)
        path["porosity"].append(cell.porosity())
        path["coordination_number"].append(scene.coordination_number())
        return sig

    steps = 0
    sig3_err = 0.0
    record(0)
    bar = _progress_bar(progress, max_steps, "triaxial compression")
    try:
        while path["axial_strain"][-1] < axial_strain:
            if steps >= max_steps:
                break
            k = min(record_every, max_steps - steps)
            cell.step(k, dt)
            steps += k
            sig = record(steps)
            if path["axial_strain"][-1] > 0.005:
                sig3_err = max(sig3_err, float(np.max(np.abs(sig[lateral] / sigma3 - 1.0))))
            if bar is not None:
                bar.update(k)
    finally:
        if bar is not None:
            bar.close()

    q = np.asarray(path["q"])
    k_peak = int(np.argmax(q))
    s1p, s3p = path["sigma1"][k_peak], path["sigma3"][k_peak]
    ea = np.asarray(path["axial_strain"])
    ev = np.asarray(path["volumetric_strain"])
    dil = []
    window = 0.02
    for k in range(len(ea)):
        sel = (ea >= ea[k]) & (ea <= ea[k] + window)
        if sel.sum() >= 3 and np.ptp(ea[sel]) > 0.5 * window:
            slope = np.polyfit(ea[sel], ev[sel], 1)[0]
            dil.append(math.degrees(math.asin(min(1.0, max(-1.0, -slope / (2.0 - slope))))))
    summary = {
        "confining_pressure": sigma3, "strain_rate": rate, "inertial_number": rate * d * math.sqrt(rho / sigma3),
        "consolidation": consolidation, "steps": steps,
        "peak_q": float(q[k_peak]), "peak_p": float(path["p"][k_peak]),
        "peak_axial_strain": float(ea[k_peak]),
        "peak_friction_angle_deg": math.degrees(math.asin((s1p - s3p) / (s1p + s3p))),
        "max_dilatancy_angle_deg": max(dil) if dil else None,
        "final_porosity": path["porosity"][-1],
        "initial_porosity": path["porosity"][0],
        "sigma3_max_relative_error": sig3_err,
        "path": path,
    }
    if output is not None:
        summary["files"] = _write_outputs(os.fspath(output), path, {k: v for k, v in summary.items()
                                                                     if k not in ("path", "consolidation")})
    if path["axial_strain"][-1] < axial_strain:
        raise ConvergenceError(f"triaxial compression reached axial strain {path['axial_strain'][-1]:.4g} "
                               f"of {axial_strain:g} in {max_steps} steps; raise max_steps", summary)
    return summary
