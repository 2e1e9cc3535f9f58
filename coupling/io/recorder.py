"""Recorder of named scalar series (``yade.plot.addData`` style), appended to an HDF5 file.

Contract
--------
A :class:`Recorder` collects *rows* of named scalars: ``rec.add(time=t,
energy=e)`` appends one row, like ``yade.plot.addData``. Columns are
identified by name and may appear at any row: a column that appears later is
NaN in the rows before it, and a column missing from a row is NaN in that row
(yade.plot fills the same way). NaN therefore means *missing*; every value is
stored as a float64 (integers are exact up to 2**53).

File layout: the root attributes ``format = "multigrain-recorder"``,
``format_version`` (:data:`FORMAT_VERSION`), ``n_rows`` (the complete rows)
and ``columns`` (a JSON list of the column names, in order of appearance), and
one 1-d float64 dataset per column in the group ``columns/``, resizable and
chunked (attribute ``unit`` when one was given). Any HDF5 reader reads it;
:func:`read_record` returns ``{name: (n_rows,) array}``.
A new :class:`Recorder` starts a new series (``mode="w"``: an existing recorder
file at its path is replaced) or continues one (``mode="a"``); a file that is not
a recorder file is never overwritten.

Appending never rewrites the file: rows are kept in memory until
``flush_every`` of them are pending, then every dataset is extended in place by
that many rows and written, a new column is created as a dataset of NaN up to
its first row, ``columns`` and then ``n_rows`` are updated and the file is
flushed (``H5Fflush``; with ``fsync=True`` also ``os.fsync``). A flush costs
O(rows flushed), not O(file). :meth:`Recorder.close` (or leaving the ``with``
block) flushes the pending rows.

Safety against a kill: as for :class:`coupling.io.timeseries.TimeSeries`,
after a flush the file on disk is a complete HDF5 file holding every row
flushed so far. A process killed later (``SIGKILL``, out of memory) loses only
the rows not flushed yet (at most ``flush_every - 1``) and leaves at most one
torn flush beyond ``n_rows``; :func:`read_record` reads the first ``n_rows``
rows of the columns listed in ``columns``, and reopening the file with
``mode="a"`` truncates the torn rows first. A power cut needs ``fsync=True``.
The file is opened without HDF5 file locking and in the default (HDF5 1.8
compatible) format, so it can be read while it is being written; a reader that
catches a flush half-way retries (:func:`read_record`). HDF5's single-writer
multiple-reader mode is not used because it forbids new datasets, hence new
columns, once enabled.

Plots (matplotlib, imported on use): :meth:`Recorder.plot` and
:func:`plot_record` draw columns against one of them, to a picture file
(PNG, written atomically) when ``out`` is given or when matplotlib has no
interactive backend (no display: :func:`display_available`), else in a
window. ``rec.plot(..., live=True)`` keeps the plot up to date while rows are
added: the window, or the picture file without a display, is redrawn after a
flush at most every ``interval`` seconds and once more when the recorder
closes.

This module imports h5py and matplotlib on use only.
"""
from __future__ import annotations

import csv
import json
import logging
import math
import numbers
import os
import time as _time
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..checks import describe, flag, integer, option, real_scalar, show
from .atomic import atomic_write, check_folder, remove_stale_temporaries
from .timeseries import _CHUNK_ROWS, _fsync

__all__ = ["FORMAT", "FORMAT_VERSION", "Recorder", "check_picture_path", "display_available",
           "plot_record", "read_record", "write_record_csv"]

log = logging.getLogger("coupling")

#: value of the root attribute ``format`` of a recorder file
FORMAT = "multigrain-recorder"
#: version of the layout described in the module docstring
FORMAT_VERSION = 1
#: group holding one dataset per column
_GROUP = "columns"
#: attempts of a reader that catches a flush half-way, and the pause between them [s]
_READ_ATTEMPTS, _READ_PAUSE = 5, 0.05
#: at most this many rows are drawn with markers (fewer points than this read as dots)
_MARKER_ROWS = 200


# ---------------------------------------------------------------------------- checks
def _column_name(name) -> str:
    if not isinstance(name, str):
        raise TypeError(f"recorder column name must be a str, got {describe(name)}")
    if (not name or "/" in name or "\0" in name or name in (".", "..")
            or name != name.strip()):
        raise ValueError(f"recorder column name must be a non-empty str without '/', NUL or "
                         f"leading/trailing spaces, and not '.' or '..', got {name!r}")
    return name


def _column_value(name: str, value, allow_inf: bool) -> float:
    """``value`` as a float; NaN is *missing*, infinities only with ``allow_inf``."""
    scalar = value[()] if isinstance(value, np.ndarray) and value.ndim == 0 else value
    if isinstance(scalar, (np.ndarray, list, tuple)):
        shape = np.shape(scalar) if not isinstance(scalar, np.ndarray) else scalar.shape
        raise TypeError(f"recorder column {name!r} takes one real number per row, got an array "
                        f"of shape {shape} ({show(value)}); record its entries as separate "
                        "columns or a reduction of it")
    if isinstance(scalar, (bool, np.bool_)) or not isinstance(scalar, numbers.Real):
        hint = ("; record int(flag) for a flag" if isinstance(scalar, (bool, np.bool_))
                else "; pass nan for a missing value" if scalar is None else "")
        raise TypeError(f"recorder column {name!r} must be a real number, got "
                        f"{describe(value)}{hint}")
    try:
        v = float(scalar)
    except OverflowError:
        raise ValueError(f"recorder column {name!r}: {show(value)} is beyond the float64 "
                         "range") from None
    if math.isinf(v) and not allow_inf:
        raise ValueError(f"recorder column {name!r} must be finite (or nan for a missing value), "
                         f"got {v!r}; create the Recorder with allow_inf=True to record "
                         "infinities")
    return v


def _plot_names(x, ys) -> tuple[str, tuple]:
    for what, name in [("x", x), *(("y", y) for y in ys)]:
        if not isinstance(name, str):
            raise TypeError(f"plot column {what} must be a column name (str), got "
                            f"{describe(name)}")
    if not ys:
        raise ValueError(f"plot needs at least one y column to draw against {x!r}")
    return x, tuple(ys)


def _unknown_columns(names, columns, path) -> None:
    unknown = [n for n in dict.fromkeys(names) if n not in columns]
    if unknown:
        where = f" of {path!r}" if path else ""
        listed = ", ".join(map(repr, columns)) if columns else "none yet"
        raise ValueError(f"unknown column{'s' if len(unknown) > 1 else ''} "
                         f"{', '.join(map(repr, unknown))}; the columns{where}: {listed}")


def check_picture_path(out) -> str:
    """``out`` as a str, checked: a file in an existing folder, with an extension matplotlib writes.

    Raises
    ------
    TypeError
        ``out`` is not a path.
    FileNotFoundError, NotADirectoryError, IsADirectoryError
        Its folder does not exist or is not a folder; ``out`` is a folder.
    ValueError
        No extension, or one matplotlib does not write (the message lists them).
    """
    if not isinstance(out, (str, os.PathLike)):
        raise TypeError(f"out must be a file name (str or os.PathLike), got {describe(out)}")
    from matplotlib.backend_bases import FigureCanvasBase

    out = check_folder(out)
    if os.path.isdir(out):
        raise IsADirectoryError(f"cannot write the plot {out!r}: it is a folder")
    formats = FigureCanvasBase.get_supported_filetypes()
    ext = os.path.splitext(out)[1].lower().lstrip(".")
    if ext not in formats:
        raise ValueError(f"out must end with a picture extension matplotlib writes "
                         f"({', '.join('.' + f for f in sorted(formats))}), got {out!r}")
    return out


# ---------------------------------------------------------------------------- files
def _h5open(path: str, mode: str):
    import h5py

    try:
        return h5py.File(path, mode, locking=False)
    except TypeError:                       # h5py without the locking option
        return h5py.File(path, mode)


def _format_problem(f, path: str) -> str | None:
    """Why the open HDF5 file ``f`` is not a recorder file, or None."""
    fmt = f.attrs.get("format")
    if isinstance(fmt, bytes):
        fmt = fmt.decode("utf-8", "replace")
    if fmt != FORMAT:
        what = f"a {fmt} file" if isinstance(fmt, str) and fmt else "an HDF5 file"
        return (f"{path!r} is {what}, not a recorder file (written by coupling.io.Recorder: root "
                f"attribute format={FORMAT!r})")
    version = int(f.attrs.get("format_version", 0))
    if version > FORMAT_VERSION or "n_rows" not in f.attrs or "columns" not in f.attrs:
        return (f"{path!r} is a recorder file of format version {version}, this multigrain "
                f"reads version {FORMAT_VERSION}")
    return None


def _check_existing(path: str) -> None:
    """Raise ValueError unless the existing file ``path`` is a recorder file."""
    import h5py

    if os.path.isdir(path):
        raise IsADirectoryError(f"recorder file {path!r} is a folder")
    if not h5py.is_hdf5(path):
        raise ValueError(f"{path!r} exists and is not an HDF5 file, not a recorder file; "
                         "choose another file name")
    with _h5open(path, "r") as f:
        problem = _format_problem(f, path)
    if problem is not None:
        raise ValueError(f"{problem}; choose another file name")


def _read(path) -> tuple[dict, dict]:
    """``(data, units)`` of the recorder file ``path`` (see :func:`read_record`)."""
    import h5py

    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"recorder file must be a path (str or os.PathLike), got {describe(path)}")
    path = os.fspath(path)
    if os.path.isdir(path):
        raise IsADirectoryError(f"recorder file {path!r} is a folder")
    if not os.path.exists(path):
        raise FileNotFoundError(f"recorder file not found: {path!r}")
    if not h5py.is_hdf5(path):
        raise ValueError(f"{path!r} is not an HDF5 file, not a recorder file (written by "
                         "coupling.io.Recorder)")
    error = None
    for attempt in range(_READ_ATTEMPTS):
        if attempt:
            _time.sleep(_READ_PAUSE)
        try:
            with _h5open(path, "r") as f:
                problem = _format_problem(f, path)
                if problem is not None:
                    raise ValueError(problem)
                datasets = {name: f[_GROUP][name] for name in json.loads(f.attrs["columns"])}
                # every column is as long as n_rows once flushed (a new one is created at that
                # length): a shorter one belongs to a flush caught half-way
                n = min([int(f.attrs["n_rows"]), *(ds.shape[0] for ds in datasets.values())])
                data, units = {}, {}
                for name, ds in datasets.items():
                    data[name] = np.asarray(ds[:n], dtype=np.float64)
                    unit = ds.attrs.get("unit")
                    if unit:
                        units[name] = unit.decode() if isinstance(unit, bytes) else str(unit)
                return data, units
        except (OSError, KeyError) as caught:   # a flush caught half-way: read again
            error = caught
    raise OSError(f"cannot read recorder file {path!r} ({_READ_ATTEMPTS} attempts): {error}")


def read_record(path) -> dict[str, np.ndarray]:
    """The complete rows of a recorder file, also while it is being written.

    Parameters
    ----------
    path : str or os.PathLike
        File written by :class:`Recorder`.

    Returns
    -------
    dict
        ``{column name: ndarray (n_rows,) float64}`` in the order the columns
        appeared; NaN where a row has no value. Only the ``n_rows`` complete
        rows: rows of a flush torn by a kill, or still being written, are left out.

    Raises
    ------
    FileNotFoundError
        No file at ``path``.
    IsADirectoryError
        ``path`` is a folder.
    ValueError
        The file is not an HDF5 file, or not a recorder file (e.g. a checkpoint).
    OSError
        The file could not be read after a few attempts (damaged).
    """
    return _read(path)[0]


def write_record_csv(data: Mapping[str, Any], path) -> str:
    """Write columns to a CSV file atomically: a header of names, one line per row.

    Parameters
    ----------
    data : mapping name -> 1-d array_like
        Columns of equal length (what :func:`read_record` returns).
    path : str or os.PathLike
        CSV file; its folder must exist. Replaced atomically
        (:func:`coupling.io.atomic.atomic_write`).

    Returns
    -------
    str
        ``path``.

    Notes
    -----
    Values are written with Python's ``repr`` of the float (shortest text that
    reads back to the same float64); a missing value is ``nan``, infinities are
    ``inf`` and ``-inf`` (``float()``, NumPy and pandas read all of them).
    """
    columns = {_column_name(name): np.asarray(values, dtype=np.float64)
               for name, values in data.items()}
    lengths = {name: a.shape for name, a in columns.items()}
    if any(len(shape) != 1 for shape in lengths.values()) or len(set(lengths.values())) > 1:
        raise ValueError(f"CSV columns must be 1-d and of one length, got shapes {lengths}")
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"CSV path must be a file name (str or os.PathLike), got {describe(path)}")
    rows = zip(*(a.tolist() for a in columns.values()))
    with atomic_write(path) as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            writer.writerow(list(columns))
            writer.writerows([repr(v) for v in row] for row in rows)
    return os.fspath(path)


# ---------------------------------------------------------------------------- plots
def display_available() -> bool:
    """Whether matplotlib opens windows here: its backend is an interactive one.

    The backend is the one matplotlib selects: ``MPLBACKEND``, the rc file, or
    its automatic choice, which is the non-interactive Agg on a machine
    without a display.
    """
    import matplotlib

    backend = matplotlib.get_backend().lower()
    try:
        from matplotlib.backends import BackendFilter, backend_registry

        interactive = backend_registry.list_builtin(BackendFilter.INTERACTIVE)
    except ImportError:                     # matplotlib < 3.9
        from matplotlib import rcsetup

        interactive = rcsetup.interactive_bk
    return backend in {b.lower() for b in interactive}


def _draw(fig, data: Mapping[str, np.ndarray], x: str, ys: Sequence[str], units: Mapping,
          logy: bool, subplots: bool, title: str | None) -> None:
    """Draw ``ys`` against ``x`` into the empty figure ``fig`` (columns absent are skipped)."""
    def label(name):
        return f"{name} [{units[name]}]" if units.get(name) else name

    present = [y for y in ys if y in data]
    n_axes = max(1, len(present)) if subplots else 1
    axes = fig.subplots(n_axes, 1, sharex=True, squeeze=False)[:, 0]
    xs = np.asarray(data[x], dtype=np.float64) if x in data else np.zeros(0)
    xs = np.where(np.isfinite(xs), xs, np.nan)
    style = dict(marker="o", markersize=2.5) if xs.size <= _MARKER_ROWS else {}
    for k, y in enumerate(present):
        ax = axes[k if subplots else 0]
        values = np.asarray(data[y], dtype=np.float64)
        values = np.where(np.isfinite(values), values, np.nan)   # infinities are gaps
        ax.plot(xs, values, label=label(y), color=f"C{k}", **style)
        if subplots:
            ax.set_ylabel(label(y))
    for ax in axes:
        if logy:
            ax.set_yscale("log", nonpositive="mask")
        ax.grid(True, alpha=0.3)
    if not subplots:
        if len(present) == 1:
            axes[0].set_ylabel(label(present[0]))
        elif present:
            axes[0].legend()
    axes[-1].set_xlabel(label(x))
    if title:
        axes[0].set_title(title)


def _save_picture(out: str, data, x, ys, units, logy, subplots, title) -> str:
    """Draw into a fresh figure (no pyplot) and write it atomically to ``out``."""
    from matplotlib.figure import Figure

    n_axes = len([y for y in ys if y in data]) if subplots else 1
    fig = Figure(figsize=(6.4, 4.0 if n_axes <= 1 else 1.2 + 1.8 * n_axes), dpi=100,
                 layout="constrained")
    _draw(fig, data, x, ys, units, logy, subplots, title)
    with atomic_write(out, keep_extension=True) as tmp:
        fig.savefig(tmp)
    return out


def _show_window(data, x, ys, units, logy, subplots, title) -> None:
    import matplotlib.pyplot as plt

    fig = plt.figure(layout="constrained")
    _draw(fig, data, x, ys, units, logy, subplots, title)
    plt.show()


def plot_record(source, x: str, *ys: str, out=None, logy: bool = False, subplots: bool = False,
                title: str | None = None) -> str | None:
    """Plot columns of a recorder file (or of a mapping of columns) against column ``x``.

    Parameters
    ----------
    source : str, os.PathLike or mapping name -> 1-d array
        A recorder file (:func:`read_record`; its units label the axes) or columns
        [unit of each column].
    x : str
        Column on the horizontal axis.
    *ys : str
        Columns drawn against it, at least one.
    out : str or os.PathLike, optional
        Picture file (``.png``, or any extension matplotlib writes), written
        atomically. Without ``out``, a window opens (blocking until it is
        closed, as :func:`matplotlib.pyplot.show`) when a display exists
        (:func:`display_available`); otherwise the PNG ``<source without
        extension>.png`` is written (for a file ``source``).
    logy : bool
        Logarithmic vertical axes (values <= 0 are not drawn).
    subplots : bool
        One panel per y column, stacked over a shared x axis; else all on one.
    title : str, optional
        Title (default: the file name of ``source``).

    Returns
    -------
    str or None
        The picture written, or None when the plot was shown in a window.

    Raises
    ------
    ValueError
        An unknown column (the message lists the columns), no y column, no
        row, a picture extension matplotlib does not write, no display and
        neither ``out`` nor a file ``source``.
    TypeError
        A column name that is not a str.
    FileNotFoundError
        The file ``source`` or the folder of ``out`` does not exist.
    """
    x, ys = _plot_names(x, ys)
    logy, subplots = flag("logy", logy), flag("subplots", subplots)
    path = None
    if isinstance(source, (str, os.PathLike)):
        path = os.fspath(source)
        data, units = _read(path)
    elif isinstance(source, Mapping):
        data, units = {str(k): np.asarray(v, dtype=np.float64) for k, v in source.items()}, {}
    else:
        raise TypeError(f"source must be a recorder file or a mapping of columns, got "
                        f"{describe(source)}")
    _unknown_columns([x, *ys], list(data), path)
    if data[x].shape[0] == 0:
        raise ValueError(f"nothing to plot: {path or 'the columns'!r} hold no rows")
    if title is None and path is not None:
        title = os.path.basename(path)
    if out is None and not display_available():
        if path is None:
            raise ValueError("no display: give out= (a picture file) to plot these columns")
        out = os.path.splitext(path)[0] + ".png"
    if out is None:
        _show_window(data, x, ys, units, logy, subplots, title)
        return None
    return _save_picture(check_picture_path(out), data, x, ys, units, logy, subplots, title)


class _LivePlot:
    """One ``Recorder.plot(..., live=True)``: a window, or a picture file without display."""

    def __init__(self, x, ys, units, logy, subplots, title, out, interval):
        self.x, self.ys, self.units = x, ys, units
        self.logy, self.subplots, self.title = logy, subplots, title
        self.out, self.interval = out, interval
        self.fig = None
        self.last = -math.inf
        self.seen: set = set()
        self.closed = False

    def due(self, force: bool) -> bool:
        """Whether a redraw is due (always when forced, unless the window was closed)."""
        return not self.closed and (force or _time.monotonic() - self.last >= self.interval)

    def update(self, data, force: bool) -> None:
        if not self.due(force):
            return
        if self.x not in data or not any(y in data for y in self.ys) or not data[self.x].size:
            return
        self.last = _time.monotonic()
        self.seen.update(n for n in (self.x, *self.ys) if n in data)
        if self.out is not None:
            _save_picture(self.out, data, self.x, self.ys, self.units, self.logy, self.subplots,
                          self.title)
            return
        import matplotlib.pyplot as plt

        if self.fig is None:
            self.fig = plt.figure(layout="constrained")
            plt.show(block=False)
        elif not plt.fignum_exists(self.fig.number):    # the user closed the window
            self.closed = True
            return
        self.fig.clear()
        _draw(self.fig, data, self.x, self.ys, self.units, self.logy, self.subplots, self.title)
        self.fig.canvas.draw_idle()
        plt.pause(1e-3)


# ---------------------------------------------------------------------------- recorder
class Recorder:
    """Rows of named scalars appended to an HDF5 file, in the spirit of ``yade.plot``.

    See the module docstring for the file layout and the safety against a kill.

    Parameters
    ----------
    path : str or os.PathLike
        HDF5 file; its folder must exist. The file is created at once.
    flush_every : int
        Rows kept in memory before they are appended to the file, >= 1
        (1: every row is on disk when :meth:`add` returns).
    mode : {"w", "a"}
        ``"w"``: start a new series (an existing recorder file at ``path`` is
        replaced). ``"a"``: continue the series in an existing recorder file
        (created if absent), e.g. after a restart.
    allow_inf : bool
        Record ``inf`` and ``-inf`` (e.g. an unbalanced force before the first
        contact); by default they are refused. NaN is always accepted, as
        *missing*.
    units : mapping column name -> str, optional
        SI units of columns [e.g. ``{"time": "s", "kinetic_energy": "J"}``],
        stored as the attribute ``unit`` of their dataset and shown on the axes.
    fsync : bool
        Also ``os.fsync`` the file after each flush (safe against a power cut).

    Raises
    ------
    FileNotFoundError, NotADirectoryError
        The folder of ``path`` does not exist or is not a folder.
    IsADirectoryError
        ``path`` is a folder.
    ValueError
        ``path`` exists and is not a recorder file (it is never overwritten),
        a bad ``mode`` or ``flush_every``, a bad unit.
    TypeError
        ``flush_every`` not an integer, a flag not a bool.

    Examples
    --------
    >>> with Recorder("results/history.h5", units={"time": "s"}) as rec:   # doctest: +SKIP
    ...     scene.add_callback(rec.callback(lambda s: {"time": s.time,
    ...                                                "unbalanced": s.unbalanced_force()}),
    ...                        every=100)
    ...     scene.run(10_000)
    ...     rec.plot("time", "unbalanced", out="results/history.png")
    """

    def __init__(self, path, *, flush_every: int = 1, mode: str = "w", allow_inf: bool = False,
                 units: Mapping[str, str] | None = None, fsync: bool = False):
        if not isinstance(path, (str, os.PathLike)):
            raise TypeError(f"recorder path must be a file name (str or os.PathLike), got "
                            f"{describe(path)}")
        self.flush_every = integer("flush_every", flush_every, lo=1)
        self.mode = option("mode", mode, ("w", "a"))
        self.allow_inf = flag("allow_inf", allow_inf)
        self.fsync = flag("fsync", fsync)
        self.units = self._check_units(units)
        self._file = None
        self._datasets: dict = {}
        self._columns: list[str] = []
        self._n = 0
        self._buffer: list[dict] = []
        self._live: list[_LivePlot] = []
        self.path = check_folder(path)
        if os.path.isdir(self.path):
            raise IsADirectoryError(f"recorder file {self.path!r} is a folder")
        self._open()

    @staticmethod
    def _check_units(units) -> dict:
        if units is None:
            return {}
        if not isinstance(units, Mapping):
            raise TypeError(f"units must be a mapping column name -> unit (str), got "
                            f"{describe(units)}")
        out = {}
        for name, unit in units.items():
            if not isinstance(unit, str):
                raise TypeError(f"unit of column {_column_name(name)!r} must be a str, got "
                                f"{describe(unit)}")
            out[_column_name(name)] = unit
        return out

    # ------------------------------------------------------------ file
    def _open(self) -> None:
        remove_stale_temporaries(os.path.dirname(os.path.abspath(self.path)))
        exists = os.path.exists(self.path)
        if exists:
            _check_existing(self.path)
            if self.mode == "w":
                os.remove(self.path)
        f = _h5open(self.path, "a")
        try:
            if self.mode == "a" and exists:
                self._recover(f)
            else:
                f.attrs["format"] = FORMAT
                f.attrs["format_version"] = FORMAT_VERSION
                f.attrs["columns"] = json.dumps([])
                f.attrs["n_rows"] = 0
                f.create_group(_GROUP)
                f.flush()
        except BaseException:
            f.close()
            raise
        self._file = f

    def _recover(self, f) -> None:
        """Continue an existing file: drop the datasets and rows of a torn flush."""
        n = int(f.attrs["n_rows"])
        columns = json.loads(f.attrs["columns"])
        group = f[_GROUP]
        for name in list(group):
            if name not in columns:
                del group[name]
        for name in columns:
            ds = group[name]
            if ds.shape[0] != n:
                ds.resize((n,))
            self._datasets[name] = ds
            unit = ds.attrs.get("unit")
            if unit and name not in self.units:
                self.units[name] = unit.decode() if isinstance(unit, bytes) else str(unit)
        self._columns, self._n = list(columns), n
        f.flush()

    def _write(self, rows: list[dict]) -> None:
        f, n, k = self._file, self._n, len(rows)
        known = set(self._columns)
        new = []
        for row in rows:
            for name in row:
                if name not in known:
                    known.add(name)
                    new.append(name)
        group = f[_GROUP]
        for name in new:
            ds = group.create_dataset(name, shape=(n,), maxshape=(None,), dtype="f8",
                                      chunks=(_CHUNK_ROWS,), fillvalue=np.nan)
            if name in self.units:
                ds.attrs["unit"] = self.units[name]
            self._datasets[name] = ds
        columns = self._columns + new
        for name in columns:
            ds = self._datasets[name]
            ds.resize((n + k,))
            ds[n:n + k] = np.array([row.get(name, np.nan) for row in rows], dtype=np.float64)
        if new:
            f.attrs["columns"] = json.dumps(columns)
            self._columns = columns
        f.attrs.modify("n_rows", n + k)
        self._n = n + k
        f.flush()
        if self.fsync:
            _fsync(f)

    def flush(self) -> None:
        """Append the rows kept in memory to the file now (then redraw the live plots due)."""
        if self._file is None:
            return
        if self._buffer:
            rows, self._buffer = self._buffer, []
            self._write(rows)
        if self._live:
            self._update_live(force=False)

    def close(self) -> None:
        """Flush the pending rows, redraw the live plots a last time and close the file.

        Closing twice is harmless; :meth:`add` after :meth:`close` is an error.
        """
        if self._file is None:
            return
        try:
            if self._buffer:
                rows, self._buffer = self._buffer, []
                self._write(rows)
            if self._live:
                self._update_live(force=True)
                self._warn_never_recorded()
        finally:
            self._file.close()
            self._file = None
            self._datasets = {}

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:                         # keep the pending rows of a recorder never closed
            if self._file is not None:
                self._live = []
                self.close()
        except Exception:  # noqa: BLE001 - never raise from a finaliser
            pass

    def __repr__(self) -> str:
        state = "closed" if self._file is None else "open"
        return (f"Recorder({self.path!r}, {self.n_rows} rows, columns {self.columns}, "
                f"flush_every={self.flush_every}, {state})")

    # ------------------------------------------------------------ rows
    @property
    def columns(self) -> list[str]:
        """Column names in order of appearance, including those of rows not flushed yet."""
        out = list(self._columns)
        known = set(out)
        for row in self._buffer:
            out += [name for name in row if name not in known]
            known.update(row)
        return out

    @property
    def n_rows(self) -> int:
        """Rows added so far (flushed or not)."""
        return self._n + len(self._buffer)

    def __len__(self) -> int:
        return self.n_rows

    def add(self, **scalars) -> None:
        """Append one row of named scalars (``yade.plot.addData`` style).

        Parameters
        ----------
        **scalars : real number
            One value per column [unit of each column] (see ``units``), e.g.
            ``rec.add(time=scene.time, unbalanced=f)``:
            a Python or NumPy real number or a 0-d array (stored as float64).
            ``nan`` means *missing*; columns absent from the row are NaN in it,
            and a new column is NaN in the rows before. The row is written to
            the file once ``flush_every`` rows are pending.

        Raises
        ------
        TypeError
            A value that is not one real number (a string, a bool, a complex
            number, an array, None), naming its column.
        ValueError
            No value; an infinite value without ``allow_inf``; a column name
            with ``/``; the recorder is closed.
        """
        self._add(scalars)

    def _add(self, scalars: Mapping) -> None:
        if self._file is None:
            raise ValueError(f"recorder {self.path!r} is closed: create a new Recorder "
                             "(mode='a' continues the file)")
        if not scalars:
            raise ValueError("a recorder row needs at least one named scalar, e.g. "
                             "rec.add(time=t, energy=e)")
        row = {}
        for name, value in scalars.items():
            row[_column_name(name)] = _column_value(name, value, self.allow_inf)
        self._buffer.append(row)
        if len(self._buffer) >= self.flush_every:
            self.flush()

    def callback(self, func: Callable[[Any], Mapping[str, Any] | None]) -> Callable[[Any], None]:
        """A ``callback(obj)`` that adds the row ``func(obj)`` returns.

        For ``scene.add_callback(rec.callback(func), every=N)`` (``obj`` is the
        scene, after every N-th step) and ``manager.run(..., callback=...)``
        (``obj`` is the coupling manager, after each window).

        Parameters
        ----------
        func : callable(obj) -> mapping column name -> real number, or None
            Computes the row [unit of each column], e.g. ``lambda s: {"time": s.time, "unbalanced":
            s.unbalanced_force()}``; returning None adds no row.

        Returns
        -------
        callable(obj) -> None

        Raises
        ------
        TypeError
            ``func`` is not callable; when called: ``func`` returned neither a
            mapping nor None, or a bad value (see :meth:`add`).
        """
        if not callable(func):
            raise TypeError(f"recorder callback needs a callable func(obj) -> dict, got "
                            f"{describe(func)}")

        def record(obj) -> None:
            row = func(obj)
            if row is None:
                return
            if not isinstance(row, Mapping):
                raise TypeError(f"recorder callback {getattr(func, '__name__', func)!r} must "
                                f"return a mapping column name -> number (or None), got "
                                f"{describe(row)}")
            self._add(row)

        record.__doc__ = f"Add the row returned by {getattr(func, '__name__', func)!r} to {self.path!r}."
        return record

    def data(self) -> dict[str, np.ndarray]:
        """Every row added so far, flushed or not: ``{name: (n_rows,) float64}``."""
        columns = self.columns
        out = {name: np.full(self.n_rows, np.nan) for name in columns}
        if self._file is not None and self._n:
            for name in self._columns:
                out[name][:self._n] = self._datasets[name][:self._n]
        elif self._n:                       # closed: read the file
            stored = read_record(self.path)
            for name in self._columns:
                out[name][:self._n] = stored[name][:self._n]
        for i, row in enumerate(self._buffer, start=self._n):
            for name, value in row.items():
                out[name][i] = value
        return out

    # ------------------------------------------------------------ export, plots
    def to_csv(self, path) -> str:
        """Write every row added so far to a CSV file, atomically (:func:`write_record_csv`).

        Returns the path written. Raises FileNotFoundError if its folder does not exist.
        """
        return write_record_csv(self.data(), path)

    @property
    def default_picture(self) -> str:
        """The PNG a plot without ``out`` writes when there is no display: ``<path>.png``."""
        return os.path.splitext(self.path)[0] + ".png"

    def plot(self, x: str, *ys: str, out=None, live: bool = False, logy: bool = False,
             subplots: bool = False, title: str | None = None, interval: float = 1.0):
        """Plot columns ``ys`` against column ``x`` (matplotlib).

        Parameters
        ----------
        x : str
            Column on the horizontal axis.
        *ys : str
            Columns drawn against it, at least one.
        out : str or os.PathLike, optional
            Picture file (``.png``, or another extension matplotlib writes),
            written atomically. Without it: a window when a display exists
            (:func:`display_available`), else :attr:`default_picture`.
        live : bool
            Keep the plot up to date while rows are added: the window (or,
            with ``out`` or without a display, the picture file) is redrawn
            after a flush at most every ``interval`` seconds, and when the
            recorder closes (call :func:`matplotlib.pyplot.show` after that to
            keep the window open). Columns may be named before they are
            recorded; those never recorded are warned about at close.
            Without ``live``: the rows so far, once; a window blocks until it
            is closed (as :func:`matplotlib.pyplot.show`).
        logy : bool
            Logarithmic vertical axes (values <= 0 are not drawn).
        subplots : bool
            One panel per y column over a shared x axis; else one panel.
        title : str, optional
            Default: the recorder file's name.
        interval : float
            Shortest time between two redraws of a live plot [s], > 0.

        Returns
        -------
        str or None
            The picture file (a live one is written once the first rows exist
            and rewritten as rows come),
            or None for a window.

        Raises
        ------
        ValueError
            An unknown column (the message lists the columns; not checked for
            a live plot), no y column, no row yet (not live), a picture
            extension matplotlib does not write, a bad ``interval``.
        TypeError
            A column name that is not a str.
        FileNotFoundError
            The folder of ``out`` does not exist.
        """
        x, ys = _plot_names(x, ys)
        live = flag("live", live)
        logy, subplots = flag("logy", logy), flag("subplots", subplots)
        interval = real_scalar("interval", interval, lo=0.0, lo_open=True, unit="s")
        if title is None:
            title = os.path.basename(self.path)
        if out is not None:
            out = check_picture_path(out)
        window = out is None and display_available()
        if out is None and not window:
            out = check_picture_path(self.default_picture)
            log.info("no display for matplotlib: plotting %s to %s", self.path, out)
        data = self.data()
        if not live:
            if not self.n_rows:
                raise ValueError(f"nothing to plot: recorder {self.path!r} holds no rows yet "
                                 "(plot(..., live=True) plots rows as they come)")
            _unknown_columns([x, *ys], list(data), self.path)
            if window:
                _show_window(data, x, ys, self.units, logy, subplots, title)
                return None
            return _save_picture(out, data, x, ys, self.units, logy, subplots, title)
        if self._file is None:
            raise ValueError(f"recorder {self.path!r} is closed: a live plot needs an open one")
        plot = _LivePlot(x, ys, self.units, logy, subplots, title, out, interval)
        self._live.append(plot)
        plot.update(data, force=True)
        return out

    def _update_live(self, force: bool) -> None:
        due = [plot for plot in self._live if plot.due(force)]
        if due:
            data = self.data()
            for plot in due:
                plot.update(data, force)

    def _warn_never_recorded(self) -> None:
        columns = self.columns
        for plot in self._live:
            never = [n for n in dict.fromkeys((plot.x, *plot.ys)) if n not in columns]
            if never:
                warnings.warn(f"live plot of {self.path!r}: column(s) {never} were never "
                              f"recorded (the columns: {columns})", UserWarning, stacklevel=3)
