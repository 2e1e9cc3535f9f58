r"""Quasi-static PFV flow as a coupling participant (YADE's FlowEngine idea).

Contract
--------
:class:`FlowParticipant` is a solver seen by :class:`coupling.manager.CouplingManager`
only through ``name`` (``"flow"``), ``exchange``, ``max_dt()``, ``step(dt)``,
``save_state()``, ``load_state(s)`` and ``write_vtk(folder)``. It does not import
the DEM nor the coupling package: the exchange is the small duck-typed
:class:`FlowExchange` below (``fields``, ``read`` copy, ``write`` validated).

Exchanged fields (location ``"particles"``, ``n_particles`` items):

=================  =======  =====  =========  ======  =====================================
name               shape    unit   extensive  access  meaning
=================  =======  =====  =========  ======  =====================================
``position``       (3,)     m      no         rw      sphere centres (written by the DEM)
``velocity``       (3,)     m/s    no         rw      sphere velocities (for transient use)
``radius``         ()       m      no         rw      sphere radii
``fluid_force``    (3,)     N      yes        r       :func:`flow.forces.fluid_forces`
=================  =======  =====  =========  ======  =====================================

One step
--------
::

    read position, radius from the exchange
    if no network, or windows since the last triangulation >= retriangulate_every,
       or max |x - x_ref| > displacement_tolerance, or a radius changed,
       or the box was moved (set_box):
        triangulate, new PoreNetwork and StokesSolver (boundary conditions re-applied),
        carry the pressure over (below), x_ref = x
    solve the pressure (the factor of the current network is reused:
        the conductances stay frozen until the next triangulation)
    fluid_force = flow.forces.fluid_forces(network, pressure)   (frozen geometry)

Between triangulations the geometry, conductances and force directions are
those of the last triangulation (quasi-static PFV with a frozen network, as
YADE does between its re-triangulations); the DEM moves the spheres by less
than ``displacement_tolerance``.

Pressure carry-over: each new pore takes the pressure of the old pore whose
power centre is nearest to its own (``scipy.spatial.cKDTree``); for the steady
solve it only warm-starts the CG path and is the state reported until the
solve, the direct solve does not depend on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .forces import fluid_forces
from .network import PoreNetwork
from .solver import StokesSolver
from .triangulation import FACES, face_index, regular_triangulation, validate_packing

__all__ = ["ExchangeField", "FlowExchange", "FlowParticipant"]


@dataclass(frozen=True)
class ExchangeField:
    """Description of one exchanged field (same attributes as ``coupling.Field``)."""

    name: str
    location: str
    shape: tuple
    unit: str
    extensive: bool
    access: str


_FIELDS = (
    ExchangeField("position", "particles", (3,), "m", False, "rw"),
    ExchangeField("velocity", "particles", (3,), "m/s", False, "rw"),
    ExchangeField("radius", "particles", (), "m", False, "rw"),
    ExchangeField("fluid_force", "particles", (3,), "N", True, "r"),
)


class FlowExchange:
    """Named arrays with validated writes (duck-typed coupling exchange).

    Parameters
    ----------
    n_particles : int
        Number of items of every field.
    """

    def __init__(self, n_particles: int):
        self.fields = {f.name: f for f in _FIELDS}
        self.n_particles = int(n_particles)
        self._data = {f.name: np.zeros((self.n_particles, *f.shape)) for f in _FIELDS}

    def __contains__(self, name):
        return name in self.fields

    def _field(self, name):
        if not isinstance(name, str):
            raise TypeError(f"field name must be a str, got {name!r}")
        if name not in self.fields:
            raise ValueError(f"unknown field {name!r}; available: {sorted(self.fields)}")
        return self.fields[name]

    def read(self, name):
        """A copy of field ``name``, shape ``(n_particles, *shape)``."""
        if "r" not in self._field(name).access:
            raise ValueError(f"field {name!r} is write-only")
        return self._data[name].copy()

    def write(self, name, values):
        """Set field ``name`` from another solver (broadcast from one item allowed).

        Raises
        ------
        ValueError
            Unknown or read-only field, wrong shape, non-finite value, radius <= 0.
        """
        if "w" not in self._field(name).access:
            raise ValueError(f"field {name!r} is read-only")
        self.set(name, values)

    def set(self, name, values):
        """The owner's validated assignment (no access check)."""
        f = self._field(name)
        try:
            arr = np.asarray(values, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError(f"values for field {name!r} must be numeric, "
                            f"got {type(values).__name__}") from None
        expected = (self.n_particles, *f.shape)
        if arr.shape == f.shape and arr.shape != expected:
            arr = np.broadcast_to(arr, expected)
        if arr.shape != expected:
            raise ValueError(f"field {name!r} expects shape {expected}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
            raise ValueError(f"field {name!r} has a non-finite value {float(arr[bad])!r} "
                             f"at index {bad}")
        if name == "radius" and arr.size and arr.min() <= 0.0:
            raise ValueError(f"radius must be > 0 m, got {float(arr.min())!r}")
        self._data[name][...] = arr

    def array(self, name):
        """The live array (owner's view)."""
        self._field(name)
        return self._data[name]


class FlowParticipant:
    """Quasi-static PFV pressure and fluid forces for a coupled DEM.

    Parameters
    ----------
    centers : array_like, shape (n, 3)
        Initial sphere centres [m] (also the exchange's ``position``).
    radii : array_like, shape (n,)
        Sphere radii [m].
    lo, hi : array_like, shape (3,)
        Box of the flow domain [m] (usually the DEM box).
    viscosity : float
        Dynamic viscosity [Pa s], > 0.
    retriangulate_every : int or None
        Re-triangulate at least every this many steps (windows); None: only
        on displacement.
    displacement_tolerance : float or None
        Re-triangulate when a sphere moved more than this [m] since the last
        triangulation; default 0.1 × the smallest radius; ``math.inf``: never.
    name : str
        Participant name (default ``"flow"``).
    **network_options
        Passed to :class:`~flow.network.PoreNetwork` (``alpha``,
        ``permeability_factor``, ``min_ratio``, ``max_ratio``).

    Attributes
    ----------
    network : PoreNetwork or None
        The current (frozen) network; None before the first step.
    solver : StokesSolver or None
    pressure : ndarray or None
        Pore pressures [Pa] on ``network``.
    n_triangulations, n_solves, n_factorizations, step_count : int
        Counters (factorisations summed over all networks).
    """

    def __init__(self, centers, radii, lo, hi, viscosity=1e-3, *, retriangulate_every=None,
                 displacement_tolerance=None, name="flow", **network_options):
        centers, radii, lo, hi = validate_packing(centers, radii, lo, hi)
        viscosity = float(viscosity)
        if not (math.isfinite(viscosity) and viscosity > 0.0):
            raise ValueError(f"viscosity must be finite and > 0 Pa s, got {viscosity!r}")
        if retriangulate_every is not None:
            if isinstance(retriangulate_every, bool) or int(retriangulate_every) != \
                    retriangulate_every or retriangulate_every < 1:
                raise ValueError("retriangulate_every must be an int >= 1 or None, "
                                 f"got {retriangulate_every!r}")
            retriangulate_every = int(retriangulate_every)
        if displacement_tolerance is None:
            displacement_tolerance = 0.1 * float(radii.min())
        displacement_tolerance = float(displacement_tolerance)
        if not displacement_tolerance > 0.0:
            raise ValueError("displacement_tolerance must be > 0 m, "
                             f"got {displacement_tolerance!r}")
        self.name = str(name)
        self.lo, self.hi = lo, hi
        self.viscosity = viscosity
        self.retriangulate_every = retriangulate_every
        self.displacement_tolerance = displacement_tolerance
        self.network_options = dict(network_options)
        self.exchange = FlowExchange(centers.shape[0])
        self.exchange.set("position", centers)
        self.exchange.set("radius", radii)
        self.face_pressure = [None] * 6
        self.face_flux = [None] * 6
        self.network = None
        self.solver = None
        self.pressure = None
        self.time = 0.0
        self.step_count = 0
        self.n_triangulations = 0
        self.n_solves = 0
        self._factorizations_before = 0
        self._steps_since = 0
        self._reference_position = None
        self._reference_radius = None
        self._box_changed = False

    def set_box(self, lo, hi):
        """Move the walls of the flow domain to ``[lo, hi]`` [m] (e.g. a moving DEM
        box); the next :meth:`step` re-triangulates. Spheres must stay inside."""
        lo = np.asarray(lo, dtype=np.float64).reshape(-1)
        hi = np.asarray(hi, dtype=np.float64).reshape(-1)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite(lo)) \
                or not np.all(np.isfinite(hi)) or not np.all(lo < hi):
            raise ValueError(f"box needs finite lo < hi with 3 components, got lo={lo}, hi={hi}")
        self.lo, self.hi = lo.copy(), hi.copy()
        self._box_changed = True

    # -- boundary conditions (mirror flow.solver.StokesSolver) ---------------------------
    def set_face_pressure(self, face, pressure):
        """Impose ``pressure`` [Pa] on every pore touching ``face`` (name or 0..5)."""
        f = face_index(face)
        pressure = float(pressure)
        if not math.isfinite(pressure):
            raise ValueError(f"pressure on {FACES[f]} must be finite, got {pressure!r}")
        self.face_pressure[f], self.face_flux[f] = pressure, None
        self._apply_bc()

    def set_face_flux(self, face, flux):
        """Impose the total flux ``flux`` [m³/s] *into* the box through ``face``."""
        f = face_index(face)
        flux = float(flux)
        if not math.isfinite(flux):
            raise ValueError(f"flux on {FACES[f]} must be finite, got {flux!r}")
        self.face_flux[f], self.face_pressure[f] = flux, None
        self._apply_bc()

    def set_no_flow(self, face):
        """Make ``face`` impermeable (the default)."""
        f = face_index(face)
        self.face_pressure[f] = self.face_flux[f] = None
        self._apply_bc()

    def _apply_bc(self):
        if self.solver is None:
            return
        for f in range(6):
            if self.face_pressure[f] is not None:
                self.solver.set_face_pressure(f, self.face_pressure[f])
            elif self.face_flux[f] is not None:
                self.solver.set_face_flux(f, self.face_flux[f])
            else:
                self.solver.set_no_flow(f)

    # -- protocol ------------------------------------------------------------------------
    @property
    def n_factorizations(self) -> int:
        current = self.solver.n_factorizations if self.solver is not None else 0
        return self._factorizations_before + current

    def max_dt(self) -> float:
        """No stability limit: the steady solve runs once per window (``math.inf``)."""
        return math.inf

    def needs_triangulation(self) -> bool:
        """Whether the next :meth:`step` re-triangulates (see the module docstring)."""
        if self.network is None or self._box_changed:
            return True
        if self.retriangulate_every is not None and self._steps_since >= self.retriangulate_every:
            return True
        x = self.exchange.array("position")
        if np.any(self.exchange.array("radius") != self._reference_radius):
            return True
        moved = np.sqrt(((x - self._reference_position) ** 2).sum(axis=1)).max()
        return bool(moved > self.displacement_tolerance)

    def triangulate(self):
        """Triangulate the current positions and radii; carry the pressure over."""
        x = self.exchange.read("position")
        r = self.exchange.read("radius")
        tri = regular_triangulation(x, r, self.lo, self.hi)
        self._install(PoreNetwork(tri, self.viscosity, **self.network_options))
        self._reference_position = x
        self._reference_radius = r
        self._steps_since = 0
        self._box_changed = False
        self.n_triangulations += 1

    def _install(self, network, pressure=None):
        old_net, old_p = self.network, self.pressure
        if self.solver is not None:
            self._factorizations_before += self.solver.n_factorizations
        self.network = network
        self.solver = StokesSolver(network)
        self._apply_bc()
        if pressure is not None:
            self.pressure = np.array(pressure, dtype=np.float64)
        elif old_net is not None and old_p is not None:
            old_c = old_net.geometry["centre"][old_net.cells]
            new_c = network.geometry["centre"][network.cells]
            self.pressure = old_p[cKDTree(old_c).query(new_c)[1]]
        else:
            self.pressure = None
        self.solver.pressure = None if self.pressure is None else self.pressure.copy()

    def step(self, dt):
        """Re-triangulate if due, solve the pressure, update ``fluid_force``.

        Preconditions: ``dt > 0`` [s] (unused by the steady solve); a pressure
        is imposed on some face (else ``ValueError`` from the solver).
        """
        dt = float(dt)
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        if self.needs_triangulation():
            self.triangulate()
        self.pressure = self.solver.solve().copy()
        self.n_solves += 1
        self.exchange.set("fluid_force", fluid_forces(self.network, self.pressure))
        self._steps_since += 1
        self.step_count += 1
        self.time += dt

    def face_fluxes(self) -> dict:
        """Flux into the box through each face [m³/s] of the last solve."""
        if self.solver is None or self.solver.pressure is None:
            raise RuntimeError("call step() first")
        return self.solver.face_fluxes()

    def save_state(self) -> dict:
        """Copies of the exchange, pressure, reference positions and counters; the
        triangulation by reference (immutable arrays; picklable)."""
        return dict(exchange={k: v.copy() for k, v in self.exchange._data.items()},
                    triangulation=None if self.network is None else self.network.triangulation,
                    pressure=None if self.pressure is None else self.pressure.copy(),
                    reference_position=None if self._reference_position is None
                    else self._reference_position.copy(),
                    reference_radius=None if self._reference_radius is None
                    else self._reference_radius.copy(),
                    counters=(self.time, self.step_count, self.n_triangulations, self.n_solves,
                              self._steps_since),
                    bc=(list(self.face_pressure), list(self.face_flux)),
                    box=(self.lo.copy(), self.hi.copy(), self._box_changed))

    def load_state(self, s: dict) -> None:
        """Restore :meth:`save_state`; the current network (and its factor) is kept
        if it is the saved triangulation, else rebuilt from it."""
        for k, v in s["exchange"].items():
            self.exchange._data[k][...] = v
        self.face_pressure, self.face_flux = list(s["bc"][0]), list(s["bc"][1])
        self.lo, self.hi = s["box"][0].copy(), s["box"][1].copy()
        self._box_changed = s["box"][2]
        tri = s["triangulation"]
        if tri is None:
            self.network = self.solver = None
            self.pressure = None
        elif self.network is None or self.network.triangulation is not tri:
            self._install(PoreNetwork(tri, self.viscosity, **self.network_options), s["pressure"])
        else:
            self._apply_bc()
        self.pressure = None if s["pressure"] is None else s["pressure"].copy()
        self._reference_position = None if s["reference_position"] is None \
            else s["reference_position"].copy()
        self._reference_radius = None if s["reference_radius"] is None \
            else s["reference_radius"].copy()
        (self.time, self.step_count, self.n_triangulations, self.n_solves,
         self._steps_since) = s["counters"]

    def write_vtk(self, folder):
        """Write the pore network with its pressure if :mod:`flow.vtk` is available.

        Returns the (pore, throat) files written by
        :func:`flow.vtk.write_network_vtu`, or None when there is nothing to write
        (no solve yet, or no VTK writer in this installation).
        """
        if self.network is None or self.pressure is None:
            return None
        try:
            from .vtk import write_network_vtu
        except ImportError:
            return None
        import os
        os.makedirs(folder, exist_ok=True)
        path = os.path.join(os.fspath(folder), f"network_{self.step_count:06d}.vtu")
        return write_network_vtu(path, self.network, self.pressure)
