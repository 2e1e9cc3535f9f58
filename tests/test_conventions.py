"""Conventions a user can rely on: one spelling of axes and box faces, one stress sign.

Reference: :mod:`coupling.box` and the "Conventions" section of the README.
Every public call that takes an axis accepts ``"x"``, ``"y"``, ``"z"`` and the
integers 0, 1, 2 (Python or NumPy) with the same result; every call that
takes a box face accepts ``"x_lo"`` ... ``"z_hi"`` and 0..5 likewise; anything
else raises ``ValueError`` (a wrong name or index) or ``TypeError`` (a float,
a bool, None) whose message names the parameter, lists the valid values and
shows the value given. The results compared here are exact (same boundary
condition, same wall, same servo set-up), so equality is tested to the bit.
The stress sign is checked on a compressed box: walls report positive
pressures, the Love–Weber stress tensor and the triaxial cell negative
normal stresses.
"""
import re

import numpy as np
import pytest

from coupling.box import AXES, FACE_NORMALS, FACES, FaceList, axis_index, face_index
from dem_core import Material, Scene
from dem_core.packing import regular_lattice
from dem_core.preparation import box_walls, isotropic_compression, wall_pressures
from dem_core.triaxial import TriaxialCell, triaxial_test
from flow import FlowParticipant, Injection, PoreNetwork, StokesSolver, TransientSolver, permeability
from thermal import ThermalParticipant

A = 1e-3                                    # lattice spacing = sphere diameter [m]
LO, HI = np.zeros(3), np.full(3, 4e-3)      # box of 4 x 4 x 4 spheres [m]

AXIS_SPELLINGS = [(name, a) for a, name in enumerate(AXES)] + \
                 [(np.int64(a), a) for a in range(3)] + [(np.uint8(2), 2), (np.str_("y"), 1)]
FACE_SPELLINGS = [(name, f) for f, name in enumerate(FACES)] + \
                 [(np.int32(f), f) for f in range(6)] + [(np.str_("z_hi"), 5)]
BAD_AXES = [("w", ValueError), ("X", ValueError), ("x_lo", ValueError), (3, ValueError),
            (-1, ValueError), (np.int64(7), ValueError), (1.0, TypeError), (True, TypeError),
            (None, TypeError), ([0], TypeError)]
BAD_FACES = [("top", ValueError), ("X_LO", ValueError), ("x", ValueError), (6, ValueError),
             (-1, ValueError), (2.0, TypeError), (False, TypeError), (None, TypeError)]


def axis_message(name, bad):
    return rf"{name} must be 'x', 'y', 'z' or an integer 0, 1, 2, got {re.escape(repr(bad))}"


def face_message(name, bad):
    return (rf"{name} must be one of \('x_lo', 'x_hi', 'y_lo', 'y_hi', 'z_lo', 'z_hi'\) or an "
            rf"integer 0\.\.5, got {re.escape(repr(bad))}")


def _ids(cases):
    return [f"{type(v).__name__}-{v!r}" for v, _ in cases]


# ------------------------------------------------------------------ coupling.box itself
@pytest.mark.parametrize("spelling, index", AXIS_SPELLINGS, ids=_ids(AXIS_SPELLINGS))
def test_axis_index_reads_every_spelling(spelling, index):
    assert axis_index(spelling) == index and type(axis_index(spelling)) is int


@pytest.mark.parametrize("bad, error", BAD_AXES, ids=_ids(BAD_AXES))
def test_axis_index_refuses_naming_the_value(bad, error):
    with pytest.raises(error, match=axis_message("axis", bad)):
        axis_index(bad)
    with pytest.raises(error, match=axis_message("loading_axis", bad)):
        axis_index(bad, "loading_axis")


@pytest.mark.parametrize("spelling, index", FACE_SPELLINGS, ids=_ids(FACE_SPELLINGS))
def test_face_index_reads_every_spelling(spelling, index):
    assert face_index(spelling) == index and type(face_index(spelling)) is int


@pytest.mark.parametrize("bad, error", BAD_FACES, ids=_ids(BAD_FACES))
def test_face_index_refuses_naming_the_value(bad, error):
    with pytest.raises(error, match=face_message("face", bad)):
        face_index(bad)


def test_face_order_and_normals():
    """Face 2a is the low end of axis a, 2a+1 its high end; normals point outwards."""
    for f, name in enumerate(FACES):
        a = f // 2
        assert name == f"{AXES[a]}_{'lo' if f % 2 == 0 else 'hi'}"
        expected = np.zeros(3)
        expected[a] = -1.0 if f % 2 == 0 else 1.0
        np.testing.assert_array_equal(FACE_NORMALS[f], expected)


def test_flow_and_thermal_share_the_face_names():
    import flow
    import flow.triangulation
    import thermal.boundary
    assert flow.FACES is FACES and flow.triangulation.FACE_NORMALS is FACE_NORMALS
    assert flow.triangulation.face_index is face_index and thermal.boundary.face_index is face_index


# ------------------------------------------------------------------ flow
@pytest.fixture(scope="module")
def packing():
    centers, radii = regular_lattice(LO, HI, A / 2)
    return centers + np.random.default_rng(2).uniform(-0.05 * A, 0.05 * A, centers.shape), radii


@pytest.fixture(scope="module")
def network(packing):
    return PoreNetwork.from_packing(*packing, LO, HI)


@pytest.fixture(scope="module")
def k_by_index(packing):
    return [permeability(*packing, LO, HI, axis=a, check=False) for a in range(3)]


@pytest.mark.parametrize("spelling, index", AXIS_SPELLINGS, ids=_ids(AXIS_SPELLINGS))
def test_permeability_axis_spellings_give_the_same_k(packing, k_by_index, spelling, index):
    assert permeability(*packing, LO, HI, axis=spelling, check=False) == k_by_index[index]


@pytest.mark.parametrize("bad, error", BAD_AXES, ids=_ids(BAD_AXES))
def test_permeability_refuses_a_bad_axis(packing, bad, error):
    with pytest.raises(error, match=axis_message("axis", bad)):
        permeability(*packing, LO, HI, axis=bad)


def _face_calls(network):
    """Every flow call taking a face, as ``name -> call(face)`` returning what it set."""
    tri = network.triangulation

    def setter(make, method, *args):
        def call(face):
            target = make()
            getattr(target, method)(face, *args)
            return list(target.face_pressure), list(target.face_flux)
        return call

    def participant():
        return FlowParticipant(tri.centers, tri.radii, LO, HI)

    def outlet(face):
        inlet = "x_hi" if isinstance(face, (str, int, np.integer)) and face in (0, "x_lo") else "x_lo"
        return Injection(network, inlet, 1.0, outlet_face=face).outlet.tolist()

    return {
        "StokesSolver.set_face_pressure": setter(lambda: StokesSolver(network), "set_face_pressure", 1.0),
        "StokesSolver.set_face_flux": setter(lambda: StokesSolver(network), "set_face_flux", 1e-9),
        "StokesSolver.set_no_flow": setter(lambda: StokesSolver(network), "set_no_flow"),
        "TransientSolver.set_face_pressure":
            setter(lambda: TransientSolver(network, 2.2e9), "set_face_pressure", 1.0),
        "FlowParticipant.set_face_pressure": setter(participant, "set_face_pressure", 1.0),
        "FlowParticipant.set_face_flux": setter(participant, "set_face_flux", 1e-9),
        "FlowParticipant.set_no_flow": setter(participant, "set_no_flow"),
        "Injection inlet_face": lambda f: Injection(network, f, 1.0).inlet.tolist(),
        "Injection outlet_face": outlet,
    }


FLOW_FACE_CALLS = ["StokesSolver.set_face_pressure", "StokesSolver.set_face_flux",
                   "StokesSolver.set_no_flow", "TransientSolver.set_face_pressure",
                   "FlowParticipant.set_face_pressure", "FlowParticipant.set_face_flux",
                   "FlowParticipant.set_no_flow", "Injection inlet_face", "Injection outlet_face"]


def test_flow_face_call_list_is_complete(network):
    assert sorted(_face_calls(network)) == sorted(FLOW_FACE_CALLS)


@pytest.mark.parametrize("call", FLOW_FACE_CALLS)
@pytest.mark.parametrize("spelling, index", [("z_hi", 5), (np.int64(5), 5), ("y_lo", 2),
                                             (np.int8(2), 2), (np.str_("x_hi"), 1)])
def test_flow_face_spellings_set_the_same_condition(network, call, spelling, index):
    fn = _face_calls(network)[call]
    assert fn(spelling) == fn(index) == fn(FACES[index])


@pytest.mark.parametrize("call", FLOW_FACE_CALLS)
@pytest.mark.parametrize("bad, error", BAD_FACES, ids=_ids(BAD_FACES))
def test_flow_face_calls_refuse_a_bad_face(network, call, bad, error):
    if call == "Injection outlet_face" and bad is None:
        pytest.skip("outlet_face=None is the documented default: no outlet")
    name = {"Injection inlet_face": "inlet_face", "Injection outlet_face": "outlet_face"}.get(call, "face")
    with pytest.raises(error, match="^" + face_message(name, bad)):
        _face_calls(network)[call](bad)


# ------------------------------------------------------------------ thermal
THERMAL_SETTERS = [("set_face_temperature", (310.0,), "face_temperature"),
                   ("set_face_flux", (5.0,), "face_flux"),
                   ("set_adiabatic", (), "face_flux"),
                   ("set_inlet_temperature", (290.0,), "inlet_temperature")]


def _thermal():
    x = np.array([[3e-3, 2e-3, 2e-3], [4.98e-3, 2e-3, 2e-3]])
    return ThermalParticipant(x, 1e-3, LO, np.array([8e-3, 4e-3, 4e-3]), density=2500.0,
                              heat_capacity=800.0, conductivity=1.0)


@pytest.mark.parametrize("setter, args, attribute", THERMAL_SETTERS, ids=[s[0] for s in THERMAL_SETTERS])
@pytest.mark.parametrize("spelling, index", FACE_SPELLINGS, ids=_ids(FACE_SPELLINGS))
def test_thermal_face_spellings_set_the_same_condition(setter, args, attribute, spelling, index):
    by_spelling, by_name = _thermal(), _thermal()
    getattr(by_spelling, setter)(spelling, *args)
    getattr(by_name, setter)(FACES[index], *args)
    assert getattr(by_spelling, attribute) == getattr(by_name, attribute)
    assert getattr(by_spelling, attribute) != getattr(_thermal(), attribute) or setter == "set_adiabatic"


@pytest.mark.parametrize("setter, args, attribute", THERMAL_SETTERS, ids=[s[0] for s in THERMAL_SETTERS])
@pytest.mark.parametrize("bad, error", BAD_FACES, ids=_ids(BAD_FACES))
def test_thermal_setters_refuse_a_bad_face(setter, args, attribute, bad, error):
    with pytest.raises(error, match=face_message("face", bad)):
        getattr(_thermal(), setter)(bad, *args)


# ------------------------------------------------------------------ DEM box walls and triaxial axes
WALL = Material(young=1e7, poisson=0.3, density=2600.0, friction=0.0, name="wall")
GRAIN = Material(young=1e7, poisson=0.3, density=2600.0, friction=0.3, name="grain")


def _boxed(n_boxes=1):
    s = Scene(gravity=(0, 0, 0))
    centers, radii = regular_lattice(LO, HI, A / 2)
    s.add_spheres(centers, radii * 0.9, GRAIN)
    boxes = [s.add_box(LO - 0.1 * A * k, HI + 0.1 * A * k, WALL) for k in range(n_boxes)]
    return s, boxes


@pytest.mark.parametrize("spelling, index", FACE_SPELLINGS, ids=_ids(FACE_SPELLINGS))
def test_box_walls_by_face_name_or_position(spelling, index):
    s, (walls,) = _boxed()
    assert isinstance(walls, FaceList) and walls == list(range(6))
    w = walls[spelling]
    assert w == walls[index] == box_walls(s)[spelling]
    # the wall of face f faces inwards: its normal is minus the outward face normal
    np.testing.assert_array_equal(s.walls.normal[w], -FACE_NORMALS[index])
    assert walls.by_face()[FACES[index]] == w


def test_second_box_walls_by_face_name():
    s, (_, second) = _boxed(2)
    assert second["x_lo"] == 6 and box_walls(s, 1)["z_hi"] == second[5] == 11
    lo, hi = s.box_bounds(1)
    assert s.walls.point[second["z_hi"], 2] == hi[2] and s.walls.point[second["x_lo"], 0] == lo[0]


BAD_FACE_NAMES = [("top", ValueError), ("X_LO", ValueError), ("x", ValueError), (np.str_("lo"), ValueError),
                  (True, TypeError), (np.False_, TypeError)]


@pytest.mark.parametrize("bad, error", BAD_FACE_NAMES, ids=_ids(BAD_FACE_NAMES))
def test_box_walls_refuse_a_bad_face_name(bad, error):
    _, (walls,) = _boxed()
    with pytest.raises(error, match=face_message("face", bad)):
        walls[bad]


@pytest.fixture(scope="module")
def compressed_box():
    """A 4 x 4 x 4 lattice squeezed to 1 kPa of wall pressure."""
    s = Scene(gravity=(0, 0, 0), damping=0.3)
    centers, radii = regular_lattice(LO, HI, A / 2)
    s.add_spheres(centers + np.random.default_rng(1).uniform(-1e-5, 1e-5, centers.shape), radii, GRAIN)
    s.add_box(LO - 0.02 * A, HI + 0.02 * A, WALL)
    summary = isotropic_compression(s, 1e3, max_steps=100_000, tolerance=0.05, unbalanced=0.05,
                                    progress=False)
    return s, summary


def test_pressures_are_compression_positive_stresses_tension_positive(compressed_box):
    """The same squeezed box: wall pressures > 0, every normal stress < 0; within the 5 %
    tolerance of the servo, pressure = -stress on each axis of the cell."""
    s, summary = compressed_box
    p = wall_pressures(s)
    assert summary["pressure"] == 1e3 and np.all(p > 0) and np.all(np.array(summary["wall_pressures"]) > 0)
    assert np.all(np.diag(s.stress()) < 0)
    cell = TriaxialCell(s)
    np.testing.assert_array_equal(cell.stress(), -p)
    np.testing.assert_allclose(-cell.stress(), 1e3, rtol=0.05)


@pytest.mark.parametrize("method, value", [("set_stress", -1e3), ("set_strain_rate", -0.5)])
@pytest.mark.parametrize("spelling, index", AXIS_SPELLINGS, ids=_ids(AXIS_SPELLINGS))
def test_triaxial_cell_axis_spellings_set_the_same_axis(compressed_box, method, value, spelling, index):
    s, _ = compressed_box
    cell = TriaxialCell(s)
    getattr(cell, method)(spelling, value)
    assert cell.value[index] == value
    assert cell.mode[index] == ("stress" if method == "set_stress" else "rate")


@pytest.mark.parametrize("method, value", [("set_stress", -1e3), ("set_strain_rate", -0.5)])
@pytest.mark.parametrize("bad, error", BAD_AXES, ids=_ids(BAD_AXES))
def test_triaxial_cell_refuses_a_bad_axis(compressed_box, method, value, bad, error):
    s, _ = compressed_box
    with pytest.raises(error, match=axis_message("axis", bad)):
        getattr(TriaxialCell(s), method)(bad, value)


class _Stop(Exception):
    pass


@pytest.mark.parametrize("spelling, index", AXIS_SPELLINGS, ids=_ids(AXIS_SPELLINGS))
def test_triaxial_test_axis_spellings_load_the_same_axis(compressed_box, monkeypatch, spelling, index):
    """The axis reaches the strain-rate servo as its index (the run is stopped there)."""
    import dem_core.triaxial as triaxial

    seen = {}

    def stop(self, axis, rate):
        seen["axis"] = axis
        raise _Stop

    monkeypatch.setattr(triaxial, "isotropic_compression", lambda *a, **k: {})
    monkeypatch.setattr(triaxial.TriaxialCell, "set_strain_rate", stop)
    s, _ = compressed_box
    with pytest.raises(_Stop):
        triaxial_test(s, 1e3, axis=spelling)
    assert seen["axis"] == index


@pytest.mark.parametrize("bad, error", BAD_AXES, ids=_ids(BAD_AXES))
def test_triaxial_test_refuses_a_bad_axis(compressed_box, bad, error):
    s, _ = compressed_box
    steps = s.step_count
    with pytest.raises(error, match=axis_message("axis", bad)):
        triaxial_test(s, 1e3, axis=bad)
    assert s.step_count == steps


# ------------------------------------------------------------------ OpenFOAM participant
@pytest.mark.parametrize("spelling, index", AXIS_SPELLINGS, ids=_ids(AXIS_SPELLINGS))
def test_openfoam_flow_axis_spellings(tmp_path, monkeypatch, spelling, index):
    """``flow_axis`` reaches the template case as its index (the case is not written)."""
    from coupling.openfoam import OpenFOAMParticipant

    seen = {}

    def stop(self, *args, **kwargs):
        seen["flow_axis"] = kwargs["flow_axis"]
        raise _Stop

    monkeypatch.setattr(OpenFOAMParticipant, "_build_template_case", stop)
    with pytest.raises(_Stop):
        OpenFOAMParticipant(tmp_path / "c", 1, box=((0, 0, 0), (0.01, 0.01, 0.02)), cells=(1, 1, 2),
                            density=1.2, viscosity=1.8e-5, flow_axis=spelling)
    assert seen["flow_axis"] == index and type(seen["flow_axis"]) is int


@pytest.mark.parametrize("bad, error", BAD_AXES, ids=_ids(BAD_AXES))
def test_openfoam_flow_axis_refused_naming_it(tmp_path, bad, error):
    from coupling.openfoam import OpenFOAMParticipant

    with pytest.raises(error, match=axis_message("flow_axis", bad)):
        OpenFOAMParticipant(tmp_path / "c", 1, box=((0, 0, 0), (0.01, 0.01, 0.02)), cells=(1, 1, 2),
                            density=1.2, viscosity=1.8e-5, flow_axis=bad)


# ------------------------------------------------------------------ command line
@pytest.mark.parametrize("bad", ["w", "X", "0"])
def test_cli_axis_is_a_name(tmp_path, capsys, bad):
    from multigrain.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(["permeability", str(tmp_path / "none.txt"), "--box", "0", "0", "0", "1", "1", "1",
              "--axis", bad])
    assert exit_info.value.code == 2
    assert re.search(rf"--axis: invalid choice: '{bad}'", capsys.readouterr().err)
