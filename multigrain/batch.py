"""Batch runs of one script over a table of parameter sets, on Dask.

Contract
--------
``run_batch(script, table, out)`` (the ``multigrain batch`` command) runs
`script` once per row of `table`, each run a Python process of its own started
by a Dask task, on a :class:`distributed.LocalCluster` of single-threaded
worker processes or on the workers of an existing scheduler.

Table
    A CSV file (``.csv``: a header row of column names, then one row per run;
    blank lines, rows of empty cells and lines starting with ``#`` are
    skipped; an empty cell means the default) or a TOML file (``.toml``: an array of tables
    ``[[run]]``, one per run, whose keys are the columns). Every column but
    ``name`` must be a parameter the script declares with
    :func:`multigrain.params`; the declaration is read from the source with
    :func:`multigrain.study.declared_params` (literal defaults), and each value
    must convert to the type of its default (:func:`multigrain.study.convert`).
    ``name`` (optional) names the run's folder: letters, digits and ``. _ - +
    = ,``, not starting with ``.`` or ``-``, unique (case-insensitively). A row
    without a name is named after its values (``friction=0.3_n=200``; the
    first row with no values set is ``defaults``; repeated names get ``-2``,
    ``-3``).
Checks before any run starts
    A missing or unreadable script, a script whose declaration cannot be
    read, an unreadable table, a malformed CSV row (its line number), a table
    column the script does not declare, a value that does not convert,
    duplicate or unsafe names, an empty table, and with a scheduler address an
    unreachable or silent scheduler (within the connect time-out) raise
    :class:`BatchError` (a :class:`ValueError`) or :class:`ConnectionError`
    naming the value, before any folder is written.
Output folder
    ``<out>/<run name>/`` holds ``params.json`` (the row: ``{"name",
    "params"}``, every declared parameter with its value), ``log.txt``
    (stdout and stderr of the run), ``results.json`` (written by
    :func:`multigrain.result`), ``status.json`` (written atomically when the
    run's process has ended: ``status`` ``"ok"`` or ``"failed"``, ``exit_code``,
    ``wall_time_s`` [s], ``started``/``finished`` (ISO 8601, offset +00:00), ``host``,
    ``params``, ``results``, ``error`` (one line) and ``traceback``) and what
    the script writes there: a run's working directory is its folder and
    :func:`multigrain.output_dir` returns it. ``<out>/summary.csv`` and
    ``<out>/summary.h5`` (columns ``name``, ``status``, ``exit_code``,
    ``wall_time_s``, ``error``, then the parameters, then the result scalars
    in order of appearance; HDF5: one dataset per column, parameters under
    ``params/``, results under ``results/``; a missing number is NaN, a
    missing text empty) are rewritten atomically as runs end. A run whose
    process was killed with the batch has no ``status.json``.
Runs
    A run is ``ok`` when its process exits with status 0. A Python exception
    (``SystemExit`` with a non-zero code included) is recorded with its
    traceback; a process that ends otherwise (``os._exit``, a crash, a signal)
    or is killed at the time-out is ``failed`` with its exit code and the end
    of its log. A failed run never stops the others. The run's environment
    has ``MULTIGRAIN_RUN`` (see :mod:`multigrain.study`),
    ``NUMBA_NUM_THREADS``, ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS`` and
    ``MKL_NUM_THREADS`` set to the threads per run, ``PYTHONUNBUFFERED=1`` and
    ``MULTIGRAIN_PROGRESS=0`` (no progress bars in logs). When its worker
    process ends (the batch was killed), the run's process kills itself and
    its process group within about 0.25 s.
Resume
    With ``resume=True`` a run is skipped when its ``status.json`` says
    ``ok``, its parameters equal the table's row and its ``results.json``
    holds the results recorded in the status; every other run (failed, never
    finished, parameters changed) runs again. Without it every run runs.
Remote clusters
    The workers must import this multigrain and see the script and the
    output folder at the same paths (a shared file system). Each worker
    thread runs one run at a time.

A batch holds ``<out>/.batch-lock`` (its process id) while it runs; a second
batch on the same folder while the first is alive is refused.
"""
from __future__ import annotations

import csv
import datetime
import hashlib
import io
import json
import logging
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field

from coupling.scheduler import probe_scheduler

from .study import PARAMS_FILE, RESULTS_FILE, RUN_ENV, convert, declared_params

__all__ = ["BatchError", "BatchReport", "Run", "read_table", "plan_runs", "run_batch",
           "execute_run", "write_summary", "probe_scheduler", "STATUS_FILE", "LOG_FILE"]

logger = logging.getLogger(__name__)

STATUS_FILE = "status.json"
LOG_FILE = "log.txt"
TRACEBACK_FILE = "traceback.txt"
LOCK_FILE = ".batch-lock"
#: columns of the summary before the parameters
FIXED_COLUMNS = ("name", "status", "exit_code", "wall_time_s", "error")
_SAFE_NAME = re.compile(r"^[A-Za-z0-9_+=,][A-Za-z0-9._+=,-]*$")
_UNSAFE_CHAR = re.compile(r"[^A-Za-z0-9._+=,-]")
_MAX_NAME = 100
#: names of files in the output folder, which a run folder cannot take
_RESERVED = frozenset({"summary.csv", "summary.h5"})
#: lines of the log quoted in the status of a run that died without a traceback
_LOG_TAIL = 20
#: seconds between two summary rewrites while runs end
_SUMMARY_EVERY = 2.0


class BatchError(ValueError):
    """A bad script, table or option of a batch, found before any run starts."""


@dataclass
class Run:
    """One row of the table: its run name, where it was defined and its parameters."""

    name: str
    where: str                     # "table.csv:5" or "table.toml: run 3"
    params: dict                   # every declared parameter, typed
    given: dict = field(default_factory=dict)   # the columns the row sets (typed)


@dataclass
class BatchReport:
    """What a batch did: the status of every run of the table, by name."""

    out: str
    statuses: dict                 # name -> status dict (None: never finished)
    ran: list                      # names run by this batch
    skipped: list                  # names skipped by resume
    wall_time_s: float = 0.0

    @property
    def failed(self) -> list:
        """Names of the runs whose status is not ``ok``."""
        return [n for n, s in self.statuses.items() if not s or s.get("status") != "ok"]


# --- the table ---------------------------------------------------------------------------------

def read_table(path: str) -> list[tuple[str, dict]]:
    """Rows of a CSV or TOML table as ``(where, {column: value})``.

    Parameters
    ----------
    path : str
        ``.csv`` or ``.toml`` file (see the module docstring).

    Returns
    -------
    list of (str, dict)
        ``where`` names the row (``"path:line"`` for CSV, ``"path: run k"``
        for TOML); CSV values are stripped text (None for an empty cell: the
        default), TOML values as parsed.

    Raises
    ------
    BatchError
        If the file is missing, not readable, of another extension, or
        malformed (naming the line or run).
    """
    if os.path.isdir(path):
        raise BatchError(f"table {path!r} is a folder, not a .csv or .toml file")
    if not os.path.exists(path):
        raise BatchError(f"table not found: {path!r}")
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".csv", ".toml"):
        raise BatchError(f"table {path!r}: expected a .csv or .toml file, got extension {ext!r}")
    try:
        with open(path, "rb") as handle:
            data = handle.read()
    except OSError as error:
        raise BatchError(f"cannot read table {path!r}: {error.strerror or error}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise BatchError(f"table {path!r} is not UTF-8 text (byte 0x{data[error.start]:02x} at "
                         f"offset {error.start})") from None
    rows = _read_csv(path, text) if ext == ".csv" else _read_toml(path, text)
    if not rows:
        raise BatchError(f"table {path!r} has no runs")
    return rows


def _read_csv(path: str, text: str) -> list[tuple[str, dict]]:
    lines = text.splitlines(keepends=True)
    # comments become blank lines, so that csv's line numbers stay those of the file
    cleaned = ["\n" if line.lstrip().startswith("#") else line for line in lines]
    reader = csv.reader(cleaned, skipinitialspace=True, strict=True)
    header, rows = None, []
    try:
        for fields in reader:
            line = reader.line_num
            if not fields or all(not f.strip() for f in fields):
                continue
            fields = [f.strip() for f in fields]
            if header is None:
                for k, name in enumerate(fields):
                    if not name:
                        raise BatchError(f"{path}:{line}: column {k + 1} of the header has no name")
                    if fields.index(name) != k:
                        raise BatchError(f"{path}:{line}: column {name!r} appears twice in the header")
                header = fields
                continue
            if len(fields) != len(header):
                raise BatchError(f"{path}:{line}: {len(fields)} fields, but the header has "
                                 f"{len(header)} ({', '.join(header)}): {lines[line - 1].strip()!r}")
            values = {k: (v if v != "" else None) for k, v in zip(header, fields)}
            rows.append((f"{path}:{line}", values))
    except csv.Error as error:
        raise BatchError(f"{path}:{reader.line_num}: malformed CSV: {error}") from None
    if header is None:
        raise BatchError(f"table {path!r} is empty (no header row)")
    return rows


def _read_toml(path: str, text: str) -> list[tuple[str, dict]]:
    import tomllib

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise BatchError(f"table {path!r}: malformed TOML: {error}") from None
    extra = [k for k in data if k != "run"]
    if extra:
        raise BatchError(f"table {path!r}: expected only [[run]] tables, got top-level key(s) "
                         f"{extra}")
    runs = data.get("run", [])
    if not isinstance(runs, list) or not all(isinstance(r, dict) for r in runs):
        raise BatchError(f"table {path!r}: 'run' must be an array of tables ([[run]] ...)")
    rows = []
    for k, run in enumerate(runs, start=1):
        where = f"{path}: run {k}"
        for key, value in run.items():
            if type(value) not in (bool, int, float, str):
                raise BatchError(f"{where}: {key!r} = {value!r} is not a number, bool or string")
        rows.append((where, dict(run)))
    return rows


def _derived_name(given: dict, raw: dict) -> str:
    parts = [f"{k}={raw[k]}" for k in given]
    name = _UNSAFE_CHAR.sub("-", "_".join(parts)) if parts else "defaults"
    name = name.lstrip(".-") or "run"
    if len(name) > _MAX_NAME:
        digest = hashlib.sha1(name.encode()).hexdigest()[:8]
        name = f"{name[:_MAX_NAME - 9]}-{digest}"
    return name


def plan_runs(script: str, table: str) -> tuple[dict, list[Run]]:
    """Check the script and the table; return the declared parameters and the runs.

    Parameters
    ----------
    script : str
        Python script declaring its parameters with ``multigrain.params``.
    table : str
        CSV or TOML table.

    Returns
    -------
    declared : dict
        ``{parameter: default}`` in the order of the declaration.
    runs : list of Run
        One per row, in table order, with unique names.

    Raises
    ------
    BatchError
        For any of the problems listed in the module docstring (script,
        table, columns, values, names).
    """
    from .cli import _text_problem

    problem = _text_problem(script, "script", "a text Python script")
    if problem is not None:
        raise BatchError(problem)
    try:
        declared = declared_params(script)
    except (ValueError, OSError) as error:
        raise BatchError(str(error)) from None
    declared = declared or {}
    if "name" in declared:
        raise BatchError(f"script {script!r} declares a parameter 'name', which is the table's "
                         f"column of run names; rename the parameter")
    rows = read_table(table)
    runs, raws, explicit = [], [], {}
    for where, values in rows:
        name = values.pop("name", None)
        unknown = [k for k in values if k not in declared]
        values = {k: v for k, v in values.items() if v is not None}   # empty cell: the default
        if unknown:
            what = (f"it declares {list(declared)}" if declared else
                    "it declares none (no multigrain.params(...) call)")
            raise BatchError(f"{where}: column {unknown[0]!r} is not a parameter of script "
                             f"{script!r}; {what}")
        given = {}
        for key, value in values.items():
            try:
                given[key] = convert(key, value, declared[key])
            except ValueError as error:
                raise BatchError(f"{where}: {error}") from None
        if name is not None:
            name = str(name)
            if (not _SAFE_NAME.match(name) or len(name) > _MAX_NAME
                    or name.casefold() in _RESERVED):
                raise BatchError(f"{where}: run name {name!r} is not a safe folder name (use "
                                 f"letters, digits and . _ - + = , , not starting with '.' or "
                                 f"'-', at most {_MAX_NAME} characters)")
            if name.casefold() in explicit:
                raise BatchError(f"{where}: duplicate run name {name!r} (also at "
                                 f"{explicit[name.casefold()]})")
            explicit[name.casefold()] = where
        runs.append(Run(name=name or "", where=where, params={**declared, **given}, given=given))
        raws.append(values)                 # the text as written, for derived names
    taken = set(explicit)
    for run, raw in zip(runs, raws):
        if run.name:
            continue
        base = _derived_name(run.given, raw)
        name, k = base, 1
        while name.casefold() in taken:
            k += 1
            name = f"{base}-{k}"
        taken.add(name.casefold())
        run.name = name
    return declared, runs


# --- one run, in a Dask task -------------------------------------------------------------------

def _utc_now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def _read_json(path: str):
    try:
        with open(path, encoding="utf-8") as handle:
            return json.load(handle)
    except (OSError, ValueError):
        return None


def _log_tail(path: str, n: int = _LOG_TAIL) -> str:
    try:
        with open(path, "rb") as handle:
            handle.seek(0, os.SEEK_END)
            size = handle.tell()
            handle.seek(max(0, size - 16384))
            text = handle.read().decode("utf-8", "replace")
    except OSError:
        return ""
    return "\n".join(text.splitlines()[-n:])


def _child_pythonpath() -> str:
    """PYTHONPATH of a run: the folder of this multigrain first, then the inherited one."""
    import multigrain

    root = os.path.dirname(os.path.dirname(os.path.abspath(multigrain.__file__)))
    inherited = os.environ.get("PYTHONPATH", "")
    parts = [] if re.search(r"(site|dist)-packages", root) else [root]
    return os.pathsep.join(parts + [p for p in inherited.split(os.pathsep) if p])


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        if hasattr(os, "killpg"):
            os.killpg(proc.pid, signal.SIGKILL)
        else:                                      # pragma: no cover - Windows
            proc.kill()
    except (ProcessLookupError, PermissionError):
        pass


def execute_run(spec: dict) -> dict:
    """Run one script in a process of its own and record its status (a Dask task).

    Parameters
    ----------
    spec : dict
        ``name``, ``folder`` (absolute), ``script`` (absolute), ``params``
        (typed values of every declared parameter), ``threads`` (Numba
        threads, >= 1) and ``timeout`` (seconds or None).

    Returns
    -------
    dict
        The status written to ``<folder>/status.json`` (see the module
        docstring).
    """
    from coupling.io.atomic import write_text

    folder = spec["folder"]
    os.makedirs(folder, exist_ok=True)
    for stale in (STATUS_FILE, RESULTS_FILE, TRACEBACK_FILE):
        try:
            os.remove(os.path.join(folder, stale))
        except FileNotFoundError:
            pass
    params_path = os.path.join(folder, PARAMS_FILE)
    write_text(params_path, json.dumps({"name": spec["name"], "params": spec["params"]},
                                       indent=1) + "\n")
    threads = str(int(spec["threads"]))
    env = dict(os.environ)
    env.update({RUN_ENV: params_path, "NUMBA_NUM_THREADS": threads, "OMP_NUM_THREADS": threads,
                "OPENBLAS_NUM_THREADS": threads, "MKL_NUM_THREADS": threads,
                "PYTHONUNBUFFERED": "1", "MULTIGRAIN_PROGRESS": "0",
                "PYTHONPATH": _child_pythonpath()})
    log_path = os.path.join(folder, LOG_FILE)
    timeout = spec.get("timeout")
    started = _utc_now()
    t0 = time.perf_counter()
    timed_out = False
    with open(log_path, "wb") as log:
        proc = subprocess.Popen([sys.executable, "-m", "multigrain._runscript", spec["script"]],
                                cwd=folder, env=env, stdin=subprocess.DEVNULL, stdout=log,
                                stderr=subprocess.STDOUT, start_new_session=True)
        try:
            code = proc.wait(timeout)
        except subprocess.TimeoutExpired:
            timed_out = True
            _kill_group(proc)
            code = proc.wait()
        except BaseException:                      # the worker is being stopped
            _kill_group(proc)
            proc.wait()
            raise
    wall = time.perf_counter() - t0
    results = _read_json(os.path.join(folder, RESULTS_FILE))
    traceback_text = None
    try:
        with open(os.path.join(folder, TRACEBACK_FILE), encoding="utf-8") as handle:
            traceback_text = handle.read()
    except OSError:
        pass
    error = None
    if timed_out:
        error = f"timed out after {timeout:g} s (killed)"
        traceback_text = (traceback_text or "") + f"{error}; end of the log:\n{_log_tail(log_path)}"
    elif code != 0 and traceback_text:
        lines = [ln for ln in traceback_text.strip().splitlines() if ln.strip()]
        error = lines[-1].strip() if lines else f"exit status {code}"
    elif code != 0:
        how = (f"killed by signal {-code}" if code < 0 else f"exited with status {code}")
        error = f"{how} without a Python traceback (os._exit, a crash or a signal)"
        traceback_text = f"{error}; end of the log:\n{_log_tail(log_path)}"
    elif results is None and os.path.exists(os.path.join(folder, RESULTS_FILE)):
        error = f"{RESULTS_FILE} is not readable JSON"
    status = {
        "name": spec["name"],
        "status": "ok" if error is None else "failed",
        "exit_code": code,
        "wall_time_s": wall,
        "started": started,
        "finished": _utc_now(),
        "host": socket.gethostname(),
        "params": spec["params"],
        "results": results if isinstance(results, dict) else {},
        "error": error,
        "traceback": traceback_text,
    }
    write_text(os.path.join(folder, STATUS_FILE), json.dumps(status, indent=1) + "\n")
    return status


def _complete(folder: str, run: Run) -> dict | None:
    """The stored status of `run` if it is ok and complete, else None."""
    status = _read_json(os.path.join(folder, STATUS_FILE))
    if not isinstance(status, dict) or status.get("status") != "ok":
        return None
    if status.get("params") != run.params:
        return None
    results = _read_json(os.path.join(folder, RESULTS_FILE))
    stored = status.get("results") or {}
    if stored and results != stored:
        return None
    return status


# --- the scheduler -----------------------------------------------------------------------------

def _check_address(address: str) -> None:
    scheme, sep, rest = address.partition("://")
    if not sep or scheme not in ("tcp", "tls", "ws", "wss", "inproc"):
        raise BatchError(f"scheduler: expected an address like 'tcp://host:8786', got "
                         f"{address!r}")
    if scheme == "inproc":
        return
    host, colon, port = rest.rpartition(":")
    if not colon or not host or not (port.isdigit() and 1 <= int(port) <= 65535):
        raise BatchError(f"scheduler address {address!r} needs a host and a port in "
                         f"[1, 65535] ('tcp://host:8786')")


# --- the summary -------------------------------------------------------------------------------

def _result_columns(statuses: list) -> list[str]:
    names: list[str] = []
    for status in statuses:
        for key in (status or {}).get("results", {}) or {}:
            if key not in names:
                names.append(key)
    return names


def _rows(declared: dict, runs: list[Run], statuses: dict):
    results = _result_columns([statuses.get(r.name) for r in runs])
    rows = []
    for run in runs:
        status = statuses.get(run.name) or {}
        row = {"name": run.name, "status": status.get("status", "pending"),
               "exit_code": status.get("exit_code"), "wall_time_s": status.get("wall_time_s"),
               "error": status.get("error") or ""}
        rows.append((row, dict(run.params), dict(status.get("results") or {})))
    return results, rows


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _column_array(values: list):
    """A NumPy array for an HDF5 column: bool, int64, float64 (NaN for missing) or text."""
    import numpy as np

    present = [v for v in values if v is not None]
    if present and all(type(v) is bool for v in present) and len(present) == len(values):
        return np.array(values, dtype=bool)
    if present and all(type(v) is int for v in present) and len(present) == len(values):
        return np.array(values, dtype=np.int64)
    if all(type(v) in (int, float) for v in present):
        return np.array([math.nan if v is None else float(v) for v in values], dtype=np.float64)
    return np.array(["" if v is None else str(v) for v in values], dtype=object)


def write_summary(out: str, declared: dict, runs: list[Run], statuses: dict, *,
                  script: str = "", table: str = "") -> tuple[str, str]:
    """Write ``<out>/summary.csv`` and ``<out>/summary.h5`` atomically.

    Parameters
    ----------
    out : str
        Output folder of the batch.
    declared : dict
        Declared parameters and their defaults (column order).
    runs : list of Run
        The table's runs (row order).
    statuses : dict
        ``{name: status}``; a run without one is ``pending``.
    script, table : str, optional
        Stored as attributes of the HDF5 file.

    Returns
    -------
    (str, str)
        Paths of the CSV and HDF5 files.
    """
    import h5py

    from coupling.io.atomic import atomic_write, write_text

    result_names, rows = _rows(declared, runs, statuses)
    param_names = list(declared)
    header = list(FIXED_COLUMNS) + param_names
    header += [f"result.{r}" if r in header else r for r in result_names]
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    for fixed, par, res in rows:
        writer.writerow([_cell(fixed[c]) for c in FIXED_COLUMNS]
                        + [_cell(par.get(p)) for p in param_names]
                        + [_cell(res.get(r)) for r in result_names])
    csv_path = os.path.join(out, "summary.csv")
    write_text(csv_path, buffer.getvalue())
    h5_path = os.path.join(out, "summary.h5")
    text = h5py.string_dtype()
    with atomic_write(h5_path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["script"] = script
            f.attrs["table"] = table
            f.attrs["n_runs"] = len(rows)
            for column in FIXED_COLUMNS:
                data = _column_array([fixed[column] for fixed, _, _ in rows])
                f.create_dataset(column, data=data, dtype=text if data.dtype == object else None)
            for group, names, index in (("params", param_names, 1), ("results", result_names, 2)):
                g = f.create_group(group)
                for name in names:
                    data = _column_array([row[index].get(name) for row in rows])
                    g.create_dataset(name, data=data,
                                     dtype=text if data.dtype == object else None)
    return csv_path, h5_path


# --- the batch ---------------------------------------------------------------------------------

def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def _acquire_lock(out: str) -> str:
    from coupling.io.atomic import write_text

    path = os.path.join(out, LOCK_FILE)
    try:
        with open(path, encoding="utf-8") as handle:
            pid = int(handle.read().strip() or 0)
    except (OSError, ValueError):
        pid = 0
    if pid > 0 and pid != os.getpid() and _pid_alive(pid):
        raise BatchError(f"another multigrain batch (process {pid}) is writing to {out!r}; wait "
                         f"for it to end (or remove {path!r} if that process is not a batch)")
    write_text(path, f"{os.getpid()}\n")
    return path


def _usable_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:                        # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _progress_enabled(progress) -> bool:
    if progress is not None:
        return bool(progress)
    return sys.stderr.isatty() and os.environ.get("MULTIGRAIN_PROGRESS", "1") != "0"


def _check_number(name: str, value, *, integer: bool, allow_none: bool = True):
    if value is None and allow_none:
        return None
    ok = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
    if integer:
        ok = ok and value == int(value) and value >= 1
    else:
        ok = ok and value > 0
    if not ok:
        what = "an integer >= 1" if integer else "a number of seconds > 0"
        raise BatchError(f"{name} must be {what}, got {value!r}")
    return int(value) if integer else float(value)


def run_batch(script: str, table: str, out: str | None = None, *, workers: int | None = None,
              scheduler: str | None = None, connect_timeout: float = 10.0,
              threads_per_run: int = 1, resume: bool = False, timeout: float | None = None,
              client=None, progress: bool | None = None) -> BatchReport:
    """Run `script` once per row of `table` on Dask; write the run folders and the summary.

    Parameters
    ----------
    script : str
        Python script declaring its parameters with :func:`multigrain.params`.
    table : str
        CSV or TOML table of parameter sets (module docstring).
    out : str, optional
        Output folder (default ``batch-<script stem>`` in the working directory).
    workers : int, optional
        Worker processes of the local cluster, one thread each (default: the
        usable CPUs divided by `threads_per_run`, at most the number of runs).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``) instead.
    connect_timeout : float, optional
        Seconds [s] the scheduler has to answer (default 10).
    threads_per_run : int, optional
        Numba (and BLAS/OpenMP) threads of each run (default 1).
    resume : bool, optional
        Skip the runs that are ok and complete (module docstring).
    timeout : float, optional
        Seconds [s] a run may take before it is killed and recorded as failed.
    client : distributed.Client, optional
        Use this client (not closed here) instead of `workers`/`scheduler`.
    progress : bool, optional
        Progress bar on stderr (tqdm: done, running, failed, ETA); default:
        when stderr is a terminal and ``MULTIGRAIN_PROGRESS`` is not ``0``.

    Returns
    -------
    BatchReport

    Raises
    ------
    BatchError
        For a bad script, table or option, before any run starts.
    ConnectionError
        If the scheduler does not answer within `connect_timeout`.
    """
    t_start = time.perf_counter()
    workers = _check_number("workers", workers, integer=True)
    threads_per_run = _check_number("threads_per_run", threads_per_run, integer=True,
                                    allow_none=False)
    timeout = _check_number("timeout", timeout, integer=False)
    connect_timeout = _check_number("connect_timeout", connect_timeout, integer=False,
                                    allow_none=False)
    if scheduler is not None and workers is not None:
        raise BatchError("give either workers (a local cluster) or a scheduler address, not both")
    declared, runs = plan_runs(script, table)
    if scheduler is not None and client is None:
        _check_address(scheduler)
        probe_scheduler(scheduler, connect_timeout)
    script_abs = os.path.abspath(script)
    if out is None:
        out = f"batch-{os.path.splitext(os.path.basename(script))[0]}"
    out_abs = os.path.abspath(out)
    if os.path.exists(out_abs) and not os.path.isdir(out_abs):
        raise BatchError(f"output folder {out!r} exists and is not a folder")
    os.makedirs(out_abs, exist_ok=True)
    lock = _acquire_lock(out_abs)
    try:
        statuses: dict = {}
        todo, skipped = [], []
        for run in runs:
            stored = _complete(os.path.join(out_abs, run.name), run) if resume else None
            if stored is not None:
                statuses[run.name] = stored
                skipped.append(run.name)
            else:
                todo.append(run)
        if skipped:
            logger.info("resume: %d of %d runs complete, skipped", len(skipped), len(runs))
        report = BatchReport(out=out, statuses=statuses, ran=[r.name for r in todo],
                             skipped=skipped)

        def summary():
            write_summary(out_abs, declared, runs, statuses, script=script_abs,
                          table=os.path.abspath(table))

        try:
            if todo:
                _execute(todo, out_abs, script_abs, statuses, summary, client=client,
                         workers=workers, scheduler=scheduler, connect_timeout=connect_timeout,
                         threads_per_run=threads_per_run, timeout=timeout,
                         progress=_progress_enabled(progress))
        finally:                              # also when interrupted: what has ended so far
            summary()
    finally:
        try:
            os.remove(lock)
        except OSError:
            pass
    report.statuses = {run.name: statuses.get(run.name) for run in runs}
    report.wall_time_s = time.perf_counter() - t_start
    return report


def _execute(todo, out_abs, script_abs, statuses, summary, *, client, workers, scheduler,
             connect_timeout, threads_per_run, timeout, progress) -> None:
    """Submit the runs of `todo`, record their statuses as they end, keep the summary current."""
    from distributed import Client, LocalCluster, as_completed
    from tqdm import tqdm

    own_cluster = own_client = None
    if client is None:
        if scheduler is not None:
            try:
                client = own_client = Client(scheduler, timeout=connect_timeout)
            except (OSError, TimeoutError) as error:
                raise ConnectionError(f"cannot reach the Dask scheduler at {scheduler!r} within "
                                      f"{connect_timeout:g} s: {type(error).__name__}: {error}"
                                      ) from None
        else:
            n = workers or max(1, _usable_cpus() // threads_per_run)
            n = min(n, len(todo))
            own_cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", silence_logs=logging.ERROR)
            client = own_client = Client(own_cluster)
    try:
        slots = max(1, sum(client.nthreads().values()))
        by_key = {}
        futures = []
        for run in todo:
            spec = {"name": run.name, "folder": os.path.join(out_abs, run.name),
                    "script": script_abs, "params": run.params, "threads": threads_per_run,
                    "timeout": timeout}
            future = client.submit(execute_run, spec, pure=False, retries=0,
                                   key=f"multigrain-run-{run.name}-{os.getpid()}-{time.time_ns()}")
            by_key[future.key] = run
            futures.append(future)
        n_failed = 0
        last_summary = time.monotonic()
        bar = tqdm(total=len(todo), unit="run", desc="batch", file=sys.stderr,
                   disable=not progress, dynamic_ncols=True, mininterval=0.5)
        try:
            pending = len(futures)
            bar.set_postfix_str(f"running {min(pending, slots)}, failed 0")
            for future in as_completed(futures):
                run = by_key[future.key]
                try:
                    status = future.result()
                except Exception as error:          # noqa: BLE001 - the worker was lost
                    status = {"name": run.name, "status": "failed", "exit_code": None,
                              "wall_time_s": None, "params": run.params, "results": {},
                              "error": f"the Dask task failed: {type(error).__name__}: {error}",
                              "traceback": None}
                statuses[run.name] = status
                pending -= 1
                if status.get("status") != "ok":
                    n_failed += 1
                    logger.info("run %s failed: %s", run.name, status.get("error"))
                bar.update(1)
                bar.set_postfix_str(f"running {min(pending, slots)}, failed {n_failed}")
                if time.monotonic() - last_summary > _SUMMARY_EVERY:
                    summary()
                    last_summary = time.monotonic()
        except BaseException:
            client.cancel(futures)
            raise
        finally:
            bar.close()
    finally:
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()
