"""Bad input to the two-phase network (:mod:`flow.two_phase`): clear errors."""
import math

import numpy as np
import pytest

from flow import PoreNetwork, TwoPhaseState, drainage_curve
from flow.two_phase import entry_pressures, imbibition_pressures

pytestmark = pytest.mark.bad_input


@pytest.fixture(scope="module")
def network():
    rng = np.random.default_rng(0)
    g = (np.arange(3) + 0.5) * 2e-3
    c = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    c = c + rng.uniform(-1e-4, 1e-4, c.shape)
    return PoreNetwork.from_packing(c, np.full(len(c), 0.8e-3), (0, 0, 0), (6e-3,) * 3)


@pytest.mark.parametrize("angle, pattern", [
    (-0.1, r"contact_angle.*-0\.1"),
    (math.pi / 2, r"contact_angle.*\[0, pi/2\).*1\.57.*90 degrees"),
    (2.0, r"contact_angle.*2\.0.*114\.59"),
    (float("nan"), r"contact_angle.*nan"),
])
def test_contact_angle_outside_range(network, angle, pattern):
    for call in (lambda: TwoPhaseState(network, 0.07, angle),
                 lambda: entry_pressures(network, 0.07, angle),
                 lambda: imbibition_pressures(network, 0.07, angle)):
        with pytest.raises(ValueError, match=pattern):
            call()


@pytest.mark.parametrize("gamma, error, pattern", [
    (-0.07, ValueError, r"surface_tension.*-0\.07"),
    (0.0, ValueError, r"surface_tension.*0"),
    ("0.07", TypeError, r"surface_tension.*'0\.07'"),
    (True, TypeError, r"surface_tension.*True"),
])
def test_bad_surface_tension(network, gamma, error, pattern):
    with pytest.raises(error, match=pattern):
        TwoPhaseState(network, gamma)
    with pytest.raises(error, match=pattern):
        drainage_curve(network, gamma)


@pytest.mark.parametrize("faces, pattern", [
    (dict(inlet="top"), r"inlet.*x_lo.*z_hi.*'top'"),
    (dict(outlet="z_bottom"), r"outlet.*z_lo.*'z_bottom'"),
    (dict(inlet=7), r"inlet.*7"),
    (dict(inlet="z_lo", outlet="z_lo"), r"inlet and outlet.*'z_lo'"),
    (dict(inlet=2, outlet="y_lo"), r"inlet and outlet.*'y_lo'"),
])
def test_bad_faces(network, faces, pattern):
    with pytest.raises(ValueError, match=pattern):
        TwoPhaseState(network, 0.07, **faces)


def test_drain_lower_and_imbibe_higher(network):
    state = TwoPhaseState(network, 0.07)
    state.drain(200.0)
    with pytest.raises(ValueError, match=r"drain needs pc >= .*200.*pc=100\.0"):
        state.drain(100.0)
    with pytest.raises(ValueError, match=r"imbibe needs pc <= .*200.*pc=300\.0"):
        state.imbibe(300.0)
    with pytest.raises(ValueError, match=r"pc.*-1"):
        state.imbibe(-1.0)
    with pytest.raises(TypeError, match=r"pc.*'300'"):
        state.drain("300")


@pytest.mark.parametrize("bad, error, pattern", [
    (dict(trapping="yes"), TypeError, r"trapping.*'yes'"),
    (dict(levels=1), ValueError, r"levels.*1"),
    (dict(levels=[3.0, 2.0]), ValueError, r"levels.*increasing"),
    (dict(imbibition=None), TypeError, r"imbibition.*None"),
])
def test_bad_options(network, bad, error, pattern):
    with pytest.raises(error, match=pattern):
        drainage_curve(network, 0.07, **bad)


def test_not_a_network():
    with pytest.raises(TypeError, match=r"network must be a flow.PoreNetwork.*dict"):
        TwoPhaseState({}, 0.07)


def test_load_state_of_another_network(network):
    state = TwoPhaseState(network, 0.07)
    with pytest.raises(ValueError, match=r"phase must have shape"):
        state.load_state(dict(phase=np.zeros(3, np.int8), capillary_pressure=0.0))
    with pytest.raises(ValueError, match=r"surface_tension=0\.05"):
        tree = state.save_state()
        tree["surface_tension"] = 0.05
        state.load_state(tree)
