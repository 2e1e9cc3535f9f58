r"""Time-window coupling of participants: explicit (serial, parallel) and implicit schemes.

Contract
--------
A :class:`CouplingManager` advances participants (:class:`coupling.field.Participant`)
through fixed time windows of length ``window`` [s]. A :class:`Coupling` copies one
field read from a *source* participant into one field of a *target* participant,
optionally through a user mapping (default identity); units must agree (SI, never
converted). Within a window each participant sub-cycles with its own time step.
Writers (HDF5 time series, VTK/PVD per participant, checkpoints) run at the end of
the windows they are due in. The manager imports no physics package: it sees only
``name``, ``exchange``, ``max_dt()``, ``step(dt)``, ``save_state()``,
``load_state(s)`` and optionally ``write_vtk(folder)``.

Several couplings may write one *extensive* target field (forces, heat rates:
e.g. the pore-fluid force, an OpenFOAM drag force and a user's force into the
DEM's ``external_force``): the target receives the sum of the mapped sources,
added in the order the couplings are given (deterministic), and an implicit
scheme iterates and relaxes that sum. The sources must agree in unit and
(mapped) shape; an intensive target (pressure, temperature) takes one source.

A source field is read again only when its ``exchange.version(field)``
changed since the last read (a field whose version is None is read every
time); the stored reads are dropped whenever the states are loaded (implicit
repetitions, :meth:`CouplingManager.restore`). An owner that changes a stored
field in place through ``exchange.array(name)`` must therefore publish the
change with ``exchange.set(name, ...)``, which bumps the version.

Checkpoints (:meth:`CouplingManager.checkpoint`) are one HDF5 state tree
(:mod:`coupling.io.checkpoint`, kind ``"coupling.manager"``) holding the
manager's clock and relaxation state and every participant's ``save_state()``,
which must therefore be a state tree; no pickle is written or read. Time
series (:meth:`CouplingManager.record`) are appended in place
(:mod:`coupling.io.timeseries`).

Schemes (preCICE vocabulary [1]_)
---------------------------------
``"serial"``
    Explicit Gauss–Seidel staggering: participants run one after the other in the
    order given; a participant reads the *end-of-window* values of the participants
    before it and the *start-of-window* values of those after it. First order in
    the window length.
``"parallel"``
    Explicit Jacobi: every participant reads the start-of-window values of all
    others, then all run (here one after the other, but independently). First order.
``"implicit"``
    The window is repeated until the coupled values are consistent: every state
    is saved at the window start and reloaded before each repetition, and the
    exchanged values are under-relaxed (constant or Aitken [2]_) until their
    relative change falls below ``tol``. With ``implicit_order="serial"``
    (default, preCICE *serial-implicit*) only the couplings read by a participant
    before their source has run are iterated ("backward" couplings); with
    ``"parallel"`` all couplings are iterated (*parallel-implicit*).

Fixed point of the implicit scheme
----------------------------------
Let :math:`v` be the values of the iterated target fields (each the sum of its
sources) at the *end* of the window and :math:`H(v)` the values the sources
produce when the window is run with the targets holding :math:`v` constant over
the window. The implicit scheme solves
:math:`H(v) = v` by

.. math::

    r_k = H(v_k) - v_k, \qquad v_{k+1} = v_k + \omega_k r_k, \qquad
    \omega_k = -\omega_{k-1}\,
        \frac{r_{k-1}\cdot(r_k - r_{k-1})}{\lVert r_k - r_{k-1}\rVert^2}

(Aitken's :math:`\Delta^2` method, vector form of Irons & Tuck [2]_, [3]_), with
:math:`\omega_0` the initial relaxation capped by the last factor of the previous
window, :math:`\omega_0 \leftarrow \operatorname{sign}(\omega_{prev})
\min(|\omega_{prev}|, \omega_0)` (as in preCICE). Convergence:
:math:`\lVert r_k\rVert_2 / \lVert H(v_k)\rVert_2 <` ``tol`` (absolute when
:math:`H(v_k) = 0`), over the floating-point values of all iterated fields in their
SI units: where fields of very different magnitudes are iterated together (fluid
forces, radii, pore volumes), the largest sets the scale of the measure. Integer fields
(network versions, indices) are not relaxed: they take the produced value, and
converge when it repeats exactly. An iterated field whose length changes within a window
(a new pore network) raises :class:`CouplingConvergenceError`. The converged solution
is the *monolithic* solution of the coupled problem with each participant's own time discretisation and the coupled
values held at their end-of-window values (e.g. a backward-Euler-like coupling of
two exactly integrated ODEs; see ``tests/test_coupling.py``).

References
----------
.. [1] Bungartz, H.-J. et al. (2016). preCICE – A fully parallel library for
   multi-physics surface coupling. Computers & Fluids 141:250–258.
.. [2] Irons, B. M. & Tuck, R. C. (1969). A version of the Aitken accelerator for
   computer iteration. Int. J. Numer. Methods Eng. 1:275–277.
.. [3] Küttler, U. & Wall, W. A. (2008). Fixed-point fluid–structure interaction
   solvers with dynamic relaxation. Comput. Mech. 43:61–72.
"""
from __future__ import annotations

import logging
import math
import os
import time as _time
import warnings
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .io.checkpoint import CheckpointError, check_tree, read_checkpoint, write_checkpoint
from .io.timeseries import TimeSeries
from .progress import bar as _progress_bar

log = logging.getLogger("coupling")

SCHEMES = ("serial", "parallel", "implicit")
#: ``kind`` of a coupling checkpoint (:mod:`coupling.io.checkpoint`)
CHECKPOINT_KIND = "coupling.manager"
#: version of the ``manager`` group of a coupling checkpoint (1 was a pickle, not read)
CHECKPOINT_VERSION = 2
#: sub-steps shorter than this fraction of the window are merged into the previous one
_WINDOW_EPS = 1e-12


class CouplingConvergenceWarning(RuntimeWarning):
    """An implicit window reached ``max_iterations`` without converging."""


class CouplingConvergenceError(RuntimeError):
    """An implicit window did not converge and ``on_nonconvergence="raise"``."""


class CouplingWindowWarning(UserWarning):
    """The window makes a participant step shorter than the fixed time step it was given."""


def _real(name: str, value, unit: str = "") -> float:
    """``value`` as a finite float; TypeError for a non-number (str, complex, bool, None)."""
    if isinstance(value, np.ndarray) and value.shape == () and value.dtype.kind in "iuf":
        value = value.item()
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        what = " (complex: the imaginary part would be dropped)" if isinstance(
            value, (complex, np.complexfloating)) else f" ({type(value).__name__})"
        raise TypeError(f"{name} must be a real number{' of ' + unit if unit else ''}, got {value!r}{what}")
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x!r}")
    return x


def _integer(name: str, value, minimum: int) -> int:
    """``value`` as an int >= ``minimum``; TypeError for a non-integer (float, str, bool ...)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int >= {minimum}, got {value!r} ({type(value).__name__})")
    if value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class Coupling:
    """Copy ``source.source_field`` into ``target.target_field`` each window.

    Parameters
    ----------
    source, target : str
        Participant names.
    source_field, target_field : str
        Field names in the source's and the target's exchange.
    mapping : callable(ndarray) -> ndarray, optional
        Maps the source array ``(n_source, *shape)`` to the target array
        ``(n_target, *shape)``; default identity. It must not convert units.
    """

    source: str
    source_field: str
    target: str
    target_field: str
    mapping: Callable[[np.ndarray], np.ndarray] | None = None

    def label(self) -> str:
        """``"source.field -> target.field"``, the name of the coupling in logs and errors."""
        return f"{self.source}.{self.source_field} -> {self.target}.{self.target_field}"


def _as_coupling(c) -> Coupling:
    if isinstance(c, Coupling):
        out = c
    elif isinstance(c, Mapping):
        try:
            out = Coupling(**c)
        except TypeError:
            raise TypeError("a coupling dict needs the keys 'source', 'source_field', 'target', "
                            f"'target_field' (and optionally 'mapping'), got {sorted(c)}") from None
    elif isinstance(c, (tuple, list)) and len(c) in (4, 5):
        out = Coupling(*c)
    else:
        raise TypeError("a coupling must be a Coupling, a dict of its fields or a tuple "
                        f"(source, source_field, target, target_field[, mapping]); got {c!r}")
    for key in ("source", "source_field", "target", "target_field"):
        if not isinstance(getattr(out, key), str):
            raise TypeError(f"coupling {c!r}: {key} must be a str (a participant or field name), "
                            f"got {getattr(out, key)!r}")
    return out


@dataclass(frozen=True)
class _Target:
    """A target field and the couplings into it (several: summed in this order)."""

    participant: str
    field: str
    couplings: tuple

    def label(self) -> str:
        return f"{self.participant}.{self.field}"


class _Schedule:
    """Due every ``every`` windows or whenever the time crosses a multiple of ``interval`` [s]."""

    def __init__(self, every, interval):
        if (every is None) == (interval is None):
            raise ValueError("give exactly one of every (windows) and interval (seconds)")
        self.every = None if every is None else _integer("every (windows)", every, 1)
        if interval is not None:
            interval = _real("interval", interval, "seconds")
            if not interval > 0:
                raise ValueError(f"interval must be finite and > 0 s, got {interval!r}")
        self.interval = interval

    def due(self, window_index: int, t_before: float, t_after: float) -> bool:
        if self.every is not None:
            return window_index % self.every == 0
        k0 = math.floor(t_before / self.interval + 1e-9)
        k1 = math.floor(t_after / self.interval + 1e-9)
        return k1 > k0


class HDF5Recorder:
    """Appends chosen fields and scalars to an HDF5 time series (see :meth:`CouplingManager.record`).

    File layout (a :class:`coupling.io.timeseries.TimeSeries`): datasets ``time``
    (n,) [s] and ``window`` (n,), ``fields/<participant>/<field>`` ``(n, n_items,
    *shape)`` with attribute ``unit``, ``scalars/<name>`` (n,); all resizable along
    axis 0 and chunked; the root attribute ``n_rows`` counts the complete rows.

    Each row is appended in place and flushed (O(row), no copy of the file): a
    killed run leaves a readable file with every row recorded before the kill.
    Rows at or after the time of a new row (left by a run restarted from an
    earlier checkpoint) are dropped, so a restart after :meth:`CouplingManager.restore`
    continues the same file cleanly. The file stays open during
    :meth:`CouplingManager.run` and is closed at its end.
    """

    def __init__(self, path, fields, scalars, schedule):
        path = os.fspath(path)
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise ValueError(f"cannot record to {path!r}: folder {folder!r} does not exist")
        self.series = TimeSeries(path)
        self.path = self.series.path
        self.fields = list(fields)
        self.scalars = dict(scalars)
        self.schedule = schedule

    def write(self, manager: "CouplingManager") -> None:
        """Append one row (the window index, the recorded fields and scalars) to the file."""
        row, units = {"window": manager.window_index}, {}
        for pname, fname in self.fields:
            p = manager.participants[pname]
            key = f"fields/{pname}/{fname}"
            row[key] = np.asarray(p.exchange.read(fname), dtype=np.float64)
            units[key] = getattr(p.exchange.fields[fname], "unit", "")
        for name, func in self.scalars.items():
            row[f"scalars/{name}"] = float(func(manager))
        self.series.append(manager.time, row, units)

    def close(self) -> None:
        """Close the file (the next row reopens it)."""
        self.series.close()


class VTKWriter:
    """Calls ``p.write_vtk(folder/<name>)`` for each participant that offers it."""

    def __init__(self, folder, names, schedule):
        self.folder = os.fspath(folder)
        self.names = list(names)
        self.schedule = schedule

    def write(self, manager: "CouplingManager") -> None:
        """Write each named participant's VTK output into its own sub-folder."""
        for name in self.names:
            sub = os.path.join(self.folder, name)
            os.makedirs(sub, exist_ok=True)
            manager.participants[name].write_vtk(sub)


class CheckpointWriter:
    """Calls :meth:`CouplingManager.checkpoint` with a path formatted from ``pattern``
    (``{window}`` and ``{time}`` are replaced; a fixed name is overwritten atomically)."""

    def __init__(self, pattern, schedule):
        self.pattern = os.fspath(pattern)
        self.schedule = schedule

    def write(self, manager: "CouplingManager") -> None:
        """Write a checkpoint of the manager under the pattern's file name for this window."""
        manager.checkpoint(self.pattern.format(window=manager.window_index, time=manager.time))


class CouplingManager:
    r"""Run coupled participants through time windows.

    Parameters
    ----------
    participants : sequence of Participant
        Solvers with unique ``name``; their order is the staggering order.
    couplings : sequence of Coupling, dict or tuple
        ``(source, source_field, target, target_field[, mapping])``. Several
        couplings into one target field are summed (extensive fields only).
    window : float
        Time-window length :math:`W` [s], > 0.
    scheme : {"serial", "parallel", "implicit"}
        See the module docstring.
    tol : float
        Relative convergence tolerance of the implicit scheme, > 0.
    max_iterations : int
        Maximum repetitions of an implicit window, >= 1.
    relaxation : tuple or None
        ``("aitken", omega0)`` (default ``("aitken", 0.5)``), ``("constant", omega)``
        or ``None`` (plain fixed point, :math:`\omega = 1`); ``0 < omega <= 1``.
    implicit_order : {"serial", "parallel"}
        Gauss–Seidel or Jacobi sweep inside an implicit window.
    substeps : mapping name -> int, optional
        Fixed number of equal sub-steps :math:`W/n` per window for some
        participants (each must satisfy ``W/n <= max_dt()``); the others
        sub-cycle with ``dt = min(p.max_dt(), W - tau)``.
    on_nonconvergence : {"warn", "raise"}
        ``"warn"``: a :class:`CouplingConvergenceWarning`, then the window is
        accepted with its last iterate. ``"raise"``: :class:`CouplingConvergenceError`
        (the participants are left at the end of the last iteration).
    start_time : float
        Time [s] of window 0.

    Attributes
    ----------
    time : float
        Current time [s], ``start_time + window_index * window``.
    window_index : int
        Number of completed windows.
    convergence : list of dict
        One entry per implicit window: ``window``, ``time`` (end) [s],
        ``iterations``, ``residual`` (last relative change), ``converged``.
    timing : dict
        See :attr:`timing`.

    Notes
    -----
    A participant may carry a fixed time step as an attribute ``dt`` [s] (``None``:
    none), like :attr:`dem_core.Scene.dt`. It still steps with ``min(max_dt(), W - tau)``
    (or ``W/n`` with ``substeps``); :meth:`run` warns with a
    :class:`CouplingWindowWarning` when that is shorter than its ``dt``.

    Raises
    ------
    TypeError
        A participant lacks a protocol member (named), a coupling is malformed,
        a number (``window``, ``tol``, ``start_time``, the relaxation factor) is
        not a real number (a str, complex, bool or None), a count
        (``max_iterations``, ``substeps``) not an int.
    ValueError
        Duplicate or unknown participant names, unknown field names (the valid
        ones are listed), a field without the needed access (the fields with it
        are listed), a unit, location, shape or extensive/intensive mismatch
        (location and shape only without a mapping), several couplings into an
        intensive field or from sources of different units or shapes (the field
        and the sources are named), the same coupling twice, a window <= 0 or not
        finite, an unknown scheme, bad ``tol``/``max_iterations``/``relaxation``/``substeps``.
    """

    def __init__(self, participants: Sequence[Any], couplings: Sequence[Any], window: float,
                 scheme: str = "serial", tol: float = 1e-8, max_iterations: int = 50,
                 relaxation=("aitken", 0.5), implicit_order: str = "serial",
                 substeps: Mapping[str, int] | None = None, on_nonconvergence: str = "warn",
                 start_time: float = 0.0):
        self.participants: dict[str, Any] = {}
        for p in participants:
            for attr in ("name", "exchange", "max_dt", "step", "save_state", "load_state"):
                if not hasattr(p, attr):
                    raise TypeError(f"participant {getattr(p, 'name', p)!r} has no {attr!r} "
                                    "(see coupling.field.Participant)")
            for attr in ("fields", "read", "write"):
                if not hasattr(p.exchange, attr):
                    raise TypeError(f"participant {p.name!r}: exchange has no {attr!r}")
            if not isinstance(p.name, str) or not p.name:
                raise ValueError(f"participant name must be a non-empty str, got {p.name!r}")
            if p.name in self.participants:
                raise ValueError(f"duplicate participant name {p.name!r}")
            self.participants[p.name] = p
        if not self.participants:
            raise ValueError("at least one participant is needed")
        self.order = list(self.participants)
        window = _real("window", window, "seconds")
        if not window > 0:
            raise ValueError(f"window must be finite and > 0 s, got {window!r}")
        self.window = window
        if not isinstance(scheme, str) or scheme not in SCHEMES:
            raise ValueError(f"unknown scheme {scheme!r}; use one of {SCHEMES}")
        self.scheme = scheme
        if not isinstance(implicit_order, str) or implicit_order not in ("serial", "parallel"):
            raise ValueError(f"implicit_order must be 'serial' or 'parallel', got {implicit_order!r}")
        self.implicit_order = implicit_order
        tol = _real("tol", tol)
        if not tol > 0:
            raise ValueError(f"tol must be finite and > 0, got {tol!r}")
        self.tol = tol
        self.max_iterations = _integer("max_iterations", max_iterations, 1)
        self.relaxation = self._check_relaxation(relaxation)
        if not isinstance(on_nonconvergence, str) or on_nonconvergence not in ("warn", "raise"):
            raise ValueError(f"on_nonconvergence must be 'warn' or 'raise', got {on_nonconvergence!r}")
        self.on_nonconvergence = on_nonconvergence
        self.substeps: dict[str, int] = {}
        if substeps is not None and not isinstance(substeps, Mapping):
            raise TypeError(f"substeps must be a mapping participant name -> int, got {substeps!r}")
        for name, n in dict(substeps or {}).items():
            if name not in self.participants:
                raise ValueError(f"substeps: unknown participant {name!r}; known: {self.order}")
            self.substeps[name] = _integer(f"substeps[{name!r}]", n, 1)
        self.start_time = _real("start_time", start_time, "seconds")
        self.couplings = [_as_coupling(c) for c in couplings]
        #: raw source reads: ``(participant, field) -> (version, array)`` (see :meth:`_pull`)
        self._reads: dict[tuple[str, str], tuple[int, np.ndarray]] = {}
        self._targets = self._check_couplings()
        rank = {name: k for k, name in enumerate(self.order)}
        parallel = scheme == "parallel" or (scheme == "implicit" and implicit_order == "parallel")
        self._parallel = parallel
        #: couplings whose values are taken at the window start (their source runs at or after
        #: their target); a target written by one of them is iterated when implicit
        self._backward = {id(c) for c in self.couplings if parallel or rank[c.source] >= rank[c.target]}
        self._iterated = [k for k, t in enumerate(self._targets)
                          if any(id(c) in self._backward for c in t.couplings)]
        self.window_index = 0
        self.omega = self.relaxation[1]
        self.convergence: list[dict] = []
        self.writers: list = []
        self._wall = dict.fromkeys(self.order, 0.0)
        self._steps = dict.fromkeys(self.order, 0)
        self._wall_total = 0.0

    # ------------------------------------------------------------ validation
    @staticmethod
    def _check_relaxation(relaxation):
        if relaxation is None:
            return ("constant", 1.0)
        if not isinstance(relaxation, (tuple, list)) or len(relaxation) != 2 \
                or relaxation[0] not in ("aitken", "constant"):
            raise ValueError(f"relaxation must be ('aitken', omega0), ('constant', omega) or None, got {relaxation!r}")
        omega = _real("relaxation factor", relaxation[1])
        if not 0 < omega <= 1:
            raise ValueError(f"relaxation factor must lie in (0, 1], got {omega!r}")
        return (relaxation[0], omega)

    def _field(self, pname: str, fname: str, mode: str):
        if not isinstance(pname, str) or pname not in self.participants:
            raise ValueError(f"unknown participant {pname!r}; known: {self.order}")
        fields = self.participants[pname].exchange.fields
        if not isinstance(fname, str) or fname not in fields:
            raise ValueError(f"participant {pname!r} has no field {fname!r}; available: {sorted(fields)}")
        f = fields[fname]
        if mode not in f.access:
            kind = "readable" if mode == "r" else "writable"
            valid = sorted(k for k, g in fields.items() if mode in g.access)
            raise ValueError(f"field {pname}.{fname} is not {kind} (access {f.access!r}); "
                             f"{kind} fields of {pname!r}: {valid}")
        return f

    def _check_couplings(self) -> list["_Target"]:
        """Validate the couplings; group them by target field, in the order given."""
        groups: dict[tuple[str, str], list[Coupling]] = {}
        for c in self.couplings:
            if c.mapping is not None and not callable(c.mapping):
                raise TypeError(f"coupling {c.label()}: mapping must be callable, got {c.mapping!r}")
            self._field(c.source, c.source_field, "r")
            self._field(c.target, c.target_field, "w")
            if c.source == c.target:
                raise ValueError(f"coupling {c.label()} couples a participant with itself")
            group = groups.setdefault((c.target, c.target_field), [])
            if any((d.source, d.source_field) == (c.source, c.source_field) for d in group):
                raise ValueError(f"coupling {c.label()} is given twice: the field would be added "
                                 "to itself")
            group.append(c)
        for (target, tfield), group in groups.items():
            if len(group) > 1:
                self._check_sources(target, tfield, group)
        for c in self.couplings:
            self._check_coupling(c)
        return [_Target(target, tfield, tuple(group)) for (target, tfield), group in groups.items()]

    def _check_sources(self, target: str, tfield: str, group: list[Coupling]) -> None:
        """Several sources into ``target.tfield``: allowed for an extensive field whose
        sources agree in unit and (mapped) shape; they are summed."""
        ft = self.participants[target].exchange.fields[tfield]
        sources = ", ".join(f"{c.source}.{c.source_field}" for c in group)
        what = f"field {target}.{tfield} is the target of {len(group)} couplings (from {sources})"
        if not ft.extensive:
            raise ValueError(f"{what}: only an extensive field (forces, heat rates) sums several "
                             "sources, this one is intensive")
        units = [self.participants[c.source].exchange.fields[c.source_field].unit for c in group]
        if len(set(units)) > 1:
            shown = ", ".join(f"{c.source}.{c.source_field} [{u}]" for c, u in zip(group, units))
            raise ValueError(f"{what}: the sources have different units ({shown}); units are not "
                             "converted")
        shapes = [self._pull(c).shape for c in group]
        if len(set(shapes)) > 1:
            shown = ", ".join(f"{c.source}.{c.source_field} {s}" for c, s in zip(group, shapes))
            raise ValueError(f"{what}: the (mapped) sources have different shapes ({shown})")

    def _check_coupling(self, c: Coupling) -> None:
        fs = self._field(c.source, c.source_field, "r")
        ft = self._field(c.target, c.target_field, "w")
        if fs.unit != ft.unit:
            raise ValueError(f"coupling {c.label()}: unit {fs.unit!r} of the source differs from "
                             f"{ft.unit!r} of the target (units are not converted)")
        if bool(fs.extensive) != bool(ft.extensive):
            kinds = {True: "extensive", False: "intensive"}
            raise ValueError(f"coupling {c.label()}: the source is {kinds[bool(fs.extensive)]}, the target "
                             f"{kinds[bool(ft.extensive)]}")
        if c.mapping is None and fs.location != ft.location:
            raise ValueError(f"coupling {c.label()}: the source lives on {fs.location!r}, the target "
                             f"on {ft.location!r}; give a mapping between them")
        if c.mapping is None and tuple(fs.shape) != tuple(ft.shape):
            raise ValueError(f"coupling {c.label()}: item shape {tuple(fs.shape)} of the source differs "
                             f"from {tuple(ft.shape)} of the target")
        values = self._pull(c)
        if "r" in ft.access:
            expected = tuple(np.shape(self.participants[c.target].exchange.read(c.target_field)))
            ok = values.shape == expected
        else:  # the item count of a write-only target is unknown here; write() checks it
            expected = ("n", *ft.shape)
            ok = values.ndim == len(expected) and values.shape[1:] == tuple(ft.shape)
        if not ok:
            raise ValueError(f"coupling {c.label()}: the (mapped) source has shape {values.shape}, "
                             f"the target expects {expected}")

    def _check_window(self, n_windows: int) -> None:
        """Before a run of ``n_windows``: refuse a window the clock cannot resolve, and warn
        (:class:`CouplingWindowWarning`) when the window, or its fixed sub-steps, is shorter
        than the fixed time step ``dt`` [s] a participant was given (an optional attribute,
        e.g. ``Scene.dt``; ``None`` or absent: the participant only has the limit ``max_dt()``
        and a shorter step is what the protocol allows)."""
        W = self.window
        last = self.window_index + max(n_windows, 1)
        if last > 2 ** 53:
            raise ValueError(f"{n_windows:.3g} windows of {W!r} s: a window count above 2**53, "
                             "where the time would no longer be exact; use a longer window")
        t = max(abs(self.time), abs(self.start_time + last * W))
        resolved = (t + W) - t
        if abs(resolved - W) > 1e-6 * W:
            raise ValueError(f"window {W!r} s is too short for the time {t:.6g} s: in double "
                             f"precision (t + window) - t = {resolved!r} s; use a longer window "
                             "or a start_time nearer 0")
        for name in self.order:
            fixed = getattr(self.participants[name], "dt", None)
            if isinstance(fixed, (bool, np.bool_)) or not isinstance(fixed, (int, float, np.integer, np.floating)) \
                    or not (math.isfinite(fixed) and fixed > 0):
                continue
            fixed = float(fixed)
            n = self.substeps.get(name)
            dt = W / n if n else W
            if dt >= fixed * (1.0 - 1e-9):
                continue
            given = f"the window/substeps {W!r}/{n} = {dt:.4g} s" if n else f"the window {W!r} s"
            advice = f"use at most {max(1, math.floor(W / fixed * (1 + 1e-9)))} substeps" if n and W >= fixed \
                else f"use a window >= {fixed!r} s"
            warnings.warn(f"participant {name!r} was given the fixed time step dt = {fixed!r} s, but "
                          f"{given} is shorter: it steps with dt = {dt:.4g} s ({fixed / dt:.3g} times "
                          f"as many steps as at its own dt); {advice}, or set its dt to None",
                          CouplingWindowWarning, stacklevel=3)

    def _pull(self, c: Coupling) -> np.ndarray:
        """The mapped source values of ``c`` (float64, a fresh array).

        The source is read again only when its ``exchange.version(field)`` differs
        from the version of the last read (or is None: unknown); otherwise the
        copy of that read is reused, by every coupling from that field. The mapping is applied on every call (it may
        depend on more than the source values). :meth:`_forget_reads` empties
        the store whenever states are loaded.
        """
        exchange = self.participants[c.source].exchange
        version_of = getattr(exchange, "version", None)
        version = version_of(c.source_field) if callable(version_of) else None
        key = (c.source, c.source_field)
        known = self._reads.get(key)
        if version is not None and known is not None and known[0] == version:
            raw = known[1]
        else:
            raw = exchange.read(c.source_field)
            if version is not None:
                self._reads[key] = (version, raw)
            else:
                self._reads.pop(key, None)
        if c.mapping is not None:
            raw = c.mapping(raw.copy() if version is not None else raw)
        return np.array(raw, dtype=np.float64, copy=True)

    def _forget_reads(self) -> None:
        """Drop the stored source reads (after ``load_state``: a version may repeat)."""
        self._reads.clear()

    def _value(self, target: "_Target", start: Mapping[int, np.ndarray]) -> np.ndarray:
        """Sum of the mapped sources of ``target`` in the coupling order; a coupling in
        ``start`` contributes its start-of-window values."""
        total = None
        for c in target.couplings:
            v = start[id(c)] if id(c) in start else self._pull(c)
            total = v.copy() if total is None else total + v
        return total

    # ------------------------------------------------------------ writers
    def record(self, path, fields: Sequence = (), scalars: Mapping[str, Callable] | None = None,
               every: int | None = None, interval: float | None = None) -> HDF5Recorder:
        """Record fields and scalars into an HDF5 time series (see :class:`HDF5Recorder`).

        Parameters
        ----------
        path : str or os.PathLike
            HDF5 file; its folder must exist.
        fields : sequence of (participant, field) or "participant.field"
            Readable fields to store.
        scalars : mapping name -> callable(manager) -> float, optional
        every, interval : int or float
            Exactly one: every ``every`` windows, or each time the time crosses a
            multiple of ``interval`` [s] (checked at window ends).
        """
        pairs = []
        for item in [fields] if isinstance(fields, str) else fields:
            if isinstance(item, str):
                if "." not in item:
                    raise ValueError(f"field {item!r} must be written 'participant.field'")
                item = tuple(item.split(".", 1))
            if not isinstance(item, (tuple, list)) or len(item) != 2:
                raise ValueError(f"a recorded field must be 'participant.field' or a pair "
                                 f"(participant, field), got {item!r}")
            pname, fname = item
            self._field(pname, fname, "r")
            pairs.append((pname, fname))
        scalars = dict(scalars or {})
        for name, func in scalars.items():
            if not callable(func):
                raise TypeError(f"scalar {name!r} must be a callable(manager) -> float")
        w = HDF5Recorder(path, pairs, scalars, _Schedule(every, interval))
        self.writers.append(w)
        return w

    def write_vtk(self, folder, participants: Sequence[str] | None = None,
                  every: int | None = None, interval: float | None = None) -> VTKWriter:
        """Call ``write_vtk(folder/<name>)`` of the participants that offer it (default all of them)."""
        names = [n for n in self.order if hasattr(self.participants[n], "write_vtk")] \
            if participants is None else [participants] if isinstance(participants, str) \
            else list(participants)
        for n in names:
            if n not in self.participants:
                raise ValueError(f"unknown participant {n!r}; known: {self.order}")
            if not callable(getattr(self.participants[n], "write_vtk", None)):
                raise ValueError(f"participant {n!r} has no write_vtk(folder)")
        w = VTKWriter(folder, names, _Schedule(every, interval))
        self.writers.append(w)
        return w

    def checkpoint_every(self, pattern, every: int | None = None,
                         interval: float | None = None) -> CheckpointWriter:
        """Schedule :meth:`checkpoint` to ``pattern`` (may contain ``{window}``, ``{time}``)."""
        w = CheckpointWriter(pattern, _Schedule(every, interval))
        self.writers.append(w)
        return w

    # ------------------------------------------------------------ checkpoint
    def checkpoint(self, path) -> None:
        """Save the whole coupled state to one HDF5 file, for :meth:`restore` (atomic write).

        The file is a :mod:`coupling.io.checkpoint` state tree of kind
        ``"coupling.manager"``, readable by h5py alone (no pickle)::

            manager/       version, window [s], scheme, order (participant names),
                           window_index, start_time [s], omega (Aitken factor),
                           convergence (list of the per-window entries)
            participants/<name>/   that participant's save_state()

        It is written to a temporary file, fsynced and renamed over ``path``:
        a crash leaves the previous checkpoint intact.

        Raises
        ------
        TypeError
            A participant whose ``save_state()`` is not a state tree (the
            message names the participant and the offending item).
        ValueError
            A participant name that cannot be a tree key (empty, with ``/``,
            starting with ``__``).
        """
        path = os.fspath(path)
        states = {}
        for name in self.order:
            state = self.participants[name].save_state()
            try:
                check_tree(state, f"participants/{name}/")
            except (TypeError, ValueError) as error:
                raise TypeError(f"participant {name!r}: save_state() must return a state tree "
                                f"(coupling.io.checkpoint) for a coupled checkpoint: {error}") from None
            states[name] = state
        manager = {"version": CHECKPOINT_VERSION, "window": self.window, "scheme": self.scheme,
                   "order": list(self.order), "window_index": self.window_index,
                   "start_time": self.start_time, "omega": self.omega,
                   "convergence": [dict(e) for e in self.convergence]}
        write_checkpoint(path, {"manager": manager, "participants": states}, kind=CHECKPOINT_KIND)

    def restore(self, path) -> None:
        """Load a :meth:`checkpoint` into these participants; the run continues bit for bit.

        Calls ``load_state`` of every participant with its state tree, sets the
        window index, time, Aitken factor and convergence history, and drops
        the stored source reads. Recorders continue their files: rows after the
        restored time are dropped when the next row is written.

        Raises
        ------
        FileNotFoundError
            If ``path`` does not exist.
        ValueError
            A pickle file (the format of older coupling checkpoints, refused
            unread: loading a pickle can execute code), a file that is not a
            coupling checkpoint (:class:`coupling.io.CheckpointError`), a newer
            checkpoint version, other participants or another window length
            than this manager's.
        """
        path = os.fspath(path)
        if os.path.isfile(path):
            with open(path, "rb") as f:
                head = f.read(2)
            if head[:1] == b"\x80":
                raise CheckpointError(
                    f"{path!r} is a pickle (the coupling checkpoint format before HDF5 state "
                    "trees); pickles are not loaded, as loading one can execute code: write a "
                    "new checkpoint with CouplingManager.checkpoint")
        tree = read_checkpoint(path, kind=CHECKPOINT_KIND)
        manager, states = tree.get("manager"), tree.get("participants")
        if not isinstance(manager, dict) or not isinstance(states, dict):
            raise CheckpointError(f"{path!r} is not a multigrain coupling checkpoint "
                                  "(no 'manager' and 'participants' groups)")
        version = manager.get("version")
        if not isinstance(version, int) or version > CHECKPOINT_VERSION:
            raise CheckpointError(f"{path!r} has coupling checkpoint version {version!r}, this "
                                  f"multigrain reads up to {CHECKPOINT_VERSION}")
        if sorted(states) != sorted(self.order):
            raise ValueError(f"{path!r} holds participants {sorted(states)}, "
                             f"this manager has {sorted(self.order)}")
        if manager["window"] != self.window:
            raise ValueError(f"{path!r} was written with window {manager['window']!r} s, this manager "
                             f"uses {self.window!r} s")
        for name in self.order:
            self.participants[name].load_state(states[name])
        self.window_index = int(manager["window_index"])
        self.start_time = float(manager["start_time"])
        self.omega = float(manager["omega"])
        self.convergence = [dict(e) for e in manager["convergence"]]
        self._forget_reads()

    # ------------------------------------------------------------ running
    @property
    def time(self) -> float:
        """Current time [s]."""
        return self.start_time + self.window_index * self.window

    @property
    def timing(self) -> dict[str, dict[str, float]]:
        """Wall time per participant since construction.

        ``{name: {"wall_time": s, "steps": n, "wall_time_per_step": s, "share": f}}``,
        plus ``"manager"`` (exchange, relaxation, save/load, writers; ``steps`` =
        windows). Shares are fractions of the total wall time in :meth:`run` and sum to 1.
        """
        total = self._wall_total
        out = {}
        for name in self.order:
            w, n = self._wall[name], self._steps[name]
            out[name] = {"wall_time": w, "steps": n, "wall_time_per_step": w / n if n else 0.0,
                         "share": w / total if total > 0 else 0.0}
        other = max(total - sum(self._wall.values()), 0.0)
        out["manager"] = {"wall_time": other, "steps": self.window_index,
                          "wall_time_per_step": other / self.window_index if self.window_index else 0.0,
                          "share": other / total if total > 0 else 0.0}
        return out

    def timing_table(self) -> str:
        """:attr:`timing` as a text table."""
        lines = [f"{'participant':<16}{'steps':>10}{'wall [s]':>12}{'per step [s]':>14}{'share':>8}"]
        for name, t in self.timing.items():
            lines.append(f"{name:<16}{t['steps']:>10d}{t['wall_time']:>12.4g}"
                         f"{t['wall_time_per_step']:>14.4g}{100 * t['share']:>7.1f}%")
        return "\n".join(lines)

    def _subcycle(self, name: str) -> None:
        p = self.participants[name]
        W = self.window
        n_fixed = self.substeps.get(name)
        clock = _time.perf_counter
        if n_fixed is not None:
            dt = W / n_fixed
            limit = float(p.max_dt())
            if dt > limit * (1 + _WINDOW_EPS):
                raise ValueError(f"participant {name!r}: {n_fixed} sub-steps give dt = {dt:.4g} s, "
                                 f"above its max_dt() = {limit:.4g} s")
            advance = getattr(p, "advance", None)
            t0 = clock()
            if callable(advance):
                advance(n_fixed, dt)
            else:
                for _ in range(n_fixed):
                    p.step(dt)
            self._wall[name] += clock() - t0
            self._steps[name] += n_fixed
            return
        tau = 0.0
        while W - tau > _WINDOW_EPS * W:
            limit = p.max_dt()
            if isinstance(limit, bool) or not isinstance(limit, (int, float, np.floating, np.integer)) \
                    or not limit > 0:  # math.inf: no limit, one step per window
                raise ValueError(f"participant {name!r}: max_dt() must be > 0 s, got {limit!r}")
            remaining = W - tau
            dt = remaining if remaining - limit <= _WINDOW_EPS * W else float(limit)
            t0 = clock()
            p.step(dt)
            self._wall[name] += clock() - t0
            self._steps[name] += 1
            tau += dt

    def _sweep(self, fixed: Mapping[int, np.ndarray], start: Mapping[int, np.ndarray]) -> None:
        """Run every participant once over the window. ``fixed`` holds the values of the
        iterated targets (by index in ``self._targets``), ``start`` the start-of-window
        values of the backward couplings (by ``id``); other sources are read when their
        target is about to run."""
        targets = self._targets

        def write(k):
            t = targets[k]
            values = fixed[k] if k in fixed else self._value(t, start)
            self.participants[t.participant].exchange.write(t.field, values)

        if self._parallel:
            for k in range(len(targets)):
                write(k)
            for name in self.order:
                self._subcycle(name)
            return
        for name in self.order:
            for k, t in enumerate(targets):
                if t.participant == name:
                    write(k)
            self._subcycle(name)

    def _window(self) -> None:
        implicit = self.scheme == "implicit"
        names = self.order
        states = {n: self.participants[n].save_state() for n in names} if implicit else None
        start = {id(c): self._pull(c) for c in self.couplings if id(c) in self._backward}
        if not implicit or not self._iterated:
            self._sweep({}, start)
            if implicit:
                self.convergence.append({"window": self.window_index + 1, "time": self.time + self.window,
                                         "iterations": 1, "residual": 0.0, "converged": True})
            return
        kind, omega0 = self.relaxation
        omega = math.copysign(min(abs(self.omega), omega0), self.omega) if kind == "aitken" else omega0
        keys = self._iterated
        fixed = {k: self._value(self._targets[k], start) for k in keys}
        # integer targets (versions, indices) are taken as produced, never relaxed
        exact = {k for k in keys if fixed[k].dtype.kind in "iu"}
        relaxed = [k for k in keys if k not in exact]
        shapes = {k: fixed[k].shape for k in keys}
        r_prev = None
        residual = math.inf
        converged = False
        for it in range(1, self.max_iterations + 1):
            if it > 1:
                for n in names:
                    self.participants[n].load_state(states[n])
                self._forget_reads()
            self._sweep(fixed, start)
            h = {k: self._value(self._targets[k], {}) for k in keys}
            for k in keys:
                if h[k].shape != shapes[k]:
                    raise CouplingConvergenceError(
                        f"implicit window {self.window_index + 1}: iterated field "
                        f"{self._targets[k].label()} changed shape within the window "
                        f"({shapes[k]} -> {h[k].shape}); a changing topology cannot be iterated: "
                        "let it change in an explicit window first")
            r = {k: h[k] - fixed[k] for k in keys}
            r_all = np.concatenate([r[k].ravel() for k in relaxed] or [np.zeros(0)])
            h_all = np.concatenate([h[k].ravel() for k in relaxed] or [np.zeros(0)])
            norm_h = float(np.linalg.norm(h_all))
            residual = float(np.linalg.norm(r_all)) / (norm_h if norm_h > 0 else 1.0)
            if residual < self.tol and all(np.array_equal(h[k], fixed[k]) for k in exact):
                converged = True
                break
            if it == self.max_iterations:
                break
            if relaxed:
                if kind == "aitken" and r_prev is not None:
                    dr = r_all - r_prev
                    denom = float(dr @ dr)
                    if denom > 0:
                        omega = -omega * float(r_prev @ dr) / denom
                    if not math.isfinite(omega) or omega == 0.0:
                        omega = omega0
                r_prev = r_all
            fixed = {k: (h[k] if k in exact else fixed[k] + omega * r[k]) for k in keys}
        self.omega = omega
        entry = {"window": self.window_index + 1, "time": self.time + self.window, "iterations": it,
                 "residual": residual, "converged": converged}
        self.convergence.append(entry)
        if not converged:
            msg = (f"implicit window {entry['window']} (t = {entry['time']:.6g} s) did not converge in "
                   f"{it} iterations: relative change {residual:.3g} >= tol {self.tol:.3g}")
            if self.on_nonconvergence == "raise":
                raise CouplingConvergenceError(msg)
            warnings.warn(msg, CouplingConvergenceWarning, stacklevel=3)

    def run(self, n_windows: int | None = None, *, t_end: float | None = None, progress: bool = True,
            callback: Callable[["CouplingManager"], Any] | None = None) -> None:
        r"""Advance ``n_windows`` windows, or until the first window end >= ``t_end`` [s].

        The loop (``W`` = :attr:`window`; *backward* couplings: all of them for the
        ``"parallel"`` scheme and ``implicit_order="parallel"``, else those whose
        source comes at or after their target in the participant order; an
        *iterated* target field: one written by a backward coupling;
        ``sum_f(...)`` adds the mapped sources of all couplings into target field
        ``f``, in the coupling order)::

            for each window [t, t + W):
                if implicit: s[p] = p.save_state() for every p
                b = mapped(source.read(g)) for every backward coupling   # start values
                v = sum_f(b) for every iterated target f (implicit only)
                repeat (iteration k = 1, 2, ...):
                    if k > 1: p.load_state(s[p]) for every p
                    for p in order:                                   # serial: Gauss-Seidel
                        for each target field f of p:
                            p.exchange.write(f, v_f if implicit and iterated
                                             else sum_f(b if backward else mapped(q.exchange.read(g))))
                        tau = 0
                        while tau < W:                                # sub-cycling
                            dt = W / n_p if n_p fixed else min(p.max_dt(), W - tau)
                            p.step(dt); tau += dt
                    (parallel: all writes first, then every p sub-cycles)
                    if explicit: break
                    h = sum_f(mapped(q.exchange.read(g))) for every iterated target f
                    r = h - v
                    if |r| / |h| < tol: break                         # converged
                    if k == max_iterations: warn or raise             # on_nonconvergence
                    omega = Aitken(omega, r, r_prev); v = v + omega r
                t += W; window_index += 1
                for each writer due this window: write (HDF5, VTK, checkpoint)
                callback(manager)

        A target field with several couplings thus receives the sum of their
        mapped sources, and an iterated target is iterated on that sum. A source
        is read again only when its ``exchange.version(field)`` changed since the
        last read (or is None); the stored reads are dropped whenever states are
        loaded.

        Parameters
        ----------
        n_windows : int, optional
            Number of windows; give exactly one of ``n_windows`` and ``t_end``.
        t_end : float, optional
            End time [s]; the run stops at the first window end ``>= t_end``
            (windows are never shortened, so restarts stay bit for bit).
        progress : bool
            Show a progress bar over windows (tqdm, on stderr) where
            :mod:`coupling.progress` allows it (stderr a terminal,
            ``MULTIGRAIN_PROGRESS`` not 0).
        callback : callable(manager), optional
            Called after each window, once its writers have run.

        Warns
        -----
        CouplingWindowWarning
            The window (or its fixed sub-steps) is shorter than the fixed time
            step ``dt`` a participant was given (see the class notes).

        Raises
        ------
        TypeError
            ``t_end`` not a real number, ``n_windows`` not an int.
        ValueError
            Both or neither of ``t_end``/``n_windows``, ``n_windows < 0``, a
            non-finite ``t_end``, a window too short for the time to resolve it
            (``(t + W) - t`` off by more than 1e-6 W), a participant whose ``max_dt()`` is not > 0
            (``math.inf`` means no limit) or whose fixed sub-steps exceed it,
            invalid values written into an exchange (raised by the exchange).
        CouplingConvergenceError
            An implicit window did not converge and ``on_nonconvergence="raise"``.

        Notes
        -----
        At the end of the run :meth:`timing_table` is logged at ``INFO`` level on
        the ``"coupling"`` logger (standard :mod:`logging`; nothing is printed).
        """
        if (t_end is None) == (n_windows is None):
            raise ValueError(f"give exactly one of t_end and n_windows, got t_end={t_end!r}, "
                             f"n_windows={n_windows!r}")
        if callback is not None and not callable(callback):
            raise TypeError(f"callback must be callable(manager), got {callback!r}")
        if n_windows is not None:
            n = _integer("n_windows", n_windows, 0)
        else:
            t_end = _real("t_end", t_end, "seconds")
            n = max(0, math.ceil((t_end - self.time) / self.window - 1e-9))
        self._check_window(n)
        bar = _progress_bar(n, unit="window", progress=progress) if n > 1 else None
        t_start = _time.perf_counter()
        try:
            for _ in range(n):
                t_before = self.time
                self._window()
                self.window_index += 1
                for w in self.writers:
                    if w.schedule.due(self.window_index, t_before, self.time):
                        w.write(self)
                if callback is not None:
                    callback(self)
                if bar is not None:
                    bar.update(1)
        finally:
            self._wall_total += _time.perf_counter() - t_start
            if bar is not None:
                bar.close()
            for w in self.writers:
                close = getattr(w, "close", None)
                if callable(close):
                    close()
        log.info("coupling run of %d windows done, t = %.6g s:\n%s", n, self.time, self.timing_table())
