"""HDF5 time series appended in place, readable after the writer was killed.

Contract
--------
A :class:`TimeSeries` is one HDF5 file of rows: the dataset ``time`` ``(n,)``
[s] and one dataset per named column ``(n, *item_shape)`` (e.g.
``fields/<participant>/<field>``, ``scalars/<name>``), every dataset resizable
along axis 0 (``maxshape=(None, ...)``) and chunked, with an optional
attribute ``unit``. The root attribute ``n_rows`` counts the complete rows.
The columns are fixed by the first row written to a new file.

Appending a row costs O(row), never a copy of the file: every dataset is
extended by one row and written, then ``n_rows`` is updated and the file is
flushed (``H5Fflush``; with ``fsync=True`` also ``os.fsync``). The file stays
open between rows and is closed by :meth:`TimeSeries.close` (the coupling
manager closes it at the end of each run). Opening it removes the temporary
files that killed writers left in its folder
(:func:`coupling.io.atomic.remove_stale_temporaries`), as every writer does.

Safety against a kill: after a flush the file on disk is a complete HDF5
file holding every row appended so far; a process killed later (``SIGKILL``,
out of memory) leaves that file, possibly with one torn row beyond
``n_rows`` (datasets extended but not all written). Readers should read the
first ``n_rows`` rows (:func:`read_series` does); reopening the file for
appending truncates every dataset to ``n_rows`` first. A kill survives
without ``fsync`` (the operating system keeps what was flushed); a power cut
needs ``fsync=True``. The file is opened without HDF5 file locking, so it can
be read while it is being written (a reader may then see a row being
written: use ``n_rows``).

Restart: a row whose time is at or before the time of the last stored row
first drops every stored row at or after its time, so a run restarted from
an earlier checkpoint continues the same file and the rows of the abandoned
continuation are replaced by the new ones (times must increase within a run).

This module imports nothing from multigrain (it needs h5py, imported on use).
"""
from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from .atomic import check_folder, remove_stale_temporaries

__all__ = ["TimeSeries", "read_series"]

#: number of rows per chunk of the 1-d datasets
_CHUNK_ROWS = 256


def _column(name: str, value: Any) -> np.ndarray:
    if not isinstance(name, str) or not name or name.startswith("/") or name == "time":
        raise ValueError(f"time series column name must be a non-empty str not starting with '/' "
                         f"and not 'time', got {name!r}")
    arr = np.asarray(value)
    if arr.dtype.kind not in "iuf":
        raise TypeError(f"time series column {name!r} must hold real numbers, got dtype {arr.dtype}")
    return arr.astype(np.int64 if arr.dtype.kind in "iu" else np.float64, copy=False)


class TimeSeries:
    """An HDF5 time series appended in place (see the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        HDF5 file; its folder must exist. An existing series is continued.
    fsync : bool
        Also ``os.fsync`` the file after each row (safe against a power cut,
        slower); a flush alone is safe against a killed process.

    Raises
    ------
    FileNotFoundError, NotADirectoryError
        The folder of ``path`` does not exist or is not a folder.
    """

    def __init__(self, path, *, fsync: bool = False):
        self.path = check_folder(path)
        self.fsync = bool(fsync)
        self._file = None
        self._columns: list = []

    # ------------------------------------------------------------ file
    def _open(self):
        import h5py

        if self._file is not None:
            return self._file
        remove_stale_temporaries(os.path.dirname(os.path.abspath(self.path)))
        try:
            f = h5py.File(self.path, "a", locking=False)
        except TypeError:                       # h5py without the locking option
            f = h5py.File(self.path, "a")
        if "time" in f:
            n = int(f.attrs.get("n_rows", f["time"].shape[0]))
            for ds in _datasets(f):
                if ds.shape[0] > n:             # a row torn by a kill
                    ds.resize(n, axis=0)
            f.attrs["n_rows"] = n
        self._file = f
        self._columns = _datasets(f)
        return f

    def close(self) -> None:
        """Close the file (appending again reopens it)."""
        if self._file is not None:
            try:
                self._file.close()
            finally:
                self._file = None
                self._columns = []

    def __enter__(self) -> "TimeSeries":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - never raise from a finaliser
            pass

    @property
    def n_rows(self) -> int:
        """Number of complete rows in the file (0 if there is none)."""
        if self._file is None and not os.path.exists(self.path):
            return 0
        f = self._open()
        return int(f.attrs.get("n_rows", 0))

    # ------------------------------------------------------------ rows
    def append(self, time: float, row: Mapping[str, Any],
               units: Mapping[str, str] | None = None) -> None:
        """Append one row at ``time`` [s].

        Parameters
        ----------
        time : float
            Time of the row [s]. At or before the last stored time, the stored
            rows at or after it are dropped first (restart).
        row : mapping column name -> array_like
            One value per column (real numbers; integers are stored as int64,
            the rest as float64). The first row of a new file fixes the columns
            and their item shapes.
        units : mapping column name -> str, optional
            Stored as the attribute ``unit`` of new columns.

        Raises
        ------
        ValueError
            A column the file does not have, a missing column, an item shape
            or column name that differs from the file's, a non-finite time.
        TypeError
            A column that does not hold real numbers.
        """
        t = float(time)
        if not np.isfinite(t):
            raise ValueError(f"time series time must be finite, got {time!r}")
        values = {name: _column(name, v) for name, v in row.items()}
        f = self._open()
        if "time" not in f:
            self._create(f, values, units or {})
            self._columns = _datasets(f)
        self._check_columns(f, values)
        n = int(f.attrs["n_rows"])
        times = f["time"]
        if n and times[n - 1] >= t:
            n = int(np.count_nonzero(times[:n] < t))
        for ds in self._columns:
            ds.resize(n + 1, axis=0)
        times[n] = t
        for name, arr in values.items():
            f[name][n] = arr
        f.attrs["n_rows"] = n + 1
        f.flush()
        if self.fsync:
            _fsync(f)

    def _create(self, f, values, units) -> None:
        f.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(_CHUNK_ROWS,))
        for name, arr in values.items():
            chunks = (_CHUNK_ROWS,) if arr.ndim == 0 else True
            ds = f.create_dataset(name, shape=(0, *arr.shape), maxshape=(None, *arr.shape),
                                  dtype=arr.dtype, chunks=chunks)
            if name in units:
                ds.attrs["unit"] = str(units[name])
        f.attrs["n_rows"] = 0

    def _check_columns(self, f, values) -> None:
        stored = sorted(ds.name.lstrip("/") for ds in self._columns if ds.name != "/time")
        for name, arr in values.items():
            if name not in f:
                raise ValueError(f"{self.path!r} has no column {name!r} (its columns: {stored}); "
                                 "record into a new file")
            if f[name].shape[1:] != arr.shape:
                raise ValueError(f"column {name!r} has item shape {arr.shape}, the series in "
                                 f"{self.path!r} has {f[name].shape[1:]}")
        missing = sorted(set(stored) - set(values))
        if missing:
            raise ValueError(f"row for {self.path!r} lacks the columns {missing}")


def _datasets(f) -> list:
    import h5py

    out = []
    f.visititems(lambda name, obj: out.append(obj) if isinstance(obj, h5py.Dataset) else None)
    return out


def _fsync(f) -> None:
    handle = f.id.get_vfd_handle()
    if isinstance(handle, int):
        os.fsync(handle)


def read_series(path) -> dict[str, np.ndarray]:
    """Every column of the time series at ``path``, its first ``n_rows`` rows.

    Returns
    -------
    dict
        ``{"time": (n,), name: (n, *item_shape), ...}``.
    """
    import h5py

    with h5py.File(os.fspath(path), "r") as f:
        n = int(f.attrs.get("n_rows", f["time"].shape[0] if "time" in f else 0))
        return {ds.name.lstrip("/"): ds[:n] for ds in _datasets(f)}
