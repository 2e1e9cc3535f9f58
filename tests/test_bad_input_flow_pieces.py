"""Bad input to the flow modes, initial states and probes: the participant's ``mode`` and
``initial_pressure``, the initial saturated region of an injection, the volume source of
a steady solve, and the point, slab and box probes of :mod:`flow.probes`.

Each case is refused with a ``ValueError``/``TypeError`` whose message names the parameter
and the bad value (a model name that does not exist lists the valid ones); the legitimate
uses are tested against physics in tests/test_flow_quasi_static.py, test_flow_probes.py
and test_flow_initial_state.py."""
import numpy as np
import pytest

from dem_core.packing import random_cloud
from flow import FlowParticipant, PoreNetwork, StokesSolver, TransientSolver
from flow.injection import Injection
from flow.probes import (plane_mean_pressure, pore_at, pores_in_box, pressure_at, slab_pores,
                         slice_mean_pressure)

pytestmark = [pytest.mark.bad_input,
              pytest.mark.filterwarnings("ignore::flow.validity.PackingWarning")]

LO, HI = np.zeros(3), np.full(3, 4e-3)


@pytest.fixture(scope="module")
def packing():
    return random_cloud(LO, HI, n=40, radius_range=(3e-4, 5e-4), seed=3)


@pytest.fixture(scope="module")
def net(packing):
    return PoreNetwork.from_packing(*packing, LO, HI)


def participant(packing, **kwargs):
    return FlowParticipant(*packing, LO, HI, **kwargs)


CONSTRUCTOR = [
    (dict(mode="quasistatic"), ValueError,
     r"mode must be one of 'steady', 'quasi_static', 'transient', got 'quasistatic'"),
    (dict(mode="Transient", bulk_modulus=2.2e9), ValueError, r"mode must be one of .*'Transient'"),
    (dict(mode=2), ValueError, r"mode must be one of .*, got 2"),
    (dict(mode="transient"), ValueError, r"mode 'transient' needs the fluid bulk_modulus.*None"),
    (dict(mode="quasi_static", bulk_modulus=2.2e9), ValueError,
     r"bulk_modulus \(got 2200000000\.0 Pa\) is used by mode 'transient' only; "
     r"mode 'quasi_static'"),
    (dict(initial_pressure="1e3"), TypeError, r"initial_pressure must .*'1e3'"),
    (dict(initial_pressure=True), TypeError, r"initial_pressure must .*True"),
    (dict(initial_pressure=float("nan")), ValueError, r"initial_pressure must .*nan"),
    (dict(initial_pressure=float("inf")), ValueError, r"initial_pressure must .*inf"),
]


@pytest.mark.parametrize("kwargs, error, match", CONSTRUCTOR,
                         ids=[f"{i}-{next(iter(c[0].items()))}" for i, c in enumerate(CONSTRUCTOR)])
def test_participant_refuses_bad_mode_and_initial_pressure(packing, kwargs, error, match):
    with pytest.raises(error, match=match):
        participant(packing, **kwargs)


FIELDS = [
    (lambda x: np.zeros(3),
     r"initial_pressure\(positions\) must have shape \(\d+,\).*got shape \(3,\)"),
    (lambda x: np.full(x.shape[0], np.nan), r"initial_pressure\(positions\) must .*nan"),
    (lambda x: x, r"initial_pressure\(positions\) must have shape .*got shape \(\d+, 3\)"),
]


@pytest.mark.parametrize("field, match", FIELDS, ids=["short", "nan", "positions"])
def test_initial_pressure_field_must_give_one_finite_value_per_pore(packing, net, field, match):
    flow = participant(packing, bulk_modulus=2.2e9, initial_pressure=field)
    with pytest.raises(ValueError, match=match):
        flow.step(1e-6)
    with pytest.raises(ValueError, match=match.replace("initial_pressure", "pressure")):
        TransientSolver(net, 2.2e9, pressure=field)


def test_state_of_another_mode_or_callable_is_refused(packing):
    steady = participant(packing)
    transient = participant(packing, bulk_modulus=2.2e9)
    with pytest.raises(ValueError, match=r"state item 'mode' is 'steady', this participant's mode "
                                         r"is 'transient'"):
        transient.load_state(steady.save_state())
    state = participant(packing, initial_pressure=lambda x: x[:, 0]).save_state()
    with pytest.raises(ValueError, match=r"state item 'initial_pressure' is 'callable'.*pass the "
                                         r"same callable"):
        steady.load_state(state)


def test_quasi_static_needs_an_imposed_pressure(packing):
    flow = participant(packing, mode="quasi_static")
    with pytest.raises(ValueError, match="no pressure imposed anywhere"):
        flow.step(1e-3)


SOURCES = [
    (lambda n: np.zeros(n + 1), ValueError, r"source must have shape \(\d+,\), got \(\d+,\)"),
    (lambda n: np.full(n, np.inf), ValueError, r"source must .*inf"),
    (lambda n: np.full(n, "1"), TypeError, r"source must .*'1'"),
]


@pytest.mark.parametrize("make, error, match", SOURCES, ids=["shape", "inf", "str"])
def test_steady_solve_refuses_a_bad_source(net, make, error, match):
    solver = StokesSolver(net)
    solver.set_face_pressure("x_lo", 1.0)
    with pytest.raises(error, match=match):
        solver.solve(source=make(net.n_pores))


POINTS = [
    ((0.0, 0.0, 5e-3), ValueError,
     r"point \(0\.0, 0\.0, 0\.005\) m lies outside the flow box lo=\(0\.0, 0\.0, 0\.0\), "
     r"hi=\(0\.004, 0\.004, 0\.004\)"),
    ((-1e-3, 2e-3, 2e-3), ValueError, r"point \(-0\.001, 0\.002, 0\.002\) m lies outside"),
    ((1e-3, 2e-3), ValueError, r"point must have 3 coordinates, got shape \(2,\)"),
    ((np.nan, 1e-3, 1e-3), ValueError, r"point must .*nan"),
    (("a", "b", "c"), TypeError, r"point must .*'a'"),
]


@pytest.mark.parametrize("point, error, match", POINTS, ids=["above", "below", "2d", "nan", "str"])
def test_point_probes_name_the_bad_point(net, point, error, match):
    with pytest.raises(error, match=match):
        pore_at(net, point)
    with pytest.raises(error, match=match):
        pressure_at(net, np.zeros(net.n_pores), point)


SLABS = [
    (("w", 0.0, 1e-3), ValueError, r"axis must be 'x', 'y', 'z' or an integer 0, 1, 2, got 'w'"),
    ((3, 0.0, 1e-3), ValueError, r"axis must be .*got 3"),
    (("z", 2e-3, 1e-3), ValueError, r"slab needs lo < hi, got lo=0\.002, hi=0\.001"),
    (("z", 1e-3, 1e-3), ValueError, r"slab needs lo < hi, got lo=0\.001, hi=0\.001"),
    (("z", 1.0, 2.0), ValueError, r"no pore barycentre in the slab 1\.0 <= 'z' < 2\.0 m"),
    (("z", np.nan, 1e-3), ValueError, r"slab lo must .*nan"),
]


@pytest.mark.parametrize("args, error, match", SLABS,
                         ids=["axis-name", "axis-int", "reversed", "empty-width", "empty", "nan"])
def test_slab_probes_name_the_bad_slab(net, args, error, match):
    with pytest.raises(error, match=match):
        slice_mean_pressure(net, np.zeros(net.n_pores), *args)


PLANES = [
    (("q", 1e-3), {}, ValueError, r"axis must be 'x', 'y', 'z' or an integer 0, 1, 2, got 'q'"),
    (("y", 5e-3), {}, ValueError, r"point \(0\.0, 0\.005, 0\.0\) m lies outside the flow box"),
    (("y", "0.001"), {}, TypeError, r"plane position must .*'0\.001'"),
    (("y", 1e-3), dict(n_points=1), ValueError, r"n_points must be an int >= 2, got 1"),
    (("y", 1e-3), dict(n_points=3.0), ValueError, r"n_points must be an int >= 2, got 3\.0"),
]


@pytest.mark.parametrize("args, kwargs, error, match", PLANES,
                         ids=["axis", "outside", "str", "one-point", "float-points"])
def test_plane_probe_names_the_bad_plane(net, args, kwargs, error, match):
    with pytest.raises(error, match=match):
        plane_mean_pressure(net, np.zeros(net.n_pores), *args, **kwargs)


def test_probes_need_a_pressure_of_the_network(net, packing):
    with pytest.raises(ValueError, match=r"no pore pressure yet \(None\)"):
        slice_mean_pressure(net, None, "z", 0.0, 1e-3)
    with pytest.raises(ValueError,
                       match=rf"pressure must have shape \({net.n_pores},\), got \(3,\)"):
        pressure_at(net, np.zeros(3), (1e-3, 1e-3, 1e-3))
    with pytest.raises(RuntimeError, match=r"flow: no pore network yet, call step\(\) first"):
        participant(packing).slice_mean_pressure("z", 0.0, 1e-3)
    with pytest.raises(ValueError, match=r"box needs lo <= hi on every axis"):
        pores_in_box(net, (2e-3, 0, 0), (1e-3, 1, 1))
    with pytest.raises(ValueError, match=r"lo and hi must be 3 numbers each"):
        pores_in_box(net, (0, 0), None)
    with pytest.raises(ValueError, match=r"axis must be"):
        slab_pores(net, "xy", 0.0, 1.0)


REGIONS = [
    (lambda n: np.zeros(n), TypeError, r"initial_saturated must be a bool mask of the \d+ pores, "
                                       r"got dtype float64"),
    (lambda n: np.zeros(n + 2, dtype=bool), ValueError,
     r"initial_saturated must have shape \(\d+,\), got \(\d+,\)"),
    (lambda n: (lambda b: b[:, 0]), TypeError,
     r"initial_saturated\(barycentres\) must be a bool mask .*got dtype float64"),
    (lambda n: (lambda b: (b[:, 0] > 0)[:3]), ValueError,
     r"initial_saturated\(barycentres\) must have shape \(\d+,\), got \(3,\)"),
]


@pytest.mark.parametrize("make, error, match", REGIONS, ids=["float", "shape", "callable-float",
                                                             "callable-shape"])
def test_injection_refuses_a_bad_initial_region(net, make, error, match):
    with pytest.raises(error, match=match):
        Injection(net, "x_lo", 1e3, initial_saturated=make(net.n_pores))

