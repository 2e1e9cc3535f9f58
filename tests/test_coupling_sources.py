r"""Several sources summed into one extensive target field, and unchanged sources not re-read.

Reference problem: one sphere of mass :math:`m`, no gravity, no contact, pushed
by constant external forces :math:`f_1, f_2, f_3` [N] from three participants
coupled into the DEM's ``external_force``. The leapfrog (velocity Verlet) update
is exact for a constant force, so after any number of steps of total time
:math:`t` the velocity is :math:`v = v_0 + (f_1 + f_2 + f_3)\,t/m`; the only
error is the round-off of adding one increment per step (under 100 steps here:
relative tolerance 1e-12).
"""
import math

import numpy as np
import pytest

from coupling import CouplingManager, Exchange, Field
from participants import StoredParticipant

F = np.array([[1.0e-3, -2.0e-3, 0.5e-3],
              [0.25e-3, 1.5e-3, -1.0e-3],
              [-0.5e-3, 0.125e-3, 2.0e-3]])          # f1, f2, f3 [N]


class ConstantForce(StoredParticipant):
    """A participant publishing one constant force [N] on one item (readable field ``force``)."""

    def __init__(self, name, force, unit="N", shape=(3,)):
        self.name = name
        self.exchange = Exchange([Field("force", "particles", shape, unit, True, "r")],
                                 {"particles": 1}, {"force": force})


class Spring(StoredParticipant):
    """Vertical force k (z0 - z) [N] on one sphere, from the DEM position it is sent."""

    def __init__(self, name, stiffness, z0, extra=(0.0, 0.0, 0.0)):
        self.name, self.stiffness, self.z0 = name, stiffness, z0
        self.extra = np.asarray(extra, dtype=np.float64)
        self.exchange = Exchange([Field("force", "particles", (3,), "N", True, "r"),
                                  Field("position", "particles", (3,), "m", False, "w")],
                                 {"particles": 1})
        self.exchange.set("position", [0.0, 0.0, z0])
        self._update()

    def _update(self):
        z = self.exchange.array("position")[0, 2]
        f = np.zeros((1, 3))
        f[0, 2] = self.stiffness * (self.z0 - z)
        self.exchange.set("force", f + self.extra)

    def step(self, dt):
        self._update()


def sphere_scene(velocity=(0.01, 0.0, -0.02)):
    from dem_core.materials import Material
    from dem_core.scene import Scene

    scene = Scene(gravity=(0.0, 0.0, 0.0))
    scene.add_spheres([[0.0, 0.0, 1.0]], 0.01,
                      Material(young=1e7, poisson=0.3, density=2500.0, friction=0.5),
                      velocity=[velocity])
    return scene


def force_couplings(names):
    return [(n, "force", "dem", "external_force") for n in names]


@pytest.mark.parametrize("scheme", ["serial", "parallel", "implicit"])
def test_forces_of_three_participants_summed_into_dem_external_force(scheme):
    """v = v0 + (f1 + f2 + f3) t / m after 5 windows of 10 steps (leapfrog exact for a
    constant force; relative tolerance 1e-12 for the round-off of 50 increments). In the
    implicit scheme the sources run after the DEM, so their sum is the iterated value."""
    scene = sphere_scene()
    v0 = scene.particles.velocity.copy()
    mass = float(scene.particles.mass[0])
    sources = [ConstantForce(f"f{k + 1}", F[k]) for k in range(3)]
    order = [scene, *sources] if scheme == "implicit" else [*sources, scene]
    window = 10 * scene.max_dt()
    m = CouplingManager(order, force_couplings(["f1", "f2", "f3"]), window=window, scheme=scheme)
    m.run(n_windows=5, progress=False)
    assert scene.step_count == 50
    total = (F[0] + F[1]) + F[2]
    assert np.array_equal(scene.particles.external_force[0], total)
    expected = v0[0] + total * scene.time / mass
    assert np.allclose(scene.particles.velocity[0], expected, rtol=1e-12, atol=0.0)
    assert not np.allclose(scene.particles.velocity[0], v0[0] + F[0] * scene.time / mass,
                           rtol=1e-6, atol=0.0)
    if scheme == "implicit":
        assert [e["iterations"] for e in m.convergence] == [1] * 5
        assert all(e["converged"] for e in m.convergence)


def test_implicit_relaxation_acts_on_the_summed_force():
    """A spring (reading the DEM position) and a constant force summed into the DEM give,
    iteration for iteration, the run of one participant publishing their sum (same float
    order, so bit for bit): the Aitken relaxation and the residual act on the sum, not on
    each source."""
    k_spring = 50.0
    const = F[0]

    def run(split):
        scene = sphere_scene()
        z0 = float(scene.particles.position[0, 2])
        window = 10 * scene.max_dt()
        if split:
            spring, force = Spring("spring", k_spring, z0), ConstantForce("const", const)
            participants = [scene, spring, force]
            couplings = force_couplings(["spring", "const"])
        else:
            spring = Spring("spring", k_spring, z0, extra=const)
            participants = [scene, spring]
            couplings = force_couplings(["spring"])
        couplings.append(("dem", "position", "spring", "position"))
        m = CouplingManager(participants, couplings, window=window, scheme="implicit", tol=1e-10,
                            max_iterations=40)
        m.run(n_windows=6, progress=False)
        return m, scene

    m_split, scene_split = run(split=True)
    m_one, scene_one = run(split=False)
    assert all(e["iterations"] > 2 for e in m_split.convergence)
    assert m_split.convergence == m_one.convergence
    assert m_split.omega == m_one.omega
    for key, value in scene_one.particles.arrays().items():
        assert np.array_equal(scene_split.particles.arrays()[key], value), key


# --------------------------------------------------------------- unchanged sources
class CountingExchange(Exchange):
    """An exchange that counts the reads of each field."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.reads = dict.fromkeys(self.fields, 0)

    def read(self, name):
        self.reads[name] += 1
        return super().read(name)


class Sink(StoredParticipant):
    """Receives a force; records the value it holds at every step."""

    name = "sink"

    def __init__(self):
        self.exchange = Exchange([Field("force", "particles", (3,), "N", True, "w")], {"particles": 1})
        self.seen = []

    def step(self, dt):
        self.seen.append(self.exchange.array("force")[0].copy())

    def save_state(self):
        return {"exchange": self.exchange.snapshot(), "n_seen": len(self.seen)}

    def load_state(self, state):
        self.exchange.restore(state["exchange"])
        del self.seen[state["n_seen"]:]


def counting_pair():
    source = ConstantForce("source", F[0])
    source.exchange = CountingExchange(source.exchange.fields.values(), {"particles": 1},
                                       {"force": F[0]})
    sink = Sink()
    return source, sink


def test_unchanged_source_is_read_once():
    """Two windows with an unchanged source: one read (when the manager checks the coupling);
    a set() of the source bumps its version and the next window reads it again, once."""
    source, sink = counting_pair()
    m = CouplingManager([source, sink], [("source", "force", "sink", "force")], window=0.1)
    m.run(n_windows=2, progress=False)
    assert source.exchange.reads["force"] == 1
    assert np.array_equal(sink.seen, [F[0], F[0]])
    source.exchange.set("force", F[1])
    m.run(n_windows=2, progress=False)
    assert source.exchange.reads["force"] == 2
    assert np.array_equal(sink.seen, [F[0], F[0], F[1], F[1]])


def test_one_read_serves_every_coupling_from_a_field():
    """One source field coupled into two participants is read once for both."""
    source, sink = counting_pair()
    other = Sink()
    other.name = "other"
    m = CouplingManager([source, sink, other], [("source", "force", "sink", "force"),
                                                ("source", "force", "other", "force")], window=0.1)
    m.run(n_windows=3, progress=False)
    assert source.exchange.reads["force"] == 1
    assert np.array_equal(other.seen, [F[0]] * 3) and np.array_equal(sink.seen, [F[0]] * 3)


class Versioned:
    """Publishes a float ``value`` and an integer ``version`` (network-like) that
    follow what it is sent: value = 0.5 * input + 1, version = 7 (or a new length
    of ``value`` once ``grow`` is set)."""

    def __init__(self, name, grow=False):
        self.name, self.grow, self.n = name, grow, 2
        self.exchange = Exchange([Field("value", "items", (), "m", False, "r"),
                                  Field("version", "network", (), "", False, "r", np.int64),
                                  Field("input", "items", (), "m", False, "w")],
                                 {"items": lambda: self.n, "network": 1})
        self.exchange.set("input", np.zeros(2))
        self.exchange.set("value", np.ones(2))
        self.exchange.set("version", 7)

    def max_dt(self):
        return math.inf

    def step(self, dt):
        if self.grow:
            self.n = 3
        x = self.exchange.array("input")
        self.exchange.set("value", 0.5 * np.resize(x, self.n) + 1.0)
        self.exchange.set("version", 7)

    def save_state(self):
        return {"x": self.exchange.snapshot(), "n": self.n}

    def load_state(self, state):
        self.n = state["n"]
        self.exchange.restore(state["x"])


class Receiver(StoredParticipant):
    def __init__(self, name):
        self.name = name
        self.exchange = Exchange([Field("value", "items", (), "m", False, "rw"),
                                  Field("version", "network", (), "", False, "rw", np.int64)],
                                 {"items": 2, "network": 1})


def test_integer_targets_of_an_implicit_window_are_exact_and_not_relaxed():
    """x = 0.5 x + 1 has the fixed point x = 2: the implicit window converges to it
    (tolerance 1e-10 relative, the manager's tol), while the integer version is
    handed over exactly as produced (no relaxed, fractional version)."""
    a, b = Versioned("a"), Receiver("b")
    m = CouplingManager([a, b], [("a", "value", "b", "value"), ("a", "version", "b", "version"),
                                 ("b", "value", "a", "input")],
                        window=1.0, scheme="implicit", tol=1e-12)
    m.run(n_windows=1, progress=False)
    assert m.convergence[0]["converged"] and m.convergence[0]["iterations"] > 1
    assert b.exchange.read("version").dtype == np.int64
    assert b.exchange.read("version").tolist() == [7]
    np.testing.assert_allclose(b.exchange.read("value"), 2.0, rtol=1e-10)


def test_an_iterated_field_changing_length_within_a_window_is_refused():
    from coupling import CouplingConvergenceError

    a, b = Versioned("a", grow=True), Receiver("b")
    m = CouplingManager([a, b], [("a", "value", "b", "value"), ("b", "value", "a", "input")],
                        window=1.0, scheme="implicit", implicit_order="parallel")
    with pytest.raises(CouplingConvergenceError, match=r"b\.value.*\(2,\) -> \(3,\)"):
        m.run(n_windows=1, progress=False)
