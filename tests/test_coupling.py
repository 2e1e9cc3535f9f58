r"""Coupling manager against dummy participants with an exact coupled solution.

The reference problem is the linear system

.. math:: x' = -a x + b y, \qquad y' = c x - d y,

split into two participants: ``X`` integrates its own equation exactly over a
step with ``y`` held constant, :math:`x \leftarrow x e^{-a\,dt} + (b y/a)(1 -
e^{-a\,dt})`, and ``Y`` likewise. Hence the only error of a coupled run is the
coupling error:

- explicit staggering (serial or parallel) holds the other's value at its
  start-of-window (or, for the second serial participant, end-of-window) value,
  an O(W) error in the window length W: first order, checked against the exact
  solution :math:`\exp(At)\,u_0`;
- the implicit scheme converges to the *monolithic* solution of the same window
  discretisation: both participants integrate their window exactly with the
  other's value held at its end-of-window value, i.e. per window the 2×2 linear
  system :math:`x_1 = E_a x_0 + (b/a)(1-E_a) y_1`, :math:`y_1 = E_d y_0 +
  (c/d)(1-E_d) x_1` with :math:`E_k = e^{-kW}`, solved directly here. Because a
  constant input makes the exact sub-steps compose exactly, the monolithic
  solution does not depend on sub-cycling.
"""
import logging
import math
import os
import pickle
import warnings

import h5py
import numpy as np
import pytest
from scipy.linalg import expm

from coupling import (Coupling, CouplingConvergenceError, CouplingConvergenceWarning,
                      CouplingManager, Exchange, Field, Participant)

A, B, C, D = 1.0, 2.0, -2.0, 1.0  # eigenvalues -1 ± 2i: a decaying oscillation
U0 = np.array([1.0, 0.0])
MATRIX = np.array([[-A, B], [C, -D]])


class ODEParticipant:
    """:math:`u' = -k u + g w`, ``w`` (written by the other participant) constant over a step."""

    def __init__(self, name, own, other, k, g, u0, max_dt=math.inf, vtk=False):
        self.name = name
        self.own, self.other, self.k, self.g = own, other, k, g
        self._max_dt = max_dt
        self.exchange = Exchange([Field(own, "points", (), "m", False, "r"),
                                       Field(other, "points", (), "m", False, "rw")],
                                      {"points": 1}, {own: u0})
        self.time = 0.0
        self.calls = 0           # step() calls, not part of the state
        self.dts = []
        if vtk:
            self.vtk_calls = []
            self.write_vtk = lambda folder: self.vtk_calls.append((folder, self.time))

    def max_dt(self):
        return self._max_dt

    def step(self, dt):
        u = self.exchange.array(self.own)[0]
        w = self.exchange.array(self.other)[0]
        e = math.exp(-self.k * dt)
        self.exchange.set(self.own, [u * e + self.g * w / self.k * (1.0 - e)])  # bumps its version
        self.time += dt
        self.calls += 1
        self.dts.append(dt)

    def save_state(self):
        return {"arrays": self.exchange.snapshot(), "time": self.time}

    def load_state(self, s):
        self.exchange.restore(s["arrays"])
        self.time = s["time"]

    @property
    def value(self):
        return float(self.exchange.array(self.own)[0])


def pair(max_dt_x=math.inf, max_dt_y=math.inf, vtk=False):
    x = ODEParticipant("X", "x", "y", A, B, U0[0], max_dt_x, vtk=vtk)
    y = ODEParticipant("Y", "y", "x", D, C, U0[1], max_dt_y)
    couplings = [("X", "x", "Y", "x"), Coupling("Y", "y", "X", "y")]
    return x, y, couplings


def exact(t):
    return expm(MATRIX * t) @ U0


def monolithic(window, n_windows):
    """Per window: both participants exact, the other's value held at its end-of-window value."""
    ea, ed = math.exp(-A * window), math.exp(-D * window)
    system = np.array([[1.0, -(B / A) * (1 - ea)], [-(C / D) * (1 - ed), 1.0]])
    u = U0.copy()
    for _ in range(n_windows):
        u = np.linalg.solve(system, np.array([ea * u[0], ed * u[1]]))
    return u


def run_ode(scheme, window, t_end, **kw):
    x, y, couplings = pair()
    m = CouplingManager([x, y], couplings, window=window, scheme=scheme, **kw)
    m.run(t_end=t_end, progress=False)
    return m, np.array([x.value, y.value])


def test_participants_satisfy_protocol():
    x, _, _ = pair()
    assert isinstance(x, Participant)


# --------------------------------------------------------------- convergence
@pytest.mark.parametrize("scheme", ["serial", "parallel"])
def test_explicit_staggering_first_order_vs_exact_solution(scheme):
    """Explicit serial (Gauss–Seidel) and parallel (Jacobi) staggering: error O(W).

    Slope of log(error) vs log(W) within 0.15 of 1 (the asymptotic rate; four
    halvings from W = 0.05 s, |lambda| W <= 0.11, are in the asymptotic range;
    from W = 0.2 s the parallel slope is still 1.2).
    """
    t_end = 2.0
    windows = t_end / np.array([40, 80, 160, 320])
    errors = []
    for w in windows:
        m, u = run_ode(scheme, w, t_end)
        assert m.time == pytest.approx(t_end, rel=1e-12)
        errors.append(np.linalg.norm(u - exact(t_end)))
    slope = np.polyfit(np.log(windows), np.log(errors), 1)[0]
    assert abs(slope - 1.0) < 0.15, (scheme, slope, errors)


@pytest.mark.parametrize("order", ["serial", "parallel"])
def test_implicit_aitken_reaches_monolithic_solution(order):
    """Implicit windows converge to the monolithic window solution to ~tol.

    tol = 1e-11 on the relative change; the distance to the fixed point is
    |J|/(1-|J|) * tol per window with |J| < 0.5 here, accumulated over 5
    stable windows: 1e-9 relative leaves a margin of ~100.
    """
    window, n = 0.4, 5
    m, u = run_ode("implicit", window, n * window, tol=1e-11, max_iterations=100,
                   relaxation=("aitken", 0.5), implicit_order=order)
    ref = monolithic(window, n)
    assert np.linalg.norm(u - ref) < 1e-9 * np.linalg.norm(ref)
    assert len(m.convergence) == n
    assert all(e["converged"] and e["residual"] < 1e-11 for e in m.convergence)
    assert [e["window"] for e in m.convergence] == list(range(1, n + 1))
    # and the monolithic solution is itself first-order accurate (sanity check of the reference)
    assert np.linalg.norm(ref - exact(n * window)) < 0.2


def test_aitken_needs_fewer_iterations_than_plain_fixed_point():
    """Aitken vs plain fixed point (omega = 1) on the same implicit problem.

    Serial-implicit iterates one scalar coupling, a linear map with factor
    J = (b/a)(1-E_a)(c/d)(1-E_d) = -0.43: plain iteration needs ~log(tol)/log|J|
    ~ 28 iterations, Aitken (a secant method) only a few.
    """
    window, n = 0.4, 5
    plain, u_plain = run_ode("implicit", window, n * window, tol=1e-11, max_iterations=200, relaxation=None)
    aitken, u_aitken = run_ode("implicit", window, n * window, tol=1e-11, max_iterations=200,
                               relaxation=("aitken", 0.5))
    it_plain = [e["iterations"] for e in plain.convergence]
    it_aitken = [e["iterations"] for e in aitken.convergence]
    assert all(e["converged"] for e in plain.convergence)
    assert max(it_aitken) < min(it_plain) / 3, (it_aitken, it_plain)
    ref = monolithic(window, n)
    assert np.linalg.norm(u_plain - ref) < 1e-9 * np.linalg.norm(ref)


def test_implicit_nonconvergence_warns_or_raises():
    """max_iterations = 2 cannot reach tol = 1e-14: a warning by default, an error on request."""
    x, y, couplings = pair()
    m = CouplingManager([x, y], couplings, window=0.4, scheme="implicit", tol=1e-14, max_iterations=2,
                        relaxation=None)
    with pytest.warns(CouplingConvergenceWarning, match="did not converge"):
        m.run(n_windows=1, progress=False)
    assert m.convergence[0]["iterations"] == 2 and not m.convergence[0]["converged"]
    x, y, couplings = pair()
    m = CouplingManager([x, y], couplings, window=0.4, scheme="implicit", tol=1e-14, max_iterations=2,
                        on_nonconvergence="raise")
    with pytest.raises(CouplingConvergenceError, match="window 1"):
        m.run(n_windows=1, progress=False)


# --------------------------------------------------------------- sub-cycling
def test_subcycling_min_of_max_dt_and_remaining_window():
    """Y with max_dt = W/7.3 takes 8 steps per window (7 full + the rest); X takes 4 fixed sub-steps.

    With constant inputs the exact sub-steps compose exactly, so the result
    equals the run without sub-cycling to rounding (1e-13 relative).
    """
    window, n = 0.1, 6
    x, y, couplings = pair(max_dt_y=window / 7.3)
    m = CouplingManager([x, y], couplings, window=window, scheme="serial", substeps={"X": 4})
    m.run(n_windows=n, progress=False)
    assert x.calls == 4 * n and y.calls == 8 * n
    assert np.allclose(x.dts, window / 4, rtol=1e-15)
    assert max(y.dts) <= window / 7.3 and sum(y.dts[:8]) == pytest.approx(window, rel=1e-14)
    _, u = run_ode("serial", window, n * window)
    assert np.allclose([x.value, y.value], u, rtol=1e-13, atol=1e-15)
    assert m.timing["X"]["steps"] == 4 * n and m.timing["Y"]["steps"] == 8 * n
    assert sum(t["share"] for t in m.timing.values()) == pytest.approx(1.0)
    assert set(m.timing["X"]) == {"wall_time", "steps", "wall_time_per_step", "share"}


def test_fixed_substeps_above_max_dt_refused():
    x, y, couplings = pair(max_dt_x=0.01)
    m = CouplingManager([x, y], couplings, window=0.1, substeps={"X": 2})
    with pytest.raises(ValueError, match="'X'.*max_dt"):
        m.run(n_windows=1, progress=False)


# --------------------------------------------------------------- writers
def test_hdf5_series_and_vtk_calls(tmp_path):
    """Rows every 2 windows hold the exchanged values bit for bit; VTK every 3 W (interval)."""
    window = 0.1
    x, y, couplings = pair(vtk=True)
    m = CouplingManager([x, y], couplings, window=window)
    path = tmp_path / "series.h5"
    m.record(path, fields=["X.x", ("Y", "y")], scalars={"sum": lambda mm: x.value + y.value}, every=2)
    m.write_vtk(tmp_path / "vtk", interval=3 * window)
    expected = []
    for _ in range(3):
        m.run(n_windows=2, progress=False)
        expected.append((m.time, x.value, y.value))
    with h5py.File(path, "r") as f:
        assert f["time"].maxshape == (None,)
        assert np.array_equal(f["time"][...], [e[0] for e in expected])
        assert np.array_equal(f["window"][...], [2, 4, 6])
        assert np.array_equal(f["fields/X/x"][:, 0], [e[1] for e in expected])
        assert np.array_equal(f["fields/Y/y"][:, 0], [e[2] for e in expected])
        assert f["fields/X/x"].attrs["unit"] == "m"
        assert np.allclose(f["scalars/sum"][...], [e[1] + e[2] for e in expected], rtol=0, atol=0)
    assert [t for _, t in x.vtk_calls] == pytest.approx([3 * window, 6 * window])
    assert {folder for folder, _ in x.vtk_calls} == {os.path.join(tmp_path / "vtk", "X")}
    assert not [p for p in os.listdir(tmp_path) if ".tmp-" in p]


# --------------------------------------------------------------- checkpoint
def implicit_manager(tmp_path):
    x, y, couplings = pair(max_dt_y=0.4 / 3.5)
    m = CouplingManager([x, y], couplings, window=0.4, scheme="implicit", tol=1e-12, max_iterations=60,
                        relaxation=("aitken", 0.5))
    m.record(tmp_path / "series.h5", fields=["X.x", "Y.y"], every=1)
    return m, x, y


def test_checkpoint_restart_bit_for_bit(tmp_path):
    """Run 10 implicit windows; or 4, checkpoint, restore into fresh participants, 6 more: identical."""
    ref_dir, run_dir = tmp_path / "ref", tmp_path / "run"
    ref_dir.mkdir(), run_dir.mkdir()
    m_ref, x_ref, y_ref = implicit_manager(ref_dir)
    m_ref.run(n_windows=10, progress=False)

    m1, x1, y1 = implicit_manager(run_dir)
    m1.run(n_windows=4, progress=False)
    m1.checkpoint(run_dir / "state.h5")
    m1.run(n_windows=2, progress=False)     # then "crash": these rows are superseded on restart
    m2, x2, y2 = implicit_manager(run_dir)
    m2.restore(run_dir / "state.h5")
    assert m2.window_index == 4 and m2.time == m_ref.start_time + 4 * 0.4
    m2.run(n_windows=6, progress=False)

    assert x2.value == x_ref.value and y2.value == y_ref.value
    assert x2.time == x_ref.time
    assert m2.omega == m_ref.omega
    assert m2.convergence == m_ref.convergence
    with h5py.File(ref_dir / "series.h5", "r") as a, h5py.File(run_dir / "series.h5", "r") as b:
        for key in ("time", "window", "fields/X/x", "fields/Y/y"):
            assert np.array_equal(a[key][...], b[key][...]), key


def test_scheduled_checkpoints_and_bad_checkpoint(tmp_path):
    """Checkpoints every 2 windows are HDF5 state trees (h5py alone reads them); a pickle is
    refused unread, a truncated file and another window length are refused."""
    x, y, couplings = pair()
    m = CouplingManager([x, y], couplings, window=0.1)
    m.checkpoint_every(str(tmp_path / "ck_{window:03d}.h5"), every=2)
    m.run(n_windows=4, progress=False)
    assert sorted(os.listdir(tmp_path)) == ["ck_002.h5", "ck_004.h5"]
    with h5py.File(tmp_path / "ck_004.h5", "r") as f:
        assert f.attrs["kind"].decode() == "coupling.manager"
        assert f["manager"].attrs["window_index"] == 4
        assert f["participants/X/arrays/x"][0] == x.value
    (tmp_path / "junk.pkl").write_bytes(pickle.dumps({"hello": 1}))
    with pytest.raises(ValueError, match=r"junk\.pkl' is a pickle .* pickles are not loaded"):
        m.restore(tmp_path / "junk.pkl")
    (tmp_path / "trunc.h5").write_bytes((tmp_path / "ck_002.h5").read_bytes()[:20])
    with pytest.raises(ValueError, match="corrupted or not a multigrain checkpoint"):
        m.restore(tmp_path / "trunc.h5")
    x2, y2, c2 = pair()
    other = CouplingManager([x2, y2], c2, window=0.2)
    with pytest.raises(ValueError, match="window"):
        other.restore(tmp_path / "ck_002.h5")


# --------------------------------------------------------------- bad input
def bad(match, **kw):
    x, y, couplings = pair()
    args = dict(participants=[x, y], couplings=couplings, window=0.1)
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        CouplingManager(**args)


def test_bad_input_raises_value_error_naming_it():
    bad("unknown participant 'Z'", couplings=[("Z", "x", "Y", "x")])
    bad("no field 'q'", couplings=[("X", "q", "Y", "x")])
    bad("not writable", couplings=[("X", "x", "Y", "y")])
    bad("window must be", window=-0.1)
    bad("window must be", window=math.nan)
    bad("unknown scheme 'gauss'", scheme="gauss")
    bad("tol", tol=0.0)
    bad("max_iterations", max_iterations=0)
    bad("relaxation", relaxation=("aitken", 1.5))
    bad("relaxation", relaxation=("anderson", 0.5))
    bad("substeps", substeps={"Z": 2})
    bad("substeps", substeps={"X": 0})
    bad(r"coupling X\.x -> Y\.x is given twice", couplings=[("X", "x", "Y", "x"), ("Y", "y", "X", "y"),
                                               ("X", "x", "Y", "x")])
    x, y, couplings = pair()
    with pytest.raises(ValueError, match="duplicate participant name 'X'"):
        CouplingManager([x, x], couplings, window=0.1)
    class NoMaxDt:
        name, exchange = "N", x.exchange

    with pytest.raises(TypeError, match="participant 'N' has no 'max_dt'"):
        CouplingManager([NoMaxDt()], [], window=0.1)

    # shape and unit mismatch
    vec = ODEParticipant("V", "v", "w", 1.0, 1.0, 0.0)
    vec.exchange = Exchange([Field("v", "points", (3,), "m", False, "r"),
                                  Field("w", "points", (), "s", False, "w")], {"points": 1})
    with pytest.raises(ValueError, match=r"item shape \(3,\)"):
        CouplingManager([vec, y], [("V", "v", "Y", "x")], window=0.1)
    vec.exchange.fields["w"] = Field("w", "points", (), "m", True, "w")
    with pytest.raises(ValueError, match="the source is intensive, the target extensive"):
        CouplingManager([vec, y], [("Y", "y", "V", "w")], window=0.1)
    vec.exchange.fields["w"] = Field("w", "points", (), "s", False, "w")
    with pytest.raises(ValueError, match="unit 'm' of the source differs from 's'"):
        CouplingManager([vec, y], [("Y", "y", "V", "w")], window=0.1)
    with pytest.raises(ValueError, match=r"mapped\) source has shape \(1, 2\)"):
        CouplingManager([x, y], [("X", "x", "Y", "x", lambda a: np.stack([a, a], axis=1))], window=0.1)
    with pytest.raises(ValueError, match=r"mapped\) source has shape \(2,\), the target expects \(1,\)"):
        CouplingManager([x, y], [("Y", "y", "X", "y", lambda a: np.concatenate([a, a]))], window=0.1)

    m = CouplingManager([x, y], couplings, window=0.1)
    with pytest.raises(ValueError, match="exactly one"):
        m.run(t_end=1.0, n_windows=3, progress=False)
    with pytest.raises(ValueError, match="n_windows"):
        m.run(n_windows=-1, progress=False)
    with pytest.raises(ValueError, match="every"):
        m.record("series.h5", fields=["X.x"], every=0)
    with pytest.raises(ValueError, match="no field 'q'"):
        m.record("series.h5", fields=["X.q"], every=1)


def test_array_exchange_validation():
    ex = Exchange([Field("force", "particles", (3,), "N", True, "rw"),
                        Field("out", "particles", (), "K", False, "r")], {"particles": 2})
    ex.write("force", [0.0, 0.0, 1.0])          # broadcast from one item
    assert np.array_equal(ex.read("force"), [[0, 0, 1.0], [0, 0, 1.0]])
    with pytest.raises(ValueError, match="unknown field 'torque'"):
        ex.write("torque", np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"expects shape \(2, 3\), got \(3, 3\)"):
        ex.write("force", np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"non-finite value nan at index \(1, 2\)"):
        ex.write("force", [[0, 0, 0], [0, 0, np.nan]])
    with pytest.raises(ValueError, match="read-only"):
        ex.write("out", [1.0, 2.0])
    with pytest.raises(ValueError, match="access"):
        Field("f", "particles", (), "N", True, "x")
    with pytest.raises(ValueError, match="no count given for location 'pores'"):
        Exchange([Field("p", "pores", (), "Pa", False, "r")], {"particles": 1})


# --------------------------------------------------------------- DEM scene as a participant
class Lift:
    """Dummy participant: vertical force m g + k (z0 - z) on each sphere, from the DEM positions."""

    name = "lift"

    def __init__(self, mass, g, z0, stiffness=0.0):
        n = mass.size
        self.mass, self.g, self.z0, self.stiffness = mass, g, z0, stiffness
        self.exchange = Exchange([Field("external_force", "particles", (3,), "N", True, "r"),
                                       Field("position", "particles", (3,), "m", False, "w")],
                                      {"particles": n})
        self.exchange.set("position", np.column_stack([np.zeros(n), np.zeros(n), z0]))
        self._update()

    def _update(self):
        z = self.exchange.array("position")[:, 2]
        f = np.zeros((self.mass.size, 3))
        f[:, 2] = self.mass * self.g + self.stiffness * (self.z0 - z)
        self.exchange.set("external_force", f)

    def max_dt(self):
        return math.inf

    def step(self, dt):
        self._update()

    def save_state(self):
        return self.exchange.snapshot()

    def load_state(self, s):
        self.exchange.restore(s)


def dem_scene(cls):
    from dem_core.materials import Material

    scene = cls(gravity=(0.0, 0.0, -9.81))
    scene.add_spheres([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0]], 0.01,
                      Material(young=1e7, poisson=0.3, density=2500.0, friction=0.5),
                      velocity=[[0.05, 0.0, 0.2], [0.0, -0.1, -0.3]])
    return scene


def dem_couplings():
    return [("lift", "external_force", "dem", "external_force"), ("dem", "position", "lift", "position")]


def test_scene_under_its_weight_moves_uniformly():
    """External force = weight: the spheres keep their velocity (leapfrog exact for a = 0).

    Tolerance 1e-12 m/s: m g / m - g leaves rounding of order 1e-15 m/s^2 per step.
    """
    from dem_core.scene import Scene

    scene = dem_scene(Scene)
    assert scene.name == "dem" and scene.max_dt() == scene._default_dt()
    p0, v0 = scene.particles.position.copy(), scene.particles.velocity.copy()
    lift = Lift(scene.particles.mass.copy(), 9.81, p0[:, 2])
    window = 10 * scene.max_dt()
    m = CouplingManager([lift, scene], dem_couplings(), window=window, scheme="serial")
    m.run(n_windows=5, progress=False)
    assert scene.step_count == 50
    assert scene.time == pytest.approx(m.time, rel=1e-12)
    assert np.allclose(scene.particles.velocity, v0, rtol=0, atol=1e-12)
    assert np.allclose(scene.particles.position, p0 + v0 * scene.time, rtol=0, atol=1e-12)


def test_scene_implicit_window_repeat_restores_exactly():
    """Implicit coupling of the DEM with a position-dependent lift (spring k about z0).

    Every repetition reloads the scene: the loaded state must equal the saved
    one bit for bit. The converged motion is the harmonic oscillation
    z - z0 = (v0/w) sin(w t), w = sqrt(k/m), to the first-order coupling error
    (w W = 0.13, after 10 windows 4 % of the amplitude: bound 8 %).
    """
    from dem_core.scene import Scene

    class CheckedScene(Scene):
        loads = 0

        def save_state(self):
            state = super().save_state()
            self._saved_arrays = {k: v.copy() for k, v in self.particles.arrays().items()}
            self._saved_clock = (self.time, self.step_count)
            return state

        def load_state(self, state):
            super().load_state(state)
            CheckedScene.loads += 1
            for k, v in self.particles.arrays().items():
                assert np.array_equal(v, self._saved_arrays[k]), k
            assert (self.time, self.step_count) == self._saved_clock

    scene = dem_scene(CheckedScene)
    p0, v0 = scene.particles.position.copy(), scene.particles.velocity.copy()
    mass = scene.particles.mass.copy()
    window = 10 * scene.max_dt()
    omega = 2 * math.pi / (50 * window)
    lift = Lift(mass, 9.81, p0[:, 2], stiffness=mass[0] * omega ** 2)
    m = CouplingManager([lift, scene], dem_couplings(), window=window, scheme="implicit", tol=1e-10,
                        max_iterations=30)
    with warnings.catch_warnings():
        warnings.simplefilter("error", CouplingConvergenceWarning)
        m.run(n_windows=10, progress=False)
    assert all(e["converged"] and e["iterations"] > 1 for e in m.convergence)
    assert CheckedScene.loads == sum(e["iterations"] - 1 for e in m.convergence)
    assert scene.step_count == 100
    t = scene.time
    amplitude = np.abs(v0[:, 2]) / omega
    expected = p0[:, 2] + v0[:, 2] / omega * np.sin(omega * t)
    assert np.all(np.abs(scene.particles.position[:, 2] - expected) < 0.08 * amplitude)
    # horizontal motion is uniform
    assert np.allclose(scene.particles.position[:, :2], p0[:, :2] + v0[:, :2] * t, rtol=0, atol=1e-12)

    # save_state / load_state: the same steps after a reload reproduce the run bit for bit
    state = scene.save_state()
    scene.run(25, progress=False)
    first = {k: v.copy() for k, v in scene.particles.arrays().items()}
    scene.load_state(state)
    scene.run(25, progress=False)
    for k, v in scene.particles.arrays().items():
        assert np.array_equal(v, first[k]), k
    from coupling.io.checkpoint import check_tree
    check_tree(state)  # a state tree, so a coupled checkpoint can hold it


def test_scene_coupled_checkpoint_vtk_and_timing(tmp_path, capsys, caplog):
    """The DEM in a coupled checkpoint: restore into a fresh scene continues bit for bit.

    Also: the manager calls ``Scene.write_vtk`` (the lift has none and is
    skipped), records DEM positions, and logs the timing table at INFO on the
    ``"coupling"`` logger (printing nothing on stdout).
    """
    from dem_core.scene import Scene

    def build():
        scene = dem_scene(Scene)
        p0 = scene.particles.position.copy()
        mass = scene.particles.mass.copy()
        window = 10 * scene.max_dt()
        lift = Lift(mass, 9.81, p0[:, 2], stiffness=mass[0] * (2 * math.pi / (50 * window)) ** 2)
        m = CouplingManager([lift, scene], dem_couplings(), window=window, scheme="implicit", tol=1e-10)
        return m, scene

    m, scene = build()
    m.write_vtk(tmp_path / "vtk", every=2)
    m.record(tmp_path / "dem.h5", fields=["dem.position", "lift.external_force"], every=1)
    m.run(n_windows=2, progress=False)
    m.checkpoint(tmp_path / "coupled.h5")
    capsys.readouterr()
    with caplog.at_level(logging.INFO, logger="coupling"):
        m.run(n_windows=2, progress=True)
    assert capsys.readouterr().out == ""
    assert [r.name for r in caplog.records] == ["coupling"]
    assert m.timing_table() in caplog.records[0].getMessage()
    assert set(m.timing) == {"lift", "dem", "manager"}
    assert os.path.exists(tmp_path / "vtk" / "dem" / "particles.pvd")
    assert not os.path.exists(tmp_path / "vtk" / "lift")
    with h5py.File(tmp_path / "dem.h5", "r") as f:
        assert f["fields/dem/position"].shape == (4, 2, 3)
        assert np.array_equal(f["fields/dem/position"][-1], scene.particles.position)

    m2, scene2 = build()
    m2.restore(tmp_path / "coupled.h5")
    assert scene2.step_count == 20
    m2.run(n_windows=2, progress=False)
    for k, v in scene.particles.arrays().items():
        assert np.array_equal(v, scene2.particles.arrays()[k]), k
    assert scene2.time == scene.time and m2.convergence == m.convergence
