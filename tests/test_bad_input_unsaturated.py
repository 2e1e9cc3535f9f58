"""Bad input of the static two-phase forces and the unsaturated participant (flow/unsaturated.py):
messages name the parameter and the bad value; face names that do not exist list the valid ones."""
import math
import re

import numpy as np
import pytest

from flow import PoreNetwork
from flow.unsaturated import UnsaturatedFlowParticipant, capillary_forces, drained_spheres

pytestmark = pytest.mark.bad_input

LO, HI = np.zeros(3), np.full(3, 4e-3)


def cubic():
    """A jittered 4 x 4 x 4 simple-cubic packing of touching spheres (legitimate)."""
    a = 1e-3
    g = (np.arange(4) + 0.5) * a
    centers = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    centers += np.random.default_rng(3).uniform(-0.03 * a, 0.03 * a, centers.shape)
    return centers, np.full(len(centers), 0.5 * a)


@pytest.fixture(scope="module")
def network():
    return PoreNetwork.from_packing(*cubic(), LO, HI)


def shown(value):
    return re.escape(repr(value))


@pytest.mark.parametrize("kwargs, error, pattern", [
    (dict(capillary_pressure=-1.0), ValueError, r"capillary_pressure.*>= 0.*-1\.0"),
    (dict(capillary_pressure=math.nan), ValueError, r"capillary_pressure.*nan"),
    (dict(capillary_pressure="1 kPa"), TypeError, r"capillary_pressure.*'1 kPa'"),
    (dict(inlet="top"), ValueError, r"inlet: face must be one of .*'z_hi'.*'top'"),
    (dict(outlet=6), ValueError, r"outlet: face must be one of .*got 6"),
    (dict(inlet=1.5), TypeError, r"inlet: face must be .*1\.5"),
    (dict(inlet="z_lo", outlet=4), ValueError, r"inlet and outlet must be different.*'z_lo'"),
    (dict(nonwetting_pressure=math.inf), ValueError, r"nonwetting_pressure.*inf"),
])
def test_capillary_forces_bad_arguments(network, kwargs, error, pattern):
    args = dict(capillary_pressure=100.0)
    args.update(kwargs)
    pc = args.pop("capillary_pressure")
    with pytest.raises(error, match=pattern):
        capillary_forces(network, np.zeros(network.n_pores, dtype=int), pc, **args)


@pytest.mark.parametrize("phase, error, pattern", [
    ("short", ValueError, r"phase must have shape \(\d+,\).*got \(3,\)"),
    ("two", ValueError, r"phase must hold 0 \(wetting\) or 1 \(non-wetting\), got 2"),
    ("negative", ValueError, r"phase must hold 0 .*got -1"),
    ("float", TypeError, r"phase must be an integer array.*float64"),
])
def test_phase_arrays(network, phase, error, pattern):
    arr = {"short": np.zeros(3, dtype=int), "two": np.full(network.n_pores, 2),
           "negative": np.full(network.n_pores, -1),
           "float": np.zeros(network.n_pores)}[phase]
    with pytest.raises(error, match=pattern):
        capillary_forces(network, arr, 100.0)
    with pytest.raises(error, match=pattern):
        drained_spheres(network, arr)


@pytest.mark.parametrize("kwargs, error, pattern", [
    (dict(surface_tension=-0.07), ValueError, r"surface_tension.*> 0.*-0\.07"),
    (dict(surface_tension=0.0), ValueError, r"surface_tension.*> 0.*0\.0"),
    (dict(surface_tension=None), TypeError, r"surface_tension.*None"),
    (dict(contact_angle=-0.1), ValueError, r"contact_angle.*\[0, pi/2\).*-0\.1 rad"),
    (dict(contact_angle=math.pi / 2), ValueError, r"contact_angle.*\[0, pi/2\).*90 deg"),
    (dict(contact_angle=100.0), ValueError, r"contact_angle.*100\.0 rad"),
    (dict(inlet="up"), ValueError, r"inlet: face must be one of .*'up'"),
    (dict(outlet="bottom"), ValueError, r"outlet: face must be one of .*'bottom'"),
    (dict(inlet=2, outlet="y_lo"), ValueError, r"inlet and outlet must be different.*'y_lo'"),
    (dict(trapping="yes"), TypeError, r"trapping must be True or False, got 'yes'"),
    (dict(retriangulate_every=0), ValueError, r"retriangulate_every must be an int >= 1.*got 0"),
    (dict(retriangulate_every=2.5), ValueError, r"retriangulate_every.*2\.5"),
    (dict(nonwetting_pressure="0"), TypeError, r"nonwetting_pressure.*'0'"),
    (dict(displacement_tolerance=-1e-6), ValueError, r"displacement_tolerance.*-1e-06"),
    (dict(name=""), TypeError, r"name must be a non-empty str, got ''"),
])
def test_participant_constructor(kwargs, error, pattern):
    args = dict(surface_tension=0.073)
    args.update(kwargs)
    gamma = args.pop("surface_tension")
    with pytest.raises(error, match=pattern):
        UnsaturatedFlowParticipant(*cubic(), LO, HI, gamma, **args)


@pytest.mark.parametrize("value, error, pattern", [
    (-10.0, ValueError, r"capillary_pressure must be >= 0 Pa.*-10\.0"),
    (math.inf, ValueError, r"capillary_pressure.*inf"),
    ([1.0], TypeError, r"capillary_pressure.*\[1\.0\]"),
])
def test_set_capillary_pressure(value, error, pattern):
    u = UnsaturatedFlowParticipant(*cubic(), LO, HI, 0.073)
    with pytest.raises(error, match=pattern):
        u.set_capillary_pressure(value)


@pytest.mark.parametrize("dt", [0.0, -1.0, math.nan])
def test_step_needs_a_positive_dt(dt):
    u = UnsaturatedFlowParticipant(*cubic(), LO, HI, 0.073)
    with pytest.raises(ValueError, match=rf"dt.*{re.escape(str(dt))}"):
        u.step(dt)


@pytest.mark.parametrize("state, pattern", [
    ("not a state", r"state must be a dict .*got str"),
    ({}, r"lacks 'exchange'"),
    ("branch", r"state item 'branch' must be one of .*'sideways'"),
    ("spheres", r"'triangulation/centers' has shape \(63, 3\), expected \(64, 3\)"),
    ("two_phase", r"state item 'two_phase' must be the dict .*NoneType"),
])
def test_load_state_names_what_is_wrong(state, pattern):
    u = UnsaturatedFlowParticipant(*cubic(), LO, HI, 0.073)
    u.step(1e-6)
    if isinstance(state, str) and state in ("branch", "spheres", "two_phase"):
        s = u.save_state()
        if state == "branch":
            s["branch"] = "sideways"
        elif state == "spheres":
            s["triangulation"] = dict(s["triangulation"], centers=np.zeros((63, 3)))
        else:
            s["two_phase"] = None
        state = s
    with pytest.raises(ValueError, match=pattern):
        u.load_state(state)


def test_exchange_refuses_bad_writes():
    u = UnsaturatedFlowParticipant(*cubic(), LO, HI, 0.073)
    with pytest.raises(ValueError, match="read-only"):
        u.exchange.write("fluid_force", np.zeros((64, 3)))
    with pytest.raises(ValueError, match="read-only"):
        u.exchange.write("pore_phase", np.zeros(0))
    with pytest.raises(ValueError, match=r"radius must be > 0 m, got -1\.0"):
        u.exchange.write("radius", np.full(64, -1.0))
    with pytest.raises(ValueError, match="box_corner needs lo < hi"):
        u.exchange.write("box_corner", np.stack([HI, LO]))
