"""Bad input to the flow fields of the thermal participant and to its route helpers:
each is refused with a message naming the field (or parameter) and the bad value."""
import re

import numpy as np
import pytest

from thermal import Fluid, ThermalParticipant, routes_with_dem, routes_with_flow
from thermal.participant import FLOW_FIELDS

pytestmark = pytest.mark.bad_input

R = 1e-3
LO, HI = np.zeros(3), np.full(3, 0.01)
SOLID = dict(density=2500.0, heat_capacity=800.0, conductivity=1.0)


@pytest.fixture(scope="module")
def network():
    from flow import PoreNetwork
    g = np.array([2e-3, 5e-3, 8e-3])
    c = np.stack(np.meshgrid(g, g, g), axis=-1).reshape(-1, 3)
    c += np.random.default_rng(0).uniform(-2e-4, 2e-4, c.shape)    # no co-spherical sets
    return c, PoreNetwork.from_packing(c, np.full(len(c), R), LO, HI)


def written(network):
    """A participant holding ``network`` through the exchange (as a flow participant
    would write it)."""
    c, net = network
    th = ThermalParticipant(c, R, LO, HI, fluid=Fluid(), **SOLID)
    th.set_flow(net, np.zeros(net.n_pores))
    return th


@pytest.mark.parametrize("field, values, message", [
    ("pore_pressure", lambda n: np.zeros(n.n_pores + 1),
     r"field 'pore_pressure' has {p1} items but network version 1 has {p}"),
    ("throat_flux", lambda n: np.zeros(n.n_throats - 1),
     r"field 'throat_flux' has {t0} items but network version 1 has {t}"),
])
def test_solution_of_another_length_is_refused_at_the_step(network, field, values, message):
    th = written(network)
    net = network[1]
    th.exchange.write(field, values(net))
    message = message.format(p1=net.n_pores + 1, p=net.n_pores, t0=net.n_throats - 1,
                             t=net.n_throats)
    with pytest.raises(ValueError, match=message):
        th.step(1e-3)


@pytest.mark.parametrize("field, values, message", [
    ("pore_void_volume", lambda n: np.zeros(n.n_pores + 2),
     r"field 'pore_void_volume' has {p2} items but 'pore_centre' has {p}"),
    ("throat_pores", lambda n: np.full((n.n_throats, 2), n.n_pores),
     r"field 'throat_pores' names pore {p}, outside 0\.\.{p_1}"),
    ("pore_void_volume", lambda n: np.full(n.n_pores, -1e-9),
     r"pore 0 has void volume -1e-09 m\^3 <= 0"),
])
def test_inconsistent_new_network_is_refused_at_the_step(network, field, values, message):
    th = written(network)
    net = network[1]
    th.exchange.write("network_version", 2)
    th.exchange.write(field, values(net))
    message = message.format(p2=net.n_pores + 2, p=net.n_pores, p_1=net.n_pores - 1)
    with pytest.raises(ValueError, match=message):
        th.step(1e-3)


@pytest.mark.parametrize("field, value, error, message", [
    ("network_version", -1, ValueError, r"network_version must be >= 0, got -1"),
    ("network_version", 1.5, ValueError, r"field 'network_version' holds integers, got 1\.5"),
    ("pore_pressure", np.array([np.nan]), ValueError, r"field 'pore_pressure'.*nan"),
    ("pore_boundary", np.array([[0.5] * 6]), ValueError, r"field 'pore_boundary' holds integers"),
    ("throat_flux", np.array([1j]), TypeError, r"field 'throat_flux'.*complex"),
])
def test_bad_flow_field_write_is_refused(field, value, error, message):
    th = ThermalParticipant([[5e-3] * 3], R, LO, HI, fluid=Fluid(), **SOLID)
    with pytest.raises(error, match=message):
        th.exchange.write(field, value)


def test_network_without_fluid_is_refused():
    th = ThermalParticipant([[5e-3] * 3], R, LO, HI, **SOLID)
    with pytest.raises(ValueError, match=r"network_version 3: a flow network needs a fluid"):
        th.exchange.write("network_version", 3)


def test_pore_heat_source_of_another_length_is_refused(network):
    th = written(network)
    n = network[1].n_pores
    with pytest.raises(ValueError, match=rf"'pore_heat_source' must have one value per pore "
                                         rf"held \({n}\), got {n + 1}"):
        th.exchange.write("pore_heat_source", np.zeros(n + 1))


@pytest.mark.parametrize("helper, name, bad", [
    (routes_with_flow, "flow", 3), (routes_with_flow, "thermal", ""),
    (routes_with_dem, "dem", None), (routes_with_dem, "thermal", b"thermal"),
])
def test_route_helpers_refuse_a_bad_name(helper, name, bad):
    with pytest.raises(TypeError, match=rf"{name} must be a non-empty str.*got {re.escape(repr(bad))}"):
        helper(**{name: bad})


def test_flow_fields_are_write_only():
    th = ThermalParticipant([[5e-3] * 3], R, LO, HI, fluid=Fluid(), **SOLID)
    with pytest.raises(ValueError, match=r"field 'pore_pressure' is write-only"):
        th.exchange.read("pore_pressure")
    assert set(FLOW_FIELDS) <= {n for n, f in th.exchange.fields.items() if f.access == "w"}
