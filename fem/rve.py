r"""Representative volume elements (RVEs) as Gauss points of the FEM×DEM scheme.

Contract
--------
An RVE is a micro-scale model with the interface of the preCICE
micro-manager's ``MicroSimulation`` (STYLE.md):

``solve(strain_increment, dt) -> (stress, tangent)``
    Advance the RVE by the strain increment (Voigt ``(6,)``, engineering
    shears, tension positive) over a duration ``dt`` [s]; return the
    homogenised stress (6,) [Pa] and the tangent (6, 6) [Pa] at the end. The
    RVE's own state advances (it is not a trial).
``save_state() -> dict`` / ``load_state(s)``
    Snapshot and restore of the whole micro state: a state tree
    (:mod:`coupling.io.checkpoint`: arrays, scalars, strings, nested dicts and
    lists, no objects), independent of later changes; ``load_state`` takes
    what :func:`coupling.io.read_checkpoint` gives back. FEM checkpoints
    store it as it is (:mod:`fem.output`).
``measures() -> dict[str, float]`` (optional)
    Scalars written per Gauss point.

The RVE pickles, so a group of them lives in a Dask actor
(:mod:`fem.evaluator`). :class:`RVEPoint` turns an RVE into a constitutive
point (:mod:`fem.points`: ``update``/``commit``/``rollback``): ``update``
restores the committed snapshot if a trial was already computed since the
last commit, then calls ``solve`` from there; ``commit`` takes a new
snapshot; ``rollback`` restores it. Newton's repeated updates of one load
step therefore always start from the committed micro state, and step
cutting simply rolls back.

The DEM RVE (:class:`DEMRVE`)
-----------------------------
:class:`DEMRVE` implements this interface on a periodic
:class:`dem_core.cell.PeriodicScene` (``fem -> dem_core`` is the one allowed
import), after Guo & Zhao (2014) [1]_:

* ``solve(de, dt)``: the symmetric strain increment (no spin, small-strain
  kinematics; :func:`velocity_gradient`) is applied as a displacement-gradient
  increment through the cell velocity gradient over ``n_steps`` DEM steps of
  ``dt / n_steps`` (:meth:`PeriodicScene.apply_strain`); it returns the
  Love–Weber stress of the cell (tension positive, as here) and the
  contact-based tangent (:meth:`PeriodicScene.tangent`: the affine, unrelaxed
  stiffness, an upper bound) or the finite-difference one
  (:func:`dem_core.cell.finite_difference_tangent`), selectable;
* ``save_state``/``load_state``: the scene's state tree
  (:meth:`PeriodicScene.save_state`: spheres, contacts, cell, image shifts, servo);
* ``measures``: void ratio, coordination number, mean particle rotation,
  fabric anisotropy;
* failure (non-finite stress, an increment the cell refuses, a cell too thin
  for its spheres, an exploding packing) raises :class:`fem.points.PointFailure`,
  so that the solver cuts the step.

Wrapped as ``RVEPoint(DEMRVE(scene, n_steps), dt)`` it plugs into
:class:`fem.solver.QuasiStaticSolver` and ``bench/femxdem.py --point
module:factory``.

References
----------
.. [1] Guo, N. & Zhao, J. (2014). A coupled FEM/DEM approach for hierarchical
       multiscale modelling of granular media. Int. J. Numer. Meth. Eng. 99(11),
       789-818.
.. [2] Desai, I. et al. (2022). Micro Manager: a Python package for adaptive and
       flexible two-scale coupling. JOSS 8(91), 5842.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from .points import PointFailure, stress_voigt_to_tensor


@runtime_checkable
class RVE(Protocol):
    """The micro-model interface (see the module contract)."""

    def solve(self, strain_increment: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Apply the Voigt strain increment (6,) [-] over ``dt`` [s]; returns the stress (6,)
        [Pa] and the tangent (6, 6) [Pa]."""

    def save_state(self) -> dict:
        """The micro state, a state tree."""

    def load_state(self, state: dict) -> None:
        """Continue from a state of :meth:`save_state`."""


def velocity_gradient(strain_increment, dt: float) -> np.ndarray:
    r"""Velocity gradient (3, 3) [1/s] that applies a small-strain increment in `dt`.

    .. math:: L = \Delta\varepsilon / \Delta t

    with :math:`\Delta\varepsilon` the symmetric strain tensor of the Voigt
    increment (engineering shears halved); no spin.
    """
    de = np.asarray(strain_increment, dtype=float)
    if de.shape != (6,):
        raise ValueError(f"strain_increment must have shape (6,), got {de.shape}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be > 0 s, got {dt!r}")
    half = de.copy()
    half[3:] *= 0.5
    return stress_voigt_to_tensor(half) / dt


def finite_difference_tangent(rve: RVE, strain_increment, dt: float, state, stress=None,
                              step: float = 1e-6) -> np.ndarray:
    r"""Forward-difference tangent of an RVE around an increment from `state`.

    .. math:: D_{:,j} \approx [\sigma(\Delta\varepsilon + h e_j) - \sigma(\Delta\varepsilon)] / h

    Parameters
    ----------
    rve : RVE
    strain_increment : array (6,)
        Voigt strain increment [-].
    dt : float
        Duration of the increment [s].
    state : object
        Snapshot (``save_state``) the increment starts from.
    stress : array (6,), optional
        :math:`\sigma(\Delta\varepsilon)` [Pa] if already known (saves one solve).
    step : float
        Perturbation h of each strain component [-].

    Returns
    -------
    ndarray, shape (6, 6)
        The RVE is left at ``state`` advanced by `strain_increment`.
    """
    de = np.asarray(strain_increment, dtype=float)
    if stress is None:
        rve.load_state(state)
        stress, _ = rve.solve(de, dt)
    D = np.empty((6, 6))
    for j in range(6):
        e = de.copy()
        e[j] += step
        rve.load_state(state)
        s, _ = rve.solve(e, dt)
        D[:, j] = (np.asarray(s) - stress) / step
    rve.load_state(state)
    rve.solve(de, dt)
    return D


class RVEPoint:
    """Constitutive point driven by an RVE (see the module contract).

    Parameters
    ----------
    rve : RVE
        The micro model; its current state is the committed one.
    dt : float
        Duration [s] over which each update's strain increment is applied
        (Guo & Zhao drive every increment over a fixed number of DEM steps).
    tangent : {"rve", "finite_difference"}, optional
        Use the tangent returned by ``rve.solve`` (default) or a forward
        difference of step `fd_step` (6 extra solves per update).
    fd_step : float, optional
        Strain perturbation of the finite-difference tangent [-].
    """

    def __init__(self, rve, dt: float, tangent: str = "rve", fd_step: float = 1e-6):
        if not isinstance(rve, RVE):
            raise TypeError(f"rve must have solve(strain_increment, dt), save_state() and load_state(), "
                            f"got {type(rve).__name__}")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        if tangent not in ("rve", "finite_difference"):
            raise ValueError(f"tangent must be 'rve' or 'finite_difference', got {tangent!r}")
        if not (fd_step > 0):
            raise ValueError(f"fd_step must be > 0, got {fd_step!r}")
        self.rve, self.dt, self.tangent, self.fd_step = rve, float(dt), tangent, float(fd_step)
        self._committed = rve.save_state()
        self._dirty = False
        self._measures = self._rve_measures()

    def _rve_measures(self) -> dict[str, float]:
        m = getattr(self.rve, "measures", None)
        return dict(m()) if callable(m) else {}

    def update(self, strain_increment):
        """Trial solve of the RVE for the Voigt ``strain_increment`` (6,) [-] from the
        committed state, over :attr:`dt`; returns ``(stress (6,) [Pa], tangent (6, 6) [Pa])``."""
        de = np.asarray(strain_increment, dtype=float)
        if de.shape != (6,):
            raise ValueError(f"strain_increment must have shape (6,), got {de.shape}")
        if not np.all(np.isfinite(de)):
            raise PointFailure(f"non-finite strain increment {de}")
        if self._dirty:
            self.rve.load_state(self._committed)
        self._dirty = True
        stress, tangent = self.rve.solve(de, self.dt)
        stress = np.array(stress, dtype=float)
        if self.tangent == "finite_difference":
            tangent = finite_difference_tangent(self.rve, de, self.dt, self._committed, stress, self.fd_step)
        tangent = np.array(tangent, dtype=float)
        if stress.shape != (6,) or tangent.shape != (6, 6):
            raise PointFailure(f"RVE returned stress {stress.shape} and tangent {tangent.shape}, "
                               f"expected (6,) and (6, 6)")
        return stress, tangent

    def commit(self) -> None:
        """Make the RVE state of the last update the committed one."""
        if self._dirty:
            self._committed = self.rve.save_state()
            self._measures = self._rve_measures()
            self._dirty = False

    def rollback(self) -> None:
        """Return the RVE to the committed state."""
        if self._dirty:
            self.rve.load_state(self._committed)
            self._dirty = False

    def measures(self) -> dict[str, float]:
        """Scalar measures of the committed RVE state (the RVE's ``measures()``, if it has one)."""
        return dict(self._measures)

    def save_state(self):
        """The committed RVE state (a state tree)."""
        return self._committed

    def load_state(self, state) -> None:
        """Load a committed RVE state of :meth:`save_state`."""
        self.rve.load_state(state)
        self._committed = self.rve.save_state()
        self._measures = self._rve_measures()
        self._dirty = False


def fabric_anisotropy(fabric: np.ndarray) -> float:
    r"""Deviatoric fabric invariant :math:`a = \sqrt{\tfrac32\, \phi' : \phi'} / \operatorname{tr}\phi`.

    0 for an isotropic fabric :math:`\phi = I/3`, 1 for all contacts along one direction
    (:math:`\phi' = \phi - \tfrac13 \operatorname{tr}\phi\, I`; Satake 1982, Oda 1982).
    """
    f = np.asarray(fabric, dtype=float)
    tr = np.trace(f)
    if tr <= 0:
        return 0.0
    dev = f - tr / 3.0 * np.eye(3)
    return float(np.sqrt(1.5 * np.sum(dev * dev)) / tr)


class DEMRVE:
    """Periodic DEM packing as an RVE (see the module docstring).

    Parameters
    ----------
    scene : dem_core.cell.PeriodicScene
        The prepared packing (e.g. by
        :func:`dem_core.periodic_control.periodic_isotropic_compression`); the
        RVE owns it from now on.
    n_steps : int
        DEM steps per strain increment (>= 1).
    tangent : {"contact", "finite_difference"}, optional
        Contact-based tangent (default) or central differences of the affine
        probe (:func:`dem_core.cell.finite_difference_tangent`).
    max_time_step : float, optional
        Largest DEM step [s] allowed (default the scene's default step, a
        fraction of the critical one); ``solve`` refuses a ``dt / n_steps`` above it.

    Raises
    ------
    TypeError
        If `scene` is not a :class:`~dem_core.cell.PeriodicScene` (an RVE must be periodic).
    ValueError
        For a bad `n_steps` or `tangent`.
    """

    def __init__(self, scene, n_steps: int, tangent: str = "contact", max_time_step: float | None = None):
        from dem_core.cell import PeriodicScene

        if not isinstance(scene, PeriodicScene):
            raise TypeError(f"scene must be a dem_core.cell.PeriodicScene (a periodic RVE), "
                            f"got {type(scene).__name__}")
        if isinstance(n_steps, bool) or int(n_steps) != n_steps or n_steps < 1:
            raise ValueError(f"n_steps must be an integer >= 1, got {n_steps!r}")
        if tangent not in ("contact", "finite_difference"):
            raise ValueError(f"tangent must be 'contact' or 'finite_difference', got {tangent!r}")
        if scene.particles.radius.size == 0:
            raise ValueError("the RVE scene has no spheres")
        self.scene, self.n_steps, self.tangent = scene, int(n_steps), tangent
        self.max_time_step = float(scene._default_dt() if max_time_step is None else max_time_step)
        self._orientation0 = scene.particles.orientation.copy()
        if not (np.isfinite(self.max_time_step) and self.max_time_step > 0):
            raise ValueError(f"max_time_step must be > 0 s, got {max_time_step!r}")

    def solve(self, strain_increment, dt: float):
        """Apply the strain increment over `dt` [s]; returns (stress (6,) [Pa], tangent (6, 6) [Pa])."""
        from dem_core.cell import VOIGT, finite_difference_tangent

        step = float(dt) / self.n_steps
        if not (np.isfinite(step) and 0 < step <= self.max_time_step * (1 + 1e-12)):
            raise ValueError(f"dt / n_steps = {step:.3g} s must be in (0, {self.max_time_step:.3g}] s "
                             f"(the RVE's stable DEM step): use dt <= {self.max_time_step * self.n_steps:.3g} s")
        increment = velocity_gradient(strain_increment, 1.0)     # strain tensor (shears halved)
        try:
            stress, tangent = self.scene.apply_strain(increment, self.n_steps, step)
            if self.tangent == "finite_difference":
                tangent = finite_difference_tangent(self.scene)
        except (ValueError, FloatingPointError, OverflowError) as exc:
            raise PointFailure(f"DEM RVE failed under the increment: {exc}") from None
        stress = np.array([stress[i, j] for i, j in VOIGT])
        if not (np.all(np.isfinite(stress)) and np.all(np.isfinite(tangent))):
            raise PointFailure("DEM RVE returned a non-finite stress or tangent (the packing exploded)")
        return stress, np.asarray(tangent, dtype=float)

    def save_state(self) -> dict:
        """The state tree of the scene (:meth:`dem_core.cell.PeriodicScene.save_state`)."""
        return self.scene.save_state()

    def load_state(self, state: dict) -> None:
        """Restore a tree of :meth:`save_state` (:meth:`dem_core.cell.PeriodicScene.load_state`)."""
        self.scene.load_state(state)

    def measures(self) -> dict[str, float]:
        """Void ratio, coordination number, mean particle rotation since the RVE was made [rad],
        fabric anisotropy (:func:`fabric_anisotropy`)."""
        n = self.scene.porosity()
        # angle of q q0^-1 for unit quaternions: 2 arccos |q . q0|
        dot = np.abs(np.einsum("ij,ij->i", self.scene.particles.orientation, self._orientation0))
        rotation = 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))
        return {"void_ratio": float(n / (1.0 - n)),
                "coordination_number": float(self.scene.coordination_number()),
                "mean_rotation": float(rotation.mean()),
                "fabric_anisotropy": fabric_anisotropy(self.scene.fabric())}
