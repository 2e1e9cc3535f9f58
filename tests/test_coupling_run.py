"""One ``run()`` shape for the time-stepping objects, and a manager run that prints nothing.

``Scene.run`` (and ``PeriodicScene.run``, inherited), ``Injection.run`` and
``CouplingManager.run`` take a count first (steps or windows), then, for the
solvers, ``dt``; ``t_end``, ``progress`` and ``callback`` are keyword-only and
come in that order; exactly one of the count and ``t_end`` is given.
"""
import inspect
import logging

import numpy as np
import pytest

from coupling import CouplingManager, Exchange, Field
from participants import StoredParticipant
from dem_core.cell import PeriodicScene
from dem_core.scene import Scene
from flow.injection import Injection

RUNS = {"Scene": Scene.run, "PeriodicScene": PeriodicScene.run, "Injection": Injection.run,
        "CouplingManager": CouplingManager.run}


@pytest.mark.parametrize("name", sorted(RUNS))
def test_run_signatures_agree(name):
    """Positional: the count (default None) and, for the solvers, dt (default None);
    keyword-only: t_end (None), then the solver's own options, progress, callback (None)."""
    params = list(inspect.signature(RUNS[name]).parameters.values())
    assert params[0].name == "self"
    positional = [p for p in params[1:] if p.kind is p.POSITIONAL_OR_KEYWORD]
    keyword = [p for p in params[1:] if p.kind is p.KEYWORD_ONLY]
    assert len(positional) + len(keyword) == len(params) - 1
    count = "n_windows" if name == "CouplingManager" else "n_steps"
    expected = [count] if name == "CouplingManager" else [count, "dt"]
    assert [p.name for p in positional] == expected
    assert all(p.default is None for p in positional)
    names = [p.name for p in keyword]
    assert names[0] == "t_end" and names[-2:] == ["progress", "callback"]
    assert keyword[0].default is None and keyword[-1].default is None
    assert isinstance(keyword[-2].default, bool)


def test_periodic_scene_inherits_scene_run():
    assert PeriodicScene.run is Scene.run


def sphere():
    from dem_core.materials import Material

    scene = Scene(gravity=(0.0, 0.0, -9.81))
    scene.add_spheres([[0.0, 0.0, 1.0]], 0.01, Material(young=1e7, poisson=0.3, density=2500.0,
                                                         friction=0.5))
    return scene


def test_scene_run_to_t_end_and_callback():
    """t_end: the first step end at or after t_end (steps never shortened); the callback
    sees every step; the same steps as run(n_steps) bit for bit."""
    a, b = sphere(), sphere()
    dt = 1e-4
    seen = []
    a.run(dt=dt, t_end=25.5 * dt, progress=False, callback=lambda s: seen.append(s.step_count))
    assert a.step_count == 26 and seen == list(range(1, 27))
    b.run(26, dt, progress=False)
    assert np.array_equal(a.particles.position, b.particles.position)
    a.run(dt=dt, t_end=10 * dt, progress=False)          # already past it: no step
    assert a.step_count == 26


class Constant(StoredParticipant):
    def __init__(self, name, value):
        self.name = name
        self.exchange = Exchange([Field("out", "points", (), "K", False, "r"),
                                  Field("in", "points", (), "K", False, "w")], {"points": 1},
                                 {"out": value})


def test_manager_run_logs_timing_and_prints_nothing(caplog, capsys):
    """No print: the timing table goes to the "coupling" logger at INFO; callback after
    every window; t_end and n_windows reach the same window."""
    a, b = Constant("A", 1.0), Constant("B", 2.0)
    m = CouplingManager([a, b], [("A", "out", "B", "in"), ("B", "out", "A", "in")], window=0.25)
    windows = []
    with caplog.at_level(logging.INFO, logger="coupling"):
        m.run(3, progress=True, callback=lambda mm: windows.append(mm.window_index))
        m.run(t_end=1.5, progress=False)
    captured = capsys.readouterr()
    assert captured.out == ""
    assert windows == [1, 2, 3] and m.window_index == 6
    messages = [r.getMessage() for r in caplog.records if r.name == "coupling"]
    assert len(messages) == 2 and all(m.timing_table().splitlines()[0] in s for s in messages)
    assert all(r.levelno == logging.INFO for r in caplog.records if r.name == "coupling")
