"""Bad input to the coupling presets, the packages' route lists, the progress switch and
the component probes: a clear error naming the parameter and the value."""
import pytest

from coupling import progress
from coupling.openfoam.routes import routes_with_dem as openfoam_routes
from dem_core import Scene
from flow.routes import box_corners, routes_with_dem as flow_routes
from multigrain import presets
from multigrain.components import optional_components

pytestmark = pytest.mark.bad_input


class NoExchange:
    name = "dem"


@pytest.mark.parametrize("call, error, match", [
    (lambda: presets.dem_flow(3), TypeError, r"dem must be a participant name \(str\) or a participant .* got 3"),
    (lambda: presets.dem_flow("dem", None), TypeError, r"flow must be a participant name .* got None"),
    (lambda: presets.dem_heat(NoExchange()), TypeError, r"dem must be a participant name .* got <.*NoExchange"),
    (lambda: presets.dem_flow_heat(thermal=["thermal"]), TypeError, r"thermal must be .* got \['thermal'\]"),
    (lambda: presets.dem_openfoam(openfoam=1.5), TypeError, r"openfoam must be .* got 1\.5"),
    (lambda: presets.dem_flow(""), TypeError, r"dem must be a non-empty str .* got ''"),
    (lambda: presets.dem_heat("dem", ""), TypeError, r"thermal must be a non-empty str .* got ''"),
    (lambda: presets.dem_openfoam("", "openfoam"), TypeError, r"dem must be a non-empty str .* got ''"),
])
def test_bad_participants(call, error, match):
    with pytest.raises(error, match=match):
        call()


@pytest.mark.parametrize("name, value", [("velocity", "yes"), ("radius", 1), ("fluid_force", None)])
def test_bad_flow_flags(name, value):
    with pytest.raises(TypeError, match=rf"{name} must be True or False, got {value!r}"):
        flow_routes(**{name: value})


@pytest.mark.parametrize("walls, error, match", [
    ([0, 1, 2, 3, 4], ValueError, r"walls must be six distinct wall ids >= 0 .* got \[0, 1, 2, 3, 4\]"),
    ([0, 1, 2, 3, 4, 4], ValueError, r"walls must be six distinct wall ids .* got \[0, 1, 2, 3, 4, 4\]"),
    ([-1, 1, 2, 3, 4, 5], ValueError, r"walls must be six distinct wall ids >= 0 .* got \[-1, 1, 2, 3, 4, 5\]"),
    ([0, 1, 2, 3, 4, 5.0], TypeError, r"walls must be six integer wall ids .* got \[0, 1, 2, 3, 4, 5\.0\]"),
    ([True, 1, 2, 3, 4, 5], TypeError, r"walls must be six integer wall ids .* got \[True, 1, 2, 3, 4, 5\]"),
    ("x_lo", TypeError, r"walls must be the six wall ids of a box .* got 'x_lo'"),
    (6, TypeError, r"walls must be the six wall ids of a box .* got 6"),
])
def test_bad_walls(walls, error, match):
    with pytest.raises(error, match=match):
        presets.dem_flow(walls=walls)


def test_box_corners_of_too_few_walls():
    """The mapping names the shape it got when the DEM has fewer walls than the ids say."""
    import numpy as np

    with pytest.raises(ValueError, match=r"box_corners needs per-wall values of shape \(n_walls > 7, 3\), "
                                         r"got shape \(6, 3\)"):
        box_corners([0, 1, 2, 3, 4, 7])(np.zeros((6, 3)))


@pytest.mark.parametrize("force", ["drag", "external_force", 3, None])
def test_bad_openfoam_force_lists_the_valid_ones(force):
    with pytest.raises(ValueError, match=rf"force must be one of fluid_force, drag_force, "
                                         rf"pressure_gradient_force, got {force!r}"):
        openfoam_routes(force=force)


@pytest.mark.parametrize("name, value", [("contacts", "yes"), ("normal_force", 1)])
def test_bad_heat_flags(name, value):
    with pytest.raises(TypeError, match=rf"{name} must be True or False, got {value!r}"):
        presets.dem_heat(**{name: value})


@pytest.mark.parametrize("value", ["2", "maybe", "-1", "none"])
def test_bad_progress_switch_names_the_variable(monkeypatch, value):
    """An unknown MULTIGRAIN_PROGRESS stops the first loop with a bar, naming the value."""
    monkeypatch.setenv(progress.ENV, value)
    with pytest.raises(ValueError, match=rf"MULTIGRAIN_PROGRESS must be one of 0, 1, auto .* got {value!r}"):
        Scene().run(200, 1e-6)


@pytest.mark.parametrize("value", ["yes", 2, None, 1.0])
def test_bad_progress_argument(value):
    with pytest.raises(TypeError, match=rf"progress must be True or False, got {value!r}"):
        progress.bar(10, progress=value)


@pytest.mark.parametrize("value", [0, -1.0, "5", True, float("nan")])
def test_bad_render_timeout(value):
    with pytest.raises(ValueError, match=rf"render_timeout must be a number of seconds > 0, got {value!r}"):
        optional_components(render_timeout=value)


@pytest.mark.parametrize("value", ["yes", 1, None])
def test_bad_render_flag(value):
    with pytest.raises(TypeError, match=rf"render must be True or False, got {value!r}"):
        optional_components(render=value)
