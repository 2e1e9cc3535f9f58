"""Which optional components of multigrain are usable on this machine, and why not.

Contract
--------
:func:`optional_components` probes each component once and returns one
:class:`Component` per row of ``multigrain info``: its name, whether it is usable,
a detail (the version, or the reason it is not usable and how to get it) and what
it is for. Nothing is printed here (the command line prints). The probes are cheap:
a module is imported only where importing is the test (CHOLMOD, a compiled extension
that may fail to load its library) or gives the answer (matplotlib's backend); the
Python packages are found on the path and their installed version read, not imported
(importing scikit-fem or Dask's ``distributed`` alone takes a second or more);
OpenFOAM's programs are looked up on ``PATH``; pyvista's off-screen rendering is tried
in a child process with a time-out, started first so that it runs while the others are
probed, and a broken graphics stack can neither hang nor crash ``multigrain info``.
"""
from __future__ import annotations

import dataclasses
import importlib
import importlib.metadata
import importlib.util
import os
import shutil
import subprocess
import sys

__all__ = ["Component", "optional_components"]

#: seconds the off-screen render check of pyvista may take
RENDER_TIMEOUT = 20.0

_RENDER_CHECK = """\
import pyvista
plotter = pyvista.Plotter(off_screen=True, window_size=(64, 64))
plotter.add_mesh(pyvista.Sphere(), color="white")
image = plotter.screenshot(return_img=True)
plotter.close()
print("blank" if image.min() == image.max() else "ok")
"""


@dataclasses.dataclass(frozen=True)
class Component:
    """One optional component.

    Attributes
    ----------
    name : str
        What it is ("scikit-fem", "OpenFOAM solvers", ...).
    usable : bool or None
        Whether multigrain can use it here; None: not checked (pyvista's off-screen
        rendering with ``render=False``).
    detail : str
        The version (and where it was found), or why it is not usable and how to get it.
    used_for : str
        What multigrain does with it.
    """

    name: str
    usable: bool | None
    detail: str
    used_for: str


def _version(distribution: str, module=None) -> str:
    """Installed version of ``distribution`` (else ``module.__version__``, else "unknown")."""
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return str(getattr(module, "__version__", "unknown"))


def _imported(module_name: str, distribution: str, install: str) -> tuple[bool, str]:
    """Import ``module_name``: (True, version) or (False, the reason and ``install``)."""
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        if getattr(error, "name", None) == module_name.split(".")[0]:
            return False, f"not installed ({install})"
        return False, f"does not import: {error} ({install})"
    except Exception as error:          # a compiled extension failing to load its library
        return False, f"does not import: {type(error).__name__}: {error} ({install})"
    return True, _version(distribution, module)


def _found(module_name: str, distribution: str, install: str) -> tuple[bool, str]:
    """``module_name`` found on the path (not imported): (True, version) or (False, why)."""
    try:
        spec = importlib.util.find_spec(module_name)
    except (ImportError, ValueError) as error:
        return False, f"cannot be found: {error} ({install})"
    if spec is None:
        return False, f"not installed ({install})"
    return True, _version(distribution)


def _scikit_fem() -> Component:
    ok, detail = _found("skfem", "scikit-fem", "pip install scikit-fem")
    return Component("scikit-fem", ok, detail, "FEM and FEM x DEM (fem/)")


def _dask() -> Component:
    ok_dask, dask = _found("dask", "dask", "pip install dask")
    ok_dist, dist = _found("distributed", "distributed", "pip install distributed")
    detail = f"dask {dask}, distributed {dist}" if ok_dask and ok_dist else (
        f"dask: {dask}; distributed: {dist}")
    return Component("dask / distributed", ok_dask and ok_dist, detail,
                     "parallel Gauss points of FEM x DEM, multigrain batch")


def _foamlib() -> Component:
    ok, detail = _found("foamlib", "foamlib", "pip install 'multigrain[openfoam]'")
    return Component("foamlib", ok, detail, "OpenFOAM case files (coupling.openfoam)")


def _openfoam() -> Component:
    found = {program: shutil.which(program) for program in ("DPMFoam", "blockMesh")}
    missing = [program for program, path in found.items() if path is None]
    if missing:
        return Component("OpenFOAM solvers", False,
                         f"{' and '.join(missing)} not on PATH (Debian: apt-get install -y openfoam)",
                         "CFD-DEM with DPMFoam (coupling.openfoam)")
    detail = ", ".join(f"{program} {path}" for program, path in found.items())
    try:
        from coupling.openfoam.case import OpenFOAMNotFoundError, find_project_dir
    except ImportError as error:      # pragma: no cover - a broken checkout
        return Component("OpenFOAM solvers", False, f"coupling.openfoam does not import: {error}",
                         "CFD-DEM with DPMFoam (coupling.openfoam)")
    try:
        project = find_project_dir()
    except OpenFOAMNotFoundError as error:
        return Component("OpenFOAM solvers", False, f"{detail}; {error}",
                         "CFD-DEM with DPMFoam (coupling.openfoam)")
    return Component("OpenFOAM solvers", True, f"{detail} (data {project})",
                     "CFD-DEM with DPMFoam (coupling.openfoam)")


def _cholmod() -> Component:
    ok, detail = _imported("sksparse.cholmod", "scikit-sparse",
                           "pip install 'multigrain[cholmod]', needs Debian's libsuitesparse-dev")
    if not ok:
        detail += "; SciPy's SuperLU is used instead"
    return Component("CHOLMOD (scikit-sparse)", ok, detail, "faster pore-pressure factorisations (flow/)")


def _start_render_check(render: bool = True):
    """The off-screen render check of pyvista started in a child process (it runs while the
    other components are probed), or ``(False, why)`` when pyvista is not found, or
    ``(None, version)`` without ``render``."""
    ok, detail = _found("pyvista", "pyvista", "pip install pyvista")
    if not ok:
        return ok, detail
    if not render:
        return None, detail
    try:
        child = subprocess.Popen([sys.executable, "-c", _RENDER_CHECK], stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True)
    except OSError as error:
        return False, f"{detail}, render check not started: {error}"
    return child, detail


def _pyvista(started, render_timeout: float) -> Component:
    """The verdict of the render check of :func:`_start_render_check`."""
    used_for = "3-D snapshots rendered off-screen (PNG)"
    child, version = started
    if child is False:
        return Component("pyvista (off-screen)", False, version, used_for)
    if child is None:
        return Component("pyvista (off-screen)", None, f"{version}, off-screen rendering not checked",
                         used_for)
    try:
        stdout, stderr = child.communicate(timeout=render_timeout)
    except subprocess.TimeoutExpired:
        child.kill()
        child.communicate()
        return Component("pyvista (off-screen)", False,
                         f"{version}, but an off-screen render took more than {render_timeout:g} s", used_for)
    result = stdout.strip().splitlines()
    if child.returncode == 0 and result and result[-1] == "ok":
        return Component("pyvista (off-screen)", True, f"{version}, off-screen rendering works", used_for)
    if child.returncode == 0 and result and result[-1] == "blank":
        return Component("pyvista (off-screen)", False, f"{version}, but the off-screen render is blank",
                         used_for)
    last = (stderr.strip().splitlines() or ["no message"])[-1]
    return Component("pyvista (off-screen)", False,
                     f"{version}, but off-screen rendering fails (exit status {child.returncode}: {last}; "
                     "on a machine without a display install OSMesa or EGL builds of VTK, or xvfb)",
                     used_for)


def _display() -> bool:
    """Whether a display is at hand (a desktop system, or an X11/Wayland display)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _matplotlib() -> Component:
    used_for = "plots: live where a display exists, else PNG files"
    ok, detail = _imported("matplotlib", "matplotlib", "pip install matplotlib")
    if not ok:
        return Component("matplotlib", False, detail, used_for)
    import matplotlib

    # the backend as configured, without resolving an automatic choice (which would import
    # pyplot and a GUI toolkit)
    getter = getattr(matplotlib.rcParams, "_get_backend_or_none", None)
    backend = getter() if callable(getter) else dict.__getitem__(matplotlib.rcParams, "backend")
    if backend is None or str(backend).startswith("<"):
        backend = ("automatic (an interactive one: a display is set)" if _display()
                   else "automatic (Agg: no display, plots are written as PNG)")
    return Component("matplotlib", True, f"{detail}, backend {backend}", used_for)


def _mpi4py() -> Component:
    ok, detail = _found("mpi4py", "mpi4py", "pip install mpi4py, needs an MPI library")
    return Component("mpi4py", ok, detail, "MPI-launched Dask clusters (dask-mpi); multigrain needs no MPI")


def optional_components(render_timeout: float = RENDER_TIMEOUT, *, render: bool = True) -> list[Component]:
    """Probe every optional component.

    Parameters
    ----------
    render_timeout : float
        Seconds the off-screen render check of pyvista may take (only when pyvista is
        installed), > 0.
    render : bool
        Try an off-screen render with pyvista (a child process: seconds); False: report
        pyvista's version only (``usable`` None).

    Returns
    -------
    list of Component
        scikit-fem, dask / distributed, foamlib, OpenFOAM solvers (``DPMFoam`` and
        ``blockMesh`` on ``PATH`` and OpenFOAM's data folder), CHOLMOD, pyvista with
        off-screen rendering, matplotlib and its backend, mpi4py; in this order.

    Raises
    ------
    ValueError
        ``render_timeout`` is not a number > 0.
    TypeError
        ``render`` is not a bool.
    """
    if isinstance(render_timeout, bool) or not isinstance(render_timeout, (int, float)) \
            or not render_timeout > 0:
        raise ValueError(f"render_timeout must be a number of seconds > 0, got {render_timeout!r}")
    if not isinstance(render, bool):
        raise TypeError(f"render must be True or False, got {render!r}")
    started = _start_render_check(render)          # runs while the others are probed
    try:
        first = [_scikit_fem(), _dask(), _foamlib(), _openfoam(), _cholmod()]
        last = [_matplotlib(), _mpi4py()]
    except BaseException:
        if started[0] not in (False, None):
            started[0].kill()
            started[0].communicate()
        raise
    return first + [_pyvista(started, float(render_timeout))] + last
