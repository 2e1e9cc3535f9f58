"""Tests of the ``multigrain`` command line (:mod:`multigrain.cli`)."""
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

from multigrain.cli import main

REPO = Path(__file__).resolve().parents[1]

SCRIPT = """\
import json, os, sys
import numba
with open(os.path.join(os.path.dirname(__file__), "out.json"), "w") as f:
    json.dump({"argv": sys.argv, "name": __name__,
               "env": os.environ.get("NUMBA_NUM_THREADS"),
               "threads": numba.get_num_threads(),
               "path0": sys.path[0]}, f)
"""


@pytest.fixture
def script(tmp_path):
    path = tmp_path / "job.py"
    path.write_text(SCRIPT)
    return path


def test_info_prints_versions_threads_and_cache(capsys):
    assert main(["info", "--no-render"]) == 0
    out = capsys.readouterr().out
    for line in ("multigrain", "python", "numba threads", "numba threading layer",
                 "numba cache dir"):
        assert line in out
    assert re.search(rf"^numpy\s+: {re.escape(np.__version__)}$", out, re.MULTILINE)
    assert f"{numba.config.NUMBA_NUM_THREADS} max" in out


def test_run_executes_script_as_main_with_argv(script, tmp_path):
    saved_argv = list(sys.argv)
    assert main(["run", str(script), "a", "--flag", "-x"]) == 0
    out = json.loads((tmp_path / "out.json").read_text())
    assert out["argv"] == [str(script), "a", "--flag", "-x"]
    assert out["name"] == "__main__"
    assert out["path0"] == str(tmp_path)
    assert sys.argv == saved_argv                      # restored


def test_run_script_system_exit_propagates(tmp_path):
    path = tmp_path / "fail.py"
    path.write_text("import sys\nsys.exit(3)\n")
    with pytest.raises(SystemExit) as error:
        main(["run", str(path)])
    assert error.value.code == 3


@pytest.mark.parametrize("position", ["before", "after"])
@pytest.mark.parametrize("n_threads", [0, -1, numba.config.NUMBA_NUM_THREADS + 1])
def test_run_rejects_thread_count_out_of_range(script, capsys, n_threads, position):
    option = ["--threads", str(n_threads)]
    argv = (["run", *option, str(script)] if position == "before"
            else ["run", str(script), *option])
    with pytest.raises(SystemExit) as error:
        main(argv)
    assert error.value.code == 2
    assert f"got {n_threads}" in capsys.readouterr().err


def test_run_rejects_non_integer_thread_count(script, capsys):
    with pytest.raises(SystemExit) as error:
        main(["run", str(script), "--threads=two"])
    assert error.value.code == 2
    assert "invalid int value" in capsys.readouterr().err


def test_run_missing_script(tmp_path, capsys):
    missing = tmp_path / "missing.py"
    with pytest.raises(SystemExit) as error:
        main(["run", str(missing)])
    assert error.value.code == 2
    assert "script not found" in capsys.readouterr().err


def test_no_command_is_an_error(capsys):
    with pytest.raises(SystemExit) as error:
        main([])
    assert error.value.code == 2


def _run_module(*args):
    """``python -m multigrain ARGS`` in a fresh process (thread settings are global)."""
    env = dict(os.environ)
    env.pop("NUMBA_NUM_THREADS", None)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    return subprocess.run([sys.executable, "-m", "multigrain", *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=120)


def test_module_run_sets_numba_threads(script, tmp_path):
    result = _run_module("run", str(script), "--threads", "1", "x")
    assert result.returncode == 0, result.stderr
    out = json.loads((tmp_path / "out.json").read_text())
    assert out["argv"] == [str(script), "x"]
    assert out["env"] == "1"
    assert out["threads"] == 1


def test_module_run_passes_later_threads_option_to_script(script, tmp_path):
    result = _run_module("run", "--threads", "1", str(script), "--threads", "7")
    assert result.returncode == 0, result.stderr
    out = json.loads((tmp_path / "out.json").read_text())
    assert out["argv"] == [str(script), "--threads", "7"]
    assert out["threads"] == 1


def test_module_info_exit_status():
    result = _run_module("info", "--no-render")
    assert result.returncode == 0, result.stderr
    from coupling import _jit    # the folder the kernels are cached in, in a fresh process too
    assert re.search(rf"^numba cache dir\s+: {re.escape(str(_jit._CACHE_DIR))}$", result.stdout,
                     re.MULTILINE), result.stdout


COMPONENTS = ("scikit-fem", "dask / distributed", "foamlib", "OpenFOAM solvers", "CHOLMOD (scikit-sparse)",
              "pyvista (off-screen)", "matplotlib", "mpi4py")


def test_info_lists_every_optional_component(capsys):
    """One row per optional component: usable with its version, or not usable with the reason
    (pyvista's render not checked with ``--no-render``); the verdicts agree with what is
    installed here."""
    import importlib.util
    import shutil

    assert main(["info", "--no-render"]) == 0
    out = capsys.readouterr().out
    rows = {}
    for name in COMPONENTS:
        found = re.search(rf"^{re.escape(name)}\s+: (usable|not usable|not checked): (.*)$", out, re.MULTILINE)
        assert found, f"no row for {name}:\n{out}"
        rows[name] = found.groups()
    import skfem
    assert rows["scikit-fem"] == ("usable", f"{skfem.__version__} (for FEM and FEM x DEM (fem/))")
    on_path = shutil.which("DPMFoam") and shutil.which("blockMesh")
    assert (rows["OpenFOAM solvers"][0] == "usable") <= bool(on_path)
    if importlib.util.find_spec("pyvista") is None:
        assert rows["pyvista (off-screen)"][0] == "not usable"
        assert rows["pyvista (off-screen)"][1].startswith("not installed (pip install pyvista)")
    else:
        assert rows["pyvista (off-screen)"][0] == "not checked"
    if importlib.util.find_spec("mpi4py") is None:
        assert rows["mpi4py"][1].startswith("not installed")


def test_info_says_why_openfoam_is_not_usable(monkeypatch):
    """Without the OpenFOAM programs on PATH the row names the missing ones and the package."""
    from multigrain import components

    monkeypatch.setattr(components.shutil, "which", lambda program: None)
    row = {c.name: c for c in components.optional_components(render=False)}["OpenFOAM solvers"]
    assert not row.usable
    assert row.detail == "DPMFoam and blockMesh not on PATH (Debian: apt-get install -y openfoam)"


FAKE_PYVISTA = """\
import numpy as np

class Plotter:
    def __init__(self, off_screen, window_size):
        assert off_screen
    def add_mesh(self, mesh, color):
        pass
    def screenshot(self, return_img):
        {screenshot}
    def close(self):
        pass

def Sphere():
    return None
"""


@pytest.mark.parametrize("screenshot, usable, detail", [
    ("return np.arange(12).reshape(2, 2, 3)", True, r"off-screen rendering works"),
    ("return np.zeros((2, 2, 3))", False, r"but the off-screen render is blank"),
    ("raise RuntimeError('no OpenGL context')", False,
     r"but off-screen rendering fails \(exit status 1: RuntimeError: no OpenGL context; .*xvfb\)"),
])
def test_info_checks_pyvista_off_screen_in_a_child(tmp_path, monkeypatch, screenshot, usable, detail):
    """The render check runs in a child process: a working, a blank and a failing renderer
    (a stand-in pyvista module) each get their verdict."""
    from multigrain import components

    (tmp_path / "pyvista.py").write_text(FAKE_PYVISTA.format(screenshot=screenshot))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    row = {c.name: c for c in components.optional_components()}["pyvista (off-screen)"]
    assert row.usable is usable
    assert re.search(detail, row.detail), row.detail
