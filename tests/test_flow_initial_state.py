r"""Initial states: a pore pressure to start from (YADE's ``pZero``) and an initially
saturated region of an injection.

References
----------
* Sealed rigid packing at :math:`p_0`: backward Euler keeps a uniform pressure
  (:math:`\mathsf L\,\mathbf 1 = 0`, no volume rate), so the pressure stays
  :math:`p_0` to the round-off of the solve, which grows with the condition number
  :math:`\sim \Delta t\, g K_f / V` of the step matrix: 1e-9 relative at
  :math:`\Delta t` = 1e-7 s (about 1e-6 at 1e-3 s).
* A drained face: the participant's first network starts from the given field, and
  the run equals :class:`flow.transient.TransientSolver` started from the same field
  on the same network, bit for bit (the same operations).
* Injection with an initially saturated region: the front starts at the region's
  boundary (the dry pores with an open throat to it, exactly); the injected volume
  equals filled + drained volume to 1e-9 (round-off of the solves); a fully saturated
  start gives the steady Darcy flux of :class:`flow.StokesSolver` at once (1e-8, the
  same linear system).
"""
import copy
import math

import numpy as np
import pytest

from coupling.io import read_checkpoint, write_checkpoint
from dem_core.packing import random_cloud
from flow import FlowParticipant, PoreNetwork, StokesSolver, TransientSolver
from flow.injection import Injection
from flow.probes import cell_barycentres, pores_in_box

pytestmark = pytest.mark.filterwarnings("ignore::flow.validity.PackingWarning")

LO, HI = np.zeros(3), np.array([4e-3, 2e-3, 2e-3])
P_IN = 1e3             # inlet overpressure [Pa]
KF = 2.2e9             # water [Pa]


@pytest.fixture(scope="module")
def packing():
    centers, radii = random_cloud(LO, HI, porosity=0.7, radius_range=(2e-4, 3e-4), seed=2)
    return centers, radii


@pytest.fixture(scope="module")
def net(packing):
    return PoreNetwork.from_packing(*packing, LO, HI)


# ------------------------------------------------------------------------ initial pressure
def test_sealed_packing_keeps_its_initial_pressure(packing):
    flow = FlowParticipant(*packing, LO, HI, bulk_modulus=KF, initial_pressure=5e3)
    for _ in range(3):
        flow.step(1e-7)
    np.testing.assert_allclose(flow.pressure, 5e3, rtol=1e-9, atol=0)
    assert flow.exchange.read("pore_pressure").min() == pytest.approx(5e3, rel=1e-9)
    assert FlowParticipant(*packing, LO, HI, bulk_modulus=KF).save_state()["initial_pressure"] \
        is None


def test_initial_field_relaxes_as_the_transient_solver_does(packing):
    """A callable field p0(x) = 1e3 + 1e6 x: the participant's pressure after each step is
    the TransientSolver's from p0 at the barycentres, bit for bit; the field decays
    toward the drained face value."""
    field = (lambda x: 1e3 + 1e6 * x[:, 0])
    flow = FlowParticipant(*packing, LO, HI, bulk_modulus=KF, initial_pressure=field,
                           displacement_tolerance=math.inf)
    flow.set_face_pressure("x_hi", 0.0)
    flow.step(1e-4)
    solver = TransientSolver(flow.network, KF, pressure=field)
    np.testing.assert_array_equal(solver.pressure, field(cell_barycentres(flow.network)))
    solver.set_face_pressure("x_hi", 0.0)
    assert np.array_equal(solver.step(1e-4), flow.pressure)
    for _ in range(3):
        flow.step(1e-4)
        assert np.array_equal(solver.step(1e-4), flow.pressure)
    void = flow.network.void_volume
    assert void @ flow.pressure < void @ field(cell_barycentres(flow.network))


def test_initial_pressure_travels_with_the_state(packing, tmp_path):
    """Saved before the first step (through HDF5), the scalar initial pressure restores into a
    participant built without one: the next steps are those of the original."""
    def build(**kwargs):
        flow = FlowParticipant(*packing, LO, HI, bulk_modulus=KF, **kwargs)
        flow.set_face_pressure("x_hi", 0.0)
        return flow

    original = build(initial_pressure=2e3)
    write_checkpoint(tmp_path / "flow.h5", original.save_state(), kind="flow")
    reference = [original.step(1e-9) or original.pressure.copy() for _ in range(3)]
    fresh = build()
    fresh.load_state(read_checkpoint(tmp_path / "flow.h5", kind="flow"))
    assert fresh.initial_pressure == 2e3
    again = [fresh.step(1e-9) or fresh.pressure.copy() for _ in range(3)]
    assert all(np.array_equal(a, b) for a, b in zip(reference, again))
    assert reference[0].max() > 50.0      # the initial pressure mattered (0 without it)


# ------------------------------------------------------------------- saturated region
def test_front_starts_at_the_region_boundary_and_mass_balances(net):
    """A half-space x < 1.5 mm saturated from the start, inlet x_lo, outlet x_hi."""
    region = (lambda b: b[:, 0] < 1.5e-3)
    inj = Injection(net, "x_lo", P_IN, "x_hi", initial_saturated=region)
    start = inj.saturated.copy()
    expected = net.boundary[:, 0] | region(cell_barycentres(net))
    assert np.array_equal(start, expected)
    assert inj.initial_volume == pytest.approx(net.void_volume[expected].sum(), rel=1e-14)
    assert inj.filled_volume == 0.0
    t = net.throats[net.conductance > 0]
    touches = np.zeros(net.n_pores, dtype=bool)
    for a, b in (t.T, t.T[::-1]):
        touches[b[start[a]]] = True
    assert np.array_equal(inj.front(), touches & ~start)
    dt = net.void_volume.sum() / inj.step(1e-12) / 20
    errors = []
    inj.run(dt=dt, t_end=200 * dt, callback=lambda s: errors.append(s.mass_balance_error()))
    assert inj.outlet_reached()
    assert max(errors) < 1e-9
    assert np.all(inj.saturated[start])


def test_box_region_and_fully_saturated_start(net):
    """A box region (flow.probes.pores_in_box) joins the inlet set; all pores saturated at
    the start: the first inlet flux is the steady Darcy flux, nothing is dry."""
    box = pores_in_box(net, (1e-3, -np.inf, -np.inf), (2e-3, np.inf, np.inf))
    inj = Injection(net, "x_lo", P_IN, initial_saturated=box)
    assert np.array_equal(inj.saturated, box | net.boundary[:, 0])
    full = Injection(net, "x_lo", P_IN, "x_hi", initial_saturated=np.ones(net.n_pores, bool))
    assert full.complete()
    full.step(1.0)
    steady = StokesSolver(net)
    steady.set_face_pressure("x_lo", P_IN)
    steady.set_face_pressure("x_hi", 0.0)
    steady.solve()
    assert full.inlet_flux == pytest.approx(steady.face_fluxes()["x_lo"], rel=1e-8)
    assert full.mass_balance_error() < 1e-9


def test_detached_and_sealed_saturated_pores_hold_zero_pressure(net):
    """A saturated region far from the inlet sits at p = 0 until the front reaches it; a
    saturated pore whose throats are all closed (g = 0) is not a singular unknown."""
    far = cell_barycentres(net)[:, 0] > 3.5e-3
    inj = Injection(net, "x_lo", P_IN, initial_saturated=far)
    inj.step(1e-9)
    assert np.all(inj.pressure[far] == 0.0)
    sealed = copy.copy(net)
    sealed._laplacian = None
    sealed._open_components = None
    pore = int(np.flatnonzero(~net.boundary.any(axis=1))[0])
    on = np.any(net.throats == pore, axis=1)
    sealed.conductance = np.where(on, 0.0, net.conductance)
    mask = np.zeros(net.n_pores, dtype=bool)
    mask[pore] = True
    inj = Injection(sealed, "x_lo", P_IN, initial_saturated=mask)
    inj.step(1e-9)
    assert inj.pressure[pore] == 0.0 and np.all(np.isfinite(inj.pressure))
    assert inj.mass_balance_error() < 1e-9
