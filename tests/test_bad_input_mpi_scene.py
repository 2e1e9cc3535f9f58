"""Bad input to the distributed scene (dem_core.parallel.scene): clear errors on every rank.

The argument checks of :func:`distribute` run before any data moves; here on a stand-in
communicator of two ranks (rank 0, every rank sending what this one sends) in this process,
and the checks of a running :class:`DistributedScene` on two MPI ranks.
"""
import json
import re

import numpy as np
import pytest

from dem_core import Material, Scene
from dem_core.cell import PeriodicScene
from dem_core.parallel import rcb_partition
from dem_core.parallel.scene import distribute
from mpi_run import needs_mpi, run_mpi

pytestmark = pytest.mark.bad_input


class TwoRanks:
    """Rank 0 of two ranks that send what this rank sends (``other``: rank 1's scene summary, the
    5-tuple :func:`distribute` compares, instead of this rank's)."""

    def __init__(self, other=None):
        self.other = other

    def Get_rank(self):
        return 0

    def Get_size(self):
        return 2

    def allgather(self, value):
        summary = isinstance(value, tuple) and len(value) == 5
        return [value, self.other if summary and self.other is not None else value]


def _material():
    return Material(young=1e6, poisson=0.3, density=1000, friction=0.3)


def _scene(n=4, kind=Scene, **kwargs):
    s = kind(**kwargs)
    s.add_spheres(np.column_stack([0.003 * np.arange(n), np.zeros(n), np.zeros(n)]), 0.001, _material())
    return s


def _with_clump():
    s = _scene()
    s.add_clump([[0.0, 0.01, 0.0], [0.0015, 0.01, 0.0]], [0.001, 0.001], _material())
    return s


def _with_callback():
    s = _scene()
    s.add_callback(lambda scene: None)
    return s


def _with_stepper():
    s = _scene()
    s.time_stepper = object()
    return s


def _periodic():
    s = PeriodicScene(np.diag([0.05, 0.05, 0.05]))
    s.add_spheres([[0.01, 0.01, 0.01], [0.03, 0.03, 0.03], [0.02, 0.04, 0.01]], 0.001, _material())
    return s


@pytest.mark.parametrize("scene, kwargs, comm, error, match", [
    (_with_clump(), {}, TwoRanks(), NotImplementedError, r"not carried across MPI ranks yet: clumps \(1\)"),
    (_with_callback(), {}, TwoRanks(), NotImplementedError, r"callbacks on the serial scene \(1;"),
    (_with_stepper(), {}, TwoRanks(), NotImplementedError, r"the time stepper <object object.*StiffnessTimeStep"),
    (_periodic(), {}, TwoRanks(), NotImplementedError, r"a periodic cell \(PeriodicScene\)"),
    (_scene(), {"rebalance": -0.1}, TwoRanks(), ValueError, r"rebalance must be finite and >= 0, got -0.1"),
    (_scene(), {"rebalance": "high"}, TwoRanks(), TypeError, r"rebalance.*'high'"),
    (_scene(), {"partition": "rcb"}, TwoRanks(), TypeError,
     r"partition must be a dem_core.parallel.Partition, got str"),
    (_scene(), {"partition": rcb_partition(np.random.default_rng(0).random((9, 3)), 3)}, TwoRanks(), ValueError,
     r"partition has 3 parts, but the communicator has 2 ranks"),
    (_scene(n=1), {}, TwoRanks(), ValueError, r"fewer particles \(1\) than ranks \(2\)"),
    (_scene(), {"grid": (1, 1, 3)}, TwoRanks(), ValueError, r"grid \(1, 1, 3\) has 3 cells, not the 2 ranks"),
    (_scene(), {}, TwoRanks(other=(5, 0.0, 0.0, 0, 0)), ValueError,
     r"the ranks built different scenes: rank 0 has .*\(4, .*rank 1 has \(5, 0.0"),
    ("scene", {}, TwoRanks(), TypeError, r"scene must be a dem_core.Scene, got str"),
])
def test_distribute_refuses(scene, kwargs, comm, error, match):
    with pytest.raises(error, match=match):
        distribute(scene, comm, **kwargs)


CALLS = r'''
import json
import numpy as np
from mpi4py import MPI
from dem_core import Material, Scene
from dem_core.parallel.scene import distribute

s = Scene()
m = Material(young=1e6, poisson=0.3, density=1000, friction=0.3)
s.add_box((0, 0, 0), (0.02, 0.01, 0.01), m)
s.add_spheres([[0.003 * (k + 1), 0.005, 0.005] for k in range(6)], 0.001, m)
d = distribute(s, MPI.COMM_WORLD)
calls = {
    "gather_name": lambda: d.gather("speed"),
    "gather_type": lambda: d.gather(3),
    "gather_root": lambda: d.gather("position", root=2),
    "scatter_shape": lambda: d.scatter("radius", np.ones(5)),
    "dt_big": lambda: d.step(1.0),
    "dt_negative": lambda: d.run(2, -1e-6),
    "run_both": lambda: d.run(2, t_end=1.0),
    "energy_off": lambda: d.energy(),
    "exchange_radius": lambda: d.exchange.write("radius", np.zeros(6)),
    "callback": lambda: d.add_callback(3),
    "radius_factor": lambda: d.exchange.write("radius", np.r_[np.full(5, 0.001), 0.0045]),
    "behind_wall": lambda: d.scatter("position", np.r_[[[0.003 * (k + 1), 0.005, 0.005] for k in range(5)],
                                                       [[0.018, 0.005, -0.002]]]),
    "coincident": lambda: d.scatter("position", [[0.003 * (k + 1), 0.005, 0.005] for k in (0, 1, 2, 3, 4, 4)]),
}
out = {}
for key, call in calls.items():
    try:
        call()
        out[key] = None
    except Exception as error:
        out[key] = [type(error).__name__, str(error)]
if MPI.COMM_WORLD.rank == 0:
    print("RESULT " + json.dumps(out))
'''


@pytest.fixture(scope="module")
def refused_calls():
    """The errors of :data:`CALLS` on two ranks (one launch)."""
    out = run_mpi(CALLS, 2, timeout=120)
    line = next(ln for ln in out.stdout.splitlines() if ln.startswith("RESULT "))
    return json.loads(line[len("RESULT "):])


@needs_mpi
@pytest.mark.parametrize("key, error, match", [
    ("gather_name", "ValueError", r"no particle array 'speed'; valid: position, velocity, .*group_mask"),
    ("gather_type", "TypeError", r"name must be a str.*got 3"),
    ("gather_root", "ValueError", r"root must be an integer in \[0, 1\], got 2"),
    ("scatter_shape", "ValueError", r"radius must have shape \(6,\), got \(5,\)"),
    ("dt_big", "ValueError", r"dt = 1 s is above the critical time step"),
    ("dt_negative", "ValueError", r"dt must be finite and > 0 s, got -1e-06"),
    ("run_both", "ValueError", r"give exactly one of n_steps and t_end, got n_steps=2, t_end=1.0"),
    ("energy_off", "ValueError", r"energy tracking is off"),
    ("exchange_radius", "ValueError", r"radius must be > 0 m, got 0.0"),
    ("callback", "TypeError", r"callback must be callable, got 3"),
    ("radius_factor", "ValueError", r"radius of particle 5 would change from 0.001 m to 0.0045 m, by a factor 4.5"),
    ("behind_wall", "ValueError", r"position of particle 5 would move .* behind its z_lo wall"),
    ("coincident", "ValueError", r"position of particle 5 would move .* the centre of particle 4"),
])
def test_distributed_scene_refuses(refused_calls, key, error, match):
    got = refused_calls[key]
    assert got is not None, f"{key} was accepted"
    assert got[0] == error, got
    assert re.search(match, got[1]), got
