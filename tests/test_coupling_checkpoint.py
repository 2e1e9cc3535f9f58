"""Coupled checkpoints: one HDF5 state tree, readable by h5py alone, restored bit for bit.

Reference: the contract of :mod:`coupling.io.checkpoint` (a state tree of
arrays, scalars, strings and lists; no pickle) and of
:meth:`coupling.CouplingManager.restore` (the run continues bit for bit).
"""
import math

import h5py
import numpy as np

from coupling import CouplingManager, Exchange, Field
from coupling.io.checkpoint import check_tree



class Decay:
    """u' = -k u + w, exact over a step with w held; the step count is part of the state."""

    def __init__(self, name, own, other, k, u0):
        self.name, self.own, self.other, self.k = name, own, other, k
        self.exchange = Exchange([Field(own, "points", (2,), "K", False, "r"),
                                  Field(other, "points", (2,), "K", False, "w")], {"points": 3},
                                 {own: np.full((3, 2), u0)})
        self.steps = 0
        self.history = []

    def max_dt(self):
        return 0.03

    def step(self, dt):
        u, w = self.exchange.array(self.own), self.exchange.array(self.other)
        e = math.exp(-self.k * dt)
        self.exchange.set(self.own, w / self.k + (u - w / self.k) * e)
        self.steps += 1
        self.history.append(float(u[0, 0]))

    def save_state(self):
        return {"exchange": self.exchange.snapshot(), "steps": self.steps,
                "history": list(self.history), "label": self.name, "nothing": None}

    def load_state(self, state):
        self.exchange.restore(state["exchange"])
        self.steps = state["steps"]
        self.history = list(state["history"])


def build(scheme="implicit"):
    a, b = Decay("A", "a", "b", 1.0, 1.0), Decay("B", "b", "a", 3.0, -1.0)
    m = CouplingManager([a, b], [("A", "a", "B", "a"), ("B", "b", "A", "b")], window=0.1,
                        scheme=scheme, tol=1e-12, relaxation=("aitken", 0.4))
    return m, a, b


def test_checkpoint_restore_continues_bit_for_bit(tmp_path):
    """8 implicit windows, or 3, checkpoint, restore into fresh participants, 5: identical
    fields, histories, Aitken factor and convergence history."""
    ref, a_ref, b_ref = build()
    ref.run(8, progress=False)
    m1, _, _ = build()
    m1.run(3, progress=False)
    m1.checkpoint(tmp_path / "ck.h5")
    m2, a2, b2 = build()
    m2.restore(tmp_path / "ck.h5")
    assert m2.window_index == 3 and a2.steps == 3 * 4
    m2.run(5, progress=False)
    for p, q in ((a_ref, a2), (b_ref, b2)):
        assert np.array_equal(p.exchange.array(p.own), q.exchange.array(q.own))
        assert p.history == q.history and p.steps == q.steps
    assert m2.omega == ref.omega and m2.time == ref.time
    assert m2.convergence == ref.convergence


def test_checkpoint_is_a_state_tree_h5py_reads(tmp_path):
    """Every dataset has a numeric dtype (no opaque or object data, no pickle)."""
    m, a, b = build()
    m.run(2, progress=False)
    check_tree(a.save_state())
    m.checkpoint(tmp_path / "ck.h5")
    kinds = []
    with h5py.File(tmp_path / "ck.h5", "r") as f:
        f.visititems(lambda name, obj: kinds.append(obj.dtype.kind)
                     if isinstance(obj, h5py.Dataset) else None)
        assert np.array_equal(f["participants/A/exchange/a"][...], a.exchange.array("a"))
        assert f["participants/B"].attrs["steps"] == b.steps
        assert f["manager"].attrs["window"] == 0.1
    assert kinds and set(kinds) <= set("biuf")


def test_restore_reads_unchanged_sources_again(tmp_path):
    """After restore a source is read again even if its version number is the same as
    before (the reads stored by the manager are dropped)."""
    from test_coupling_sources import Sink, counting_pair

    source, sink = counting_pair()
    m = CouplingManager([source, sink], [("source", "force", "sink", "force")], window=0.1)
    m.run(2, progress=False)
    assert source.exchange.reads["force"] == 1
    m.checkpoint(tmp_path / "ck.h5")
    m.run(1, progress=False)
    assert source.exchange.reads["force"] == 1
    m.restore(tmp_path / "ck.h5")
    m.run(1, progress=False)
    assert source.exchange.reads["force"] == 2
    assert isinstance(sink, Sink) and len(sink.seen) == 3
