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

pytestmark = pytest.mark.bad_input


class Source:
    def __init__(self, name, unit="N", shape=(3,), extensive=True, n=1):
        self.name = name
        self.exchange = Exchange([Field("out", "items", shape, unit, extensive, "r")], {"items": n})

    def max_dt(self):
        return math.inf

    def step(self, dt):
        pass

    def save_state(self):
        return self.exchange.snapshot()

    def load_state(self, state):
        self.exchange.restore(state)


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
