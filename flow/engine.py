r"""Quasi-static PFV flow as a coupling participant (YADE's FlowEngine idea).

Contract
--------
:class:`FlowParticipant` is a solver seen by :class:`coupling.manager.CouplingManager`
only through ``name`` (``"flow"``), ``exchange``, ``max_dt()``, ``step(dt)``,
``save_state()``, ``load_state(s)`` and ``write_vtk(folder)``. It does not import
the DEM nor the coupling manager: the exchange is the protocol's
:class:`coupling.exchange.Exchange` (``fields``, ``read`` copy, ``write`` validated;
``radius`` must be > 0 m and ``box_corner`` needs lo < hi on every axis).

Exchanged fields (location ``"particles"``, ``n_particles`` items):

=================  =======  =====  =========  ======  =====================================
name               shape    unit   extensive  access  meaning
=================  =======  =====  =========  ======  =====================================
``position``       (3,)     m      no         rw      sphere centres (written by the DEM)
``velocity``       (3,)     m/s    no         rw      sphere velocities (for transient use)
``radius``         ()       m      no         rw      sphere radii
``fluid_force``    (3,)     N      yes        r       :func:`flow.forces.fluid_forces`
=================  =======  =====  =========  ======  =====================================

and, location ``"box"`` (2 items: the ``lo`` and ``hi`` corners of the flow domain),
``box_corner`` [m] (rw; writing it moves the box, e.g. from the DEM's wall positions)
and ``box_velocity`` [m/s] (rw; the corner velocities, for the transient pore volume
rates).

The pore network and its solution, read only, behind getters (locations ``"pores"``,
``"throats"``, ``"pore_links"`` with the counts of the current network, 0 before the
first triangulation; ``"network"``, 1 item). Pores are numbered as in
:class:`~flow.network.PoreNetwork` (its ``cells``), throats as its ``throats``:

======================  ==========  =====  ======  =========  ===================================
name                    location    shape  dtype   unit       meaning
======================  ==========  =====  ======  =========  ===================================
``network_version``     network     ()     int64              1, 2, ... per installed network
``network_porosity``    network     ()     float              void volume / box volume
``pore_pressure``       pores       ()     float   Pa         pore pressure of the last solve
``pore_inflow``         pores       ()     float   m³/s (e)   inflow from outside (below)
``pore_centre``         pores       (3,)   float   m          power centres
``pore_void_volume``    pores       ()     float   m³ (e)     void volume
``pore_volume``         pores       ()     float   m³ (e)     cell volume (void + solid)
``pore_boundary``       pores       (6,)   int64              1: the pore touches face ``FACES[f]``
``pore_wall_area``      pores       (6,)   float   m² (e)     its area on each face
``throat_flux``         throats     ()     float   m³/s (e)   :math:`g(p_a - p_b)`, from a to b
``throat_pores``        throats     (2,)   int64              the pores a, b
``throat_fluid_area``   throats     ()     float   m²         fluid cross-section
``throat_length``       throats     ()     float   m          distance of the power centres
``pore_link_pairs``     pore_links  (2,)   int64              (sphere, pore) of each sphere vertex
``pore_link_area``      pore_links  ()     float   m² (e)     sphere surface inside the pore
======================  ==========  =====  ======  =========  ===================================

(e: extensive). ``pore_inflow`` is the fluid entering each pore from outside the
network: transient, :meth:`~flow.transient.TransientSolver.external_inflow`
(:math:`(\mathsf L p)_i` at imposed-pressure pores plus the imposed face fluxes);
quasi-static, :meth:`~flow.solver.StokesSolver.external_inflow` (:math:`(\mathsf L p)_i`
on face pores). The links are :func:`flow.geometry.pore_particle_links`. The exchange
version of a geometry field (and of ``network_version``) changes with each installed
network and each :meth:`~FlowParticipant.load_state`, that of ``pore_pressure``,
``pore_inflow``, ``throat_flux`` also with each solve (process-local counters, never
rewound; ``network_version`` itself is part of the state and is rewound by
``load_state``, so two participants restored together agree on it).

Volume source written by another solver (e.g. the thermal expansion of the pore
fluid), stored by the exchange and held in :meth:`~FlowParticipant.save_state`:

========================  ========  =====  ======  ====  =====================================
name                      location  shape  dtype   unit  meaning
========================  ========  =====  ======  ====  =====================================
``fluid_volume_added``    pores     ()     float   m³    cumulative volume added per pore (w)
``fluid_volume_version``  network   ()     int64         ``network_version`` it refers to (w)
========================  ========  =====  ======  ====  =====================================

The writer publishes the *cumulative* volume added to each pore since the network
``fluid_volume_version`` appeared, not a rate: at each step the participant applies
``added - seen`` as the source ``(added - seen) / dt`` [m³/s] of the transient step and
keeps ``seen = added``; ``seen`` is part of the saved state. A writer that is rewound
with this participant (``load_state`` of both, an implicit coupling iteration) and
writes its cumulative total again therefore adds nothing twice, and a checkpoint taken
between the write and the step keeps the pending part (``added - seen``). A rate
hand-over keyed on step counts cannot tell a repeated iteration from a new step. A
write for another network version is ignored (nothing of it is pending); when this
step re-triangulates, the pending volume of the old network goes to the new pore of
nearest power centre (the total is kept). The quasi-static mode takes it as a source
like the transient one (with no storage it leaves through the drained faces at
once); the steady mode has no volume source: the volume is booked as seen and has
no effect.

Modes
-----
Chosen by ``mode`` (:data:`MODES`); without it, ``"steady"`` or, given a
``bulk_modulus``, ``"transient"``.

``"steady"`` (the default): an incompressible steady solve per step with the imposed
boundary conditions only, :math:`\mathsf L p = s` (a frozen skeleton: the sphere
velocities are not read; YADE's FlowEngine without the volume source).

``"quasi_static"``: an incompressible solve per step with the pore-volume rate of the
moving spheres and walls as the source (YADE's default FlowEngine consolidation,
``fluidBulkModulus=0``),

.. math:: \mathsf L\, p = s - \dot V,
          \qquad \dot V = \mathsf B\,\dot x + \mathsf B_{box}\dot x_{box}

(a pore that shrinks pushes its fluid to its neighbours; the source is dropped on
imposed-pressure pores, which drain to the outside, and on isolated pores, which get
pressure 0). :math:`\dot V` is the rate of the void volume of each pore (cell minus
sphere sectors), with the current velocities; YADE takes the change of the whole
cell volume since the previous step (equal sums: the spheres are rigid). It is the :math:`K_f \to \infty` limit of the transient mode: the
skeleton consolidates with :math:`c_v = k M / \mu` and no undrained settlement
(``tests/test_flow_quasi_static.py``). A pressure must be imposed somewhere (a sealed
incompressible packing cannot deform).

``"transient"`` (``bulk_modulus=K_f``): a backward-Euler step of
:class:`~flow.transient.TransientSolver` per step, with the same pore volume rates
:math:`\dot V` of the sphere and box velocities (:class:`~flow.transient.VolumeRate`,
linearised once per triangulation), so a loaded saturated packing consolidates with
the storage of a compressible fluid (Terzaghi; ``tests/test_flow_consolidation.py``).

Initial pressure (YADE's ``pZero``): ``initial_pressure`` (a float [Pa] or a callable
of positions (m, 3) [m] giving (m,) pressures, evaluated at the pore barycentres) is
the pressure of the pores of the first triangulation: the initial state of the
transient mode; in the incompressible modes only the first guess of the CG path (the
solve does not depend on it). Later networks take the carried-over pressure.

Probes: :meth:`~FlowParticipant.pressure_at`, :meth:`~FlowParticipant.cell_barycentres`,
:meth:`~FlowParticipant.slice_mean_pressure`, :meth:`~FlowParticipant.plane_mean_pressure`
(:mod:`flow.probes`).

One step
--------
::

    read position, radius (and box) from the exchange; take added - seen (below)
    if no network, or windows since the last triangulation >= retriangulate_every,
       or max |x - x_ref| > displacement_tolerance, or a radius changed,
       or the box moved by more than displacement_tolerance (or set_box):
        triangulate, new PoreNetwork and solver (boundary conditions re-applied),
        carry the pressure over (below), x_ref = x; quasi_static, transient: new VolumeRate
    steady:       p = StokesSolver.solve()            (factor of the current network reused)
    quasi_static: p = StokesSolver.solve(source=(added - seen) / dt - (B v + B_box v_box))
    transient:    p = TransientSolver.step(dt, B v + B_box v_box,
                                       source=(added - seen) / dt)  (factor reused)
    fluid_force = F p   (flow.forces.fluid_force_operator: frozen geometry)

Between triangulations the geometry, conductances and force directions are
those of the last triangulation (quasi-static PFV with a frozen network, as
YADE does between its re-triangulations); the DEM moves the spheres by less
than ``displacement_tolerance``.

Pressure carry-over: the new pores take the pressure of a local linear
least-squares fit over the nearest old pore centres (:func:`carry_over_pressure`;
exact for a linear field, no new extrema). In the
transient mode this is the initial state of the new network; for the steady solve
it only warm-starts the CG path (the direct solve does not depend on it).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
import time
import warnings
from functools import partial

import numpy as np
from scipy.spatial import cKDTree

from coupling.exchange import Exchange
from coupling.field import Field

from ._checks import real_array, real_number
from .conductance import _check_viscosity
from .forces import fluid_force_operator
from .geometry import pore_particle_links
from .network import PoreNetwork
from . import probes
from .probes import pore_values
from .solver import StokesSolver
from .sparse import ParallelCSR
from .transient import TransientSolver, VolumeRate
from .triangulation import (FACES, Triangulation, box_gap_message, face_index, faces_at_spheres,
                            flow_box, regular_triangulation, validate_packing)
from .validity import PackingWarning, porosity_message

__all__ = ["FlowParticipant", "flow_exchange"]


_FIELDS = (
    Field("position", "particles", (3,), "m", False, "rw"),
    Field("velocity", "particles", (3,), "m/s", False, "rw"),
    Field("radius", "particles", (), "m", False, "rw"),
    Field("fluid_force", "particles", (3,), "N", True, "r"),
    Field("box_corner", "box", (3,), "m", False, "rw"),
    Field("box_velocity", "box", (3,), "m/s", False, "rw"),
)

#: the pore network and its solution, behind getters (read only)
_NETWORK_FIELDS = (
    Field("network_version", "network", (), "", False, "r", np.int64),
    Field("network_porosity", "network", (), "", False, "r"),
    Field("pore_pressure", "pores", (), "Pa", False, "r"),
    Field("pore_inflow", "pores", (), "m³/s", True, "r"),
    Field("pore_centre", "pores", (3,), "m", False, "r"),
    Field("pore_void_volume", "pores", (), "m³", True, "r"),
    Field("pore_volume", "pores", (), "m³", True, "r"),
    Field("pore_boundary", "pores", (6,), "", False, "r", np.int64),
    Field("pore_wall_area", "pores", (6,), "m²", True, "r"),
    Field("throat_flux", "throats", (), "m³/s", True, "r"),
    Field("throat_pores", "throats", (2,), "", False, "r", np.int64),
    Field("throat_fluid_area", "throats", (), "m²", False, "r"),
    Field("throat_length", "throats", (), "m", False, "r"),
    Field("pore_link_pairs", "pore_links", (2,), "", False, "r", np.int64),
    Field("pore_link_area", "pore_links", (), "m²", True, "r"),
)

#: the volume another solver adds to the pore fluid (stored, written by that solver)
_SOURCE_FIELDS = (
    Field("fluid_volume_added", "pores", (), "m³", True, "w"),
    Field("fluid_volume_version", "network", (), "", False, "w", np.int64),
)

#: pore-network fields whose value changes with each solve (the others with the network)
_SOLUTION_FIELDS = ("pore_pressure", "pore_inflow", "throat_flux")


def _check_radius(radius):
    if radius.size and radius.min() <= 0.0:
        raise ValueError(f"radius must be > 0 m, got {float(radius.min())!r}")


def _check_box_corner(corner):
    if not np.all(corner[0] < corner[1]):
        raise ValueError(f"box_corner needs lo < hi on every axis, got lo={corner[0]}, hi={corner[1]}")


def _check_version(version):
    if version.size and version.min() < 0:
        raise ValueError(f"fluid_volume_version must be >= 0, got {int(version.min())!r}")


def flow_exchange(n_particles: int, owner=None) -> Exchange:
    """The exchange of a :class:`FlowParticipant` of ``n_particles`` spheres.

    Without ``owner``: the particle and box fields only (stored arrays, zeros; ``box``
    has the 2 corners ``lo``, ``hi``). With ``owner`` (a :class:`FlowParticipant`):
    also the pore-network fields behind getters over ``owner._network_field`` (counts
    ``pores``, ``throats``, ``pore_links`` of its current network, 0 before the first
    triangulation; ``network`` = 1) and the stored, writable volume-source fields.
    """
    checks = {"radius": _check_radius, "box_corner": _check_box_corner}
    counts = {"particles": int(n_particles), "box": 2}
    if owner is None:
        return Exchange(_FIELDS, counts, check=checks)
    counts.update(pores=partial(owner._count, "pores"), throats=partial(owner._count, "throats"),
                  pore_links=partial(owner._count, "pore_links"), network=1)
    get = {f.name: partial(owner._network_field, f.name) for f in _NETWORK_FIELDS}
    versions = {f.name: (owner._solution_revision_of if f.name in _SOLUTION_FIELDS
                         else owner._network_revision_of) for f in _NETWORK_FIELDS}
    checks["fluid_volume_version"] = _check_version
    return Exchange(_FIELDS + _NETWORK_FIELDS + _SOURCE_FIELDS, counts, get=get,
                    check=checks, versions=versions)


def carry_over_pressure(old_centres, old_pressure, new_centres, k=8):
    r"""Pressures [Pa] at ``new_centres`` from the old pores, by a local linear fit.

    For each new centre :math:`x`, the ``k`` nearest old centres :math:`x_j`
    (``scipy.spatial.cKDTree``) give the weighted least-squares plane
    :math:`p(y) = a + g\cdot(y - x)`, weights :math:`1/(|x_j - x| + \epsilon)^2`,
    and the new value is :math:`a`, clipped to the range of the neighbours'
    pressures (no new extrema). Exact for a linear field wherever the fit is not
    clipped; a degenerate neighbourhood (coplanar centres) falls back to the
    nearest old pore. Cost: one k-nearest query and a batch of 4x4 solves.
    """
    old_centres = np.asarray(old_centres, dtype=np.float64)
    new_centres = np.asarray(new_centres, dtype=np.float64)
    old_pressure = np.asarray(old_pressure, dtype=np.float64)
    k = min(int(k), old_centres.shape[0])
    tree = cKDTree(old_centres)
    if k < 4:
        return old_pressure[tree.query(new_centres)[1]]
    dist, idx = tree.query(new_centres, k=k)
    scale = float(np.max(np.ptp(old_centres, axis=0))) or 1.0
    rel = (old_centres[idx] - new_centres[:, None, :]) / scale       # (m, k, 3), O(1) numbers
    a = np.concatenate([np.ones(rel.shape[:2] + (1,)), rel], axis=2)  # (m, k, 4)
    w = 1.0 / (dist / scale + 1e-12) ** 2
    w /= w.sum(axis=1, keepdims=True)
    values = old_pressure[idx]
    ata = np.einsum("mki,mk,mkj->mij", a, w, a)
    atb = np.einsum("mki,mk,mk->mi", a, w, values)
    # regularise only the gradient terms, relative to the spread of the neighbours
    spread = np.einsum("mii->mi", ata)[:, 1:].sum(axis=1)
    ata[:, 1:, 1:] += (1e-12 * spread)[:, None, None] * np.eye(3)
    ok = np.linalg.cond(ata) < 1e10
    out = values[:, 0].copy()                                         # nearest
    if np.any(ok):
        sol = np.linalg.solve(ata[ok], atb[ok][..., None])[..., 0]
        out[ok] = np.clip(sol[:, 0], values[ok].min(axis=1), values[ok].max(axis=1))
    return out


def _move_extensive(values, old, new):
    """Per-pore extensive ``values`` of network ``old`` on the pores of network ``new``:
    each old pore hands its value to the new pore of nearest power centre (sums kept)."""
    if new is old:
        return values
    old_c = old.geometry["centre"][old.cells]
    new_c = new.geometry["centre"][new.cells]
    nearest = cKDTree(new_c).query(old_c)[1]
    return np.bincount(nearest, weights=values, minlength=new.n_pores)


#: the arrays of a Triangulation, in a state tree
_TRIANGULATION_ARRAYS = tuple(f.name for f in dataclasses.fields(Triangulation))
#: what FlowParticipant.save_state holds
_STATE_KEYS = ("exchange", "network_version", "volume_seen", "volume_seen_version", "volume_source",
               "triangulation", "pressure", "reference_position", "reference_radius",
               "reference_box", "counters", "bc", "box", "factor")


def _triangulation_tree(tri: Triangulation) -> dict:
    """The arrays of `tri` as a state tree (shared, not copied)."""
    return {name: getattr(tri, name) for name in _TRIANGULATION_ARRAYS}


def _triangulation_of(tree) -> Triangulation:
    """A :class:`Triangulation` of the arrays of :func:`_triangulation_tree` (copies)."""
    return Triangulation(**{name: np.array(tree[name]) for name in _TRIANGULATION_ARRAYS})


def _same_triangulation(tri: Triangulation, tree) -> bool:
    """Whether the saved arrays `tree` are those of `tri` (the same objects or equal)."""
    for name in _TRIANGULATION_ARRAYS:
        a, b = getattr(tri, name), tree[name]
        if a is b:
            continue
        b = np.asarray(b)
        if a.shape != b.shape or a.dtype != b.dtype or not np.array_equal(a, b):
            return False
    return True


#: stages of :attr:`FlowParticipant.timing`
TIMING_STAGES = ("triangulate", "volume_rate", "pressure", "forces")

#: what one step of a FlowParticipant solves, by ``mode`` name (module docstring)
MODES = ("steady", "quasi_static", "transient")


def _check_mode(mode, bulk_modulus) -> str:
    """The mode of a participant: ``mode``, or from ``bulk_modulus`` when None."""
    if mode is None:
        return "steady" if bulk_modulus is None else "transient"
    if not isinstance(mode, str) or mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(map(repr, MODES))}, got {mode!r}")
    if mode == "transient" and bulk_modulus is None:
        raise ValueError("mode 'transient' needs the fluid bulk_modulus [Pa] > 0, got None")
    if mode != "transient" and bulk_modulus is not None:
        raise ValueError(f"bulk_modulus (got {bulk_modulus!r} Pa) is used by mode 'transient' "
                         f"only; mode {mode!r} is incompressible")
    return mode


def _check_initial_pressure(value):
    """None, a float [Pa] or a callable of positions (m, 3) [m] -> pressures (m,) [Pa]."""
    if value is None or callable(value):
        return value
    return real_number(value, "initial_pressure", "Pa")


def _bc_value(value):
    return None if value is None else float(value)


def _float_copy(value):
    return None if value is None else np.array(value, dtype=np.float64)


def _require(mapping, keys, what) -> None:
    missing = [key for key in keys if key not in mapping]
    if missing:
        raise ValueError(f"{what} lacks {missing[0]!r}")


def _check_state(s, n_particles) -> None:
    """Raise ValueError unless `s` has the layout of FlowParticipant.save_state."""
    if not isinstance(s, dict):
        raise ValueError(f"state must be a dict from FlowParticipant.save_state(), "
                         f"got {type(s).__name__}")
    _require(s, _STATE_KEYS, "state from FlowParticipant.save_state()")
    tri = s["triangulation"]
    if tri is not None:
        if not isinstance(tri, dict):
            raise ValueError(f"state item 'triangulation' must be a dict of arrays or None, "
                             f"got {type(tri).__name__}")
        _require(tri, _TRIANGULATION_ARRAYS, "state item 'triangulation'")
        centers = np.asarray(tri["centers"])
        if centers.shape != (n_particles, 3):
            raise ValueError(f"state item 'triangulation/centers' has shape {centers.shape}, "
                             f"expected ({n_particles}, 3) for this participant's spheres")
    factor = s["factor"]
    if factor is not None:
        if not isinstance(factor, dict):
            raise ValueError(f"state item 'factor' must be a dict or None, "
                             f"got {type(factor).__name__}")
        _require(factor, ("key", "solves"), "state item 'factor'")
        key, solves = factor["key"], factor["solves"]
        if not isinstance(key, dict):
            raise ValueError(f"state item 'factor/key' must be a dict, got {type(key).__name__}")
        _require(key, ("fixed", "dt"), "state item 'factor/key'")
        if isinstance(solves, (bool, np.bool_)) or not isinstance(solves, numbers.Integral) \
                or solves < 0:
            raise ValueError(f"state item 'factor/solves' must be an int >= 0, got {solves!r}")
    if len(s["counters"]) != 5 or len(s["bc"]) != 2:
        raise ValueError(f"state items 'counters' (5 numbers) and 'bc' (2 lists) malformed: "
                         f"{s['counters']!r}, {s['bc']!r}")


class RetriangulationSchedule:
    """When a pore-network participant re-triangulates, and its flow box (a mixin).

    The participant holds the exchange fields ``position``, ``radius`` and
    ``box_corner`` and the attributes ``network`` (None before the first
    triangulation), ``retriangulate_every``, ``displacement_tolerance`` [m] and
    ``n_triangulations``; its ``triangulate`` calls :meth:`_remember_packing` once
    the new network is installed.
    """

    def _init_schedule(self):
        self._steps_since = 0
        self._reference_position = None
        self._reference_radius = None
        self._reference_box = None
        self._box_changed = False

    @property
    def lo(self) -> np.ndarray:
        """Lower box corner [m] (exchange ``box_corner[0]``)."""
        return self.exchange.array("box_corner")[0]

    @property
    def hi(self) -> np.ndarray:
        """Upper box corner [m] (exchange ``box_corner[1]``)."""
        return self.exchange.array("box_corner")[1]

    def set_box(self, lo, hi):
        """Move the walls of the flow domain to ``[lo, hi]`` [m] (e.g. a moving DEM
        box); the next :meth:`step` re-triangulates. Spheres must stay inside."""
        lo = real_array(lo, "lo", finite=False).reshape(-1)
        hi = real_array(hi, "hi", finite=False).reshape(-1)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite(lo)) \
                or not np.all(np.isfinite(hi)) or not np.all(lo < hi):
            raise ValueError(f"box needs finite lo < hi with 3 components, got lo={lo}, hi={hi}")
        self.exchange.set("box_corner", np.stack([lo, hi]))
        self._box_changed = True

    def needs_triangulation(self) -> bool:
        """Whether the next :meth:`step` re-triangulates: no network yet, the box was
        set, ``retriangulate_every`` steps since the last one, a radius changed, or a
        sphere or a box corner moved more than ``displacement_tolerance`` [m]."""
        if self.network is None or self._box_changed:
            return True
        if self.retriangulate_every is not None and self._steps_since >= self.retriangulate_every:
            return True
        if np.any(self.exchange.array("radius") != self._reference_radius):
            return True
        if self.displacement_tolerance == math.inf:
            return False
        x = self.exchange.array("position")
        moved = np.sqrt(((x - self._reference_position) ** 2).sum(axis=1)).max()
        box = np.abs(self.exchange.array("box_corner") - self._reference_box).max()
        return bool(max(moved, box) > self.displacement_tolerance)

    def _remember_packing(self, x, r):
        """The packing ``x`` [m], ``r`` [m] and box the new network was built from."""
        self._reference_position = x
        self._reference_radius = r
        self._reference_box = self.exchange.read("box_corner")
        self._steps_since = 0
        self._box_changed = False
        self.n_triangulations += 1


class FlowParticipant(RetriangulationSchedule):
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
    bulk_modulus : float or None
        Fluid bulk modulus :math:`K_f` [Pa] of the transient (compressible) mode;
        None for the incompressible modes.
    mode : {"steady", "quasi_static", "transient"} or None
        What a step solves (module docstring, :data:`MODES`); None (default):
        ``"transient"`` if ``bulk_modulus`` is given, else ``"steady"``.
    initial_pressure : float or callable or None
        Initial pore pressure [Pa] (YADE's ``pZero``): a float, or a callable mapping
        positions (m, 3) [m] to (m,) pressures [Pa], evaluated at the pore
        barycentres of the first triangulation; None (default): 0 in the transient
        mode. Held in :meth:`save_state` (a callable as the string ``"callable"``: pass
        the same callable to the participant that loads it).
    box_at_spheres : bool or iterable of faces
        Faces of the flow domain placed at the sphere extents instead of
        ``[lo, hi]`` at every triangulation (:func:`flow.triangulation.flow_box`,
        YADE ``boundaryUseMaxMin``); default False.
    **network_options
        Passed to :class:`~flow.network.PoreNetwork`: ``alpha``,
        ``permeability_factor``, ``min_ratio``, ``max_ratio``,
        ``clamp_reference``, ``cap_at_mean``, ``hydraulic_radius``,
        ``wall_throats``, ``open_faces``, ``conductance_model``,
        ``conductivity``.

    Attributes
    ----------
    network : PoreNetwork or None
        The current (frozen) network; None before the first step.
    mode : str
        One of :data:`MODES`.
    solver : StokesSolver or TransientSolver or None
    pressure : ndarray or None
        Pore pressures [Pa] on ``network``.
    network_version : int
        1, 2, ... per installed network (0: none); the exchange's ``network_version``.
    volume_source : ndarray or None
        Transient and quasi-static modes: an extra volume source per pore of ``network`` [m³/s]
        added to each step, set directly by a caller; ignored if its length is not
        ``n_pores`` (a new network). Coupled solvers (``thermal.routes_with_flow``)
        write ``fluid_volume_added`` instead (module docstring).
    n_triangulations, n_solves, n_factorizations, step_count : int
        Counters (factorisations summed over all networks).
    timing : dict
        Wall seconds spent in :meth:`step` so far, by stage (:data:`TIMING_STAGES`):
        ``triangulate`` (triangulation, network, solver and operators of a new
        network; the factorisation happens in the first solve), ``volume_rate`` (the
        pore volume rates), ``pressure`` (the solve or time step, factorisation
        included), ``forces`` (fluid forces into the exchange). Not part of the state.

    Warns
    -----
    flow.validity.PackingWarning
        Once per participant, when a triangulated packing has a porosity above
        0.5, outside the dense packings the PFV model is meant for
        (:mod:`flow.validity`; :func:`flow.permeability` refuses above 0.8, a
        coupled run only warns); once, when the flow box leaves gaps wider than
        :data:`flow.triangulation.WIDE_GAP_RATIO` mean radii to the spheres on a
        no-flow face (:func:`flow.triangulation.box_gap_message`, naming faces
        and gaps).
    """

    def __init__(self, centers, radii, lo, hi, viscosity=1e-3, *, retriangulate_every=None,
                 displacement_tolerance=None, name="flow", bulk_modulus=None, mode=None,
                 initial_pressure=None, box_at_spheres=False, **network_options):
        centers, radii, lo, hi = validate_packing(centers, radii, lo, hi)
        viscosity = _check_viscosity(viscosity)
        if retriangulate_every is not None:
            if isinstance(retriangulate_every, (bool, np.bool_)) \
                    or not isinstance(retriangulate_every, numbers.Integral) \
                    or retriangulate_every < 1:
                raise ValueError("retriangulate_every must be an int >= 1 or None, "
                                 f"got {retriangulate_every!r}")
            retriangulate_every = int(retriangulate_every)
        if displacement_tolerance is None:
            displacement_tolerance = 0.1 * float(radii.min())
        displacement_tolerance = real_number(displacement_tolerance, "displacement_tolerance",
                                             "m", positive=True, finite=False)
        if bulk_modulus is not None:
            bulk_modulus = real_number(bulk_modulus, "bulk_modulus", "Pa", positive=True)
        if not isinstance(name, str):
            raise TypeError(f"name must be a str, got {name!r}")
        self.mode = _check_mode(mode, bulk_modulus)
        self.initial_pressure = _check_initial_pressure(initial_pressure)
        self.bulk_modulus = bulk_modulus
        self.name = name
        self.viscosity = viscosity
        self.retriangulate_every = retriangulate_every
        self.displacement_tolerance = displacement_tolerance
        self.network_options = dict(network_options)
        faces_at_spheres(box_at_spheres)                # checked here, applied per triangulation
        self.box_at_spheres = box_at_spheres
        self._gap_warned = False
        self.network = None
        self.network_version = 0
        self._network_revision = 0
        self._solution_revision = 0
        self._field_cache = {}
        self._links = None
        self._volume_seen = None
        self._volume_seen_version = -1
        self.exchange = flow_exchange(centers.shape[0], self)
        self.exchange.set("position", centers)
        self.exchange.set("radius", radii)
        self.exchange.set("box_corner", np.stack([lo, hi]))
        self.face_pressure = [None] * 6
        self.face_flux = [None] * 6
        self.network = None
        self.solver = None
        self.pressure = None
        self.volume_source = None
        self.time = 0.0
        self.step_count = 0
        self.n_triangulations = 0
        self.n_solves = 0
        self._factorizations_before = 0
        self._init_schedule()
        self._volume_rate = None
        self._force_operator = None
        self._porosity_warned = False
        self.timing = dict.fromkeys(TIMING_STAGES, 0.0)

    # -- boundary conditions (mirror flow.solver.StokesSolver) ---------------------------
    def set_face_pressure(self, face, pressure):
        """Impose ``pressure`` [Pa] on every pore touching ``face`` (name or 0..5)."""
        f = face_index(face)
        pressure = real_number(pressure, f"pressure on {FACES[f]}", "Pa")
        self.face_pressure[f], self.face_flux[f] = pressure, None
        self._apply_bc()

    def set_face_flux(self, face, flux):
        """Impose the total flux ``flux`` [m³/s] *into* the box through ``face``."""
        f = face_index(face)
        flux = real_number(flux, f"flux on {FACES[f]}", "m³/s")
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
        self._solution_revision += 1           # the inflow of a new solver follows the bc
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
        """Factorisations of the pressure matrix so far, summed over all networks."""
        current = self.solver.n_factorizations if self.solver is not None else 0
        return self._factorizations_before + current

    def max_dt(self) -> float:
        """No stability limit (``math.inf``): the steady solve runs once per window, the
        transient one is backward Euler (unconditionally stable); the accuracy of a
        coupled consolidation is set by the window (see the coupling manager's substeps)."""
        return math.inf

    def triangulate(self):
        """Triangulate the current positions and radii; carry the pressure over."""
        x = self.exchange.read("position")
        r = self.exchange.read("radius")
        lo, hi = flow_box(x, r, self.lo, self.hi, self.box_at_spheres)
        tri = regular_triangulation(x, r, lo, hi)
        network = PoreNetwork(tri, self.viscosity, **self.network_options)
        if not self._gap_warned:
            message = box_gap_message(x, r, lo, hi, faces=[  # the gaps along no-flow faces
                f for f in range(6) if self.face_pressure[f] is None and self.face_flux[f] is None])
            if message is not None:
                self._gap_warned = True
                warnings.warn(f"{self.name}: at step {self.step_count}, {message}",
                              PackingWarning, stacklevel=3)
        if not self._porosity_warned:               # once per participant, not per step
            message = porosity_message(network.porosity())[0]
            if message is not None:
                self._porosity_warned = True
                warnings.warn(f"{self.name}: at step {self.step_count}, {message}",
                              PackingWarning, stacklevel=3)
        self._install(network)
        self._remember_packing(x, r)

    def _install(self, network, pressure=None):
        old_net, old_p = self.network, self.pressure
        if self.solver is not None:
            self._factorizations_before += self.solver.n_factorizations
        self.network = network
        self.network_version += 1
        self._network_revision += 1
        self._solution_revision += 1
        if pressure is not None:
            self.pressure = np.array(pressure, dtype=np.float64)
        elif old_net is not None and old_p is not None:
            old_c = old_net.geometry["centre"][old_net.cells]
            new_c = network.geometry["centre"][network.cells]
            self.pressure = carry_over_pressure(old_c, old_p, new_c)
        else:
            self.pressure = pore_values(self.initial_pressure, network, "initial_pressure")
        if self.mode != "transient":
            self.solver = StokesSolver(network, ordering="metis")   # re-solved every step
            self.solver.pressure = None if self.pressure is None else self.pressure.copy()
            self._volume_rate = (VolumeRate(network.triangulation) if self.mode == "quasi_static"
                                 else None)
        else:
            self.solver = TransientSolver(network, self.bulk_modulus, self.pressure)
            if self.pressure is None:
                self.pressure = self.solver.pressure.copy()
            self._volume_rate = VolumeRate(network.triangulation)
        self._force_operator = ParallelCSR(fluid_force_operator(network))
        self._apply_bc()

    def step(self, dt):
        """Re-triangulate if due, solve the pressure, update ``fluid_force``.

        Preconditions: ``dt > 0`` [s] (unused by the steady solve); steady and
        quasi-static modes: a pressure is imposed on some face (else ``ValueError``
        from the solver); quasi-static: ``velocity`` (and ``box_velocity``) written.
        """
        dt = real_number(dt, "dt", "s", positive=True)
        clock = time.perf_counter
        timing = self.timing
        added = self._take_fluid_volume()
        if self.needs_triangulation():
            t0 = clock()
            before = self.network
            self.triangulate()
            if added is not None:
                added = _move_extensive(added, before, self.network)
            timing["triangulate"] += clock() - t0
        t0 = clock()
        if self.mode == "steady":
            self.pressure = self.solver.solve().copy()
        else:
            vbox = self.exchange.array("box_velocity")
            rate = self._volume_rate(self.exchange.array("velocity"), vbox[0], vbox[1])
            t1 = clock()
            timing["volume_rate"] += t1 - t0
            t0 = t1
            extra = self.volume_source
            if extra is not None and np.shape(extra) != (self.network.n_pores,):
                extra = None
            if added is not None:
                extra = added / dt if extra is None else extra + added / dt
            if self.mode == "transient":
                self.pressure = self.solver.step(dt, rate, source=extra).copy()
            else:                                   # quasi-static: L p = s - V' (+ extra)
                self.pressure = self.solver.solve(
                    source=-rate if extra is None else extra - rate).copy()
        t1 = clock()
        timing["pressure"] += t1 - t0
        self.n_solves += 1
        self._solution_revision += 1
        force = (self._force_operator @ self.pressure).reshape(-1, 3)
        self.exchange.set("fluid_force", force)
        timing["forces"] += clock() - t1
        self._steps_since += 1
        self.step_count += 1
        self.time += dt

    # -- volume source written by another solver ------------------------------------------
    def _take_fluid_volume(self):
        """The volume [m³] per pore of the current network written into
        ``fluid_volume_added`` since the last step (None: nothing for this network).

        ``fluid_volume_added`` is cumulative since the writer's ``fluid_volume_version``;
        the part already applied (``_volume_seen``, same version) is subtracted, so a
        writer that re-writes the same total (an implicit iteration after
        :meth:`load_state`, which restores ``_volume_seen``) adds nothing twice."""
        if self.network is None:
            return None
        version = int(self.exchange.array("fluid_volume_version")[0])
        added = self.exchange.array("fluid_volume_added")
        if version != self.network_version or added.shape != (self.network.n_pores,):
            return None
        if self._volume_seen is not None and self._volume_seen_version == version:
            increment = added - self._volume_seen
        else:
            increment = added.copy()
        self._volume_seen = added.copy()
        self._volume_seen_version = version
        return increment if increment.any() else None

    # -- pore-network fields (getters of the exchange) --------------------------------------
    def _count(self, location):
        net = self.network
        if net is None:
            return 0
        if location == "pores":
            return net.n_pores
        if location == "throats":
            return net.n_throats
        return self._pore_links()[0].size

    def _network_revision_of(self):
        return self._network_revision

    def _solution_revision_of(self):
        return self._solution_revision

    def _pore_links(self):
        if self._links is None or self._links[0] is not self.network:
            self._links = (self.network, pore_particle_links(self.network))
        return self._links[1]

    def _network_field(self, name):
        """Current value of pore-network field ``name`` (read-only array, cached while the
        network, resp. the solution, is unchanged)."""
        key = self._solution_revision if name in _SOLUTION_FIELDS else self._network_revision
        hit = self._field_cache.get(name)
        if hit is not None and hit[0] == key:
            return hit[1]
        value = np.ascontiguousarray(self._compute_network_field(name),
                                     dtype=self.exchange.fields[name].dtype)
        value.setflags(write=False)
        self._field_cache[name] = (key, value)
        return value

    def _compute_network_field(self, name):
        net, p = self.network, self.pressure
        if name == "network_version":
            return np.array([self.network_version])
        if net is None:
            f = self.exchange.fields[name]
            return np.zeros((1 if f.location == "network" else 0, *f.shape))
        g = net.geometry
        if name == "network_porosity":
            return np.array([net.porosity()])
        if name == "pore_pressure":
            return np.zeros(net.n_pores) if p is None else p.copy()
        if name == "pore_inflow":
            if p is None or self.solver is None or self.solver.pressure is None:
                return np.zeros(net.n_pores)
            return self.solver.external_inflow()
        if name == "throat_flux":
            if p is None:
                return np.zeros(net.n_throats)
            t = net.throats
            return net.conductance * (p[t[:, 0]] - p[t[:, 1]])
        if name in ("pore_link_pairs", "pore_link_area"):
            particle, pore, area = self._pore_links()
            return np.column_stack([particle, pore]) if name == "pore_link_pairs" else area
        return {"pore_centre": lambda: g["centre"][net.cells],
                "pore_void_volume": lambda: net.void_volume,
                "pore_volume": lambda: g["volume"][net.cells],
                "pore_boundary": lambda: net.boundary,
                "pore_wall_area": lambda: net.wall_area,
                "throat_pores": lambda: net.throats,
                "throat_fluid_area": lambda: g["fluid_area"],
                "throat_length": lambda: g["length"]}[name]().copy()

    def face_fluxes(self) -> dict:
        """Flux into the box through each face [m³/s] of the last solve."""
        if self.solver is None or self.pressure is None or self.n_solves == 0:
            raise RuntimeError("call step() first")
        if self.mode == "transient":
            inflow = self.solver.boundary_inflow()
            out = {}
            for f, face in enumerate(FACES):
                on = self.network.boundary[:, f]
                out[face] = float(inflow[on].sum())
            return out
        return self.solver.face_fluxes()

    # -- probes (flow.probes) ---------------------------------------------------------------
    def _probe_network(self):
        if self.network is None or self.pressure is None:
            raise RuntimeError(f"{self.name}: no pore network yet, call step() first")
        return self.network

    def pressure_at(self, point):
        """Pressure [Pa] of the pore containing ``point`` ((3,) or (m, 3) [m]; YADE's
        ``getPorePressure``); ValueError naming a point outside the flow box
        (:func:`flow.probes.pressure_at`)."""
        return probes.pressure_at(self._probe_network(), self.pressure, point)

    def cell_barycentres(self) -> np.ndarray:
        """Barycentres of all pores [m], shape (n_pores, 3) (YADE's ``getCellBarycenter``
        of every cell; :func:`flow.probes.cell_barycentres`)."""
        return probes.cell_barycentres(self._probe_network())

    def slice_mean_pressure(self, axis, lo, hi) -> float:
        """Void-volume-weighted mean pressure [Pa] of the pores whose barycentre lies in
        ``lo <= x[axis] < hi`` [m] (``axis`` "x".."z" or 0..2;
        :func:`flow.probes.slice_mean_pressure`; YADE's ``averageSlicePressure`` samples a
        plane instead: :meth:`plane_mean_pressure`)."""
        return probes.slice_mean_pressure(self._probe_network(), self.pressure, axis, lo, hi)

    def plane_mean_pressure(self, axis, position, n_points=31) -> float:
        """Mean pressure [Pa] at an ``n_points`` x ``n_points`` grid of the plane
        ``x[axis] = position`` [m] (YADE's ``averageSlicePressure`` exactly: 31 x 31
        points; :func:`flow.probes.plane_mean_pressure`)."""
        return probes.plane_mean_pressure(self._probe_network(), self.pressure, axis, position,
                                          n_points)

    def save_state(self) -> dict:
        """The state to continue from, as a state tree (:mod:`coupling.io.checkpoint`).

        Returns
        -------
        dict
            ``exchange`` (copies of the stored fields, with the written
            ``fluid_volume_added`` and its version), ``triangulation`` (the arrays
            of the current network's :class:`~flow.triangulation.Triangulation`,
            shared, not copied: a triangulation is never modified; None before the
            first step), ``pressure`` [Pa], the reference positions of the
            re-triangulation test (``reference_position``, ``reference_radius``,
            ``reference_box`` [m]), ``network_version``, the applied part of the
            written volume (``volume_seen`` [m³], ``volume_seen_version``),
            ``volume_source`` [m³/s], ``counters`` (time [s], step count,
            triangulations, solves, steps since the last triangulation), ``bc``
            (imposed face pressures [Pa] and fluxes [m³/s], None where not imposed)
            ``box`` (a :meth:`set_box` pending) and ``factor`` (the solver's
            current factor and its solve count, :meth:`flow.solver.FactorRecord.factor_state`:
            the count decides when the threaded re-solve takes over, whose rounding
            differs; None before the first step), ``mode`` and ``initial_pressure``
            ([Pa], None, or ``"callable"``).
        """
        copy = (lambda a: None if a is None else np.array(a, dtype=np.float64))
        return dict(exchange=self.exchange.snapshot(),
                    network_version=int(self.network_version),
                    volume_seen=copy(self._volume_seen),
                    volume_seen_version=int(self._volume_seen_version),
                    volume_source=copy(self.volume_source),
                    triangulation=None if self.network is None
                    else _triangulation_tree(self.network.triangulation),
                    pressure=copy(self.pressure),
                    reference_position=copy(self._reference_position),
                    reference_radius=copy(self._reference_radius),
                    reference_box=copy(self._reference_box),
                    counters=(float(self.time), int(self.step_count), int(self.n_triangulations),
                              int(self.n_solves), int(self._steps_since)),
                    bc=([_bc_value(v) for v in self.face_pressure],
                        [_bc_value(v) for v in self.face_flux]),
                    box=bool(self._box_changed),
                    factor=None if self.solver is None else self.solver.factor_state(),
                    mode=self.mode,
                    initial_pressure="callable" if callable(self.initial_pressure)
                    else self.initial_pressure)

    def load_state(self, s: dict) -> None:
        """Restore :meth:`save_state` (or the tree :func:`coupling.io.read_checkpoint`
        gives back). The current network is kept if its triangulation is the saved
        one (same arrays), else the network is rebuilt from the saved triangulation;
        its factor is kept if it is the saved one, else rebuilt from the same matrix
        at the next step, and takes the saved solve count (so the switch to the
        threaded re-solve happens at the same solve as in the uninterrupted run).

        Raises
        ------
        ValueError
            If `s` is not a state of a :class:`FlowParticipant` (names the missing
            item), or its triangulation is not one of this participant's spheres.
        """
        _check_state(s, self.exchange.count("particles"))
        initial = self._restored_initial_pressure(s)
        self.exchange.restore(s["exchange"])
        self.initial_pressure = initial
        self.face_pressure, self.face_flux = list(s["bc"][0]), list(s["bc"][1])
        self._box_changed = bool(s["box"])
        tri = s["triangulation"]
        if tri is None:
            self.network = self.solver = None
            self.pressure = None
        elif self.network is None or not _same_triangulation(self.network.triangulation, tri):
            self._install(PoreNetwork(_triangulation_of(tri), self.viscosity, **self.network_options),
                          s["pressure"])
        else:
            self._apply_bc()
        self.pressure = None if s["pressure"] is None else np.array(s["pressure"], dtype=np.float64)
        if self.solver is not None and (self.mode != "transient" or self.pressure is not None):
            # transient: the initial state; steady: the warm start of a CG solve
            self.solver.pressure = None if self.pressure is None else self.pressure.copy()
        if self.solver is not None:
            self.solver.resume_factor(s["factor"])
        self.network_version = int(s["network_version"])
        self._volume_seen = _float_copy(s["volume_seen"])
        self._volume_seen_version = int(s["volume_seen_version"])
        self.volume_source = _float_copy(s["volume_source"])
        self._network_revision += 1
        self._solution_revision += 1
        self._reference_position = _float_copy(s["reference_position"])
        self._reference_radius = _float_copy(s["reference_radius"])
        self._reference_box = _float_copy(s["reference_box"])
        time, step_count, n_triangulations, n_solves, steps_since = s["counters"]
        self.time = float(time)
        self.step_count, self.n_triangulations = int(step_count), int(n_triangulations)
        self.n_solves, self._steps_since = int(n_solves), int(steps_since)

    def _restored_initial_pressure(self, s):
        """The initial pressure of state `s` (a state without one keeps this participant's);
        ValueError if `s` is of another mode, or was saved with a callable this
        participant does not have."""
        mode = s.get("mode", self.mode)
        if mode != self.mode:
            raise ValueError(f"state item 'mode' is {mode!r}, this participant's mode is "
                             f"{self.mode!r}")
        initial = s.get("initial_pressure", self.initial_pressure)
        if isinstance(initial, str):
            if initial != "callable" or not callable(self.initial_pressure):
                raise ValueError(f"state item 'initial_pressure' is {initial!r}: the state was "
                                 "saved with a callable initial pressure, pass the same callable "
                                 "as initial_pressure to this participant")
            return self.initial_pressure
        return None if initial is None else float(initial)

    def write_vtk(self, folder):
        """Append the pore network with its pressure to the ``.pvd`` series in ``folder``
        (:class:`flow.vtk.NetworkSeries`: ``network.pvd`` of the pores and
        ``network_throats.pvd`` of the throats; entries at or after :attr:`time` are
        dropped first, so a restored run continues its series). Returns the pore file,
        or None before the first solve."""
        if self.network is None or self.pressure is None:
            return None
        from .vtk import NetworkSeries

        folder = os.fspath(folder)
        series = getattr(self, "_vtk_series", None)
        if series is None or series.folder != folder:
            series = self._vtk_series = NetworkSeries(folder, "network")
        return series.write(self.time, self.network, self.pressure)
