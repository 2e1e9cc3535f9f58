"""Exchanged fields and the participant protocol of the coupling manager.

Contract
--------
The coupling manager (:mod:`coupling.manager`) sees a solver only through the
:class:`Participant` protocol: a ``name``, an ``exchange``, ``max_dt()``,
``step(dt)``, ``save_state()`` and ``load_state(state)``. An *exchange* is any
object with

- ``fields``: a mapping ``name -> Field``-like object (attributes ``name``,
  ``location``, ``shape``, ``unit``, ``extensive``, ``access``, ``dtype``);
- ``read(name)``: a copy of the field, shape ``(n_items, *field.shape)``, in
  the field's dtype;
- ``write(name, values)``: validated assignment (unknown name, wrong shape,
  wrong access mode, a non-finite value or a non-integral value for an integer
  field raise ``ValueError``).

Every participant of the toolkit uses the one implementation,
:class:`coupling.exchange.Exchange` (stored arrays, or getter/setter adapters
over the solver's own state). This module and :mod:`coupling.exchange` are the
protocol that physics packages may import (as solvers import the preCICE
bindings); they import nothing else of ``coupling``.

Units are SI and never converted: two coupled fields must carry the same unit.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Protocol, runtime_checkable

import numpy as np

#: allowed values of :attr:`Field.access`
ACCESS_MODES = ("r", "w", "rw")


@dataclass(frozen=True)
class Field:
    """Description of one exchanged field (preCICE's *data*).

    Parameters
    ----------
    name : str
        Field name, e.g. ``"external_force"``.
    location : str
        Where its items live: ``"particles"``, ``"pores"``, ``"gauss_points"``...
    shape : tuple of int
        Shape of one item: ``()`` for a scalar, ``(3,)`` for a vector.
    unit : str
        SI unit, e.g. ``"N"``; ``""`` for dimensionless.
    extensive : bool
        True for quantities whose sums a mapping conserves (force [N], heat
        rate [W]); False for intensive ones that are interpolated (pressure
        [Pa], temperature [K]).
    access : str
        What *other* solvers may do: ``"r"`` (read), ``"w"`` (write) or ``"rw"``.
    dtype : numpy dtype-like, optional
        Type of the values: a float (kind ``"f"``, default ``float64``) or a
        signed integer (kind ``"i"``, e.g. ``int64`` for indices such as
        contact pairs, which travel as integers). Stored as a ``numpy.dtype``.

    Raises
    ------
    ValueError
        If ``name`` or ``location`` is empty, ``shape`` is not a tuple of
        non-negative ints, ``access`` is not one of :data:`ACCESS_MODES`, or
        ``dtype`` is not a float or signed integer type.
    """

    name: str
    location: str
    shape: tuple
    unit: str
    extensive: bool
    access: str
    dtype: Any = np.float64

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"field name must be a non-empty str, got {self.name!r}")
        if not isinstance(self.location, str) or not self.location:
            raise ValueError(f"field {self.name!r}: location must be a non-empty str, got {self.location!r}")
        try:
            shape = tuple(int(k) for k in self.shape)
        except TypeError:
            raise ValueError(f"field {self.name!r}: shape must be a tuple of ints, got {self.shape!r}") from None
        if any(k < 0 for k in shape):
            raise ValueError(f"field {self.name!r}: shape must be non-negative, got {self.shape!r}")
        object.__setattr__(self, "shape", shape)
        if not isinstance(self.unit, str):
            raise ValueError(f"field {self.name!r}: unit must be a str, got {self.unit!r}")
        if self.access not in ACCESS_MODES:
            raise ValueError(f"field {self.name!r}: access must be one of {ACCESS_MODES}, got {self.access!r}")
        object.__setattr__(self, "extensive", bool(self.extensive))
        try:
            dtype = np.dtype(self.dtype)
        except TypeError:
            raise ValueError(f"field {self.name!r}: dtype must be a NumPy float or signed integer "
                             f"type, got {self.dtype!r}") from None
        if dtype.kind not in "fi":
            raise ValueError(f"field {self.name!r}: dtype must be a float or signed integer type "
                             f"(kind 'f' or 'i'), got {dtype}")
        object.__setattr__(self, "dtype", dtype)


@runtime_checkable
class ExchangeProtocol(Protocol):
    """What the manager needs from a participant's exchange (see the module docstring);
    :class:`coupling.exchange.Exchange` implements it."""

    fields: Mapping[str, Any]

    def read(self, name: str) -> np.ndarray:
        """A copy of field ``name`` (needs ``"r"`` access)."""

    def write(self, name: str, values) -> None:
        """Set field ``name`` from another solver (needs ``"w"`` access)."""


@runtime_checkable
class Participant(Protocol):
    """A solver driven by :class:`coupling.manager.CouplingManager`.

    Lifecycle (preconditions of each call)
    --------------------------------------
    - ``max_dt()``: any time; the stability limit [s] of the next step, > 0
      (``math.inf`` for none: one step per window).
    - ``step(dt)``: advance by ``dt`` [s], ``0 < dt <= max_dt()``; inputs are
      the values last written into ``exchange``.
    - ``save_state()``: any time between steps; returns a *state tree*
      (:mod:`coupling.io.checkpoint`: nested dicts of arrays, scalars, strings
      and lists, no objects) that does not share mutable data with the solver
      (a later ``step`` must not change it); the manager's checkpoint stores it
      in HDF5.
    - ``load_state(s)``: ``s`` from ``save_state()`` of this participant, or
      read back from a checkpoint (lists as lists, NumPy scalars as Python
      scalars); may
      be called several times with the same ``s`` (implicit iterations), after
      which ``step`` continues bit for bit as from the saved state.

    Optional: ``write_vtk(folder)``, called by the manager's VTK writer, and
    ``advance(n_steps, dt)``, which must equal ``n_steps`` calls of ``step(dt)``
    (the manager uses it for a fixed number of sub-steps, so a compiled solver
    runs them without returning to Python between steps).
    """

    name: str
    exchange: ExchangeProtocol

    def max_dt(self) -> float:
        """Stability limit of the next step [s], > 0 (``math.inf``: none)."""

    def step(self, dt: float) -> None:
        """Advance by ``dt`` [s], ``0 < dt <= max_dt()``, from the values last written."""

    def save_state(self) -> dict:
        """The state as a state tree that shares no mutable data with the solver."""

    def load_state(self, s: dict) -> None:
        """Continue from ``s`` (from :meth:`save_state`), bit for bit."""
