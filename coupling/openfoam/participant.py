r"""The OpenFOAM participant: an unmodified DPMFoam restarted once per coupling window.

Contract
--------
:class:`OpenFOAMParticipant` owns an OpenFOAM case folder (made from the shipped
template, :func:`coupling.openfoam.case.write_template_case`, or a user's
DPMFoam case) and behaves as a :class:`coupling.field.Participant`:

- it *reads* (the others write) the particles' ``position`` [m], ``velocity``
  [m/s] and ``radius`` [m];
- it *offers* per particle ``fluid_force`` = ``drag_force`` +
  ``pressure_gradient_force`` [N] (couple it into the DEM's ``external_force``)
  and ``inside`` (1 if the particle is in the mesh, 0 if it was dropped), and
  per cell ``porosity`` [-] (DPMFoam's fluid fraction, at least ``alpha_min``:
  see *Porosity clipping*), ``fluid_velocity`` (interstitial) [m/s] and
  ``pressure`` [Pa].

One ``step(dt)`` is one coupling window (``max_dt()`` is infinite, so the
manager calls it once per window; the DEM sub-cycles)::

    drop particles outside the mesh (logged, ``inside`` = 0, force 0)
    write <t>/lagrangian/kinematicCloud (positions, U = DEM velocity, d, huge rho)
    controlDict: endTime = t + dt, deltaT = dt / n, write at the window end
    DPMFoam (timeout; exit code and log checked; on failure the case is rolled back to t)
    read alpha.<phase>, U.<phase>, p, kinematicCloud:UTrans at t + dt
    per particle: K_i from the drag law with its cell's alpha and U,
                  F_i = K_i (u_f - v_i) + K_i / sum_c(K) * (F_c - sum_c(K (u_f - v))),
                  F_c = -UTrans_c / deltaT (the force OpenFOAM applied; exact momentum balance)
                  (only in cells where UCoeff / deltaT matches sum_c(K) within 5 %, i.e. OpenFOAM
                  counted the same particles there; else F_i = K_i (u_f - v_i))
                  buoyancy -rho_f V_p g
    prune time folders but the newest ``keep_times``

Physics. DPMFoam solves the volume-averaged equations in the form where the
whole pressure gradient balances the drag (model B of Zhou et al. 2010, see
:mod:`coupling.openfoam.drag`); gravity is switched off in the OpenFOAM case
so that its pressure is the dynamic pressure and the particles it carries do
not fall within a window, and the participant adds the hydrostatic part: the
exposed pressure is ``reference_pressure + rho_f (p_OpenFOAM + g . (x - x_ref))``
and the pressure-gradient force is the buoyancy ``-rho_f V_p g``. OpenFOAM's
particles have a density of 1e12 kg/m^3, so it carries them at the DEM velocity
without changing it; its drag (``ErgunWenYuDrag`` or ``WenYuDrag``) acts on the
fluid, and the DEM receives the same momentum (split among the particles of a
cell by the same correlation), so momentum is conserved to round-off. For
``drag="di_felice"`` OpenFOAM v1912 has no such cloud force: the fluid feels
Wen–Yu drag while the particles feel Di Felice's, computed from their cell's
values (momentum is then conserved only up to the difference of the two laws).

Porosity clipping. DPMFoam's fluid fraction is ``max(1 - theta, alpha_min)``,
with theta the particle volume in a cell (each particle counted whole in the
cell holding its centre) over the cell volume and ``alpha_min = 1 - alphaMax``
(``kinematicCloudProperties``). This mapping over-fills cells that the packing
does not: a dense bed's count per cell fluctuates (about +-0.05 in fluid
fraction for cells 5 diameters wide), and a particle larger than its cell puts
all its volume there (theta > 1). In such a cell the exposed ``porosity`` and
both drags (OpenFOAM's and ours, which must agree for the momentum balance)
use ``alpha_min`` instead of the particles' value, so the drag there, growing
like (1 - eps) / eps^3, is too low. The limiter keeps DPMFoam's equations
well-posed and a rare fluctuating cell barely matters, so this is not refused
but made visible: after each window the participant recomputes every cell's
fluid fraction from the particles it wrote; cells more than
:data:`CLIP_TOLERANCE` below ``alpha_min`` are recorded in ``clipped`` and
logged, and a :class:`PorosityClippingWarning` (cell count, lowest value)
is issued for the first such window and for every window that clips deeper
than all earlier warnings. Remedies: cells several particle diameters wide,
or a lower ``alpha_min``.

Case ownership. A template case is built in a hidden sibling folder
(``.<name>.partial-<host>-<pid>``) and renamed into place only once meshed, so a
failed start (blockMesh missing or failing) leaves nothing behind and an
existing case is kept; ``overwrite=True`` replaces only a folder that
:func:`coupling.openfoam.case.check_replaceable` recognises as a case made by
multigrain (marker file, ``system/controlDict``, no foreign entries).

Known limitation (DPMFoam v1912). Where the fluid fraction jumps, between a
particle-free cell (or a velocity inlet) and the first particle-laden cell,
DPMFoam's reconstructed cell velocity of that first laden cell is about half
the interstitial velocity (measured: 0.116 instead of 0.222 m/s at
eps = 0.45), so the particles there feel about half the drag. In the interior
of a bed the cell velocity and Ergun's pressure gradient agree to 1e-9. The
fixed-bed validation therefore fills the column and uses ``inlet_pressure``;
with a velocity inlet, the bottom row of a bed is under-dragged (a 6 %
smaller total drag for a bed of 8 cell rows).

Why DPMFoam restarts. Debian's OpenFOAM cannot compile a coupling solver
(no wmake, no headers) and refuses ``coded`` function objects as root; of the
standard solvers only DPMFoam/MPPICFoam carry a particle-dependent fluid
fraction and momentum source, and DPMFoam without injection, collisions or
packing models is the simplest. A restart costs ~0.15 s for a small case.

Format. The Lagrangian files are always written in ASCII (OpenFOAM reads
each file in the format its header names); ``write_format="binary"`` makes
OpenFOAM write its fields in binary, which foamlib reads.
"""
from __future__ import annotations

import logging
import math
import os
import re
import shutil
import socket
import time as _time
import warnings

import numpy as np
from scipy.spatial import cKDTree

from ..box import axis_index
from ..exchange import Exchange
from ..field import Field
from ..io.atomic import write_bytes
from . import drag as drag_laws
from .case import (CASE_MARKER, OpenFOAMError, check_replaceable, find_project_dir, latest_time, prune_times,
                   run_openfoam, time_folders, write_atomic, write_template_case)
from .lagrangian import write_cloud

log = logging.getLogger("coupling.openfoam")

_INPUT_FIELDS = ("position", "velocity", "radius")
#: parcel density in OpenFOAM: the particles keep the DEM velocity over a window
CARRIED_DENSITY = 1e12
#: relative mismatch of OpenFOAM's and our drag-coefficient sum of a cell above which
#: the cell's particles keep their own correlation force (membership differs)
MATCH_TOLERANCE = 0.05
#: a cell whose fluid fraction from the particles lies more than this below alpha_min counts as
#: clipped (near alpha_min = 0.3, 0.001 in fluid fraction changes Ergun's viscous drag by about 1 %)
CLIP_TOLERANCE = 1e-3


def _foamlib():
    try:
        import foamlib
    except ImportError:  # pragma: no cover - foamlib is a dependency of the openfoam extra
        raise ImportError("the OpenFOAM participant needs foamlib: pip install 'multigrain[openfoam]'") from None
    return foamlib


_REAL = (int, float, np.integer, np.floating)
_PHASE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class PorosityClippingWarning(RuntimeWarning):
    """OpenFOAM clipped the fluid fraction of over-filled cells to ``alpha_min`` (see the module docstring)."""


def _unit(unit):
    return f" {unit}" if unit else ""


def _real(name, value, unit=""):
    """A finite real number (no bool, str or complex)."""
    if isinstance(value, bool) or not isinstance(value, _REAL):
        raise TypeError(f"{name} must be a real number{f' [{unit}]' if unit else ''}, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite{_unit(unit)}, got {value!r}")
    return value


def _positive(name, value, unit=""):
    """A finite real number > 0."""
    if isinstance(value, bool) or not isinstance(value, _REAL):
        raise TypeError(f"{name} must be a real number{f' [{unit}]' if unit else ''}, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be finite and > 0{_unit(unit)}, got {value!r}")
    return value


def _holds_bool(value) -> bool:
    """Whether a (nested) list/tuple holds a bool, which NumPy would silently turn into 0 or 1."""
    if isinstance(value, (bool, np.bool_)):
        return True
    return isinstance(value, (list, tuple)) and any(_holds_bool(v) for v in value)


def _real_array(name, value, shape, unit):
    """A finite float64 array of ``shape`` from real numbers (no bool, str, complex or None)."""
    what = ("a real 3-vector" if shape == (3,) else f"real numbers of shape {shape}") + f" [{unit}]"
    if isinstance(value, (str, bytes)) or _holds_bool(value):
        raise TypeError(f"{name} must be {what}, got {value!r}")
    try:
        arr = np.asarray(value)
    except ValueError:  # ragged nesting
        raise ValueError(f"{name} must have shape {shape}, got {value!r}") from None
    if arr.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be {what}, got {value!r}")
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got shape {arr.shape}: {value!r}")
    arr = arr.astype(np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def _integer(name, value, low):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int >= {low}, got {value!r}")
    if value < low:
        raise ValueError(f"{name} must be an int >= {low}, got {value!r}")
    return int(value)


def _choice(name, value, options):
    if not isinstance(value, str):
        raise TypeError(f"{name} must be one of {options}, got {value!r}")
    if value not in options:
        raise ValueError(f"{name} must be one of {options}, got {value!r}")
    return value


def _flag(name, value):
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _remove_stale_builds(parent: str, base: str) -> None:
    """Remove this host's build folders of ``base`` left by processes that died (they hold our marker)."""
    host = re.escape(socket.gethostname())
    pattern = re.compile(rf"\.{re.escape(base)}\.(?:partial|replaced)-{host}-(\d+)")
    for entry in os.listdir(parent):
        m = pattern.fullmatch(entry)
        path = os.path.join(parent, entry)
        if (m and int(m.group(1)) != os.getpid() and not _pid_alive(int(m.group(1)))
                and os.path.isfile(os.path.join(path, CASE_MARKER))):
            log.info("removing %s, left by an interrupted case build", path)
            shutil.rmtree(path, ignore_errors=True)


def _float_or_nan(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


class OpenFOAMParticipant:
    """DPMFoam as a coupling participant (see the module docstring).

    Parameters
    ----------
    case : str or os.PathLike
        Case folder. With ``box`` and ``cells`` it is created from the template
        (it must not exist, unless ``overwrite``); otherwise it must be a
        DPMFoam case with a ``0`` folder and ``constant/kinematicCloudProperties``
        (its mesh is made with blockMesh if ``constant/polyMesh`` is missing).
    n_particles : int
        Number of particles exchanged.
    box : ((3,), (3,)) array_like, optional
        Lower and upper corner of the template's box mesh [m].
    cells : (3,) ints, optional
        Cell counts of the template mesh.
    density, viscosity : float
        Fluid density [kg/m^3] and dynamic viscosity [Pa s] (for a user's
        case they must match its ``transportProperties``).
    inlet_velocity : (3,) array_like
        Template: superficial inlet velocity [m/s] at the low end of ``flow_axis``.
    inlet_pressure : float, optional
        Template: dynamic inlet pressure [Pa] above the outlet's; given, the
        inlet is pressure-driven instead of velocity-driven.
    flow_axis : {"x", "y", "z"} or int
        Template: axis along which the fluid flows (or its index 0, 1, 2).
    side_walls : {"slip", "noSlip"}
        Template: walls parallel to the flow.
    drag : str
        Drag law (:mod:`coupling.openfoam.drag`): ``"ergun_wen_yu"``, ``"wen_yu"``,
        ``"di_felice"`` or a registered one.
    gravity : (3,) array_like
        [m/s^2]; used for the buoyancy and the hydrostatic pressure.
    cfd_dt : float
        Largest OpenFOAM time step [s]; each window uses ``ceil(dt/cfd_dt)`` steps.
    timeout : float
        Time allowed for one DPMFoam run [s].
    write_format : {"ascii", "binary"}
        Template: OpenFOAM's ``writeFormat``.
    keep_times : int
        Time folders kept (besides ``0``); older ones are removed after each window.
    reference_pressure : float
        Pressure [Pa] at ``reference_point`` (the outlet centre for the template).
    reference_point : (3,) array_like, optional
        Where the pressure is ``reference_pressure`` [m].
    phase : str
        Name of the continuous phase.
    alpha_min : float
        Template: lowest fluid fraction DPMFoam allows.
    two_way : bool
        Template: whether the particles act back on the fluid.
    solver : str
        OpenFOAM program (``DPMFoam``).
    project_dir : str, optional
        ``WM_PROJECT_DIR``; default found with :func:`coupling.openfoam.case.find_project_dir`.
    name : str
        Participant name.
    overwrite : bool
        Replace an existing, non-empty ``case`` folder when creating it from
        the template; only a case made by multigrain is replaced
        (:func:`coupling.openfoam.case.check_replaceable`), anything else is
        refused and left untouched. The new case is complete before the old
        one is removed.

    Attributes
    ----------
    time : float
        Current time [s] (the newest time folder).
    timing : dict
        Wall seconds spent in ``write``, ``run``, ``read`` over all windows, and ``windows``.
    dropped : list of (float, ndarray)
        ``(time, indices)`` of the particles dropped at each window start.
    alpha_min : float or None
        DPMFoam's lowest fluid fraction (``1 - alphaMax``); None if a user's
        case does not say (then clipping is not checked).
    clipped : list of (float, ndarray, float)
        ``(window end time [s], cells, lowest fluid fraction)`` of each window
        in which the particles over-filled cells beyond ``alpha_min`` (see
        the module docstring).

    Raises
    ------
    ValueError, TypeError
        Bad parameters (named, with the value), an unusable case folder, a
        folder that ``overwrite`` may not delete.
    ImportError
        foamlib is missing.
    coupling.openfoam.case.OpenFOAMNotFoundError
        OpenFOAM is not installed (nothing is left on disk).
    coupling.openfoam.case.OpenFOAMError
        blockMesh or postProcess failed (a template case is not created).
    """

    def __init__(self, case, n_particles, box=None, cells=None, density=1.2, viscosity=1.8e-5,
                 inlet_velocity=(0.0, 0.0, 0.0), inlet_pressure=None, flow_axis="z", side_walls="slip",
                 drag="ergun_wen_yu", gravity=(0.0, 0.0, -9.81), cfd_dt=1e-3, timeout=600.0,
                 write_format="ascii", keep_times=2, reference_pressure=101325.0, reference_point=None,
                 phase="air", alpha_min=0.3, two_way=True, solver="DPMFoam", project_dir=None,
                 name="openfoam", overwrite=False):
        # every argument is checked before anything touches OpenFOAM or the disk
        if not isinstance(case, (str, os.PathLike)):
            raise TypeError(f"case must be a folder path (str or os.PathLike), got {case!r}")
        n_particles = _integer("n_particles", n_particles, 0)
        drag_law = drag_laws.get(drag)  # TypeError/ValueError listing the registered laws
        _choice("write_format", write_format, ("ascii", "binary"))
        _choice("side_walls", side_walls, ("slip", "noSlip"))
        flow_axis = axis_index(flow_axis, "flow_axis")
        keep_times = _integer("keep_times", keep_times, 1)
        density = _positive("density", density, "kg/m^3")
        viscosity = _positive("viscosity", viscosity, "Pa s")
        cfd_dt = _positive("cfd_dt", cfd_dt, "s")
        timeout = _positive("timeout", timeout, "s")
        inlet_velocity = _real_array("inlet_velocity", inlet_velocity, (3,), "m/s")
        if inlet_pressure is not None:
            inlet_pressure = _real("inlet_pressure", inlet_pressure, "Pa")
        gravity = _real_array("gravity", gravity, (3,), "m/s^2")
        reference_pressure = _real("reference_pressure", reference_pressure, "Pa")
        if reference_point is not None:
            reference_point = _real_array("reference_point", reference_point, (3,), "m")
        if not isinstance(phase, str):
            raise TypeError(f"phase must be a str, got {phase!r}")
        if not _PHASE_NAME.fullmatch(phase):
            raise ValueError(f"phase must be an OpenFOAM word (letters, digits, _), got {phase!r}")
        alpha_min = _real("alpha_min", alpha_min)
        if not 0.0 < alpha_min < 1.0:
            raise ValueError(f"alpha_min must lie in (0, 1), got {alpha_min!r}")
        two_way = _flag("two_way", two_way)
        overwrite = _flag("overwrite", overwrite)
        if not isinstance(solver, str):
            raise TypeError(f"solver must be the name of an OpenFOAM program (a str), got {solver!r}")
        if not solver.strip():
            raise ValueError(f"solver must be the name of an OpenFOAM program, got {solver!r}")
        if project_dir is not None and not isinstance(project_dir, (str, os.PathLike)):
            raise TypeError(f"project_dir must be a folder path (str or os.PathLike), got {project_dir!r}")
        if (box is None) != (cells is None):
            raise ValueError("give both box and cells (template case) or neither (existing case)")
        if box is not None:
            lo, hi = _real_array("box", box, (2, 3), "m")
            if np.any(hi <= lo):
                raise ValueError(f"box must be (lo, hi) with lo < hi in each axis, got {box!r}")
            try:
                cell_array = None if isinstance(cells, (str, bytes)) or _holds_bool(cells) else np.asarray(cells)
            except ValueError:  # ragged nesting
                cell_array = np.zeros(0, np.int64)
            if cell_array is None or cell_array.dtype.kind not in "iu":
                raise TypeError(f"cells must be three ints >= 1, got {cells!r}")
            if cell_array.shape != (3,) or cell_array.min() < 1:
                raise ValueError(f"cells must be three ints >= 1, got {cells!r}")
            cells = tuple(int(c) for c in cell_array)

        self.case = os.path.abspath(os.fspath(case))
        if box is not None:
            self._refuse_to_delete(overwrite)  # a folder we may not replace is refused before anything runs
        self._foam = _foamlib()
        self.name = str(name)
        self.density = density
        self.viscosity = viscosity
        self.cfd_dt = cfd_dt
        self.timeout = timeout
        self.drag = drag
        self.phase = phase
        self.solver = solver
        self.keep_times = keep_times
        self.gravity = gravity
        self.reference_pressure = reference_pressure
        self.project_dir = find_project_dir(None if project_dir is None else os.fspath(project_dir))
        self.two_way = two_way
        self.timing = {"write": 0.0, "run": 0.0, "read": 0.0, "windows": 0}
        self.dropped: list[tuple[float, np.ndarray]] = []
        self.clipped: list[tuple[float, np.ndarray, float]] = []
        self._warned_fraction = math.inf

        if box is not None:
            self._build_template_case(lo, hi, cells, phase=self.phase, density=self.density,
                                      viscosity=self.viscosity, inlet_velocity=inlet_velocity,
                                      inlet_pressure=None if inlet_pressure is None else inlet_pressure / self.density,
                                      flow_axis=flow_axis, side_walls=side_walls, write_format=write_format,
                                      alpha_min=alpha_min, drag_model=drag_law.openfoam_model,
                                      two_way=two_way)
            self.alpha_min = alpha_min
            if reference_point is None:
                reference_point = 0.5 * (lo + hi)
                reference_point[flow_axis] = hi[flow_axis]
        else:
            for need in ("system/controlDict", "constant/kinematicCloudProperties", "0"):
                if not os.path.exists(os.path.join(self.case, need)):
                    raise ValueError(f"{self.case!r} is not a DPMFoam case: {need} is missing")
            self._mesh_users_case()
            self.alpha_min = self._read_alpha_min()
        self.reference_point = np.zeros(3) if reference_point is None else reference_point

        base = os.path.basename(self.case.rstrip(os.sep)) or "case"
        write_atomic(os.path.join(self.case, f"{base}.foam"), "")  # ParaView opens the case through it
        self.time, self._time_name = latest_time(self.case)

        n = n_particles
        self.n_particles = n
        self.n_cells = self.cell_centres.shape[0]
        fields = [Field("position", "particles", (3,), "m", False, "w"),
                  Field("velocity", "particles", (3,), "m/s", False, "w"),
                  Field("radius", "particles", (), "m", False, "w"),
                  Field("fluid_force", "particles", (3,), "N", True, "r"),
                  Field("drag_force", "particles", (3,), "N", True, "r"),
                  Field("pressure_gradient_force", "particles", (3,), "N", True, "r"),
                  Field("inside", "particles", (), "", False, "r"),
                  Field("porosity", "cells", (), "", False, "r"),
                  Field("fluid_velocity", "cells", (3,), "m/s", False, "r"),
                  Field("pressure", "cells", (), "Pa", False, "r")]
        self.exchange = Exchange(fields, {"particles": n, "cells": self.n_cells})
        self.exchange.set("radius", np.full(n, 1e-3))
        self.exchange.set("inside", np.ones(n))
        self.exchange.set("porosity", np.ones(self.n_cells))
        self.exchange.set("pressure", self._absolute_pressure(np.zeros(self.n_cells)))

    # ---------------------------------------------------------------- case
    def _refuse_to_delete(self, overwrite: bool) -> None:
        """Refuse a ``case`` path that holds anything we may not replace (checked before building)."""
        if not os.path.lexists(self.case):
            return
        if os.path.islink(self.case) or not os.path.isdir(self.case):
            raise ValueError(f"case {self.case!r} exists and is not a folder (a file or a symbolic link)")
        if os.listdir(self.case):
            if not overwrite:
                raise ValueError(f"case folder {self.case!r} exists and is not empty (pass overwrite=True to "
                                 "replace it, if it is a case made by multigrain)")
            check_replaceable(self.case)

    def _build_template_case(self, lo, hi, cells, **template) -> None:
        """Write, mesh and read the template case in a sibling folder, then rename it to ``case``.

        On any failure the sibling folder is removed and ``case`` is as it was.
        """
        parent, base = os.path.split(self.case.rstrip(os.sep))
        os.makedirs(parent, exist_ok=True)
        _remove_stale_builds(parent, base)
        tag = f"{socket.gethostname()}-{os.getpid()}"
        build = os.path.join(parent, f".{base}.partial-{tag}")
        if os.path.lexists(build):  # left by an earlier failed attempt of this process
            shutil.rmtree(build)
        try:
            write_template_case(build, lo, hi, cells, **template)
            run_openfoam(build, "blockMesh", timeout=self.timeout, project_dir=self.project_dir)
            self._read_mesh(build)
        except OpenFOAMError as err:
            shutil.rmtree(build, ignore_errors=True)
            raise type(err)(f"could not create the case {self.case!r}, nothing was left on disk "
                            f"(the log quoted here was in the removed build folder): {err}",
                            err.log, err.tail) from err
        except BaseException:
            shutil.rmtree(build, ignore_errors=True)
            raise
        old = os.path.join(parent, f".{base}.replaced-{tag}")
        try:
            if os.path.isdir(self.case) and os.listdir(self.case):
                check_replaceable(self.case)  # again, just before deleting: nothing foreign appeared meanwhile
                os.rename(self.case, old)
                os.rename(build, self.case)
            else:
                os.replace(build, self.case)  # over nothing or an empty folder
        except BaseException:
            if os.path.isdir(old) and not os.path.lexists(self.case):
                os.rename(old, self.case)  # put the old case back
            if os.path.isdir(build):
                shutil.rmtree(build, ignore_errors=True)
            raise
        if os.path.isdir(old):
            shutil.rmtree(old)

    def _mesh_users_case(self) -> None:
        """Mesh a user's case if it has no mesh (a failed blockMesh leaves no partial mesh) and read it."""
        mesh = os.path.join(self.case, "constant", "polyMesh")
        if not os.path.isdir(mesh):
            try:
                run_openfoam(self.case, "blockMesh", timeout=self.timeout, project_dir=self.project_dir)
            except BaseException:
                if os.path.isdir(mesh):
                    shutil.rmtree(mesh, ignore_errors=True)
                raise
        self._read_mesh(self.case)

    def _read_alpha_min(self):
        """``1 - alphaMax`` of a user's ``kinematicCloudProperties``, or None (logged) if it cannot be read."""
        path = os.path.join(self.case, "constant", "kinematicCloudProperties")
        try:
            value = 1.0 - float(self._foam.FoamFile(path)["constantProperties"]["alphaMax"])
        except (KeyError, TypeError, ValueError) as err:
            log.warning("%s: cannot read constantProperties/alphaMax from %s (%s); porosity clipping is not "
                        "checked", self.name, path, err)
            return None
        return value

    # ---------------------------------------------------------------- mesh
    def _read_mesh(self, case) -> None:
        """Cell centres and volumes (postProcess writes them into ``0``; removed again, also on failure)."""
        foam = self._foam
        zero = os.path.join(case, "0")
        try:
            run_openfoam(case, "postProcess", ["-func", "writeCellCentres", "-time", "0"], timeout=self.timeout,
                         project_dir=self.project_dir, log_name="log.writeCellCentres")
            run_openfoam(case, "postProcess", ["-func", "writeCellVolumes", "-time", "0"], timeout=self.timeout,
                         project_dir=self.project_dir, log_name="log.writeCellVolumes")
            centres = np.asarray(foam.FoamFieldFile(os.path.join(zero, "C")).internal_field, float).reshape(-1, 3)
            volume = np.asarray(foam.FoamFieldFile(os.path.join(zero, "V")).internal_field, float)
        finally:
            for extra in ("C", "Cx", "Cy", "Cz", "V"):
                path = os.path.join(zero, extra)
                if os.path.exists(path):
                    os.remove(path)
        self.cell_centres = centres
        self.cell_volumes = np.broadcast_to(volume, (centres.shape[0],)).copy()
        points = np.asarray(foam.FoamFile(os.path.join(case, "constant", "polyMesh", "points"))[None], float)
        self.mesh_bounds = (points.min(axis=0), points.max(axis=0))
        self._tree = cKDTree(self.cell_centres)
        # a point farther than this from every cell centre is outside the mesh: the largest
        # distance of a mesh vertex to its nearest cell centre (the half-diagonal of a box cell)
        self._cell_radius = float(self._tree.query(points)[0].max()) * (1 + 1e-9)

    def locate(self, position) -> tuple[np.ndarray, np.ndarray]:
        """Cell of each point (nearest centre; exact for the template's uniform hexahedra) and an inside mask.

        A point is outside if it lies outside the mesh's bounding box or farther
        from the nearest cell centre than any mesh vertex is from its nearest
        centre (a cell's half-diagonal for the template).
        """
        x = np.asarray(position, dtype=np.float64).reshape(-1, 3)
        lo, hi = self.mesh_bounds
        span = hi - lo
        inside = np.all((x > lo + 1e-9 * span) & (x < hi - 1e-9 * span), axis=1)
        if x.shape[0] == 0:
            return np.zeros(0, np.int64), inside
        dist, cell = self._tree.query(x)
        inside &= dist <= self._cell_radius
        return cell.astype(np.int64), inside

    # ---------------------------------------------------------------- protocol
    def max_dt(self) -> float:
        """No limit: one OpenFOAM run per coupling window (it sub-steps with ``cfd_dt`` itself)."""
        return math.inf

    def _absolute_pressure(self, p_dynamic_pa):
        return self.reference_pressure + p_dynamic_pa + self.density * (
            (self.cell_centres - self.reference_point) @ self.gravity)

    def step(self, dt: float) -> None:
        """Run OpenFOAM over ``[time, time + dt]`` with the particles last written into the exchange.

        Raises
        ------
        ValueError
            ``dt`` not finite and > 0, or a radius <= 0.
        coupling.openfoam.case.OpenFOAMError
            DPMFoam failed or timed out (the message quotes its log); the case
            is rolled back to ``time``.
        """
        dt = _positive("dt", dt, "s")
        clock = _time.perf_counter
        t0 = clock()
        ex = self.exchange
        x = ex.array("position")
        v = ex.array("velocity")
        r = ex.array("radius")
        if r.size and r.min() <= 0:
            raise ValueError(f"radius must be > 0 m, got {float(r.min())!r}")
        _, inside = self.locate(x)
        if not inside.all():
            idx = np.flatnonzero(~inside)
            self.dropped.append((self.time, idx))
            log.warning("%s: %d particle(s) outside the mesh at t = %.6g s dropped from the CFD (first: %s)",
                        self.name, idx.size, self.time, idx[:10].tolist())
        start = os.path.join(self.case, self._time_name)
        write_cloud(start, x[inside], v[inside], 2.0 * r[inside], density=CARRIED_DENSITY)
        n_steps = max(1, math.ceil(dt / self.cfd_dt - 1e-9))
        delta = dt / n_steps
        foam = self._foam
        control = foam.FoamFile(os.path.join(self.case, "system", "controlDict"))
        control["startFrom"] = "latestTime"
        control["stopAt"] = "endTime"
        control["endTime"] = self.time + dt
        control["deltaT"] = delta
        control["writeControl"] = "timeStep"
        control["writeInterval"] = n_steps
        control["timeFormat"] = "general"
        control["timePrecision"] = 12
        time_file = os.path.join(start, "uniform", "time")
        if os.path.exists(time_file):  # restart the step counter so the window end is a write step
            tf = foam.FoamFile(time_file)
            tf["index"] = 0
            tf["deltaT"] = delta
            tf["deltaT0"] = delta
        t1 = clock()
        before = {name for _, name in time_folders(self.case)}
        try:
            run_openfoam(self.case, self.solver, timeout=self.timeout, project_dir=self.project_dir)
        except OpenFOAMError:
            self._roll_back(before)
            raise
        t2 = clock()
        new_time, new_name = latest_time(self.case)
        if new_name in before or abs(new_time - (self.time + dt)) > 1e-6 * max(dt, 1e-300) + 1e-12:
            self._roll_back(before)
            raise OpenFOAMError(f"{self.solver} ran but wrote no time folder at t = {self.time + dt:.12g} s "
                                f"(newest: {new_name}); see {os.path.join(self.case, 'log.' + self.solver)}")
        self._read_window(os.path.join(self.case, new_name), x, v, r, inside, delta, dt)
        self.time, self._time_name = new_time, new_name
        prune_times(self.case, keep=self.keep_times)
        t3 = clock()
        self.timing["write"] += t1 - t0
        self.timing["run"] += t2 - t1
        self.timing["read"] += t3 - t2
        self.timing["windows"] += 1

    def _roll_back(self, before) -> None:
        for _, name in time_folders(self.case):
            if name not in before:
                shutil.rmtree(os.path.join(self.case, name))

    def _read_window(self, folder, x, v, r, inside, delta, dt) -> None:
        foam = self._foam
        ex = self.exchange
        nc = self.n_cells
        alpha = np.broadcast_to(np.asarray(foam.FoamFieldFile(os.path.join(folder, f"alpha.{self.phase}"))
                                           .internal_field, float), (nc,)).copy()
        u = np.broadcast_to(np.asarray(foam.FoamFieldFile(os.path.join(folder, f"U.{self.phase}"))
                                       .internal_field, float), (nc, 3)).copy()
        p = np.broadcast_to(np.asarray(foam.FoamFieldFile(os.path.join(folder, "p")).internal_field, float),
                            (nc,)).copy()
        ex.set("porosity", alpha)
        ex.set("fluid_velocity", u)
        ex.set("pressure", self._absolute_pressure(self.density * p))

        n = self.n_particles
        drag = np.zeros((n, 3))
        idx = np.flatnonzero(inside)
        if idx.size:
            # the cells the particles were in at OpenFOAM's last step of the window
            cell, _ = self.locate(x[idx] + v[idx] * (dt - delta))
            d = 2.0 * r[idx]
            self._check_clipping(cell, d, self.time + dt)
            slip = u[cell] - v[idx]
            k = drag_laws.drag_coefficient(self.drag, alpha[cell], np.linalg.norm(slip, axis=1), d,
                                           self.density, self.viscosity)
            f = k[:, None] * slip
            trans_path = os.path.join(folder, "kinematicCloud:UTrans")
            if self.two_way and drag_laws.get(self.drag).openfoam_same and os.path.exists(trans_path):
                trans = np.asarray(foam.FoamFile(trans_path)["value"], float)
                f_cell = -np.broadcast_to(trans, (nc, 3)) / delta  # force of the fluid on the particles
                k_sum = np.bincount(cell, weights=k, minlength=nc)
                f_sum = np.stack([np.bincount(cell, weights=f[:, a], minlength=nc) for a in range(3)], axis=1)
                # cells whose particles OpenFOAM saw as we do (a particle that crossed a face in the
                # last step is counted elsewhere): its coefficient sum UCoeff / deltaT matches ours
                coeff_path = os.path.join(folder, "kinematicCloud:UCoeff")
                matched = k_sum > 0
                if os.path.exists(coeff_path):
                    ucoeff = np.broadcast_to(np.asarray(foam.FoamFile(coeff_path)["value"], float), (nc,)) / delta
                    matched &= np.abs(ucoeff - k_sum) <= MATCH_TOLERANCE * k_sum
                ok = matched[cell]
                share = np.divide(k, k_sum[cell], out=np.zeros_like(k), where=ok)
                f = f + share[:, None] * (f_cell[cell] - f_sum[cell])
            drag[idx] = f
        buoyancy = np.zeros((n, 3))
        buoyancy[idx] = -self.density * (np.pi / 6.0 * (2.0 * r[idx]) ** 3)[:, None] * self.gravity
        ex.set("drag_force", drag)
        ex.set("pressure_gradient_force", buoyancy)
        ex.set("fluid_force", drag + buoyancy)
        ex.set("inside", inside.astype(float))

    def _check_clipping(self, cell, diameter, t_end) -> None:
        """Record, log and warn about cells the particles fill beyond ``alpha_min`` (module docstring)."""
        if self.alpha_min is None:
            return
        solid = np.bincount(cell, weights=np.pi / 6.0 * diameter ** 3, minlength=self.n_cells)
        fluid = 1.0 - solid / self.cell_volumes
        low = np.flatnonzero(fluid < self.alpha_min - CLIP_TOLERANCE)
        if not low.size:
            return
        lowest = float(fluid[low].min())
        self.clipped.append((t_end, low, lowest))
        message = (f"{self.name}: porosity clipped in {low.size} of {self.n_cells} cell(s) in the window ending "
                   f"at t = {t_end:.6g} s: the particles leave a fluid fraction as low as {lowest:.3g} (cells "
                   f"{low[:10].tolist()}{' ...' if low.size > 10 else ''}), but OpenFOAM uses alpha_min = "
                   f"{self.alpha_min:.3g} there, so the drag in these cells is too low; use cells several "
                   "particle diameters wide or a lower alpha_min")
        log.info(message)
        if lowest < self._warned_fraction:
            self._warned_fraction = lowest
            warnings.warn(message + " (warned again only if clipping gets deeper; every window is in "
                          ".clipped)", PorosityClippingWarning, stacklevel=4)

    # ---------------------------------------------------------------- state
    def save_state(self) -> dict:
        """The state to continue from, as a state tree (:mod:`coupling.io.checkpoint`).

        Returns
        -------
        dict
            ``time`` [s] and ``time_name`` (the current time folder), ``exchange``
            (copies of the exchange arrays), ``files`` (every file of the current
            time folder: ``names``, paths relative to it with ``/`` separators,
            and ``data``, their bytes as ``uint8`` arrays), ``dropped``
            (``(time, indices)`` per window) and ``clipped``
            (``(time, cells, lowest fraction)`` per window).
        """
        folder = os.path.join(self.case, self._time_name)
        names, data = [], []
        for root, dirs, files in os.walk(folder):
            dirs.sort()
            for nm in sorted(files):
                path = os.path.join(root, nm)
                with open(path, "rb") as f:
                    data.append(np.frombuffer(f.read(), dtype=np.uint8).copy())
                names.append(os.path.relpath(path, folder).replace(os.sep, "/"))
        return {"time": float(self.time), "time_name": str(self._time_name),
                "exchange": self.exchange.snapshot(), "files": {"names": names, "data": data},
                "dropped": [(float(t), np.array(i)) for t, i in self.dropped],
                "clipped": [(float(t), np.array(c), float(f)) for t, c, f in self.clipped]}

    def load_state(self, s: dict) -> None:
        """Return to a :meth:`save_state` (or the tree :func:`coupling.io.read_checkpoint`
        gives back): later time folders are removed, the saved one is rewritten.

        Raises
        ------
        ValueError
            If `s` is not a state of an OpenFOAMParticipant (names the missing item),
            or a saved file name is absolute or leaves the time folder (``..``);
            nothing on disk is changed then.
        """
        if not isinstance(s, dict):
            raise ValueError(f"not a state of an OpenFOAMParticipant: {type(s).__name__}")
        missing = [k for k in ("time", "time_name", "exchange", "files", "dropped") if k not in s]
        if missing:
            raise ValueError(f"not a state of an OpenFOAMParticipant: it lacks {missing[0]!r}")
        files = s["files"]
        if not (isinstance(files, dict) and isinstance(files.get("names"), (list, tuple))
                and isinstance(files.get("data"), (list, tuple))
                and len(files["names"]) == len(files["data"])):
            raise ValueError("state item 'files' of an OpenFOAMParticipant must hold the lists "
                             "'names' and 'data' of one length")
        time_name = s["time_name"]
        if not isinstance(time_name, str) or "/" in time_name or os.sep in time_name \
                or not math.isfinite(_float_or_nan(time_name)):
            raise ValueError(f"state item 'time_name' must be an OpenFOAM time folder name, "
                             f"got {time_name!r}")
        for rel in files["names"]:
            parts = str(rel).split("/")
            if not isinstance(rel, str) or os.path.isabs(rel) or "\\" in rel or ".." in parts \
                    or "" in parts:
                raise ValueError(f"state file name {rel!r} must be a relative path inside the "
                                 f"time folder")
        for t, name in time_folders(self.case):
            if t > s["time"] + 1e-15:
                shutil.rmtree(os.path.join(self.case, name))
        folder = os.path.join(self.case, time_name)
        if time_name != "0" and os.path.isdir(folder):
            shutil.rmtree(folder)
        for rel, data in zip(files["names"], files["data"]):
            path = os.path.join(folder, *rel.split("/"))
            os.makedirs(os.path.dirname(path), exist_ok=True)
            write_bytes(path, np.asarray(data, dtype=np.uint8).tobytes())
        self.time, self._time_name = float(s["time"]), time_name
        self.exchange.restore(s["exchange"])
        self.dropped = [(float(t), np.array(i)) for t, i in s["dropped"]]
        self.clipped = [(float(t), np.array(c), float(f)) for t, c, f in s.get("clipped", [])]
