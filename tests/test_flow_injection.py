"""Injection of a viscous fluid into a dry packing (flow.injection)."""
import numpy as np
import pytest

from dem_core.packing import random_cloud
from flow import PoreNetwork, StokesSolver
from flow.injection import Injection

LO, HI = np.zeros(3), np.array([4e-3, 2e-3, 2e-3])
P_IN = 1e3             # inlet overpressure [Pa]


@pytest.fixture(scope="module")
def net():
    centers, radii = random_cloud(LO, HI, porosity=0.7, radius_range=(2e-4, 3e-4), seed=2)
    return PoreNetwork.from_packing(centers, radii, LO, HI)


def fill_time(net):
    """Pore volume over the initial inlet flux [s]: a time scale of the run."""
    inj = Injection(net, "x_lo", P_IN, "x_hi")
    return net.void_volume.sum() / inj.step(1e-12)


def test_mass_balance_and_monotone_front_to_outlet(net):
    """Injected volume (time integral of the inlet flux from the solved pressures)
    equals filled + drained volume at every step to 1e-9 relative (solver
    round-off only); the saturated set only grows, and the front reaches x_hi."""
    dt = fill_time(net) / 10
    inj = Injection(net, "x_lo", P_IN, "x_hi")
    previous = inj.saturated.copy()
    errors, reach = [], []

    def check(s):
        nonlocal previous
        errors.append(s.mass_balance_error())
        assert np.all(s.saturated[previous])          # no pore dries again
        previous = s.saturated.copy()
        reach.append(s.network.geometry["centre"][s.network.cells][s.saturated, 0].max())

    inj.run(dt=dt, t_end=1e3 * dt, callback=check)
    assert inj.outlet_reached()
    assert max(errors) < 1e-9
    assert inj.injected_volume > 0 and inj.drained_volume == 0.0
    assert np.all(np.diff(reach) >= 0.0)
    assert np.all(inj.filled <= net.void_volume * (1 + 1e-12))


def test_large_steps_cascade_and_keep_mass_balance(net):
    """A step that fills many pores at once passes the excess on (overflow rule)
    and still balances to 1e-9."""
    inj = Injection(net, "x_lo", P_IN)
    inj.step(fill_time(net) / 2)
    assert inj.saturated.sum() > net.boundary[:, 0].sum() + 5
    assert inj.mass_balance_error() < 1e-9


def test_saturated_state_gives_steady_darcy_flux(net):
    """Run past the outlet until no dry pore is left: then the inlet flux equals the
    steady flux of flow.solver with the same face pressures to 1e-8 (same linear
    system, round-off only); all pores are saturated."""
    dt = fill_time(net) / 5
    inj = Injection(net, "x_lo", P_IN, "x_hi")
    inj.run(dt=dt, t_end=1e4 * dt, stop_at_outlet=False)
    assert inj.complete() and inj.saturated.all()
    inj.step(dt)
    steady = StokesSolver(net)
    steady.set_face_pressure("x_lo", P_IN)
    steady.set_face_pressure("x_hi", 0.0)
    steady.solve()
    assert inj.inlet_flux == pytest.approx(steady.face_fluxes()["x_lo"], rel=1e-8)
    assert inj.mass_balance_error() < 1e-9


def test_bad_input(net):
    with pytest.raises(ValueError, match="inlet_pressure"):
        Injection(net, "x_lo", -1.0)
    with pytest.raises(ValueError, match="outlet_face"):
        Injection(net, "x_lo", 1.0, "x_lo")
    with pytest.raises(ValueError, match="face"):
        Injection(net, "w_lo", 1.0)
    inj = Injection(net, "x_lo", 1.0)
    with pytest.raises(ValueError, match="dt"):
        inj.step(0.0)
    with pytest.raises(ValueError, match="dt"):
        inj.run(dt=-1.0, t_end=1.0)
    fake = type("Net", (), {})()
    fake.boundary = np.zeros((3, 6), dtype=bool)
    with pytest.raises(ValueError, match="no pore touches"):
        Injection(fake, "x_lo", 1.0)
