r"""Quasi-static incompressible PFV flow with the pore-volume-rate source
(``FlowParticipant(mode="quasi_static")``, YADE's default FlowEngine consolidation).

References
----------
* Mass conservation (incompressible fluid): the outflow through the drained face equals
  the loss of pore volume, :math:`-\sum_i \dot V_i = -\dot V_{box}` for rigid spheres in
  a box of moving walls; the linearised volume rates are O(h²)-exact, so 1e-6 relative.
* Instantaneous Darcy response (the first step of Terzaghi's problem): a column of
  height H compacted affinely at the top-wall speed v, drained at the top, carries the
  flux q(z) = v z / H, so :math:`p(z) = \mu v (H^2 - z^2) / (2 k H)` with k the Darcy
  permeability of the same packing (:func:`flow.permeability`). The slab means of the
  lower half match the slab-averaged parabola within 8 %: the local permeability of a
  300-sphere packing varies along z by a few per cent, and the drained pores sit about
  half a pore below the top wall.
* Incompressible limit: the transient mode with :math:`K_f \to \infty` solves the same
  system (:math:`\mathsf C = V/K_f \to 0`); at :math:`K_f` = 1e18 Pa the storage term is
  ~1e-9 of the conductance term, so the pressures agree to 1e-7 of their span.
* Terzaghi (slow): the example ``examples/yade/oedometer_consolidation.py`` on YADE's
  300-sphere packing, degree of consolidation and bottom excess pressure against the
  series for the wet height (its docstring).
"""
import importlib.util
import math
import pathlib

import numpy as np
import pytest

from coupling.io import check_tree, read_checkpoint, write_checkpoint
from flow import FlowParticipant, permeability

DATA = pathlib.Path(__file__).parent / "data" / "yade" / "permeability_walls"
EXAMPLE = pathlib.Path(__file__).parents[1] / "examples" / "yade" / "oedometer_consolidation.py"
SPEED = 1e-4             # top wall speed [m/s]
MU = 1e-3                # viscosity [Pa s]


def load_packing(path):
    """Centres, radii and box (lo, hi) of a stored packing [m]."""
    box = [line for line in open(path) if line.startswith("# box")][0]
    box = np.array(box.split("=")[1].split(), dtype=np.float64)
    data = np.loadtxt(path)
    return data[:, :3], data[:, 3], box[:3], box[3:]


@pytest.fixture(scope="module")
def packing():
    return load_packing(DATA / "packing_N300.txt")


def compacted(packing, mode="quasi_static", **kwargs):
    """A participant whose spheres and top wall move affinely down at SPEED (top drained)."""
    centers, radii, lo, hi = packing
    flow = FlowParticipant(centers, radii, lo, hi, viscosity=MU, mode=mode,
                           displacement_tolerance=math.inf, **kwargs)
    flow.set_face_pressure("z_hi", 0.0)
    height = hi[2] - lo[2]
    velocity = np.zeros_like(centers)
    velocity[:, 2] = -SPEED * (centers[:, 2] - lo[2]) / height
    box_velocity = np.zeros((2, 3))
    box_velocity[1, 2] = -SPEED
    flow.exchange.write("velocity", velocity)
    flow.exchange.write("box_velocity", box_velocity)
    return flow


def test_mode_names_and_default(packing):
    centers, radii, lo, hi = packing
    assert FlowParticipant(centers, radii, lo, hi).mode == "steady"
    assert FlowParticipant(centers, radii, lo, hi, bulk_modulus=2.2e9).mode == "transient"
    assert FlowParticipant(centers, radii, lo, hi, mode="quasi_static").mode == "quasi_static"


def test_drained_outflow_equals_pore_volume_loss(packing):
    """Module notes: the z_hi outflow is -dV_box/dt to 1e-6, the other faces carry nothing;
    the steady mode (no volume source) gives no flow at all for the same velocities."""
    centers, radii, lo, hi = packing
    flow = compacted(packing)
    flow.step(1e-3)
    area = (hi[0] - lo[0]) * (hi[1] - lo[1])
    fluxes = flow.face_fluxes()
    assert fluxes["z_hi"] == pytest.approx(-SPEED * area, rel=1e-6)
    assert all(fluxes[f] == 0.0 for f in fluxes if f != "z_hi")
    inflow = flow.exchange.read("pore_inflow")
    assert inflow.sum() == pytest.approx(-SPEED * area, rel=1e-6)
    assert flow.pressure.min() >= -1e-12 * flow.pressure.max()     # compaction: p >= 0
    steady = compacted(packing, mode="steady")
    steady.step(1e-3)
    assert np.abs(steady.pressure).max() == 0.0


def test_uniform_compaction_pressure_is_the_darcy_parabola(packing):
    """Module notes: slab means of the lower half (5 slabs of 10) vs the slab mean of
    mu v (H² - z²) / (2 k H), within 8 %."""
    centers, radii, lo, hi = packing
    k = permeability(centers, radii, lo, hi, axis="z", viscosity=MU)
    flow = compacted(packing)
    flow.step(1e-3)
    height = hi[2] - lo[2]
    edges = np.linspace(lo[2], hi[2], 11)
    for z0, z1 in zip(edges[:5], edges[1:6]):
        a, b = z0 - lo[2], z1 - lo[2]
        expected = MU * SPEED / (2 * k * height) * (height ** 2 - (a * a + a * b + b * b) / 3)
        assert flow.slice_mean_pressure("z", z0, z1) == pytest.approx(expected, rel=0.08)


def test_quasi_static_is_the_incompressible_limit_of_transient(packing):
    """Module notes: transient at K_f = 1e18 Pa equals quasi-static to 1e-7 of the span."""
    qs = compacted(packing)
    qs.step(1e-3)
    tr = compacted(packing, mode="transient", bulk_modulus=1e18)
    tr.step(1e-3)
    span = np.ptp(qs.pressure)
    assert span > 0
    np.testing.assert_allclose(tr.pressure, qs.pressure, rtol=0, atol=1e-7 * span)
    np.testing.assert_allclose(tr.exchange.read("fluid_force"), qs.exchange.read("fluid_force"),
                               rtol=0, atol=1e-7 * np.abs(qs.exchange.read("fluid_force")).max())


@pytest.mark.filterwarnings("ignore::flow.validity.PackingWarning")
@pytest.mark.parametrize("threads", [1, 2])
def test_restored_quasi_static_participant_continues_bit_for_bit(packing, threads, tmp_path,
                                                                restore_threads, monkeypatch):
    """Saved after a few steps (through an HDF5 checkpoint), restored into a fresh
    participant and into the same one: the next steps (a re-triangulation among them,
    more solves than THREADED_SOLVE_AFTER on two threads) give identical pressures and
    forces."""
    import numba

    import flow.solver
    from flow.solver import THREADED_SOLVE_AFTER

    monkeypatch.setattr(flow.solver, "THREADED_SOLVE", True)   # the default, whatever set
    if threads > numba.config.NUMBA_NUM_THREADS:
        pytest.skip(f"needs {threads} Numba threads")
    numba.set_num_threads(threads)
    centers = packing[0]
    n_after = THREADED_SOLVE_AFTER + 4 if threads > 1 else 6

    def build():
        flow = compacted(packing, retriangulate_every=n_after)
        flow.set_face_pressure("z_lo", 10.0)
        return flow

    threaded = []

    def run(flow, n):
        out = []
        for _ in range(n):
            flow.exchange.write("position", centers + 1e-7 * (flow.step_count + 1))
            flow.step(1e-3)
            out.append((flow.pressure.copy(), flow.exchange.read("fluid_force")))
            state = getattr(flow.solver._factor, "state", None)
            threaded.append(state is not None and state["threaded"] not in (None, False))
        return out

    flow = build()
    run(flow, 3)
    state = flow.save_state()
    check_tree(state)
    reference = run(flow, n_after)
    assert flow.n_triangulations == 2
    from flow.solver import cholmod_available
    if threads > 1 and cholmod_available():
        assert any(threaded)                          # the threaded re-solve took over
    write_checkpoint(tmp_path / "flow.h5", state, kind="flow")
    for target in (build(), flow):
        target.load_state(read_checkpoint(tmp_path / "flow.h5", kind="flow"))
        again = run(target, n_after)
        for k, ((p0, f0), (p1, f1)) in enumerate(zip(reference, again)):
            assert np.array_equal(p0, p1) and np.array_equal(f0, f1), f"step {k} after the restore"


def test_compaction_pressures_reproduce_yade_flowengine():
    """tests/data/yade/quasi_static_compaction (its README): the same packing compacted along
    y, drained at y_hi. The y_hi outflow equals YADE's to 1e-8 (both -dV_box/dt); the
    31 x 31 plane means (YADE's averageSlicePressure), each normalised by its code's
    Darcy scale mu V H / (2 k), agree within 0.05 (the remaining model differences: YADE
    takes the rate of the whole cell volume, we that of the void volume, and the wall
    throats are conducted differently, which shapes the field near the side walls)."""
    import json

    ref = json.loads((DATA.parent / "quasi_static_compaction" / "results.json").read_text())
    centers, radii, lo, hi = load_packing(DATA / "packing_N300.txt")
    mu, speed = ref["viscosity_Pa_s"], ref["wall_speed_m_s"]
    flow = FlowParticipant(centers, radii, lo, hi, viscosity=mu, mode="quasi_static",
                           displacement_tolerance=math.inf)
    flow.set_face_pressure("y_hi", 0.0)
    height = hi[1] - lo[1]
    velocity = np.zeros_like(centers)
    velocity[:, 1] = -speed * (centers[:, 1] - lo[1]) / height
    box_velocity = np.zeros((2, 3))
    box_velocity[1, 1] = -speed
    flow.exchange.write("velocity", velocity)
    flow.exchange.write("box_velocity", box_velocity)
    flow.step(ref["dt_s"])
    assert -flow.face_fluxes()["y_hi"] == pytest.approx(ref["flux_per_wall_id_0to5"][3], rel=1e-8)
    k = permeability(centers, radii, lo, hi, axis="y", viscosity=mu)
    scale = mu * speed * height / (2 * k)
    for h, yade in zip(ref["probe_heights_over_H"], ref["averageSlicePressure_Pa"]):
        ours = flow.plane_mean_pressure("y", lo[1] + h * height)
        assert abs(ours / scale - yade / ref["darcy_scale_Pa"]) <= 0.05, (h, ours / scale)


def load_example():
    spec = importlib.util.spec_from_file_location("yade_oedometer_consolidation", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_terzaghi_consolidation_of_the_yade_oedometer():
    """YADE's oedometer (examples/yade/oedometer_consolidation.py) on YADE's 300-sphere
    packing, 1500 DEM steps per unit time factor, to T = 1: the degree of consolidation
    within 0.04 of Terzaghi's for the wet height (the example's ``prediction``) at
    T = 0.05 ... 1, and the excess pressure of the lowest tenth of the pores within
    0.05 dsigma at T = 0.1 ... 1 (measured: 0.022 and 0.025). Tolerances: a packing 8
    grains high (its local permeability and stiffness vary by several per cent along it),
    the load applied by a servo over the first ~0.01 T (hence the pressure only from
    T = 0.1), the drained layer known to a fraction of a pore, and DEM trajectories that
    differ in their last digits between CPUs."""
    ex = load_example()
    res = ex.run(t_end=1.0, packing=ex.DATA / "packing_N300.txt", steps_per_t=1500,
                 dry_steps=1500)
    assert np.all(np.isfinite(res["U"])) and np.all(np.isfinite(res["bottom_pressure"]))
    assert 0.0 < res["drained_layer"] < 0.1 * res["height"]
    for t in (0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0):
        i = ex.at(res, t)
        u, slab, _ = (v[0] for v in ex.prediction(res, res["time_factor"][i]))
        assert abs(res["U"][i] - u) <= 0.04, (t, res["U"][i], u)
        if t >= 0.1:
            assert abs(res["bottom_pressure"][i] / ex.DSIGMA - slab) <= 0.05, (t, slab)
