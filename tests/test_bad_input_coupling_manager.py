"""Bad input to the coupling manager: target fields with several sources.

Reference: the error contract of the project style guide (section *Errors*):
the manager's constructor validates its couplings and raises ``ValueError``
whose message names the offending field and values. Several sources may only
be summed into an extensive field (forces, heat rates: their sum is
meaningful), from sources of one unit and one (mapped) shape.
"""
import math

import numpy as np
import pytest

from coupling import CouplingManager, Exchange, Field
from participants import StoredParticipant

pytestmark = pytest.mark.bad_input


class Source(StoredParticipant):
    def __init__(self, name, unit="N", shape=(3,), extensive=True, n=1):
        self.name = name
        self.exchange = Exchange([Field("out", "items", shape, unit, extensive, "r")], {"items": n})


class Target(Source):
    def __init__(self):
        self.name = "target"
        self.exchange = Exchange([Field("force", "items", (3,), "N", True, "rw"),
                                  Field("temperature", "items", (), "K", False, "rw")], {"items": 1})


def twice(a):
    return np.concatenate([a, a])


@pytest.mark.parametrize("sources, field, mappings, message", [
    ([dict(unit="K", shape=(), extensive=False)] * 2, "temperature", [None, None],
     r"field target\.temperature is the target of 2 couplings \(from a\.out, b\.out\): only an "
     r"extensive field .* this one is intensive"),
    ([dict(), dict(unit="kN")], "force", [None, None],
     r"field target\.force is the target of 2 couplings \(from a\.out, b\.out\): the sources have "
     r"different units \(a\.out \[N\], b\.out \[kN\]\)"),
    ([dict(), dict()], "force", [None, twice],
     r"field target\.force is the target of 2 couplings \(from a\.out, b\.out\): the \(mapped\) "
     r"sources have different shapes \(a\.out \(1, 3\), b\.out \(2, 3\)\)"),
])
def test_several_sources_into_one_field_are_refused(sources, field, mappings, message):
    parts = [Source(name, **kw) for name, kw in zip("ab", sources)]
    couplings = [(p.name, "out", "target", field, f) for p, f in zip(parts, mappings)]
    with pytest.raises(ValueError, match=message):
        CouplingManager([*parts, Target()], couplings, window=0.1)


def test_the_same_source_twice_is_refused():
    a = Source("a")
    with pytest.raises(ValueError, match=r"coupling a\.out -> target\.force is given twice"):
        CouplingManager([a, Target()], [("a", "out", "target", "force")] * 2, window=0.1)


# --------------------------------------------------------------- run() arguments
def scene():
    from dem_core.materials import Material
    from dem_core.scene import Scene

    s = Scene(gravity=(0.0, 0.0, -9.81))
    s.add_spheres([[0.0, 0.0, 1.0]], 0.01, Material(young=1e7, poisson=0.3, density=2500.0,
                                                     friction=0.5))
    return s


def manager():
    a = Source("a")
    return CouplingManager([a, Target()], [("a", "out", "target", "force")], window=0.1)


@pytest.mark.parametrize("make, kw, error, message", [
    (scene, dict(), ValueError, r"give exactly one of n_steps and t_end, got n_steps=None, t_end=None"),
    (scene, dict(n_steps=2, t_end=1.0), ValueError, r"exactly one of n_steps and t_end, got n_steps=2, "
                                                    r"t_end=1\.0"),
    (scene, dict(t_end="1"), TypeError, r"t_end must be a real number, got '1'"),
    (scene, dict(t_end=math.nan), ValueError, r"t_end must be finite, got nan"),
    (scene, dict(n_steps=1, callback="print"), TypeError, r"callback must be callable\(scene\), got 'print'"),
    (manager, dict(), ValueError, r"give exactly one of t_end and n_windows, got t_end=None, n_windows=None"),
    (manager, dict(n_windows=1, callback=3), TypeError, r"callback must be callable\(manager\), got 3"),
])
def test_run_arguments_are_refused(make, kw, error, message):
    obj = make()
    with pytest.raises(error, match=message):
        obj.run(progress=False, **kw)


@pytest.mark.parametrize("kw, error, message", [
    (dict(dt=1.0), ValueError, r"give exactly one of n_steps and t_end, got n_steps=None, t_end=None"),
    (dict(n_steps=2, t_end=1.0, dt=1.0), ValueError, r"got n_steps=2, t_end=1\.0"),
    (dict(n_steps=2.0, dt=1.0), TypeError, r"n_steps must be an int >= 0, got 2\.0 \(float\)"),
    (dict(n_steps=-1, dt=1.0), ValueError, r"n_steps must be an int >= 0, got -1"),
    (dict(n_steps=1), ValueError, r"dt \[s\] is required"),
    (dict(t_end=1.0, dt=-1.0), ValueError, r"dt.*-1\.0"),
    (dict(n_steps=1, dt=1.0, callback=3), TypeError, r"callback must be callable\(injection\), got 3"),
])
def test_injection_run_arguments_are_refused(kw, error, message):
    from flow.injection import Injection

    inj = Injection.__new__(Injection)       # run() checks its arguments before touching a network
    with pytest.raises(error, match=message):
        inj.run(**kw)


# --------------------------------------------------------------- checkpoints
class Opaque(Source):
    """save_state() returns an object inside the dict: not a state tree."""

    def save_state(self):
        return {"exchange": self.exchange.snapshot(), "material": object()}


def test_checkpoint_of_a_state_that_is_not_a_tree_is_refused(tmp_path):
    a, b = Source("a"), Opaque("b")
    m = CouplingManager([a, b, Target()], [("a", "out", "target", "force")], window=0.1)
    with pytest.raises(TypeError, match=r"participant 'b': save_state\(\) must return a state tree .*"
                                        r"'participants/b/material' is a object"):
        m.checkpoint(tmp_path / "ck.h5")
    assert not (tmp_path / "ck.h5").exists()


class _Payload:
    """Unpickling this would create the file ``marker``."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_pickle_checkpoint_is_refused_unread(tmp_path):
    """An old pickle checkpoint is refused with a message saying so, and never unpickled
    (this one would create a file when loaded)."""
    import pickle

    marker = tmp_path / "executed"
    path = tmp_path / "old.pkl"
    path.write_bytes(pickle.dumps({"format": "multigrain-coupling-checkpoint", "version": 1,
                                   "payload": _Payload(str(marker))}, protocol=2))
    m = manager()
    with pytest.raises(ValueError, match=r"old\.pkl' is a pickle .* pickles are not loaded, as "
                                         r"loading one can execute code"):
        m.restore(path)
    assert not marker.exists()


def test_checkpoint_of_another_kind_or_newer_version_is_refused(tmp_path):
    from coupling.io.checkpoint import write_checkpoint

    m = manager()
    write_checkpoint(tmp_path / "scene.h5", {"particles": {"x": np.zeros(3)}}, kind="dem.scene")
    with pytest.raises(ValueError, match=r"is a 'dem\.scene' checkpoint, not a 'coupling\.manager' one"):
        m.restore(tmp_path / "scene.h5")
    m.checkpoint(tmp_path / "ck.h5")
    from coupling.io.checkpoint import read_checkpoint

    tree = read_checkpoint(tmp_path / "ck.h5")
    tree["manager"]["version"] = 99
    write_checkpoint(tmp_path / "new.h5", tree, kind="coupling.manager")
    with pytest.raises(ValueError, match=r"coupling checkpoint version 99, this multigrain reads up to 2"):
        m.restore(tmp_path / "new.h5")
    write_checkpoint(tmp_path / "empty.h5", {"other": 1}, kind="coupling.manager")
    with pytest.raises(ValueError, match=r"no 'manager' and 'participants' groups"):
        m.restore(tmp_path / "empty.h5")
