"""Coupling presets (:mod:`multigrain.presets`) and the route lists the packages own
(:mod:`flow.routes`, :mod:`thermal.routes`, :mod:`coupling.openfoam.routes`).

Each preset is checked twice: every route names a field its source offers for reading
and its target for writing (the participants' exchanges), and one coupled window of a
tiny scene runs through :class:`coupling.CouplingManager` with it. The DEM + OpenFOAM
window runs a real DPMFoam and is skipped where OpenFOAM is absent.
"""
import warnings

import numpy as np
import pytest

from coupling import CouplingManager
from coupling.openfoam import openfoam_available
from dem_core import Material, Scene
from flow import FlowParticipant
from flow.routes import box_corners
from multigrain import presets
from thermal import Fluid, ThermalParticipant

R = 1e-3
GRAIN = Material(young=5e6, poisson=0.25, density=2600.0, friction=0.3)


def _packing():
    """27 spheres on a jittered 3 x 3 x 3 lattice, slightly overlapping, in a box."""
    rng = np.random.default_rng(5)
    g = R + 1.96 * R * np.arange(3)
    c = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    c += rng.uniform(-0.03 * R, 0.03 * R, c.shape)
    return c, np.full(len(c), R), np.zeros(3), np.full(3, 5.92 * R)


def _dem():
    c, r, lo, hi = _packing()
    dem = Scene(gravity=(0, 0, 0), damping=0.7)
    dem.add_spheres(c, r, GRAIN)
    dem.add_box(lo, hi, GRAIN)
    dem.dt = 0.5 * dem.critical_dt()
    return dem, c, r, lo, hi


def _flow(c, r, lo, hi, **kw):
    flow = FlowParticipant(c, r, lo, hi, viscosity=1e-3, **kw)
    flow.set_face_pressure("x_lo", 1.0)
    flow.set_face_pressure("x_hi", 0.0)
    return flow


def _heat(c, r, lo, hi, **kw):
    return ThermalParticipant(c, r, lo, hi, density=2600.0, heat_capacity=800.0, conductivity=2.0,
                              temperature=300.0, contacts="exchange", **kw)


def _check_fields(routes, participants):
    """Every route reads a readable field of its source and writes a writable one of its target."""
    by_name = {p.name: p for p in participants}
    assert routes
    for route in routes:
        source, field, target, target_field = route[:4]
        assert field in by_name[source].exchange.fields, route
        assert "r" in by_name[source].exchange.fields[field].access, route
        assert target_field in by_name[target].exchange.fields, route
        assert "w" in by_name[target].exchange.fields[target_field].access, route


def _one_window(participants, routes, window):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # porosity warning of a 27-sphere packing
        m = CouplingManager(participants, routes, window=window, scheme="serial")
        m.run(n_windows=1, progress=False)
    return m


def test_dem_flow_routes_exist_and_run_a_window():
    """DEM + steady flow: positions, velocities, radii to the flow, fluid forces back; after one
    window the DEM's external force is the flow's fluid force (the route adds it)."""
    dem, c, r, lo, hi = _dem()
    flow = _flow(c, r, lo, hi)
    routes = presets.dem_flow(dem, flow)
    _check_fields(routes, [dem, flow])
    _one_window([flow, dem], routes, 2 * dem.dt)          # the flow first: its force reaches the DEM
    force = flow.exchange.read("fluid_force")
    assert np.abs(force).max() > 0.0
    np.testing.assert_array_equal(dem.exchange.read("external_force"), force)


def test_dem_flow_box_follows_the_walls():
    """With ``walls``, the flow box corners are the wall planes of the DEM box: lo from the
    x_lo, y_lo, z_lo walls, hi from the others (exact copies)."""
    dem, c, r, lo, hi = _dem()
    dem.walls.point[5, 2] += 0.05 * R                    # the lid moved up
    flow = _flow(c, r, lo, hi, displacement_tolerance=float("inf"))
    routes = presets.dem_flow(dem, flow, radius=False, walls=dem.boxes[0])
    _check_fields(routes, [dem, flow])
    _one_window([dem, flow], routes, 2 * dem.dt)
    expected = np.array([lo, hi])
    expected[1, 2] = dem.walls.point[5, 2]
    np.testing.assert_array_equal(flow.exchange.read("box_corner"), expected)


def test_box_corners_maps_any_wall_order():
    """The mapping reads each corner component from the wall of that face, by wall id."""
    points = np.arange(8 * 3, dtype=float).reshape(8, 3)
    ids = [7, 1, 6, 2, 5, 3]                              # x_lo, x_hi, y_lo, y_hi, z_lo, z_hi
    np.testing.assert_array_equal(box_corners(ids)(points),
                                  [[points[7, 0], points[6, 1], points[5, 2]],
                                   [points[1, 0], points[2, 1], points[3, 2]]])


def test_dem_heat_routes_exist_and_run_a_window():
    """DEM + heat: positions and contacts to the thermal participant, radii and temperatures
    back; after one window the DEM holds the thermal temperatures."""
    dem, c, r, lo, hi = _dem()
    heat = _heat(c, r, lo, hi)
    routes = presets.dem_heat(dem, heat, normal_force=True)
    _check_fields(routes, [dem, heat])
    assert ("dem", "contact_normal_force", "thermal", "contact_normal_force") in routes
    _one_window([dem, heat], routes, min(heat.max_dt(), 2 * dem.dt))
    np.testing.assert_array_equal(dem.exchange.read("temperature"), heat.exchange.read("temperature"))


def test_dem_flow_heat_routes_exist_and_run_a_window():
    """DEM + flow + heat in the order DEM, flow, thermal: the network built in the first window
    reaches the thermal participant in that window."""
    dem, c, r, lo, hi = _dem()
    flow = _flow(c, r, lo, hi)
    heat = _heat(c, r, lo, hi, fluid=Fluid())
    routes = presets.dem_flow_heat(dem, flow, heat, velocity=False)
    _check_fields(routes, [dem, flow, heat])
    _one_window([dem, flow, heat], routes, min(heat.max_dt(), 2 * dem.dt))
    assert heat.network_version == flow.network_version == 1


def test_presets_are_the_routes_the_examples_wrote():
    """The presets give the lists the examples used to write by hand, in the same order."""
    assert presets.dem_openfoam() == [
        ("dem", "position", "openfoam", "position"), ("dem", "velocity", "openfoam", "velocity"),
        ("dem", "radius", "openfoam", "radius"), ("openfoam", "fluid_force", "dem", "external_force")]
    assert presets.dem_flow(velocity=False) == [
        ("dem", "position", "flow", "position"), ("dem", "radius", "flow", "radius"),
        ("flow", "fluid_force", "dem", "external_force")]
    oedometer = presets.dem_flow(radius=False, walls=range(6))
    assert [route[:4] for route in oedometer] == [
        ("dem", "position", "flow", "position"), ("dem", "velocity", "flow", "velocity"),
        ("dem", "wall_position", "flow", "box_corner"), ("dem", "wall_velocity", "flow", "box_velocity"),
        ("flow", "fluid_force", "dem", "external_force")]
    from thermal import routes_with_dem, routes_with_flow
    assert presets.dem_flow_heat("a", "b", "c", velocity=False) == (
        presets.dem_flow("a", "b", velocity=False) + routes_with_flow("b", "c") + routes_with_dem("a", "c"))
    assert presets.dem_heat(temperature=False) == routes_with_dem(temperature=False)


def test_dem_openfoam_fields_match_the_participant():
    """The preset's OpenFOAM fields are the participant's inputs and forces (its own lists)."""
    from coupling.openfoam import participant, routes
    assert routes.INPUT_FIELDS == participant._INPUT_FIELDS
    for force in routes.FORCES:
        fields = {route[1] for route in presets.dem_openfoam(force=force) if route[0] == "openfoam"}
        assert fields == {force}


@pytest.mark.skipif(not openfoam_available(), reason="OpenFOAM (DPMFoam + WM_PROJECT_DIR) is not installed")
def test_dem_openfoam_routes_exist_and_run_a_window(tmp_path):
    """DEM + OpenFOAM: one DPMFoam window of one sphere in a 3 x 3 x 5 mesh; the sphere
    settling in water gets an upward fluid force."""
    from coupling.openfoam import OpenFOAMParticipant

    h = 0.02
    of = OpenFOAMParticipant(tmp_path / "case", 1, box=((0, 0, 0), (3 * h, 3 * h, 5 * h)), cells=(3, 3, 5),
                             density=1000.0, viscosity=1e-3, phase="water", cfd_dt=2e-3)
    dem = Scene(gravity=(0.0, 0.0, -9.81))
    dem.add_spheres([[1.5 * h, 1.5 * h, 4.5 * h]], 0.25e-3, Material(1e3, 0.3, 2500.0, 0.3))
    routes = presets.dem_openfoam(dem, of)
    _check_fields(routes, [dem, of])
    CouplingManager([of, dem], routes, window=4e-3).run(n_windows=1, progress=False)
    assert dem.exchange.read("external_force")[0, 2] > 0.0
