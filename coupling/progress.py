"""What a long run is doing: progress bars and the first-compilation notice.

Contract
--------
Every long loop of the toolkit (DEM runs, coupled runs, sample preparation,
servo and stress-control loops, injections, FEM load steps) asks :func:`bar`
for its tqdm bar, and every Numba kernel is compiled under the listener of
:func:`install_compile_notice` (installed by :mod:`coupling._jit`, which each
package with kernels imports). Part of the coupling base layer: imports no
physics package, so each of them may import it.

One switch
----------
``MULTIGRAIN_PROGRESS`` (environment variable):

* unset, empty or ``auto``: bars are shown when stderr is a terminal (or a
  Jupyter notebook's), never in a log file, a pipe, a batch run or a test;
* ``0`` (or ``off``, ``false``, ``no``): no bar anywhere;
* ``1`` (or ``on``, ``true``, ``yes``): bars on stderr even when it is not a
  terminal (e.g. to watch ``tail -f`` a log).

Each loop also takes ``progress=False`` to turn its bar off; ``progress=True``
(the default) shows it where the switch allows. Any other value of the
variable raises ``ValueError`` naming it at the first bar.

Compilation notice
------------------
When a run is about to compile kernels, :data:`COMPILE_NOTICE` is said once per
process: at the import of :mod:`coupling._jit` if the cache folder holds none of
the toolkit's kernels (the first run after installing or editing the sources:
within the first second, before Numba is imported), else at the first
compilation of a cached kernel (no compiled version in the cache, e.g. a new
argument type):

* where bars are shown (a terminal, or ``MULTIGRAIN_PROGRESS=1``), as a line
  on stderr (through :func:`tqdm.tqdm.write`, so an open bar stays intact);
* elsewhere (not a terminal, or ``MULTIGRAIN_PROGRESS=0``), as an ``INFO``
  record of the ``"coupling"`` logger only: silent unless the application
  configures logging (``logging.basicConfig(level=logging.INFO)``, a batch
  run's log), so a pipe or a test sees nothing.

Loading kernels from the cache compiles nothing and says nothing; kernels
without a cache (``cache=False``) compile in every process and are not
announced.
"""
from __future__ import annotations

import logging
import os
import sys

log = logging.getLogger("coupling")

ENV = "MULTIGRAIN_PROGRESS"
"""Name of the environment variable that switches the bars (see the module docstring)."""

COMPILE_NOTICE = "multigrain: compiling kernels (first run only, cached afterwards)"
"""The line said before the first compilation of a cached kernel in a process."""

_OFF = ("0", "off", "false", "no")
_ON = ("1", "on", "true", "yes")
_AUTO = ("", "auto")


def mode() -> str:
    """The switch ``MULTIGRAIN_PROGRESS`` read now: ``"auto"``, ``"on"`` or ``"off"``.

    Raises
    ------
    ValueError
        The variable holds another value (the message names it and the valid ones).
    """
    value = os.environ.get(ENV, "").strip().lower()
    if value in _AUTO:
        return "auto"
    if value in _OFF:
        return "off"
    if value in _ON:
        return "on"
    raise ValueError(f"{ENV} must be one of 0, 1, auto (or off/on, false/true, no/yes), "
                     f"got {os.environ[ENV]!r}")


def _interactive() -> bool:
    """Whether stderr is a terminal or a Jupyter kernel's output stream."""
    stream = sys.stderr
    if stream is None:
        return False
    try:
        if stream.isatty():
            return True
    except (AttributeError, ValueError):   # no isatty, or a closed stream
        return False
    return "ipykernel" in sys.modules and type(stream).__module__.startswith("ipykernel")


def enabled(progress: bool = True) -> bool:
    """Whether a loop called with ``progress`` shows its bar here and now.

    Parameters
    ----------
    progress : bool
        The loop's own switch; False: never.

    Returns
    -------
    bool
        ``progress`` and the environment switch allow it (``auto``: stderr is a
        terminal).

    Raises
    ------
    TypeError
        ``progress`` is not a bool (or 0, 1).
    ValueError
        ``MULTIGRAIN_PROGRESS`` holds an unknown value.
    """
    from .checks import flag

    if not flag("progress", progress):
        return False
    m = mode()
    return m == "on" or (m == "auto" and _interactive())


def bar(total, desc: str | None = None, *, unit: str = "step", progress: bool = True, **options):
    """A tqdm progress bar on stderr, or None when bars are off (:func:`enabled`).

    Parameters
    ----------
    total : int or float
        Expected total (steps, windows, seconds of simulated time, load factor).
    desc : str, optional
        Label shown before the bar.
    unit : str
        Unit of ``total`` (``"step"``, ``"window"``, ``"s"``).
    progress : bool
        The calling loop's switch.
    **options
        Further :class:`tqdm.tqdm` options (they override ``mininterval=0.5``
        and ``leave=False``).

    Returns
    -------
    tqdm.tqdm or None
        Update it with ``bar.update(n)`` outside the per-step hot loop (once per
        chunk of steps) and close it in a ``finally``; None: nothing to do.
    """
    if not enabled(progress):
        return None
    from tqdm.auto import tqdm

    settings = dict(total=total, desc=desc, unit=unit, mininterval=0.5, leave=False, file=sys.stderr,
                    disable=False)
    settings.update(options)
    return tqdm(**settings)


# --------------------------------------------------------------------------- compile notice
_state = {"installed": False, "said": False}


def say_compiling() -> bool:
    """Say :data:`COMPILE_NOTICE` if it was not said yet in this process (see the module
    docstring for where it goes); returns whether it was said now."""
    if _state["said"]:
        return False
    _state["said"] = True
    try:
        shown = enabled(True)
    except ValueError:            # a bad switch is reported by the next bar, not here
        shown = False
    if shown:
        from tqdm import tqdm

        tqdm.write(COMPILE_NOTICE, file=sys.stderr)
        sys.stderr.flush()
    else:
        log.info(COMPILE_NOTICE)
    return True


def _cached(dispatcher) -> bool:
    """Whether ``dispatcher`` keeps what it compiles in the on-disk cache."""
    from numba.core.caching import NullCache

    cache = getattr(dispatcher, "_cache", None)
    return cache is not None and not isinstance(cache, NullCache)


def install_compile_notice() -> None:
    """Listen to Numba's compilations (``numba.core.event``, kind ``"numba:compile"``,
    sent only when no cached version was found) and call :func:`say_compiling` at
    the first one of a cached kernel. Idempotent; a Numba without the event API
    gets no notice."""
    if _state["installed"]:
        return
    _state["installed"] = True
    try:
        from numba.core import event
    except ImportError:     # pragma: no cover - only with a Numba without the event API
        return

    class _CompileListener(event.Listener):
        def on_start(self, ev):
            if not _state["said"] and _cached((ev.data or {}).get("dispatcher")):
                say_compiling()

        def on_end(self, ev):
            pass

    event.register("numba:compile", _CompileListener())


__all__ = ["COMPILE_NOTICE", "ENV", "bar", "enabled", "install_compile_notice", "mode", "say_compiling"]
