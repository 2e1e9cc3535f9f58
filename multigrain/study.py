"""What a study script sees of a batch: its parameters, its folder, its results.

Contract
--------
A script run by ``multigrain batch SCRIPT.py TABLE`` (:mod:`multigrain.batch`)
declares its parameters once, with their defaults, and declares its result
scalars::

    import multigrain

    p = multigrain.params(n=200, friction=0.3, law="hertz", smooth=False)
    out = multigrain.output_dir()
    ...
    multigrain.result(porosity=phi, steps=n_steps)

One documented channel brings a table row to the run: the batch worker starts
the script as a Python process of its own with the environment variable
``MULTIGRAIN_RUN`` naming the JSON file ``<run folder>/params.json``, which
holds ``{"name": <run name>, "params": {<column>: <value>, ...}}`` (the row's
values, already converted to the types of the defaults). The process's working
directory is the run folder. Without ``MULTIGRAIN_RUN`` (``python SCRIPT.py``,
``multigrain run SCRIPT.py``) the script gets its defaults and writes to
``results/``.

- :func:`params` returns a :class:`Params`, a read-only mapping with attribute
  access (``p.n``, ``p["n"]``). Each value has the type of its default: int,
  float, bool or str (:func:`convert` says how text becomes each type).
- :func:`output_dir` is the run folder in a batch, else ``results`` (relative
  to the working directory); created if missing.
- :func:`result` stores result scalars (int, float, bool, str; NumPy scalars
  are accepted) in ``<output_dir>/results.json``, written atomically
  (:mod:`coupling.io.atomic`); later calls add to or replace earlier keys. The
  batch collects them into its summary.

``multigrain batch`` reads the defaults from the script's source without
running it (:func:`declared_params`): the call must be
``params(name=<literal>, ...)`` (keyword arguments whose values are literal
numbers, booleans or strings, optionally negated), spelled
``multigrain.params``, ``mg.params`` after ``import multigrain as mg``, or
``params`` after ``from multigrain import params``.

This module imports only the standard library at import time.
"""
from __future__ import annotations

import ast
import json
import math
import os
from collections.abc import Iterator, Mapping

__all__ = ["Params", "params", "output_dir", "result", "convert", "check_default", "declared_params",
           "RUN_ENV", "PARAMS_FILE", "RESULTS_FILE"]

#: environment variable naming the JSON file of the run's row (set by the batch worker)
RUN_ENV = "MULTIGRAIN_RUN"
#: file of the run's row in its folder
PARAMS_FILE = "params.json"
#: file of the run's result scalars in its folder
RESULTS_FILE = "results.json"
#: the types a parameter default may have
_TYPES = (bool, int, float, str)
_TRUE = frozenset({"true", "yes", "on", "1"})
_FALSE = frozenset({"false", "no", "off", "0"})

_results: dict = {}


class Params(Mapping):
    """Read-only mapping of a run's parameters with attribute access.

    ``p["friction"]`` and ``p.friction`` are the same value; iteration follows
    the order of the declaration. Assignment is refused.
    """

    __slots__ = ("_values",)

    def __init__(self, values: Mapping):
        object.__setattr__(self, "_values", dict(values))

    def __getitem__(self, key):
        try:
            return self._values[key]
        except KeyError:
            raise KeyError(f"no parameter {key!r}; the declared ones are "
                           f"{sorted(self._values)}") from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __getattr__(self, name):
        values = object.__getattribute__(self, "_values")
        try:
            return values[name]
        except KeyError:
            raise AttributeError(f"no parameter {name!r}; the declared ones are "
                                 f"{sorted(values)}") from None

    def __setattr__(self, name, value):
        raise AttributeError(f"parameters are read-only (tried to set {name!r})")

    def __reduce__(self):
        return (Params, (self._values,))

    def __repr__(self) -> str:
        inner = ", ".join(f"{k}={v!r}" for k, v in self._values.items())
        return f"Params({inner})"


def _type_name(default) -> str:
    return type(default).__name__


def check_default(name: str, default) -> None:
    """Raise TypeError unless `default` is an int, float, bool or str."""
    if type(default) not in _TYPES:
        raise TypeError(f"parameter {name!r}: the default must be an int, float, bool or "
                        f"str, got {default!r} ({type(default).__name__})")


def convert(name: str, value, default):
    """Convert a table value to the type of the parameter's default.

    Parameters
    ----------
    name : str
        Parameter name (for the message).
    value : int, float, bool or str
        The table's value: text from a CSV cell, or a TOML value.
    default : int, float, bool or str
        The declared default; its type is the target type.

    Returns
    -------
    int, float, bool or str
        int: an int, a float with an integral value, or text of an integer
        (``"12"``); float: a number or text of one (``"1e-3"``, ``"inf"``);
        bool: a bool, 0/1, or ``true/false/yes/no/on/off/1/0`` in any case;
        str: text as it is, a number as ``str(number)``.

    Raises
    ------
    ValueError
        Naming the parameter, the value and the type, if it does not convert.
    """
    target = type(default)
    check_default(name, default)
    bad = ValueError(f"parameter {name!r}: {value!r} does not convert to {target.__name__} "
                     f"(the type of its default {default!r})")
    if target is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, int) and value in (0, 1):
            return bool(value)
        if isinstance(value, str):
            text = value.strip().lower()
            if text in _TRUE:
                return True
            if text in _FALSE:
                return False
        raise bad
    if target is int:
        if isinstance(value, bool):
            raise bad
        if isinstance(value, int):
            return value
        if isinstance(value, float):
            if math.isfinite(value) and value == int(value):
                return int(value)
            raise bad
        if isinstance(value, str):
            try:
                return int(value.strip())
            except ValueError:
                raise bad from None
        raise bad
    if target is float:
        if isinstance(value, bool):
            raise bad
        if isinstance(value, (int, float)):
            return float(value)
        if isinstance(value, str):
            try:
                return float(value.strip())
            except ValueError:
                raise bad from None
        raise bad
    # str
    if isinstance(value, str):
        return value
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return str(value)
    raise bad


def _row() -> dict | None:
    """The run's row ``{"name", "params"}`` from ``MULTIGRAIN_RUN``, or None outside a batch."""
    path = os.environ.get(RUN_ENV)
    if not path:
        return None
    try:
        with open(path, encoding="utf-8") as handle:
            row = json.load(handle)
    except (OSError, ValueError) as error:
        raise RuntimeError(f"cannot read the run's parameters from {RUN_ENV}={path!r}: "
                           f"{error}") from None
    if not isinstance(row, dict) or not isinstance(row.get("params"), dict):
        raise RuntimeError(f"{RUN_ENV}={path!r} does not hold {{'name': ..., 'params': {{...}}}}")
    return row


def params(**defaults) -> Params:
    """Declare the script's parameters with their defaults; return this run's values.

    Parameters
    ----------
    **defaults : int, float or bool or str
        Each parameter with its default, which fixes its type. For
        ``multigrain batch`` the defaults must be literals in the call (see
        the module docstring).

    Returns
    -------
    Params
        In a batch, the defaults updated with the run's row (converted with
        :func:`convert`); otherwise the defaults.

    Raises
    ------
    TypeError
        If a default is not an int, float, bool or str.
    ValueError
        If the run's row names a parameter that is not declared, or a value
        does not convert to the type of its default.
    """
    for name, default in defaults.items():
        check_default(name, default)
    values = dict(defaults)
    row = _row()
    if row is not None:
        unknown = [k for k in row["params"] if k not in defaults]
        if unknown:
            raise ValueError(f"the batch table sets {unknown}, which this script does not declare "
                             f"in params(...); declared: {sorted(defaults)}")
        for name, value in row["params"].items():
            values[name] = convert(name, value, defaults[name])
    return Params(values)


def output_dir() -> str:
    """The folder for this run's output files, created if missing.

    Returns
    -------
    str
        In a batch, the run's own folder (absolute path, also the working
        directory of the run); otherwise ``"results"``, relative to the
        working directory.
    """
    path = os.environ.get(RUN_ENV)
    folder = os.path.dirname(os.path.abspath(path)) if path else "results"
    os.makedirs(folder, exist_ok=True)
    return folder


def _scalar(name: str, value):
    """A JSON-ready int, float, bool or str (NumPy scalars via ``.item()``)."""
    if type(value) not in _TYPES and hasattr(value, "item") and getattr(value, "ndim", 0) == 0:
        value = value.item()
    if type(value) not in _TYPES:
        raise TypeError(f"result {name!r} must be an int, float, bool or str scalar, got "
                        f"{value!r} ({type(value).__name__})")
    return value


def result(**scalars) -> None:
    """Declare result scalars of this run (written at once, atomically).

    Parameters
    ----------
    **scalars : int, float, bool or str
        Named values (NumPy scalars and 0-d arrays are accepted). A name given
        again replaces the earlier value.

    Raises
    ------
    TypeError
        If a value is not such a scalar (the file is then left as it was).

    Notes
    -----
    All values declared so far by this process are written to
    ``<output_dir()>/results.json`` with :func:`coupling.io.atomic.write_text`,
    so a reader sees the previous complete file or the new one. Non-finite
    floats are written as ``NaN``/``Infinity`` (Python's JSON).
    """
    from coupling.io.atomic import write_text

    checked = {name: _scalar(name, value) for name, value in scalars.items()}
    _results.update(checked)
    path = os.path.join(output_dir(), RESULTS_FILE)
    write_text(path, json.dumps(_results, indent=1) + "\n")


# --- reading the declaration from the source ------------------------------------------------

def _params_calls(tree: ast.AST) -> list[ast.Call]:
    """The calls of ``multigrain.params`` in `tree`, by the names imports bind."""
    modules, functions = {"multigrain"}, set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == "multigrain":
                    modules.add(alias.asname or "multigrain")
        elif isinstance(node, ast.ImportFrom) and node.module == "multigrain" and node.level == 0:
            for alias in node.names:
                if alias.name == "params":
                    functions.add(alias.asname or "params")
    calls = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        func = node.func
        if isinstance(func, ast.Name) and func.id in functions:
            calls.append(node)
        elif (isinstance(func, ast.Attribute) and func.attr == "params"
              and isinstance(func.value, ast.Name) and func.value.id in modules):
            calls.append(node)
    return calls


def declared_params(path: str) -> dict | None:
    """The parameters a script declares, read from its source without running it.

    Parameters
    ----------
    path : str
        Python script.

    Returns
    -------
    dict or None
        ``{name: default}`` of its ``multigrain.params(...)`` call, or None
        if it makes none.

    Raises
    ------
    ValueError
        Naming the line, if the script does not parse, calls ``params`` more
        than once with different declarations, passes positional or ``**``
        arguments, or a default that is not a literal int, float, bool or str.
    """
    with open(path, "rb") as handle:
        source = handle.read()
    try:
        tree = ast.parse(source, filename=path)
    except SyntaxError as error:
        raise ValueError(f"script {path!r} does not parse: {error.msg} (line {error.lineno})"
                         ) from None
    found = None
    for call in _params_calls(tree):
        where = f"{path}:{call.lineno}"
        if call.args:
            raise ValueError(f"{where}: params() takes keyword arguments only "
                             f"(name=default), got {len(call.args)} positional")
        declared = {}
        for keyword in call.keywords:
            if keyword.arg is None:
                raise ValueError(f"{where}: params(**...) cannot be read without running the "
                                 f"script; write each default as name=<literal>")
            try:
                value = ast.literal_eval(keyword.value)
            except ValueError:
                raise ValueError(f"{where}: the default of parameter {keyword.arg!r} must be a "
                                 f"literal number, bool or string (multigrain batch reads it "
                                 f"without running the script), got "
                                 f"{ast.get_source_segment(source.decode('utf-8', 'replace'), keyword.value)!r}"
                                 ) from None
            try:
                check_default(keyword.arg, value)
            except TypeError as error:
                raise ValueError(f"{where}: {error}") from None
            declared[keyword.arg] = value
        if found is not None and found != declared:
            raise ValueError(f"{where}: params() is called more than once with different "
                             f"parameters; declare them in one call")
        found = declared
    return found
