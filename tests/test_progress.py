"""Progress bars and the first-compilation notice (:mod:`coupling.progress`).

The switch: ``MULTIGRAIN_PROGRESS=0`` silences every bar, ``progress=False`` one call,
and with neither a bar shows only where stderr is a terminal (here a stand-in whose
``isatty()`` is True); ``MULTIGRAIN_PROGRESS=1`` forces the bars on a pipe. The
compile notice is checked in child processes with an empty Numba cache folder: said
once on the first run, not at all once the kernels are cached.
"""
import hashlib
import importlib.util
import io
import logging
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from coupling import CouplingManager, progress
from dem_core import Material, Scene
from dem_core.packing import regular_lattice
from dem_core.preparation import gravity_deposition

ROOT = Path(__file__).resolve().parents[1]
GRAIN = Material(young=1e6, poisson=0.3, density=2500.0, friction=0.3)


class Terminal(io.StringIO):
    """A stderr that says it is a terminal."""

    def isatty(self):
        return True


def on_terminal(monkeypatch):
    """stderr replaced by a terminal stand-in, MULTIGRAIN_PROGRESS unset; called in the test
    body (pytest's capture sets sys.stderr again after the fixtures)."""
    monkeypatch.delenv(progress.ENV, raising=False)
    stream = Terminal()
    monkeypatch.setattr(sys, "stderr", stream)
    return stream


def _scene():
    """27 spheres on a cubic lattice in a box, under gravity."""
    c, r = regular_lattice((0, 0, 0), (0.006, 0.006, 0.006), 1e-3)
    s = Scene(gravity=(0.0, 0.0, -9.81), damping=0.5)
    s.add_spheres(c, 0.9 * r, GRAIN)
    s.add_box((0, 0, 0), (0.006, 0.006, 0.006), GRAIN)
    return s


def _dem_run(**kw):
    _scene().run(200, **kw)


def _coupled_run(**kw):
    s = _scene()
    CouplingManager([s], [], window=2 * s.max_dt()).run(3, **kw)


def _deposition(**kw):
    s = _scene()
    try:
        gravity_deposition(s, max_steps=200, check_every=100, **kw)
    except RuntimeError:            # not settled in 200 steps: the bar is what is tested
        pass


#: loop -> (call, a word of its bar)
LOOPS = {"Scene.run": (_dem_run, "step"), "CouplingManager.run": (_coupled_run, "window"),
         "gravity_deposition": (_deposition, "deposition")}


@pytest.mark.parametrize("loop", sorted(LOOPS))
def test_bar_on_a_terminal(monkeypatch, loop):
    """On a terminal, with the switch unset, each loop draws its tqdm bar on stderr."""
    terminal = on_terminal(monkeypatch)
    call, word = LOOPS[loop]
    call()
    assert word in terminal.getvalue()


@pytest.mark.parametrize("loop", sorted(LOOPS))
def test_environment_switch_turns_bars_off(monkeypatch, loop):
    """``MULTIGRAIN_PROGRESS=0``: nothing on a terminal."""
    terminal = on_terminal(monkeypatch)
    monkeypatch.setenv(progress.ENV, "0")
    LOOPS[loop][0]()
    assert terminal.getvalue() == ""


@pytest.mark.parametrize("loop", sorted(LOOPS))
def test_argument_turns_a_bar_off(monkeypatch, loop):
    """``progress=False``: nothing on a terminal."""
    terminal = on_terminal(monkeypatch)
    LOOPS[loop][0](progress=False)
    assert terminal.getvalue() == ""


@pytest.mark.parametrize("loop", sorted(LOOPS))
def test_silent_when_stderr_is_not_a_terminal(capsys, monkeypatch, loop):
    """A pipe (pytest's capture) gets no bar; ``MULTIGRAIN_PROGRESS=1`` forces it there."""
    monkeypatch.delenv(progress.ENV, raising=False)
    LOOPS[loop][0]()
    assert capsys.readouterr().err == ""
    monkeypatch.setenv(progress.ENV, "1")
    LOOPS[loop][0]()
    assert capsys.readouterr().err != ""


def test_switch_values(monkeypatch):
    """The spellings of the switch and what :func:`coupling.progress.enabled` answers."""
    for value, expected in [("0", "off"), ("off", "off"), ("False", "off"), ("no", "off"),
                            ("1", "on"), ("ON", "on"), ("true", "on"), ("yes", "on"),
                            ("", "auto"), ("auto", "auto"), (" 1 ", "on")]:
        monkeypatch.setenv(progress.ENV, value)
        assert progress.mode() == expected, value
    monkeypatch.setenv(progress.ENV, "1")
    assert progress.enabled() and not progress.enabled(False)
    assert progress.bar(10, progress=False) is None
    monkeypatch.setenv(progress.ENV, "0")
    assert not progress.enabled() and progress.bar(10) is None


def test_notice_is_said_once(monkeypatch, caplog):
    """:func:`coupling.progress.say_compiling` speaks once per process: a log record when
    stderr is not a terminal, a stderr line on a terminal."""
    monkeypatch.delenv(progress.ENV, raising=False)
    monkeypatch.setitem(progress._state, "said", False)
    with caplog.at_level(logging.INFO, logger="coupling"):
        assert progress.say_compiling() is True
        assert progress.say_compiling() is False
    assert [r.getMessage() for r in caplog.records] == [progress.COMPILE_NOTICE]
    monkeypatch.setitem(progress._state, "said", False)
    stream = Terminal()
    monkeypatch.setattr(sys, "stderr", stream)
    assert progress.say_compiling() and not progress.say_compiling()
    assert stream.getvalue() == progress.COMPILE_NOTICE + "\n"


KERNELS = textwrap.dedent("""\
    from numba import njit

    @njit(cache=True)
    def add(a, b):
        return a + b

    @njit(cache=True)
    def twice(a):
        return add(a, a)
""")

SCRIPT = textwrap.dedent("""\
    import logging, sys
    logging.basicConfig(level=logging.INFO, stream=sys.stdout, format="log: %(message)s")
    import coupling._jit
""") + KERNELS + 'print("result", twice(2.0), add(1, 2))\n'


def _child(tmp_path, cache, **env):
    script = tmp_path / "kernels.py"
    if not script.exists():          # rewriting it would invalidate its cache entries (mtime)
        script.write_text(SCRIPT)
    environ = {k: v for k, v in os.environ.items() if k != progress.ENV}
    environ.update(NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT), NUMBA_NUM_THREADS="1", **env)
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=environ,
                          cwd=tmp_path, timeout=120)


def _mark_cached(cache):
    """Put an (empty) index file where Numba caches the kernels of ``dem_core/kernels``."""
    folder = os.path.abspath(ROOT / "dem_core" / "kernels")
    sub = Path(cache) / f"kernels_{hashlib.sha1(folder.encode()).hexdigest()}"
    sub.mkdir(parents=True, exist_ok=True)
    (sub / "stepper.advance-1.py311.nbi").write_bytes(b"")


def test_an_empty_cache_folder_is_told_from_one_with_kernels(tmp_path):
    """:func:`coupling._jit._holds_kernels`: a missing or empty folder, or one with other
    projects' kernels, holds none of ours; an index file in the folder of one of our source
    folders counts."""
    from coupling import _jit

    assert not _jit._holds_kernels(tmp_path / "missing")
    assert not _jit._holds_kernels(tmp_path)
    (tmp_path / "other_0123").mkdir()
    (tmp_path / "other_0123" / "f-1.py311.nbi").write_bytes(b"")
    assert not _jit._holds_kernels(tmp_path)
    _mark_cached(tmp_path)
    assert _jit._holds_kernels(tmp_path)


@pytest.mark.slow
def test_compile_notice_first_run_only_in_new_processes(tmp_path):
    """Three processes. Empty cache: the notice once (here forced onto the pipe by
    MULTIGRAIN_PROGRESS=1), though the empty folder is seen at import and kernels compile
    later; second run, the toolkit's kernels and the script's cached: no notice; a pipe
    without the switch: the notice only as a log record."""
    cache = tmp_path / "cache"
    first = _child(tmp_path, cache, MULTIGRAIN_PROGRESS="1")
    assert first.returncode == 0, first.stderr
    assert "result 4.0 3" in first.stdout
    assert first.stderr.count(progress.COMPILE_NOTICE) == 1, first.stderr
    assert progress.COMPILE_NOTICE not in first.stdout
    _mark_cached(cache)
    second = _child(tmp_path, cache, MULTIGRAIN_PROGRESS="1")
    assert second.returncode == 0, second.stderr
    assert progress.COMPILE_NOTICE not in second.stderr + second.stdout
    piped = _child(tmp_path, tmp_path / "cache2")
    assert piped.returncode == 0, piped.stderr
    assert progress.COMPILE_NOTICE not in piped.stderr
    assert piped.stdout.count("log: " + progress.COMPILE_NOTICE) == 1


def test_injection_run_takes_the_switch(monkeypatch):
    """:meth:`flow.Injection.run` shows a bar on a terminal and none with ``progress=False``."""
    terminal = on_terminal(monkeypatch)
    from flow import Injection, PoreNetwork

    c, r = regular_lattice((0, 0, 0), (0.006, 0.006, 0.006), 1e-3)
    rng = np.random.default_rng(1)
    c = c + rng.uniform(-2e-5, 2e-5, c.shape)
    net = PoreNetwork.from_packing(c, 0.95 * r, np.zeros(3), np.full(3, 0.006), viscosity=0.1)
    inj = Injection(net, "z_lo", 100.0, outlet_face="z_hi")
    inj.run(3, dt=1e-6, progress=False)
    assert terminal.getvalue() == ""
    inj.run(3, dt=1e-6)
    assert "injection" in terminal.getvalue()


def test_fem_load_steps_take_the_switch(monkeypatch):
    """:meth:`fem.QuasiStaticSolver.solve` over several load steps shows a bar on a terminal
    and none with ``progress=False``."""
    terminal = on_terminal(monkeypatch)
    import skfem
    from fem import LinearElasticPoint, QuasiStaticSolver

    mesh = skfem.MeshQuad.init_tensor(np.linspace(0, 1, 3), np.linspace(0, 1, 3)).with_boundaries(
        {"bottom": lambda x: np.isclose(x[1], 0), "top": lambda x: np.isclose(x[1], 1)})
    s = QuasiStaticSolver(mesh, LinearElasticPoint(1e7, 0.3))
    s.fix("bottom", 1)
    s.fix(np.array([0]), 0)
    s.traction("top", [0.0, 1e4])
    s.solve(0.5, n_steps=2, progress=False)
    assert terminal.getvalue() == ""
    s.solve(1.0, n_steps=2)
    assert "load steps" in terminal.getvalue()


def _load(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_compile_notice_once_and_not_for_cached_kernels(tmp_path, monkeypatch):
    """In this process, with an empty cache folder: compiling two cached kernels says the notice
    once (on a terminal); the same file loaded again (new dispatchers, as in the next run) finds
    them in the cache and compiles nothing, so even a reset notice stays silent."""
    import numba

    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path / "cache"))
    path = tmp_path / "kernels_for_notice.py"
    path.write_text(KERNELS)
    terminal = on_terminal(monkeypatch)
    monkeypatch.setitem(progress._state, "said", False)
    first = _load(path, "kernels_first_run")
    assert first.twice(2.0) == 4.0 and first.add(1, 2) == 3
    assert terminal.getvalue() == progress.COMPILE_NOTICE + "\n"
    monkeypatch.setitem(progress._state, "said", False)
    second = _load(path, "kernels_second_run")
    assert second.twice(2.0) == 4.0 and second.add(1, 2) == 3
    assert terminal.getvalue() == progress.COMPILE_NOTICE + "\n"
    assert not progress._state["said"]
