"""Command-line entry point ``multigrain``.

Contract
--------
``multigrain run SCRIPT.py [--threads N] [ARGS ...]``
    Run a Python script as ``__main__`` with ``sys.argv == [SCRIPT.py, *ARGS]``,
    its folder first on ``sys.path`` (as ``python SCRIPT.py`` does). With
    ``--threads N``, given as the first argument after the script or before it
    (``multigrain run --threads N SCRIPT.py ARGS``, which passes a later
    ``--threads`` on to the script), the Numba thread count is set to ``N``
    before the script starts: if Numba's thread pool has not been launched yet,
    ``NUMBA_NUM_THREADS`` is set to ``N`` too, so the pool has exactly ``N``
    threads and child processes inherit the setting. ``N`` must lie in
    ``[1, numba.config.NUMBA_NUM_THREADS]``.
``multigrain --version``
    Print the installed version of multigrain.
``multigrain COMMAND ...`` for the other commands
    Each is a module of :mod:`multigrain.commands` (see there for the shape of
    one); ``multigrain --help`` lists them.
``multigrain info``
    Print the versions of multigrain and its main dependencies, the Numba
    thread settings, threading layer and cache folder, and every optional
    component with whether it is usable here, and why not
    (:func:`multigrain.components.optional_components`); ``--no-render`` skips
    the off-screen render check of pyvista.
``multigrain permeability PACKING.txt --box X0 Y0 Z0 X1 Y1 Z1 [--axis y] [--viscosity MU]``
    Darcy permeability [m²] of a frozen sphere packing in the box
    (:func:`flow.permeability`: 1 Pa on the ``lo`` face of the axis, 0 on its
    ``hi`` face, the other faces no-flow). ``PACKING.txt`` holds one sphere per
    row, ``x y z r`` [m], whitespace separated; ``#`` starts a comment, blank
    lines are skipped. Prints the permeability, the porosity and the numbers
    of spheres and pores. A packing outside the range of the flow model
    (:mod:`flow.validity`: porosity above 0.8, no percolation, flow mostly
    through throats wider than the spheres) is an error; a loose one (porosity
    above 0.5, or a quarter of the flow through such throats) gets a warning
    on stderr.

Errors in the command line (unknown command, a script or packing file that is
missing, a folder, unreadable, binary or not decodable text, a malformed
packing row, bad box, bad thread count) exit with status 2 and a message on
stderr that says which, like every ``argparse`` error. ``python -m multigrain``
is the same as ``multigrain``. Negative ``--box`` values are given in decimal
notation (``-0.01``): ``argparse`` reads ``-1e-2`` as an option.
"""
from __future__ import annotations

import argparse
import codecs
import importlib
import io
import os
import platform
import runpy
import sys
import tokenize
from collections.abc import Sequence

_DEPENDENCIES = ("numpy", "scipy", "numba", "h5py", "meshio")
#: bytes of a file inspected to tell text from binary
_SNIFF_BYTES = 1 << 20


def _multigrain_version() -> str:
    """Installed version of the ``multigrain`` distribution, or ``"unknown"``."""
    from multigrain import __version__

    return __version__


def _module_version(name: str) -> str:
    """``__version__`` of an importable module, or why it is not available."""
    try:
        module = importlib.import_module(name)
    except ImportError as error:
        return f"not available ({error})"
    return str(getattr(module, "__version__", "unknown"))


def _text_problem(path: str, what: str, expected: str) -> str | None:
    """Why ``path`` is not a readable text file, or None.

    ``what`` names the file in the message ("script", "packing file"),
    ``expected`` what it should be ("a Python script"). A folder, a missing or
    unreadable path, NUL bytes in the first MiB (a binary file) or bytes that
    do not decode in the file's encoding (a script's PEP 263 ``coding`` line,
    else UTF-8) are named in the message.
    """
    if os.path.isdir(path):
        return f"{what} {path!r} is a folder, not {expected}"
    if not os.path.exists(path):
        return f"{what} not found: {path!r}"
    if not os.path.isfile(path):
        return f"{what} {path!r} is not a regular file, not {expected}"
    try:
        with open(path, "rb") as handle:
            head = handle.read(_SNIFF_BYTES)
            complete = len(head) < _SNIFF_BYTES
    except OSError as error:
        return f"cannot read {what} {path!r}: {error.strerror}"
    nul = head.find(b"\0")
    if nul >= 0:
        return (f"{what} {path!r} is a binary file, not {expected} (NUL byte at offset "
                f"{nul})")
    encoding = "utf-8-sig"
    if what == "script":
        try:
            encoding, _ = tokenize.detect_encoding(io.BytesIO(head).readline)
        except SyntaxError as error:       # a bad coding line, or undecodable first lines
            if b"coding" in b"\n".join(head.splitlines()[:2]):
                return f"{what} {path!r} is not {expected}: {error}"
    try:
        codecs.getincrementaldecoder(encoding)().decode(head, final=complete)
    except UnicodeDecodeError as error:
        shown = "UTF-8" if encoding.startswith("utf-8") else encoding
        return (f"{what} {path!r} is not {expected}: it cannot be decoded as {shown} (byte "
                f"0x{error.object[error.start]:02x} at offset {error.start})")
    return None


def _build_parser() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    """The ``multigrain`` parser and its sub-parsers by command (used for errors)."""
    parser = argparse.ArgumentParser(
        prog="multigrain",
        description="multigrain: discrete element toolkit on Numba.",
    )
    parser.add_argument("--version", action="version",
                        version=f"multigrain {_multigrain_version()}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = commands.add_parser(
        "run",
        help="run a Python script, optionally with a given Numba thread count",
        description=(
            "Run SCRIPT as __main__ with sys.argv = [SCRIPT, *ARGS]. "
            "--threads may be given before SCRIPT or as the first argument after it; "
            "all other arguments, including a --threads after one given before "
            "SCRIPT, are passed to the script."
        ),
    )
    run.add_argument(
        "--threads", type=int, metavar="N", default=None,
        help="number of Numba threads, 1 <= N <= numba.config.NUMBA_NUM_THREADS",
    )
    run.add_argument("script", metavar="SCRIPT", help="path of the Python script")
    run.add_argument("args", nargs=argparse.REMAINDER, metavar="ARGS",
                     help="arguments passed to the script")

    info = commands.add_parser(
        "info",
        help="print versions, Numba threads and cache settings, optional components",
        description=("Print versions, Numba thread settings, the Numba cache folder and whether "
                     "each optional component is usable here (and why not)."),
    )
    info.add_argument("--no-render", action="store_true",
                      help="skip the off-screen render check of pyvista (a child process, seconds)")
    perm = commands.add_parser(
        "permeability",
        help="Darcy permeability of a sphere packing in a box",
        description=(
            "Darcy permeability [m^2] of the spheres in PACKING (rows 'x y z r' in m, "
            "'#' comments) in the box [X0, X1] x [Y0, Y1] x [Z0, Z1], from the pore-scale "
            "flow model of flow.permeability (1 Pa on the lo face of AXIS, 0 on its hi "
            "face, the other faces no-flow)."
        ),
    )
    perm.add_argument("packing", metavar="PACKING", help="text file of 'x y z r' rows [m]")
    perm.add_argument("--box", type=float, nargs=6, required=True,
                      metavar=("X0", "Y0", "Z0", "X1", "Y1", "Z1"),
                      help="box corners lo and hi [m]")
    perm.add_argument("--axis", choices=("x", "y", "z"), default="y",
                      help="flow direction (default y)")
    perm.add_argument("--viscosity", type=float, default=1e-3, metavar="MU",
                      help="dynamic viscosity [Pa s] (default 1e-3; k does not depend on it)")
    by_name = {"run": run, "permeability": perm}
    for name, module in _command_modules().items():
        sub = commands.add_parser(name, help=module.HELP, description=module.DESCRIPTION)
        module.add_arguments(sub)
        by_name[name] = sub
    return parser, by_name


def _command_modules() -> dict:
    """``{command: module}`` of the commands defined in :mod:`multigrain.commands`.

    Each module there defines ``COMMAND`` (its name), ``HELP`` (one line),
    ``DESCRIPTION``, ``add_arguments(parser)`` and ``main(parser, namespace)``
    returning the exit status; ``parser.error`` reports a command-line error.
    The modules are imported when the parser is built, so they import their own
    heavy dependencies (the physics packages, Dask, matplotlib) inside ``main``.
    """
    import pkgutil

    from multigrain import commands

    out = {}
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"multigrain.commands.{info.name}")
        out[module.COMMAND] = module
    return out


def read_packing(path: str) -> tuple:
    """Read sphere centres and radii from a text file of ``x y z r`` rows [m].

    Parameters
    ----------
    path : str
        Text file; ``#`` starts a comment, blank lines are skipped.

    Returns
    -------
    centers : ndarray, shape (n, 3)
        [m].
    radii : ndarray, shape (n,)
        [m].

    Raises
    ------
    FileNotFoundError
        If `path` does not exist.
    ValueError
        If `path` is a folder, a binary file or not UTF-8 text, or naming
        the line, if a row does not hold four finite numbers or a radius is
        not > 0.
    """
    import numpy as np

    if not os.path.exists(path):
        raise FileNotFoundError(f"packing file not found: {path!r}")
    problem = _text_problem(path, "packing file", "a text file of 'x y z r' rows")
    if problem is not None:
        raise ValueError(problem)
    rows = []
    with open(path, encoding="utf-8-sig") as handle:
        try:
            lines = list(handle)
        except UnicodeDecodeError as error:   # beyond the bytes _text_problem inspected
            raise ValueError(f"packing file {path!r} is not a text file of 'x y z r' rows: it "
                             f"cannot be decoded as UTF-8 (byte 0x{error.object[error.start]:02x})"
                             ) from None
        for number, line in enumerate(lines, start=1):
            text = line.split("#", 1)[0].strip()
            if not text:
                continue
            fields = text.split()
            try:
                values = [float(v) for v in fields]
            except ValueError:
                bad = next(v for v in fields if not _is_number(v))
                raise ValueError(f"{path}:{number}: expected four numbers 'x y z r', got "
                                 f"{bad!r}, not a number, in {line.strip()!r}") from None
            if len(values) != 4:
                raise ValueError(f"{path}:{number}: expected four numbers 'x y z r', got "
                                 f"{len(values)}: {line.strip()!r}")
            if not all(np.isfinite(values)):
                raise ValueError(f"{path}:{number}: values must be finite, got {line.strip()!r}")
            if values[3] <= 0.0:
                raise ValueError(f"{path}:{number}: radius must be > 0 m, got {values[3]!r}")
            rows.append(values)
    if not rows:
        raise ValueError(f"{path}: no spheres (rows 'x y z r') found")
    data = np.array(rows, dtype=np.float64)
    return data[:, :3].copy(), data[:, 3].copy()


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _permeability(parser: argparse.ArgumentParser, namespace: argparse.Namespace) -> int:
    import numpy as np

    lo, hi = np.array(namespace.box[:3]), np.array(namespace.box[3:])
    if not (np.all(np.isfinite(namespace.box)) and np.all(lo < hi)):
        parser.error(f"argument --box: need finite X0 < X1, Y0 < Y1, Z0 < Z1, "
                     f"got lo={lo.tolist()}, hi={hi.tolist()}")
    try:
        centers, radii = read_packing(namespace.packing)
    except (FileNotFoundError, ValueError) as error:
        parser.error(str(error))
    except OSError as error:                  # permission denied, I/O error ...
        parser.error(f"cannot read packing file {namespace.packing!r}: {error.strerror or error}")
    import warnings

    from flow import PackingWarning, permeability   # lazy: keeps `multigrain info` light

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", PackingWarning)
            k, out = permeability(centers, radii, lo, hi, axis=namespace.axis,
                                  viscosity=namespace.viscosity, full_output=True)
    except ValueError as error:               # spheres outside the box, not a packing ...
        parser.error(str(error))
    for warning in caught:                    # a loose packing: say so, still print k
        print(f"{parser.prog}: warning: {warning.message}", file=sys.stderr)
    network = out["network"]
    print(f"permeability k_{namespace.axis} = {float(k)!r} m^2")
    print(f"porosity {network.porosity():.6f}, {centers.shape[0]} spheres, "
          f"{network.n_pores} pores, {network.n_throats} throats")
    return 0


def _split_threads(parser: argparse.ArgumentParser, namespace: argparse.Namespace) -> None:
    """Move a ``--threads N`` that directly follows the script into ``namespace.threads``.

    Left to the script when ``--threads`` was already given before it.
    """
    args = list(namespace.args)
    if not args or namespace.threads is not None:
        return
    value = None
    if args[0] == "--threads":
        if len(args) < 2:
            parser.error("argument --threads: expected one argument")
        value, args = args[1], args[2:]
    elif args[0].startswith("--threads="):
        value, args = args[0].split("=", 1)[1], args[1:]
    if value is None:
        return
    try:
        namespace.threads = int(value)
    except ValueError:
        parser.error(f"argument --threads: invalid int value: {value!r}")
    namespace.args = args


def _set_threads(parser: argparse.ArgumentParser, n_threads: int) -> None:
    """Validate and apply a Numba thread count; ``parser.error`` (exit 2) if invalid.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        Parser used to report the error.
    n_threads : int
        Requested number of threads.

    Notes
    -----
    The upper bound is the size of Numba's thread pool,
    ``numba.config.NUMBA_NUM_THREADS`` (the ``NUMBA_NUM_THREADS`` environment
    variable, or the number of usable CPUs). Importing Numba does not launch
    the pool, so while it is not launched the environment variable and Numba's
    configuration are set to ``n_threads`` and the pool is created with exactly
    that many threads. Once launched, its size cannot change and only
    ``numba.set_num_threads`` is applied.
    """
    import numba
    from numba.np.ufunc import parallel

    limit = numba.config.NUMBA_NUM_THREADS
    if not 1 <= n_threads <= limit:
        parser.error(
            f"argument --threads: must be between 1 and {limit} "
            f"(numba.config.NUMBA_NUM_THREADS), got {n_threads}"
        )
    # `_is_initialized` is private; assume a launched pool if it ever disappears.
    if not getattr(parallel, "_is_initialized", True):
        os.environ["NUMBA_NUM_THREADS"] = str(n_threads)
        numba.config.reload_config()
    numba.set_num_threads(n_threads)


def _run(parser: argparse.ArgumentParser, namespace: argparse.Namespace) -> int:
    _split_threads(parser, namespace)
    script = namespace.script
    problem = _text_problem(script, "script", "a text Python script")
    if problem is not None:
        parser.error(problem)
    if namespace.threads is not None:
        _set_threads(parser, namespace.threads)

    saved_argv, saved_path = sys.argv, list(sys.path)
    sys.argv = [script, *namespace.args]
    sys.path.insert(0, os.path.dirname(os.path.abspath(script)))
    try:
        runpy.run_path(script, run_name="__main__")
    finally:
        sys.argv = saved_argv
        sys.path[:] = saved_path
    return 0


def _info(render: bool = True) -> int:
    rows = [
        ("multigrain", _multigrain_version()),
        ("python", f"{platform.python_version()} ({sys.executable})"),
    ]
    rows += [(name, _module_version(name)) for name in _DEPENDENCIES]
    try:
        import coupling._jit  # noqa: F401  (sets the kernel cache folder)
        import numba
    except ImportError:
        rows.append(("numba threads", "numba not available"))
    else:
        rows.append(("numba threads",
                     f"{numba.get_num_threads()} in use, "
                     f"{numba.config.NUMBA_NUM_THREADS} max (NUMBA_NUM_THREADS)"))
        requested = numba.config.THREADING_LAYER
        try:
            layer = numba.threading_layer()
        except ValueError:
            layer = "not initialised"
        rows.append(("numba threading layer", f"{layer} (requested: {requested})"))
        cache_dir = numba.config.CACHE_DIR
        rows.append(("numba cache dir",
                     cache_dir or "__pycache__ next to each module (default)"))
    from multigrain.components import optional_components

    verdict = {True: "usable", False: "not usable", None: "not checked"}
    rows += [(c.name, f"{verdict[c.usable]}: {c.detail} (for {c.used_for})")
             for c in optional_components(render=render)]
    width = max(len(key) for key, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}} : {value}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``multigrain`` command line.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name; ``sys.argv[1:]`` if omitted.

    Returns
    -------
    int
        Exit status, 0 on success.

    Raises
    ------
    SystemExit
        With status 2 on a command-line error (unknown command, a script or
        packing file that is missing, a folder, binary or not text, a
        malformed packing row, bad box,
        thread count out of range); a ``SystemExit`` raised by the script run
        with ``multigrain run`` propagates unchanged.
    """
    parser, commands = _build_parser()
    namespace = parser.parse_args(None if argv is None else list(argv))
    if namespace.command == "run":
        return _run(commands["run"], namespace)
    if namespace.command == "permeability":
        return _permeability(commands["permeability"], namespace)
    if namespace.command == "info":
        return _info(render=not namespace.no_render)
    return _command_modules()[namespace.command].main(commands[namespace.command], namespace)


if __name__ == "__main__":
    sys.exit(main())
