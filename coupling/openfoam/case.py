"""An OpenFOAM case on disk: the shipped DPMFoam template, running a solver, time folders.

Contract
--------
:func:`write_template_case` creates a complete DPMFoam case (box mesh from
``blockMeshDict``, fields ``U.<phase>``, ``p``, ``alpha.<phase>``, the cloud
dictionary without injection or collisions) from a box, cell counts and the
fluid properties. :func:`run_openfoam` runs one OpenFOAM program in a case with
``WM_PROJECT_DIR`` set, a timeout and its log kept; a non-zero exit code, a
``FOAM FATAL`` line in the log or a timeout raise :class:`OpenFOAMError`
quoting the last error lines. :func:`time_folders`, :func:`latest_time` and
:func:`prune_times` list and remove numbered time folders.
:func:`openfoam_missing` says what of OpenFOAM and foamlib is missing.

Ownership. :func:`write_template_case` first writes the marker file
:data:`CASE_MARKER` into the case; :func:`check_replaceable` accepts for
deletion only a folder holding that marker, ``system/controlDict`` and nothing
at its top level but what a case holds (``system``, ``constant``, time
folders, ``log.*``, ``*.foam``, ``postProcessing``, ``VTK``, ``processor<N>``,
``dynamicCode``), so a user's folder or a file dropped into a case is never
deleted.

This module imports no physics package. Files are written atomically
(:mod:`coupling.io.atomic`).

Debian's ``openfoam`` package (v1912) puts its programs on ``PATH``; they only
need ``WM_PROJECT_DIR`` pointing at the folder that holds ``etc/controlDict``
(found with :func:`find_project_dir`; sourcing Debian's ``bashrc`` prints
errors because the package ships no ``bin/`` there).
"""
from __future__ import annotations

import glob
import math
import os
import re
import shutil
import subprocess

import numpy as np

from ..io.atomic import write_text

#: the folders where Debian's and OpenCFD's packages put etc/controlDict
_PROJECT_DIR_CANDIDATES = ("/usr/share/openfoam", "/usr/lib/openfoam/openfoam*", "/opt/openfoam*",
                           "/usr/lib/openfoam")
_HEADER = """/*--------------------------------*- C++ -*----------------------------------*\\
  written by multigrain (coupling.openfoam)
\\*---------------------------------------------------------------------------*/
FoamFile
{{
    version     2.0;
    format      {format};
    class       {cls};
    location    "{location}";
    object      {obj};
}}
"""


class OpenFOAMError(RuntimeError):
    """An OpenFOAM program failed (exit code, fatal error in the log or timeout).

    Attributes
    ----------
    log : str
        Path of the program's log file.
    tail : str
        The last error lines of the log, quoted in the message.
    """

    def __init__(self, message, log="", tail=""):
        super().__init__(message)
        self.log = log
        self.tail = tail


class OpenFOAMNotFoundError(OpenFOAMError, FileNotFoundError):
    """The OpenFOAM program or the OpenFOAM data folder (``WM_PROJECT_DIR``) is missing."""


def write_atomic(path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file renamed over it
    (:func:`coupling.io.atomic.write_text`)."""
    write_text(path, text)


def header(cls: str, obj: str, location: str, fmt: str = "ascii") -> str:
    """The ``FoamFile`` header of an OpenFOAM file."""
    return _HEADER.format(format=fmt, cls=cls, location=location, obj=obj)


def find_project_dir(project_dir=None) -> str:
    """The OpenFOAM data folder (the one holding ``etc/controlDict``).

    Parameters
    ----------
    project_dir : str, optional
        Explicit folder; default ``$WM_PROJECT_DIR``, then the folders of the
        Debian and OpenCFD packages.

    Raises
    ------
    OpenFOAMNotFoundError
        If no candidate holds ``etc/controlDict`` (the message says how to install it).
    """
    candidates = [project_dir] if project_dir is not None else \
        [os.environ.get("WM_PROJECT_DIR")] + [p for pat in _PROJECT_DIR_CANDIDATES for p in sorted(glob.glob(pat))]
    for c in candidates:
        if c and os.path.isfile(os.path.join(c, "etc", "controlDict")):
            return os.path.abspath(c)
    raise OpenFOAMNotFoundError(
        f"no OpenFOAM data folder with etc/controlDict found (tried {[c for c in candidates if c]}); "
        "install OpenFOAM (Debian: apt-get install -y openfoam) or pass project_dir / set WM_PROJECT_DIR")


def openfoam_missing(solver: str = "DPMFoam") -> str | None:
    """What the OpenFOAM participant lacks to run, or None if nothing.

    Checks, in this order, that foamlib imports (the ``openfoam`` extra),
    that ``solver`` is on PATH and that an OpenFOAM data folder is found
    (:func:`find_project_dir`).

    Returns
    -------
    str or None
        A sentence naming the first missing piece and how to install it,
        e.g. ``"foamlib is not installed: pip install 'multigrain[openfoam]'"``.
    """
    try:
        import foamlib  # noqa: F401
    except ImportError:
        return "foamlib is not installed: pip install 'multigrain[openfoam]' (or pip install foamlib)"
    if shutil.which(solver) is None:
        return f"OpenFOAM's {solver} is not on PATH: install OpenFOAM (Debian: apt-get install -y openfoam)"
    try:
        find_project_dir()
    except OpenFOAMNotFoundError as err:
        return str(err)
    return None


def openfoam_available(solver: str = "DPMFoam") -> bool:
    """True if foamlib imports, ``solver`` is on PATH and an OpenFOAM data folder is found.

    :func:`openfoam_missing` says which of them is missing.
    """
    return openfoam_missing(solver) is None


def _error_tail(log_text: str, n_lines: int = 20) -> str:
    """The first OpenFOAM error block of a log (``FOAM FATAL``, a signal), else its last lines."""
    lines = log_text.rstrip().splitlines()
    for marker in ("FOAM FATAL", "Floating point exception (core dumped)", "Segmentation fault", "sigFpe :",
                   "sigSegv :"):
        for k, line in enumerate(lines):
            if marker in line:
                return "\n".join(lines[k:k + n_lines])
    return "\n".join(lines[-n_lines:])


def run_openfoam(case, program: str, args=(), timeout: float = 600.0, project_dir=None,
                 log_name: str | None = None) -> str:
    """Run an OpenFOAM program in ``case``; return the path of its log.

    Parameters
    ----------
    case : str
        Case folder.
    program : str
        Program on ``PATH``, e.g. ``"blockMesh"``, ``"DPMFoam"``.
    args : sequence of str
        Extra arguments (``-case`` is added).
    timeout : float
        Time [s] before the run is killed and :class:`OpenFOAMError` raised.
    project_dir : str, optional
        ``WM_PROJECT_DIR`` (default :func:`find_project_dir`).
    log_name : str, optional
        Log file in ``case`` (default ``log.<program>``); overwritten each run.

    Raises
    ------
    OpenFOAMNotFoundError
        ``program`` not on PATH or no OpenFOAM data folder.
    OpenFOAMError
        Non-zero exit code, ``FOAM FATAL`` in the log, or timeout; the message
        quotes the last error lines of the log.
    """
    case = os.path.abspath(os.fspath(case))
    exe = shutil.which(program)
    if exe is None:
        raise OpenFOAMNotFoundError(f"OpenFOAM program {program!r} not found on PATH; install OpenFOAM "
                                    "(Debian: apt-get install -y openfoam)")
    env = dict(os.environ, WM_PROJECT_DIR=find_project_dir(project_dir), PWD=case)
    env.setdefault("FOAM_SIGFPE", "true")
    log = os.path.join(case, log_name or f"log.{program}")
    try:
        with open(log, "w") as f:
            proc = subprocess.run([exe, "-case", case, *args], stdout=f, stderr=subprocess.STDOUT,
                                  env=env, timeout=timeout, cwd=case)
    except subprocess.TimeoutExpired:
        text = _read(log)
        tail = "\n".join(text.rstrip().splitlines()[-10:])
        raise OpenFOAMError(f"{program} in {case} did not finish within {timeout:g} s; last log lines "
                            f"({log}):\n{tail}", log, tail) from None
    text = _read(log)
    if proc.returncode != 0 or "FOAM FATAL" in text:
        tail = _error_tail(text)
        raise OpenFOAMError(f"{program} in {case} failed (exit code {proc.returncode}); from {log}:\n{tail}",
                            log, tail)
    return log


def _read(path) -> str:
    try:
        with open(path, errors="replace") as f:
            return f.read()
    except OSError:
        return ""


# ------------------------------------------------------------------ time folders
def _is_time_name(name: str) -> bool:
    try:
        value = float(name)
    except ValueError:
        return False
    return math.isfinite(value)


def time_folders(case) -> list[tuple[float, str]]:
    """Numbered time folders of ``case`` as sorted ``(time, name)`` pairs."""
    case = os.fspath(case)
    out = []
    for name in os.listdir(case):
        if _is_time_name(name) and os.path.isdir(os.path.join(case, name)):
            out.append((float(name), name))
    return sorted(out)


def latest_time(case) -> tuple[float, str]:
    """``(time, name)`` of the newest time folder.

    Raises
    ------
    FileNotFoundError
        If ``case`` has no time folder.
    """
    times = time_folders(case)
    if not times:
        raise FileNotFoundError(f"case {os.fspath(case)!r} has no time folder")
    return times[-1]


def prune_times(case, keep: int = 1, protect=("0",)) -> list[str]:
    """Remove all but the newest ``keep`` time folders (never those named in ``protect``).

    Returns the removed names.
    """
    if keep < 1:
        raise ValueError(f"keep must be >= 1, got {keep!r}")
    times = time_folders(case)
    removed = []
    for _, name in times[:-keep]:
        if name in protect:
            continue
        shutil.rmtree(os.path.join(os.fspath(case), name))
        removed.append(name)
    return removed


# ------------------------------------------------------------------ ownership
#: file that :func:`write_template_case` puts into every case it makes
CASE_MARKER = ".multigrain-case"
_MARKER_TEXT = ("This OpenFOAM case was written by multigrain (coupling.openfoam.write_template_case);\n"
                "OpenFOAMParticipant(..., overwrite=True) may delete and recreate it.\n")
#: top-level entries of a case besides its time folders: these names, and names matching _CASE_PATTERNS
#: (logs, ParaView's .foam file, decomposed parts, and the temporary files of an interrupted write of ours)
_CASE_ENTRIES = {CASE_MARKER, "system", "constant", "postProcessing", "VTK", "dynamicCode"}
_CASE_PATTERNS = re.compile(r"(?:log\..+|.+\.foam|processor\d+|\.multigrain-case)(?:\.tmp-.+)?")


def check_replaceable(case) -> None:
    """Refuse unless ``case`` is recognisably a case made by :func:`write_template_case`.

    Parameters
    ----------
    case : str or os.PathLike
        An existing folder.

    Raises
    ------
    ValueError
        The folder has no :data:`CASE_MARKER` or no ``system/controlDict``, or
        holds top-level entries that such a case does not (they are named):
        deleting it could destroy a user's data.
    """
    case = os.fspath(case)
    if not os.path.isfile(os.path.join(case, CASE_MARKER)):
        raise ValueError(f"refusing to delete {case!r}: it is not a case made by multigrain (it has no "
                         f"{CASE_MARKER} marker); remove it yourself or choose another case folder")
    if not os.path.isfile(os.path.join(case, "system", "controlDict")):
        raise ValueError(f"refusing to delete {case!r}: it has a {CASE_MARKER} marker but no system/controlDict, "
                         "so it is not a complete OpenFOAM case; remove it yourself or choose another case folder")
    foreign = sorted(name for name in os.listdir(case)
                     if name not in _CASE_ENTRIES and not _CASE_PATTERNS.fullmatch(name)
                     and not (_is_time_name(name) and os.path.isdir(os.path.join(case, name))))
    if foreign:
        raise ValueError(f"refusing to delete {case!r}: besides the OpenFOAM case it holds {foreign}, which a case "
                         "made by multigrain does not; move them out or choose another case folder")


# ------------------------------------------------------------------ template
def _vec(v) -> str:
    return "(" + " ".join(f"{float(x):.12g}" for x in v) + ")"


def write_template_case(case, lo, hi, cells, phase: str = "air", density: float = 1.2,
                        viscosity: float = 1.8e-5, inlet_velocity=(0.0, 0.0, 0.0), inlet_pressure=None, flow_axis: int = 2,
                        side_walls: str = "slip", write_format: str = "ascii", alpha_min: float = 0.3,
                        drag_model: str = "ErgunWenYuDrag", two_way: bool = True) -> None:
    """Create the shipped DPMFoam case: a box mesh, quiescent or uniformly fed fluid.

    The box ``[lo, hi]`` is cut into ``cells = (nx, ny, nz)`` equal hexahedra.
    Fluid enters through the face ``inlet`` at the low end of ``flow_axis``
    with the superficial velocity ``inlet_velocity`` (the inlet cells hold no
    particles, so superficial = interstitial there) and leaves through
    ``outlet`` (pressure 0) at the high end; the four other faces form the
    patch ``walls`` (``slip`` or ``noSlip``). Gravity is 0 in the OpenFOAM case:
    the participant adds the hydrostatic part of the pressure and the
    buoyancy itself, so OpenFOAM's ``p`` is the dynamic (modified) pressure
    :math:`p - \\rho_f \\mathbf g\\cdot\\mathbf x` and the particles it carries do
    not fall within a window.

    Parameters
    ----------
    case : str
        Folder to create (must not exist or be empty); it receives the
        marker :data:`CASE_MARKER` first.
    lo, hi : (3,) array_like
        Box corners [m].
    cells : (3,) ints
        Cell counts.
    phase : str
        Name of the continuous phase (fields ``U.<phase>``, ``alpha.<phase>``).
    density, viscosity : float
        Fluid density [kg/m^3] and dynamic viscosity [Pa s].
    inlet_velocity : (3,) array_like
        Superficial velocity at the inlet [m/s].
    inlet_pressure : float, optional
        Kinematic dynamic pressure [m^2/s^2] at the inlet; given, the inlet is
        pressure-driven (``fixedValue`` p, velocity from the flux) instead of
        velocity-driven. A velocity inlet makes DPMFoam's first cell row see a
        lower cell velocity (its reconstruction from the inlet flux), so the
        pressure-driven inlet is the exact one for fixed-bed checks.
    side_walls : {"slip", "noSlip"}
    write_format : {"ascii", "binary"}
    alpha_min : float
        Smallest fluid fraction DPMFoam allows (``1 - alphaMax``).
    drag_model : str
        OpenFOAM's particle force model name (``ErgunWenYuDrag``, ``WenYuDrag``...).
    two_way : bool
        Whether the cloud forces act back on the fluid (``coupled``).
    """
    case = os.fspath(case)
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    n = [int(c) for c in cells]
    os.makedirs(case, exist_ok=True)
    write_atomic(os.path.join(case, CASE_MARKER), _MARKER_TEXT)  # first: a partial case is ours too
    os.makedirs(os.path.join(case, "system"), exist_ok=True)
    os.makedirs(os.path.join(case, "constant"), exist_ok=True)
    os.makedirs(os.path.join(case, "0"), exist_ok=True)
    v = [[lo[0], lo[1], lo[2]], [hi[0], lo[1], lo[2]], [hi[0], hi[1], lo[2]], [lo[0], hi[1], lo[2]],
         [lo[0], lo[1], hi[2]], [hi[0], lo[1], hi[2]], [hi[0], hi[1], hi[2]], [lo[0], hi[1], hi[2]]]
    # faces of the hex (0 1 2 3 4 5 6 7) on the low/high side of each axis
    faces = {(0, 0): "(0 4 7 3)", (0, 1): "(1 2 6 5)", (1, 0): "(0 1 5 4)", (1, 1): "(3 7 6 2)",
             (2, 0): "(0 3 2 1)", (2, 1): "(4 5 6 7)"}
    side = "\n".join(f"            {faces[(a, s)]}" for a in range(3) if a != flow_axis for s in (0, 1))
    block = header("dictionary", "blockMeshDict", "system") + f"""
scale 1;
vertices
(
{chr(10).join('    ' + _vec(p) for p in v)}
);
blocks ( hex (0 1 2 3 4 5 6 7) ({n[0]} {n[1]} {n[2]}) simpleGrading (1 1 1) );
edges ();
boundary
(
    inlet  {{ type patch; faces ( {faces[(flow_axis, 0)]} ); }}
    outlet {{ type patch; faces ( {faces[(flow_axis, 1)]} ); }}
    walls
    {{
        type wall;
        faces
        (
{side}
        );
    }}
);
"""
    write_atomic(os.path.join(case, "system", "blockMeshDict"), block)
    write_atomic(os.path.join(case, "system", "controlDict"), header("dictionary", "controlDict", "system") + f"""
application     DPMFoam;
startFrom       latestTime;
startTime       0;
stopAt          endTime;
endTime         0;
deltaT          1e-4;
writeControl    runTime;
writeInterval   1;
purgeWrite      0;
writeFormat     {write_format};
writePrecision  12;
writeCompression off;
timeFormat      general;
timePrecision   12;
runTimeModifiable false;
""")
    write_atomic(os.path.join(case, "system", "fvSchemes"), header("dictionary", "fvSchemes", "system") + f"""
ddtSchemes {{ default Euler; }}
gradSchemes {{ default Gauss linear; }}
divSchemes
{{
    default         none;
    div(alphaPhi.{phase},U.{phase}) Gauss linearUpwindV grad(U.{phase});
    div(((alpha.{phase}*nuEff.{phase})*dev2(T(grad(U.{phase}))))) Gauss linear;
}}
laplacianSchemes {{ default Gauss linear corrected; }}
interpolationSchemes {{ default linear; }}
snGradSchemes {{ default corrected; }}
""")
    write_atomic(os.path.join(case, "system", "fvSolution"), header("dictionary", "fvSolution", "system") + f"""
solvers
{{
    p     {{ solver GAMG; tolerance 1e-10; relTol 0.01; smoother GaussSeidel; }}
    pFinal {{ solver GAMG; tolerance 1e-10; relTol 0; smoother GaussSeidel; }}
    "U.{phase}.*" {{ solver PBiCGStab; preconditioner DILU; tolerance 1e-12; relTol 0; }}
}}
PIMPLE
{{
    nOuterCorrectors 1;
    nCorrectors     2;
    momentumPredictor yes;
    nNonOrthogonalCorrectors 0;
    pRefCell        0;
    pRefValue       0;
}}
relaxationFactors {{ }}
""")
    nu = viscosity / density
    write_atomic(os.path.join(case, "constant", "transportProperties"),
                 header("dictionary", "transportProperties", "constant") + f"""
continuousPhase {phase};
rho.{phase}     {density:.12g};
transportModel  Newtonian;
nu              {nu:.12g};
""")
    write_atomic(os.path.join(case, "constant", f"turbulenceProperties.{phase}"),
                 header("dictionary", f"turbulenceProperties.{phase}", "constant") + "simulationType laminar;\n")
    write_atomic(os.path.join(case, "constant", "g"),
                 header("uniformDimensionedVectorField", "g", "constant") +
                 "dimensions [0 1 -2 0 0 0 0];\nvalue (0 0 0);\n")
    write_atomic(os.path.join(case, "constant", "kinematicCloudProperties"),
                 header("dictionary", "kinematicCloudProperties", "constant") + f"""
solution
{{
    active          true;
    coupled         {'true' if two_way else 'false'};
    transient       yes;
    cellValueSourceCorrection off;
    maxCo           1;
    interpolationSchemes
    {{
        rho.{phase}     cell;
        U.{phase}       cell;
        mu.{phase}      cell;
        alpha.{phase}   cell;
    }}
    averagingMethod basic;
    integrationSchemes {{ U Euler; }}
    sourceTerms {{ schemes {{ U semiImplicit 1; }} }}
}}
constantProperties
{{
    parcelTypeId    1;
    rhoMin          1e-15;
    minParcelMass   1e-30;
    rho0            1e12;
    youngsModulus   1e8;
    poissonsRatio   0.35;
    constantVolume  false;
    alphaMax        {1.0 - alpha_min:.12g};
}}
subModels
{{
    particleForces
    {{
        {drag_model} {{ alphac alpha.{phase}; }}
    }}
    injectionModels {{ }}
    dispersionModel none;
    patchInteractionModel standardWallInteraction;
    standardWallInteractionCoeffs {{ type rebound; e 1; mu 0; }}
    heatTransferModel none;
    surfaceFilmModel none;
    collisionModel none;
    stochasticCollisionModel none;
    packingModel none;
    dampingModel none;
    isotropyModel none;
    radiation off;
}}
cloudFunctions {{ }}
""")
    U0 = np.asarray(inlet_velocity, float)
    if inlet_pressure is None:
        u_inlet = f"""inlet
    {{
        type            interstitialInletVelocity;
        inletVelocity   uniform {_vec(U0)};
        value           uniform {_vec(U0)};
        phi             phi.{phase};
        alpha           alpha.{phase};
    }}"""
        p_inlet = f"inlet  {{ type fixedFluxPressure; phi phi.{phase}; value uniform 0; }}"
    else:
        u_inlet = (f"inlet  {{ type pressureInletOutletVelocity; phi phi.{phase}; inletValue uniform (0 0 0); "
                   "value uniform (0 0 0); }")
        p_inlet = f"inlet  {{ type fixedValue; value uniform {float(inlet_pressure):.12g}; }}"
    write_atomic(os.path.join(case, "0", f"U.{phase}"), header("volVectorField", f"U.{phase}", "0") + f"""
dimensions      [0 1 -1 0 0 0 0];
internalField   uniform {_vec(U0)};
boundaryField
{{
    {u_inlet}
    outlet {{ type pressureInletOutletVelocity; phi phi.{phase}; inletValue uniform (0 0 0); value uniform (0 0 0); }}
    walls  {{ type {side_walls}; }}
}}
""")
    write_atomic(os.path.join(case, "0", "p"), header("volScalarField", "p", "0") + f"""
dimensions      [0 2 -2 0 0 0 0];
internalField   uniform 0;
boundaryField
{{
    {p_inlet}
    outlet {{ type fixedValue; value uniform 0; }}
    walls  {{ type fixedFluxPressure; phi phi.{phase}; value uniform 0; }}
}}
""")
