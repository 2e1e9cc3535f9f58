r"""Stress and strain-rate control of the six walls of a box (YADE's
``TriaxialStressController``), and compaction by radius growth with the walls
fixed (its ``internalCompaction``).

Contract
--------
:class:`BoxServo` drives the walls of a box made by
:meth:`Scene.add_box <dem_core.scene.Scene.add_box>`. Each axis is either
*stress-controlled* (a wall pressure goal) or *strain-controlled* (a strain
rate, optionally ramped up from zero); this choice per axis is the *stress
mask*. A goal is set per axis (both walls, which then move symmetrically on
the mean pressure of the axis) or per wall (that wall alone, on its own
pressure). Any wall may be fixed (it never moves: one wall of an oedometer).
Wall speeds are bounded. Readings are per wall (:meth:`BoxServo.wall_pressures`,
:meth:`BoxServo.pressure`, faces named as :data:`coupling.box.FACES`) and per
axis (:meth:`BoxServo.axis_pressures`).
:func:`radius_growth_compaction` compacts a packing to an isotropic wall
pressure by scaling all radii, the walls fixed.

Everything here runs between steps in Python over the public scene arrays
(wall forces of the last step, box bounds, contacts); the walls move with the
velocity set here during the following steps.

Sign conventions (README "Conventions"): names with *pressure* are
**compression positive** (a confining goal is ``+1e4`` Pa); names with
*stress* are **tension positive** (``-1e4`` Pa). A goal of the wrong sign is
refused with a message naming the convention. Strain rates are extension
positive (an axial compression has a negative rate).

Coming from YADE
----------------
============================================  ==========================================================
YADE ``TriaxialStressController``             :class:`BoxServo`
============================================  ==========================================================
``stressMask`` (bit ``2**a`` set: axis a      ``set_mask(stress_mask, goals)`` (the same int, or three
stress-controlled)                            bools), or ``set_pressure`` / ``set_strain_rate`` per axis
``goal1, goal2, goal3`` (stresses tension     ``goals`` of ``set_mask``: **pressures** (compression
positive, or strain rates)                    positive) for stress axes, strain rates [1/s] for the others
``stressDamping`` (``wall_damping``, 0.25)    ``gain = 1 - stressDamping`` (YADE's default is ``gain=0.75``)
``max_vel`` [m/s] (per axis scaled by         ``max_wall_speed`` [m/s] (the same bound on every wall) or
``3 L_a / (L_x+L_y+L_z)``)                    ``max_strain_rate`` [1/s] (wall speed ``rate L_a / 2``)
``wall_<side>_activated = False``             ``fix("y_lo")`` (faces ``x_lo`` .. ``z_hi``)
``stiffnessUpdateInterval`` (10)              ``stiffness_every`` (updates between two evaluations)
``strainDamping`` (0.99: the rate relaxes     ``set_rate_ramp(axis, strain=..., time=...)``: a linear
over about ``1/(1-0.99)`` steps)              ramp from 0
``stress(id)``                                ``pressure(face)`` (compression positive) / ``wall_pressures()``
``internalCompaction=True``                   :func:`radius_growth_compaction`
``maxMultiplier, finalMaxMultiplier``         ``max_multiplier, final_max_multiplier``
``radiusControlInterval`` (10)                ``interval``
============================================  ==========================================================

The gain relation: YADE moves a wall per step by
:math:`(1 - d)\,\Delta F / K` (plus 0.8 times its previous displacement, a
leaky memory), with ``d = stressDamping``; here a wall moves per servo
interval by :math:`g\,\Delta F / K`, so ``g = 1 - d`` (``d = 0`` is YADE's
"perfect control", ``g = 1`` here). YADE's 0.8 memory has no equivalent;
the integral term (``integral_gain``) plays its role of removing the lag
behind a steadily dilating sample. With one wall of an axis fixed, a strain
rate here is the rate of the axis (the free wall moves at ``rate * L``);
YADE moves the free wall at ``goal * L / 2`` (half the rate).

Units: SI (m, s, N, Pa).
"""
from __future__ import annotations

import math
import numbers

import numpy as np

from coupling.box import AXES, FACES, axis_index, face_index

from . import _checks as chk
from .preparation import (DEFAULT_INERTIAL_NUMBER, ConvergenceError, _axis_pressures, _box_walls,
                          _check_particles, _count, _positive, _progress_bar, _summary_common,
                          _time_step, _wall_stiffness)

__all__ = ["BoxServo", "face_pressures", "radius_growth_compaction", "CONVENTION"]

#: what the sign-error messages quote
CONVENTION = ("names with 'pressure' are compression positive, names with 'stress' tension positive "
              "(README Conventions)")


def _face_areas(span) -> np.ndarray:
    return np.array([span[1] * span[2], span[0] * span[2], span[0] * span[1]])


def face_pressures(scene, box: int = 0) -> np.ndarray:
    r"""Normal pressure on each of the six walls of a box [Pa], **compression positive**.

    Parameters
    ----------
    scene : Scene
    box : int
        Box index (order of :meth:`Scene.add_box` calls).

    Returns
    -------
    ndarray, shape (6,)
        [Pa] :math:`p_w = -F_w\cdot n_w / A_a` in face order ``x_lo, x_hi, y_lo, y_hi, z_lo, z_hi``
        (:data:`coupling.box.FACES`), with :math:`F_w` the force of the spheres on wall
        :math:`w` in the last step, :math:`n_w` its inward normal and :math:`A_a` the current
        area of a face normal to its axis. The mean of the two faces of an axis is
        :func:`~dem_core.preparation.wall_pressures`.
    """
    return _face_pressures(scene, _box_walls(scene, box), box)


def _face_pressures(scene, ids, box) -> np.ndarray:
    lo, hi = scene.box_bounds(box)
    area = _face_areas(hi - lo)
    f, nrm = scene.walls.force, scene.walls.normal
    return np.array([-float(f[w] @ nrm[w]) / area[k // 2] for k, w in enumerate(ids)])


def _faces(where, name="face") -> list[int]:
    """Face indices named by an axis (both faces) or by one face."""
    if isinstance(where, (str, np.str_)) and str(where) in AXES:
        a = AXES.index(str(where))
        return [2 * a, 2 * a + 1]
    if isinstance(where, (str, np.str_)):
        if str(where) not in FACES:
            raise ValueError(f"{name} must be an axis {AXES} or a face {FACES}, got {where!r}")
        return [FACES.index(str(where))]
    raise TypeError(f"{name} must be an axis name {AXES} or a face name {FACES} (a str), got {where!r}")


class BoxServo:
    r"""Per-wall stress / strain-rate controller of the six walls of a box.

    Parameters
    ----------
    scene : Scene
        A scene with spheres and a box (:meth:`Scene.add_box`).
    box : int
        Box index.
    gain : float
        Servo gain :math:`g` in (0, 1], ``1 - stressDamping`` of YADE (module docstring).
    max_strain_rate : float, optional
        Bound of the wall speeds as a strain rate [1/s], > 0 (``inf``: no bound): every wall of
        axis ``a`` moves at most at ``max_strain_rate * L_a / 2``. Default from the inertial
        number :data:`~dem_core.preparation.DEFAULT_INERTIAL_NUMBER` at the largest pressure goal,
        :math:`\dot\varepsilon = I / (\bar d\sqrt{\rho/p})`, and at least the largest strain-rate goal.
    max_wall_speed : float, optional
        Bound of every wall speed [m/s], > 0 (YADE's ``max_vel``); both bounds apply when both are given.
    integral_gain : float
        Integral gain :math:`h` in [0, 0.2] (Notes); 0: a proportional servo.
    stiffness_every : int
        Servo updates between two evaluations of the wall stiffness (it changes slowly).
    servo_every : int
        Steps between two servo updates in :meth:`step`.

    Notes
    -----
    Servo law of a stress-controlled wall (evaluated from the wall forces of the
    previous step): the inward speed is

    .. math::
        \dot u = \operatorname{clip}\Big(g\,\frac{(p^* - p)\,A_a}{K\,\Delta t},\ \pm \dot u_{max}\Big),

    with :math:`p^*` the goal, :math:`A_a` the face area, :math:`\Delta t` the
    servo interval, and, for a goal set per axis (both walls free), :math:`p`
    the mean pressure of the two walls and :math:`K = (K_{a^-} + K_{a^+})/2`
    (both walls move at :math:`\dot u`); for a goal set per wall (or a wall
    whose partner is fixed), its own pressure and :math:`K_w`.
    :math:`K_w = \sum_c F_n^c/\delta^c` is the secant normal stiffness of the
    contacts on the wall (:func:`~dem_core.preparation.wall_stiffness`): a
    displacement :math:`\Delta u` changes the wall force by at most
    :math:`K_w\Delta u`, hence no overshoot for :math:`g \le 1`. A wall without
    contacts moves at the speed bound (without a bound it stays). With :math:`h > 0` an integral term is
    added, :math:`\dot u \mathrel{+}= v_I`, :math:`v_I \mathrel{+}= h\,x` with
    :math:`x = (p^*-p)A_a/(K\Delta t)` (clipped to the bound): it removes the
    lag :math:`\dot u_{drift} K \Delta t/(g A)` of a proportional servo behind a
    sample that dilates or contracts steadily.

    A strain-controlled axis moves its walls at :math:`-\dot\varepsilon L_a/2`
    each (the free one at :math:`-\dot\varepsilon L_a` when the other is
    fixed), :math:`\dot\varepsilon` times the ramp factor
    (:meth:`set_rate_ramp`). Fixed walls do not move.

    References
    ----------
    .. [1] Šmilauer, V. et al. (2021). Yade documentation, 3rd ed.,
       ``TriaxialStressController``. doi:10.5281/zenodo.5705394
    """

    def __init__(self, scene, box: int = 0, *, gain: float = 0.5, max_strain_rate=None, max_wall_speed=None,
                 integral_gain: float = 0.0, stiffness_every: int = 10, servo_every: int = 1):
        self.scene = scene
        self.box = box
        self.gain = _positive("gain", gain)
        if self.gain > 1.0:
            raise ValueError(f"gain must lie in (0, 1] (it is 1 - YADE's stressDamping), got {gain!r}")
        self.max_strain_rate = None if max_strain_rate is None else chk.real_scalar(
            "max_strain_rate", max_strain_rate, lo=0.0, lo_open=True, unit="1/s", finite=False)
        self.max_wall_speed = None if max_wall_speed is None else chk.real_scalar(
            "max_wall_speed", max_wall_speed, lo=0.0, lo_open=True, unit="m/s", finite=False)
        self.integral_gain = chk.real_scalar("integral_gain", integral_gain, lo=0.0, hi=0.2)
        self.stiffness_every = _count("stiffness_every", stiffness_every)
        self.servo_every = _count("servo_every", servo_every)
        self.ids = _box_walls(scene, box)
        if scene.particles.n == 0:
            raise ValueError("the scene has no spheres; add some with Scene.add_spheres")
        self.mode = ["rate", "rate", "rate"]        # per axis: "stress" | "rate"
        self.paired = [True, True, True]            # per axis: goal of the axis (mean pressure)
        self.fixed = np.zeros(6, bool)              # per wall
        self.rate = np.zeros(3)                     # per axis [1/s]
        self._goal = np.zeros(6)                    # per wall pressure goal [Pa]
        self._goal_start = np.full(6, np.nan)       # goal ramps: start value, time, duration
        self._goal_t0 = np.zeros(6)
        self._goal_ramp = np.zeros(6)
        self._rate_t0 = np.zeros(3)
        self._rate_ramp = np.zeros(3)
        self._v_integral = np.zeros(6)
        self._pressure_sum = np.zeros(3)
        self._pressure_count = 0
        self._stiffness = None
        self._stiffness_age = 0
        self._callback = None
        self.reset_reference()

    # ------------------------------------------------------------------ set-up
    def set_pressure(self, where, pressure: float, ramp_time: float | None = None) -> None:
        """Servo an axis (``"x"``: both walls, on their mean pressure) or one wall (``"z_hi"``:
        on its own pressure) to ``pressure`` [Pa], **compression positive** (> 0).

        ``ramp_time`` [s]: the goal moves linearly from its current value (the measured
        pressure if there was no goal) to ``pressure`` over that simulated time.
        """
        faces = _faces(where, "where")
        value = chk.real_scalar("pressure", pressure, finite=False)
        if not math.isfinite(value) or value <= 0.0:
            raise ValueError(
                f"pressure goal of {where!r} is {value:g} Pa: {CONVENTION}, so a confining pressure "
                f"goal is positive, e.g. {abs(value) if math.isfinite(value) and value else 1e4:g} Pa "
                "(walls cannot pull on a cohesionless sample)")
        self._set_goal(faces, value, ramp_time)

    def set_stress(self, where, stress: float, ramp_time: float | None = None) -> None:
        """As :meth:`set_pressure` with the normal stress ``stress`` [Pa], **tension positive**
        (< 0); ``where`` is also accepted as an axis index 0, 1, 2."""
        if not isinstance(where, (str, np.str_)):
            where = AXES[axis_index(where)]
        value = chk.real_scalar("stress", stress, finite=False)
        if not math.isfinite(value) or value >= 0.0:
            raise ValueError(
                f"target stress of {where!r} is {value:g} Pa: {CONVENTION}; stresses are tension positive "
                f"(compression negative), so a confining target is negative, e.g. "
                f"{-abs(value) if math.isfinite(value) and value else -1e4:g} Pa; "
                "walls cannot pull on a cohesionless sample")
        self._set_goal(_faces(where, "where"), -value, ramp_time)

    def _set_goal(self, faces, pressure, ramp_time) -> None:
        if ramp_time is not None:
            ramp_time = chk.real_scalar("ramp_time", ramp_time, lo=0.0, unit="s")
        a = faces[0] // 2
        now = None
        for w in faces:
            if ramp_time:
                if now is None:
                    now = self._face_pressures()
                start = self._current_goal(w) if self.mode[a] == "stress" else now[w]
                self._goal_start[w], self._goal_t0[w], self._goal_ramp[w] = start, self.scene.time, ramp_time
            else:
                self._goal_start[w] = np.nan
            self._goal[w] = pressure
            self._v_integral[w] = 0.0
        self.mode[a] = "stress"
        self.paired[a] = len(faces) == 2

    def set_strain_rate(self, axis, rate: float) -> None:
        """Move the walls of ``axis`` (``"x"``, ``"y"``, ``"z"`` or 0, 1, 2) at the strain rate
        ``rate`` [1/s], **extension positive** (compression < 0)."""
        a = axis_index(axis)
        rate = chk.real_scalar("strain rate", rate, unit="1/s")
        self.mode[a] = "rate"
        self.rate[a] = rate
        self._rate_ramp[a] = 0.0

    def set_rate_ramp(self, axis, strain: float | None = None, time: float | None = None) -> None:
        r"""Ramp the strain rate of ``axis`` from 0 to its value, linearly in time, from now.

        Give the duration ``time`` [s], or the axis strain ``strain`` (> 0) reached at the
        end of the ramp: then the duration is :math:`T = 2\varepsilon_r/|\dot\varepsilon|`
        (the strain of a rate rising linearly from 0 to :math:`\dot\varepsilon` in :math:`T`).
        Call after :meth:`set_strain_rate`.
        """
        a = axis_index(axis)
        if self.mode[a] != "rate":
            raise ValueError(f"axis {AXES[a]!r} is stress-controlled; set_strain_rate first")
        if (strain is None) == (time is None):
            raise ValueError(f"give exactly one of strain and time, got strain={strain!r}, time={time!r}")
        if time is not None:
            duration = _positive("time", time, "s")
        else:
            strain = _positive("strain", strain)
            if self.rate[a] == 0.0:
                raise ValueError(f"the strain rate of axis {AXES[a]!r} is 0: a ramp over a strain needs a rate")
            duration = 2.0 * strain / abs(self.rate[a])
        self._rate_t0[a] = self.scene.time
        self._rate_ramp[a] = duration

    def set_mask(self, stress_mask, goals) -> None:
        """YADE-style set-up of the three axes at once.

        Parameters
        ----------
        stress_mask : int or sequence of 3 bool
            Bit ``2**a`` (or item ``a``) set: axis ``a`` is stress-controlled (YADE's
            ``stressMask``, 7: all three).
        goals : sequence of 3 float
            Pressure goals [Pa] (**compression positive**) of the stress axes and strain
            rates [1/s] (extension positive) of the others (YADE's ``goal1..3``, whose
            stresses are tension positive: ``goal = -pressure``).
        """
        if isinstance(stress_mask, numbers.Integral) and not isinstance(stress_mask, bool):
            m = chk.integer("stress_mask", stress_mask, lo=0, hi=7)
            mask = [bool(m & (1 << a)) for a in range(3)]
        else:
            mask = [chk.flag(f"stress_mask[{a}]", v) for a, v in enumerate(list(stress_mask))]
            if len(mask) != 3:
                raise ValueError(f"stress_mask must be an int 0..7 or three bools, got {stress_mask!r}")
        goals = chk.real_array("goals", goals)
        if goals.shape != (3,):
            raise ValueError(f"goals must hold three values (one per axis), got shape {goals.shape}")
        for a in range(3):
            if mask[a]:
                self.set_pressure(AXES[a], float(goals[a]))
            else:
                self.set_strain_rate(a, float(goals[a]))

    def fix(self, where) -> None:
        """Fix a wall (``"y_lo"``) or both walls of an axis (``"y"``): it does not move
        (YADE's ``wall_<side>_activated = False``)."""
        for w in _faces(where, "where"):
            self.fixed[w] = True
            self.scene.walls.velocity[self.ids[w]] = 0.0

    def release(self, where) -> None:
        """Undo :meth:`fix`."""
        for w in _faces(where, "where"):
            self.fixed[w] = False

    def reset_reference(self) -> None:
        """Measure strains from the current box size."""
        lo, hi = self.scene.box_bounds(self.box)
        self.reference_size = hi - lo

    # ---------------------------------------------------------------- measures
    def size(self) -> np.ndarray:
        """Box size ``L_x, L_y, L_z`` [m]."""
        lo, hi = self.scene.box_bounds(self.box)
        return hi - lo

    def _face_pressures(self) -> np.ndarray:
        return _face_pressures(self.scene, self.ids, self.box)

    def wall_pressures(self) -> np.ndarray:
        """Pressure on each wall [Pa], compression positive, shape (6,), face order
        ``x_lo .. z_hi`` (:func:`face_pressures`)."""
        return self._face_pressures()

    def pressure(self, face) -> float:
        """Pressure on wall ``face`` (``"x_lo"`` .. ``"z_hi"`` or 0..5) [Pa], compression positive."""
        return float(self._face_pressures()[face_index(face)])

    def axis_pressures(self) -> np.ndarray:
        """Mean pressure of the two walls of each axis [Pa], compression positive, shape (3,)
        (:func:`~dem_core.preparation.wall_pressures`)."""
        return _axis_pressures(self.scene, self.ids, self.box)

    def mean_pressure(self, reset: bool = True) -> np.ndarray:
        """Mean of the axis pressures [Pa] seen by the servo updates since the last call (or
        :meth:`axis_pressures` if there was none): averages out the wall-force noise."""
        out = self._pressure_sum / self._pressure_count if self._pressure_count else self.axis_pressures()
        if reset:
            self._pressure_sum = np.zeros(3)
            self._pressure_count = 0
        return out

    def strain(self) -> np.ndarray:
        """Axis strains ``L / L_0 - 1`` (extension positive) since :meth:`reset_reference`."""
        return self.size() / self.reference_size - 1.0

    def volumetric_strain(self) -> float:
        """``V / V_0 - 1`` (extension positive)."""
        return float(np.prod(self.size()) / np.prod(self.reference_size) - 1.0)

    def porosity(self) -> float:
        """Porosity of the box."""
        return self.scene.porosity(*self.scene.box_bounds(self.box))

    # ---------------------------------------------------------------- stepping
    def _current_goal(self, w) -> float:
        if math.isnan(self._goal_start[w]):
            return self._goal[w]
        f = min(1.0, (self.scene.time - self._goal_t0[w]) / self._goal_ramp[w])
        return self._goal_start[w] + f * (self._goal[w] - self._goal_start[w])

    def _rate_factor(self, a) -> float:
        if self._rate_ramp[a] <= 0.0:
            return 1.0
        return min(1.0, max(0.0, (self.scene.time - self._rate_t0[a]) / self._rate_ramp[a]))

    def rate_limit(self) -> float:
        """The strain-rate bound of the wall speeds [1/s] (``max_strain_rate`` or its default)."""
        if self.max_strain_rate is not None:
            return self.max_strain_rate
        ps = self.scene.particles
        rate_max = max([abs(self.rate[a]) for a in range(3) if self.mode[a] == "rate"] + [0.0])
        goals = [self._goal[w] for w in range(6) if self.mode[w // 2] == "stress"]
        if goals:
            d = 2.0 * float(ps.radius.mean())
            rho = float(ps.mass.sum() / np.sum(4.0 / 3.0 * math.pi * ps.radius ** 3))
            rate_max = max(rate_max, DEFAULT_INERTIAL_NUMBER / (d * math.sqrt(rho / max(goals))))
        return rate_max

    def _wall_stiffness(self) -> np.ndarray:
        if self._stiffness is None or self._stiffness_age >= self.stiffness_every:
            self._stiffness = _wall_stiffness(self.scene)
            self._stiffness_age = 0
        self._stiffness_age += 1
        return self._stiffness

    def _speed(self, err, area, k, interval, vmax, slot) -> float:
        """Inward speed of a stress-controlled wall (or pair) from its pressure error."""
        if k > 0:
            if self.integral_gain > 0.0:
                x = err * area / (k * interval)
                self._v_integral[slot] = min(max(self._v_integral[slot] + self.integral_gain * x, -vmax), vmax)
                v = self.gain * x + self._v_integral[slot]
            else:
                v = self.gain * err * area / (k * interval)
        elif math.isfinite(vmax):
            v = float(np.sign(err)) * vmax
        else:
            v = 0.0             # no contact and no speed bound: the wall waits
        return min(max(v, -vmax), vmax)

    def update(self, interval: float, rate_max: float | None = None) -> np.ndarray:
        """Set the wall velocities for the next ``interval`` [s] from the wall forces of the
        last step; returns the inward wall speeds [m/s], shape (6,), face order.

        For driving the walls from one's own loop (or a scene callback, :meth:`attach`);
        :meth:`step` calls it every ``servo_every`` steps.
        """
        scene = self.scene
        walls = scene.walls
        lo, hi = scene.box_bounds(self.box)
        span = hi - lo
        area = _face_areas(span)
        p_axis = _axis_pressures(scene, self.ids, self.box)
        self._pressure_sum += p_axis
        self._pressure_count += 1
        if rate_max is None:
            rate_max = self.rate_limit()
        speed = np.zeros(6)
        if "stress" in self.mode:
            stiffness = self._wall_stiffness()
            p_wall = None
        for a in range(3):
            w_lo, w_hi = 2 * a, 2 * a + 1
            free = [w for w in (w_lo, w_hi) if not self.fixed[w]]
            vmax = 0.5 * rate_max * span[a]
            if self.max_wall_speed is not None:
                vmax = min(vmax, self.max_wall_speed)
            if not free:
                pass
            elif self.mode[a] == "stress":
                if self.paired[a] and len(free) == 2:
                    k = 0.5 * (stiffness[self.ids[w_lo]] + stiffness[self.ids[w_hi]])
                    goal = self._current_goal(w_lo)
                    speed[w_lo] = speed[w_hi] = self._speed(goal - p_axis[a], area[a], k, interval, vmax, w_lo)
                else:
                    if p_wall is None:
                        p_wall = self._face_pressures()
                    for w in free:
                        err = self._current_goal(w) - p_wall[w]
                        speed[w] = self._speed(err, area[a], stiffness[self.ids[w]], interval, vmax, w)
            else:
                rate = self.rate[a] * self._rate_factor(a)
                v = -0.5 * rate * span[a] if len(free) == 2 else -rate * span[a]
                for w in free:
                    speed[w] = v
            for w in (w_lo, w_hi):
                walls.velocity[self.ids[w]] = speed[w] * walls.normal[self.ids[w]]
        return speed

    def stop(self) -> None:
        """Stop all six walls."""
        for w in self.ids:
            self.scene.walls.velocity[w] = 0.0

    def step(self, n_steps: int = 1, dt=None, *, progress: bool = True) -> None:
        """Advance ``n_steps`` steps of ``dt`` [s] (default the scene's), the servo acting every
        ``servo_every``; the walls stop afterwards. ``progress``: a progress bar for 100 steps
        or more, where :mod:`coupling.progress` allows it (stderr a terminal)."""
        n_steps = _count("n_steps", n_steps)
        dt = _time_step(self.scene, dt)
        rate_max = self.rate_limit()
        progress = chk.flag("progress", progress)
        bar = _progress_bar(progress, n_steps, "servo") if n_steps >= 100 else None
        done = 0
        try:
            while done < n_steps:
                k = min(self.servo_every, n_steps - done)
                self.update(k * dt, rate_max)
                self.scene.run(k, dt, progress=False)
                done += k
                if bar is not None:
                    bar.update(k)
        finally:
            self.stop()
            if bar is not None:
                bar.close()

    def attach(self, every: int = 1) -> None:
        """Run the servo as a scene callback after every ``every``-th step (interval
        ``every * dt``, ``dt`` the scene's default step): for runs driven by someone else,
        e.g. a :class:`coupling.CouplingManager`. :meth:`detach` removes it."""
        every = _count("every", every)
        self.detach()

        def servo(scene):
            self.update(every * scene._default_dt())

        self._callback = (every, servo)
        self.scene.add_callback(servo, every=every)

    def detach(self) -> None:
        """Remove the callback of :meth:`attach` (if any) and stop the walls."""
        if self._callback is not None:
            if self._callback in self.scene._callbacks:
                self.scene._callbacks.remove(self._callback)
            self._callback = None
            self.stop()


# --------------------------------------------------------------------------- radius growth
def _count_growth_as_displacement(scene, growth: float) -> None:
    r"""Let the candidate lists see a radius growth of at most ``growth`` [m] per sphere.

    A growth :math:`\Delta r` closes every gap as a displacement :math:`\Delta r` of
    each sphere would. The lists are rebuilt when twice the largest displacement
    since the last rebuild exceeds the margin, measured from the reference positions
    of that rebuild: moving each reference ``growth`` further away from its sphere
    (along the displacement so far) adds ``growth`` to every measured displacement,
    so the rebuild comes in time, without rebuilding at every growth.
    """
    if scene._need_rebuild or scene._reference.shape != scene.particles.position.shape:
        scene._need_rebuild = True
        return
    ref = scene._reference
    d = scene.particles.position - ref
    norm = np.sqrt(np.einsum("ij,ij->i", d, d))
    moved = norm > 0.0
    ref[moved] -= d[moved] * (growth / norm[moved])[:, None]
    ref[~moved, 0] -= growth


def radius_growth_compaction(scene, pressure, *, box=0, max_multiplier=1.001, final_max_multiplier=1.00001,
                             interval=10, tolerance=0.01, unbalanced=0.01, max_steps, dt=None,
                             progress=True) -> dict:
    r"""Compact a box of spheres to the isotropic wall ``pressure`` by growing (or shrinking)
    all radii, the walls fixed (YADE's ``TriaxialStressController(internalCompaction=True)``).

    Parameters
    ----------
    scene : Scene
        Spheres in box ``box`` (:meth:`Scene.add_box`), usually a loose cloud, no gravity.
    pressure : float
        Goal of the mean pressure of the six walls [Pa], **compression positive**, > 0.
    box : int
        Box index.
    max_multiplier, final_max_multiplier : float
        Largest radius factor of one growth, > 1 (YADE's ``maxMultiplier``, 1.001, and
        ``finalMaxMultiplier``, 1.00001): the first until the mean pressure first reaches
        the goal, the second afterwards.
    interval : int
        Steps between two growths (YADE's ``radiusControlInterval``).
    tolerance : float
        Relative tolerance of the mean wall pressure, in (0, 1).
    unbalanced : float
        Threshold of :meth:`Scene.unbalanced_force` [-], > 0.
    max_steps : int
        Most steps.
    dt : float, optional
        Time step [s]; default the scene's (checked against the critical step after every
        growth, since larger spheres are heavier and stiffer).
    progress : bool
        Show a progress bar where :mod:`coupling.progress` allows it (stderr a
        terminal, ``MULTIGRAIN_PROGRESS`` not 0).

    Returns
    -------
    dict
        ``converged``, ``steps``, ``time``, ``pressure`` (the goal), ``wall_pressures``
        (six, face order), ``mean_pressure``, ``relative_error``, ``radius_factor`` (product of
        the growths), ``porosity`` (of the box), ``unbalanced_force``,
        ``coordination_number``, ``n_particles``, ``dt``.

    Raises
    ------
    ValueError, TypeError
        Bad arguments (``pressure <= 0``: it is compression positive), no box or spheres.
    ConvergenceError
        ``max_steps`` reached first (``err.summary`` has ``converged=False``).

    Notes
    -----
    Every ``interval`` steps, with :math:`\bar p` the mean of the six wall pressures
    (:func:`face_pressures`), all radii are multiplied by

    .. math:: m = 1 + \frac{p^* - \bar p}{p^*}\,(m_{max} - 1),

    masses by :math:`m^3` and moments of inertia by :math:`m^5` (the density is kept),
    and the candidate lists rebuilt. :math:`m_{max}` is ``max_multiplier`` until
    :math:`\bar p \ge p^*` once, then ``final_max_multiplier`` (a fast growth through
    the loose state, then a fine adjustment), as YADE. The walls stay where they are
    (their velocity is 0 throughout). Converged when :math:`|\bar p - p^*| \le`
    ``tolerance`` :math:`p^*` and the unbalanced force is below ``unbalanced``.

    References
    ----------
    .. [1] Šmilauer, V. et al. (2021). Yade documentation, 3rd ed.,
       ``TriaxialStressController.internalCompaction``, ``maxMultiplier``.
       doi:10.5281/zenodo.5705394
    """
    target = _positive("pressure", pressure, "Pa (compression positive)")
    ids = _box_walls(scene, box)
    _check_particles(scene)
    max_multiplier = chk.real_scalar("max_multiplier", max_multiplier, lo=1.0, lo_open=True, hi=2.0)
    final_max_multiplier = chk.real_scalar("final_max_multiplier", final_max_multiplier, lo=1.0,
                                           lo_open=True, hi=2.0)
    interval = _count("interval", interval)
    tolerance = _positive("tolerance", tolerance)
    if tolerance >= 1.0:
        raise ValueError(f"tolerance is relative and must lie in (0, 1), got {tolerance!r}")
    unbalanced = _positive("unbalanced", unbalanced)
    max_steps = _count("max_steps", max_steps)
    explicit_dt = dt
    dt = _time_step(scene, dt)
    ps = scene.particles
    for w in ids:
        scene.walls.velocity[w] = 0.0
    time0 = scene.time
    steps = 0
    factor = 1.0
    m_max = max_multiplier
    converged = False
    p = _face_pressures(scene, ids, box)
    bar = _progress_bar(progress, max_steps, "radius growth")
    try:
        while steps < max_steps:
            k = min(interval, max_steps - steps)
            scene.run(k, dt, progress=False)
            steps += k
            if bar is not None:
                bar.update(k)
            p = _face_pressures(scene, ids, box)
            mean = float(p.mean())
            if abs(mean - target) <= tolerance * target and scene.unbalanced_force() < unbalanced:
                converged = True
                break
            if mean >= target:
                m_max = final_max_multiplier
            m = 1.0 + (target - mean) / target * (m_max - 1.0)
            ps.radius *= m
            ps.mass *= m ** 3
            ps.inertia *= m ** 5
            factor *= m
            if m > 1.0:
                _count_growth_as_displacement(scene, (m - 1.0) * float(ps.radius.max()) / m)
            scene._critical_dt = None
            scene._writes += 1              # touching-pair cache key
            dt = _time_step(scene, explicit_dt if explicit_dt is not None else None)
    finally:
        if bar is not None:
            bar.close()
    lo, hi = scene.box_bounds(box)
    out = {"converged": converged}
    out.update(_summary_common(scene, steps, time0))
    out.update({
        "dt": dt, "pressure": target, "wall_pressures": [float(x) for x in p],
        "mean_pressure": float(p.mean()), "relative_error": float(abs(p.mean() - target) / target),
        "radius_factor": float(factor), "porosity": float(scene.porosity(lo, hi)),
    })
    if not converged:
        raise ConvergenceError(
            f"radius-growth compaction did not converge in {max_steps} steps: mean wall pressure "
            f"{out['mean_pressure']:.4g} Pa vs goal {target:g} Pa (tolerance {tolerance:g}), unbalanced force "
            f"{out['unbalanced_force']:.3g} (threshold {unbalanced:g}); raise max_steps or the multipliers", out)
    return out
