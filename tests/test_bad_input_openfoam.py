"""Bad input and faults of the OpenFOAM participant (coupling.openfoam).

Reference: the error contract of the project style guide (section *Errors*):
the constructor and ``step`` raise ``ValueError`` (bad value) or ``TypeError``
(bad type) whose message names the parameter and shows the value; every case
matches it with a regex holding both. Besides: ``overwrite=True`` deletes only
a case made by multigrain, a failed start leaves nothing on disk, missing
foamlib counts as missing OpenFOAM, and clipped porosity is reported.

The constructor checks its arguments before it touches OpenFOAM or the disk,
so the argument matrix runs without OpenFOAM; tests marked ``needs_openfoam``
run Debian's OpenFOAM v1912 (blockMesh, postProcess, DPMFoam), kept to a few
small cases.
"""
import importlib.util
import math
import os
import pathlib
import re
import subprocess
import sys
import warnings

import numpy as np
import pytest

from coupling.openfoam import (CASE_MARKER, OpenFOAMError, OpenFOAMNotFoundError, OpenFOAMParticipant,
                               PorosityClippingWarning, check_replaceable, openfoam_available, openfoam_missing,
                               write_template_case)
from coupling.openfoam import case as case_module
from coupling.openfoam import participant as participant_module

pytestmark = pytest.mark.bad_input

needs_openfoam = pytest.mark.skipif(not openfoam_available(), reason="OpenFOAM (DPMFoam + WM_PROJECT_DIR) and "
                                    "foamlib are not installed; CI installs them")

AIR = dict(density=1.2, viscosity=1.8e-5)
BOX = ((0.0, 0.0, 0.0), (0.01, 0.01, 0.02))
CELLS = (1, 1, 2)
NAN, INF = math.nan, math.inf


def shown(bad):
    """Regex for the value as the message shows it (its repr)."""
    return re.escape(repr(bad))


# --------------------------------------------------------------------------- constructor arguments
# (keyword, bad value, exception, how the message shows the value; None: its repr)
BAD_ARGUMENTS = [
    ("case", 3, TypeError, None),
    ("case", None, TypeError, None),
    ("n_particles", -1, ValueError, None),
    ("n_particles", 2.5, TypeError, None),
    ("n_particles", "3", TypeError, None),
    ("n_particles", True, TypeError, None),
    ("box", ((0, 0, 0), (0.01, NAN, 0.02)), ValueError, None),
    ("box", ((0, 0, 0), (0.01, INF, 0.02)), ValueError, None),
    ("box", ((0, 0, 0), (0.01, 0.01)), ValueError, None),
    ("box", ((0, 0, 0), (0.01, 0.01, 0.02), (1, 1, 1)), ValueError, None),
    ("box", ((0, 0, 0), (0.01j, 0.01, 0.02)), TypeError, None),
    ("box", (("0", "0", "0"), ("1", "1", "1")), TypeError, None),
    ("box", "unit box", TypeError, None),
    ("box", ((0, 0, 0), (0.01, -0.01, 0.02)), ValueError, None),
    ("box", ((0, 0, 0), (0.01, 0.0, 0.02)), ValueError, None),
    ("cells", (1, 0, 2), ValueError, None),
    ("cells", (1, 2), ValueError, None),
    ("cells", (1.5, 1, 2), TypeError, None),
    ("cells", (1.0, 1, 2), TypeError, None),
    ("cells", ("1", 1, 2), TypeError, None),
    ("cells", (True, 1, 2), TypeError, None),
    ("cells", (NAN, 1, 2), TypeError, None),
    ("cells", "1 1 2", TypeError, None),
    ("density", -1.0, ValueError, None),
    ("density", 0.0, ValueError, None),
    ("density", NAN, ValueError, None),
    ("density", INF, ValueError, None),
    ("density", "1.2", TypeError, None),
    ("density", 1.2j, TypeError, None),
    ("density", True, TypeError, None),
    ("viscosity", -1.8e-5, ValueError, None),
    ("viscosity", NAN, ValueError, None),
    ("viscosity", "1.8e-5", TypeError, None),
    ("viscosity", np.complex128(1.8e-5), TypeError, None),
    ("drag", "stokes", ValueError, None),
    ("drag", 3, TypeError, None),
    ("drag", ["wen_yu"], TypeError, None),
    ("inlet_velocity", (0.0, 0.0, NAN), ValueError, None),
    ("inlet_velocity", (0.0, 0.0, INF), ValueError, None),
    ("inlet_velocity", (0.0, 0.1), ValueError, None),
    ("inlet_velocity", (0.0, 0.0, 0.1j), TypeError, None),
    ("inlet_velocity", ("0", "0", "0.1"), TypeError, None),
    ("inlet_velocity", (0.0, 0.0, None), TypeError, None),
    ("inlet_velocity", (0.0, 0.0, True), TypeError, None),
    ("inlet_velocity", "fast", TypeError, None),
    ("inlet_pressure", NAN, ValueError, None),
    ("inlet_pressure", "20", TypeError, None),
    ("inlet_pressure", 20j, TypeError, None),
    ("gravity", (0.0, 0.0, NAN), ValueError, None),
    ("gravity", (0.0, -9.81), ValueError, None),
    ("gravity", "down", TypeError, None),
    ("flow_axis", 3, ValueError, None),
    ("flow_axis", -1, ValueError, None),
    ("flow_axis", 1.0, TypeError, None),
    ("flow_axis", 1.7, TypeError, None),
    ("flow_axis", True, TypeError, None),
    ("flow_axis", "w", ValueError, None),
    ("flow_axis", "Z", ValueError, None),
    ("side_walls", "sticky", ValueError, None),
    ("side_walls", 0, TypeError, None),
    ("write_format", "hdf5", ValueError, None),
    ("alpha_min", 0.0, ValueError, None),
    ("alpha_min", 1.0, ValueError, None),
    ("alpha_min", 1.5, ValueError, None),
    ("alpha_min", -0.3, ValueError, None),
    ("alpha_min", NAN, ValueError, None),
    ("alpha_min", "0.3", TypeError, None),
    ("phase", "hot air", ValueError, None),
    ("phase", "air/water", ValueError, None),
    ("phase", 3, TypeError, None),
    ("two_way", "no", TypeError, None),
    ("overwrite", "yes", TypeError, None),
    ("overwrite", 1, TypeError, None),
    ("reference_pressure", NAN, ValueError, None),
    ("reference_pressure", "1e5", TypeError, None),
    ("reference_point", (0.0, 0.0), ValueError, None),
    ("reference_point", (0.0, 0.0, NAN), ValueError, None),
    ("cfd_dt", 0.0, ValueError, None),
    ("cfd_dt", NAN, ValueError, None),
    ("timeout", -1.0, ValueError, None),
    ("timeout", "60", TypeError, None),
    ("keep_times", 0, ValueError, None),
    ("keep_times", 1.5, TypeError, None),
    ("keep_times", True, TypeError, None),
    ("solver", 3, TypeError, None),
    ("solver", "", ValueError, None),
    ("project_dir", 3, TypeError, None),
]


def _arguments(tmp_path, keyword, bad):
    args = dict(case=tmp_path / "c", n_particles=1, box=BOX, cells=CELLS, **AIR)
    args[keyword] = bad
    return args


@pytest.mark.parametrize("keyword, bad, error, text", BAD_ARGUMENTS,
                         ids=[f"{k}={v!r}" for k, v, _, _ in BAD_ARGUMENTS])
def test_bad_constructor_argument_is_named_before_anything_runs(tmp_path, keyword, bad, error, text):
    """Each bad argument: the error names the parameter and shows the value; nothing is written to disk."""
    with pytest.raises(error, match=rf"{keyword}\b.*{text or shown(bad)}"):
        OpenFOAMParticipant(**_arguments(tmp_path, keyword, bad))
    assert os.listdir(tmp_path) == []


def test_box_without_cells_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"give both box and cells"):
        OpenFOAMParticipant(tmp_path / "c", 1, box=BOX)


# --------------------------------------------------------------------------- overwrite: only our own case
def test_overwrite_refuses_a_folder_with_a_users_file(tmp_path):
    """overwrite=True on a folder that is not a case made by multigrain: refused, the user's file is kept."""
    folder = tmp_path / "c"
    folder.mkdir()
    (folder / "measurements.csv").write_text("t,p\n0,101325\n")
    with pytest.raises(ValueError, match=rf"refusing to delete '{re.escape(str(folder))}'.*no "
                                         rf"{re.escape(CASE_MARKER)} marker"):
        OpenFOAMParticipant(folder, 1, box=BOX, cells=CELLS, overwrite=True, **AIR)
    assert (folder / "measurements.csv").read_text() == "t,p\n0,101325\n"
    assert sorted(os.listdir(tmp_path)) == ["c"]


def test_overwrite_refuses_a_case_of_ours_holding_a_users_file(tmp_path):
    """A case we wrote, into which the user put a file: refused, naming the file."""
    folder = tmp_path / "c"
    write_template_case(folder, *BOX, CELLS)
    (folder / "notes.txt").write_text("keep me")
    with pytest.raises(ValueError, match=r"refusing to delete .*\['notes\.txt'\]"):
        OpenFOAMParticipant(folder, 1, box=BOX, cells=CELLS, overwrite=True, **AIR)
    assert (folder / "notes.txt").read_text() == "keep me"


def test_overwrite_refuses_a_marker_without_a_case(tmp_path):
    folder = tmp_path / "c"
    folder.mkdir()
    (folder / CASE_MARKER).write_text("")
    (folder / "data").mkdir()
    with pytest.raises(ValueError, match=r"refusing to delete .*no system/controlDict"):
        check_replaceable(folder)
    assert (folder / "data").is_dir()


def test_without_overwrite_an_existing_case_is_refused(tmp_path):
    folder = tmp_path / "c"
    write_template_case(folder, *BOX, CELLS)
    with pytest.raises(ValueError, match=rf"case folder '{re.escape(str(folder))}' exists.*overwrite=True"):
        OpenFOAMParticipant(folder, 1, box=BOX, cells=CELLS, **AIR)


def test_a_file_as_case_is_refused(tmp_path):
    path = tmp_path / "c"
    path.write_text("not a folder")
    with pytest.raises(ValueError, match=rf"case '{re.escape(str(path))}' exists and is not a folder"):
        OpenFOAMParticipant(path, 1, box=BOX, cells=CELLS, overwrite=True, **AIR)
    assert path.read_text() == "not a folder"


def test_case_with_logs_time_folders_and_foam_file_is_replaceable(tmp_path):
    """What OpenFOAM and the participant add to a case (logs, time folders, .foam) does not block replacing it."""
    folder = tmp_path / "c"
    write_template_case(folder, *BOX, CELLS)
    for name in ("0.002", "log.DPMFoam", "c.foam", "postProcessing", "processor0"):
        (folder / name).mkdir() if name[0] in "0pP" else (folder / name).write_text("")
    check_replaceable(folder)  # does not raise


def test_stale_build_folders_of_dead_processes_are_removed(tmp_path):
    """A build folder left by a killed process (same host, dead pid, our marker) is removed; others are kept."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    host = participant_module.socket.gethostname()
    names = {f".c.partial-{host}-{dead.pid}": True, f".c.replaced-{host}-{dead.pid}": True,
             f".c.partial-{host}-{os.getppid()}": True, f".c.partial-otherhost-{dead.pid}": True,
             f".d.partial-{host}-{dead.pid}": True, f".c.partial-{host}-{dead.pid + 100000000}": False}
    for name, marked in names.items():
        (tmp_path / name).mkdir()
        if marked:
            (tmp_path / name / CASE_MARKER).write_text("")
    participant_module._remove_stale_builds(str(tmp_path), "c")
    left = set(os.listdir(tmp_path))
    assert left == set(names) - {f".c.partial-{host}-{dead.pid}", f".c.replaced-{host}-{dead.pid}"}


@needs_openfoam
def test_overwrite_replaces_our_case_and_a_failed_overwrite_keeps_it(tmp_path, monkeypatch):
    """Our case + overwrite=True: replaced by the new one (new mesh, old time folders gone). A replacement
    whose blockMesh fails leaves the old case as it was and no build folder."""
    folder = tmp_path / "c"
    old = OpenFOAMParticipant(folder, 1, box=BOX, cells=CELLS, **AIR)
    assert old.n_cells == 2
    (folder / "0.002").mkdir()  # as a run leaves it
    before = sorted(os.listdir(folder))
    fake = tmp_path / "fakebin"
    fake.mkdir()
    (fake / "blockMesh").write_text("#!/bin/sh\necho 'FOAM FATAL ERROR: fake blockMesh'\nexit 1\n")
    (fake / "blockMesh").chmod(0o755)
    path = os.environ["PATH"]
    monkeypatch.setenv("PATH", str(fake))
    with pytest.raises(OpenFOAMError, match=rf"(?s)could not create the case '{re.escape(str(folder))}'.*"
                                            r"fake blockMesh"):
        OpenFOAMParticipant(folder, 1, box=BOX, cells=(1, 1, 4), overwrite=True, **AIR)
    assert sorted(os.listdir(folder)) == before
    assert sorted(os.listdir(tmp_path)) == ["c", "fakebin"]
    monkeypatch.setenv("PATH", path)
    new = OpenFOAMParticipant(folder, 1, box=BOX, cells=(1, 1, 4), overwrite=True, **AIR)
    assert new.n_cells == 4 and new.time == 0.0
    assert not (folder / "0.002").exists() and (folder / CASE_MARKER).is_file()
    assert sorted(os.listdir(tmp_path)) == ["c", "fakebin"]


@needs_openfoam
def test_start_without_blockmesh_leaves_nothing_and_the_retry_succeeds(tmp_path, monkeypatch):
    """blockMesh missing from PATH, then failing: each a clear error, no partial case; with OpenFOAM back
    on PATH the same call (without overwrite) succeeds."""
    folder = tmp_path / "runs" / "c"
    empty = tmp_path / "emptybin"
    empty.mkdir()
    path = os.environ["PATH"]
    monkeypatch.setenv("PATH", str(empty))
    with pytest.raises(OpenFOAMNotFoundError, match=r"'blockMesh' not found on PATH"):
        OpenFOAMParticipant(folder, 1, box=BOX, cells=CELLS, **AIR)
    assert os.listdir(folder.parent) == []
    (empty / "blockMesh").write_text("#!/bin/sh\nexit 3\n")
    (empty / "blockMesh").chmod(0o755)
    with pytest.raises(OpenFOAMError, match=r"blockMesh .* failed \(exit code 3\)"):
        OpenFOAMParticipant(folder, 1, box=BOX, cells=CELLS, **AIR)
    assert os.listdir(folder.parent) == []
    monkeypatch.setenv("PATH", path)
    of = OpenFOAMParticipant(folder, 1, box=BOX, cells=CELLS, **AIR)
    assert of.n_cells == 2 and os.listdir(folder.parent) == ["c"]


# --------------------------------------------------------------------------- foamlib missing
@pytest.fixture
def no_foamlib(monkeypatch):
    """``import foamlib`` raises ImportError, as after ``pip install -e .`` without the openfoam extra."""
    monkeypatch.setitem(sys.modules, "foamlib", None)


def test_missing_foamlib_is_reported_missing(no_foamlib):
    assert openfoam_available() is False
    assert re.search(r"foamlib is not installed: pip install 'multigrain\[openfoam\]'", openfoam_missing())


def test_missing_foamlib_is_an_import_error_naming_it(tmp_path, no_foamlib):
    with pytest.raises(ImportError, match=r"needs foamlib"):
        OpenFOAMParticipant(tmp_path / "c", 1, box=BOX, cells=CELLS, **AIR)
    assert os.listdir(tmp_path) == []


def test_missing_solver_and_data_folder_are_reported(tmp_path, monkeypatch):
    pytest.importorskip("foamlib")
    monkeypatch.setenv("PATH", str(tmp_path))
    assert re.search(r"DPMFoam is not on PATH", openfoam_missing())
    (tmp_path / "DPMFoam").write_text("#!/bin/sh\n")
    (tmp_path / "DPMFoam").chmod(0o755)
    monkeypatch.delenv("WM_PROJECT_DIR", raising=False)
    monkeypatch.setattr(case_module, "_PROJECT_DIR_CANDIDATES", ())
    assert re.search(r"no OpenFOAM data folder", openfoam_missing())
    assert openfoam_available() is False


def test_fluidised_bed_example_without_foamlib_says_so_and_exits_cleanly(no_foamlib, capsys):
    """The Quick start install has no foamlib: the example prints why it shows nothing and returns."""
    path = pathlib.Path(__file__).parents[1] / "examples" / "fluidised_bed.py"
    spec = importlib.util.spec_from_file_location("fluidised_bed_example", path)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    assert example.main() is None
    out = capsys.readouterr().out
    assert re.search(r"needs OpenFOAM \(DPMFoam\) and foamlib; foamlib is not installed", out)


# --------------------------------------------------------------------------- running
@pytest.fixture(scope="module")
def small_case(tmp_path_factory):
    if not openfoam_available():
        pytest.skip("OpenFOAM (DPMFoam + WM_PROJECT_DIR) and foamlib are not installed")
    of = OpenFOAMParticipant(tmp_path_factory.mktemp("of") / "c", 1, box=BOX, cells=CELLS, **AIR)
    of.exchange.write("position", [[0.005, 0.005, 0.005]])
    of.exchange.write("radius", [5e-4])
    return of


@pytest.mark.parametrize("bad, error", [(NAN, ValueError), (INF, ValueError), (0.0, ValueError),
                                        (-0.002, ValueError), ("0.002", TypeError), (0.002j, TypeError),
                                        (True, TypeError), (None, TypeError)])
def test_bad_window_length_is_named(small_case, bad, error):
    with pytest.raises(error, match=rf"dt .*{shown(bad)}"):
        small_case.step(bad)
    assert small_case.time == 0.0


@pytest.mark.parametrize("radius", [0.0, -5e-4])
def test_radius_not_positive_is_refused_at_step(small_case, radius):
    small_case.exchange.write("radius", [radius])
    try:
        with pytest.raises(ValueError, match=rf"radius must be > 0 m, got {shown(radius)}"):
            small_case.step(0.002)
    finally:
        small_case.exchange.write("radius", [5e-4])
    assert small_case.time == 0.0


@pytest.mark.parametrize("field, bad, match", [
    ("position", [[0.005, NAN, 0.005]], r"field 'position' has a non-finite value nan"),
    ("velocity", [[0.0, 0.0, INF]], r"field 'velocity' has a non-finite value inf"),
    ("radius", [NAN], r"field 'radius' has a non-finite value nan"),
    ("position", [[0.005, 0.005]], r"field 'position' expects shape \(1, 3\), got \(1, 2\)"),
    ("radius", [5e-4, 5e-4], r"field 'radius' expects shape \(1,\), got \(2,\)"),
    ("porosity", np.ones(2), r"field 'porosity' is read-only"),
])
def test_bad_exchange_write_is_named(small_case, field, bad, match):
    with pytest.raises(ValueError, match=match):
        small_case.exchange.write(field, bad)


# --------------------------------------------------------------------------- porosity clipping
@needs_openfoam
def test_over_filled_cell_clipped_by_openfoam_is_reported(tmp_path):
    """Two 1 cm cells: 200 spheres of 2 mm in the lower one (fluid fraction 1 - 200 V_p / V_c = 0.162, below
    alpha_min = 0.3), 131 in the upper one (0.451). OpenFOAM clips the lower cell to exactly 0.3 (so the
    clipping is real) and keeps the upper one (to 1e-9, the fixed-bed agreement of DPMFoam's basic
    averaging); the participant warns once, naming 1 cell and 0.162, and records every clipped window."""
    h, d = 0.01, 2e-3
    vp = math.pi / 6 * d ** 3
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(0.1 * h, 0.9 * h, (200, 3)),
                        rng.uniform(0.1 * h, 0.9 * h, (131, 3)) + [0, 0, h]])
    eps = 1 - np.array([200, 131]) * vp / h ** 3
    of = OpenFOAMParticipant(tmp_path / "c", len(x), box=((0, 0, 0), (h, h, 2 * h)), cells=(1, 1, 2), **AIR)
    of.exchange.write("position", x)
    of.exchange.write("radius", np.full(len(x), d / 2))
    with pytest.warns(PorosityClippingWarning,
                      match=rf"porosity clipped in 1 of 2 cell\(s\).*as low as {eps[0]:.3g} \(cells \[0\]\).*"
                            r"alpha_min = 0\.3"):
        of.step(0.002)
    alpha = of.exchange.read("porosity")
    assert alpha[0] == pytest.approx(0.3, rel=1e-9)
    assert alpha[1] == pytest.approx(eps[1], rel=1e-9)
    assert len(of.clipped) == 1 and of.clipped[0][1].tolist() == [0]
    assert of.clipped[0][2] == pytest.approx(eps[0], rel=1e-9)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PorosityClippingWarning)
        of.step(0.002)  # as deep as before: recorded, not warned again
    assert len(of.clipped) == 2 and of.clipped[1][0] == pytest.approx(0.004)
