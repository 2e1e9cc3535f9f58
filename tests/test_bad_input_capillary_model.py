"""Bad input to the capillary bridge models (dem_core.capillary): clear errors naming the value."""
import math

import pytest

from dem_core.capillary import (MODELS, bridge_model, check_contact_angle, check_surface_tension,
                                rupture_distance_lian)

pytestmark = pytest.mark.bad_input


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("theta, match", [
    (-0.1, r"contact_angle must lie in \[0, pi/2\).*-0\.1"),
    (0.5 * math.pi, r"contact_angle must lie in \[0, pi/2\).*1\.5707"),
    (2.0, r"contact_angle must lie in \[0, pi/2\).*2\.0 rad.*114\.6 deg"),
    (math.nan, r"contact_angle must be finite.*nan"),
])
def test_contact_angle_outside_wetting_range(name, theta, match):
    with pytest.raises(ValueError, match=match):
        bridge_model(name, contact_angle=theta, mode="volume")


@pytest.mark.parametrize("theta", ["0.3", None, 1j])
def test_contact_angle_not_a_number(theta):
    with pytest.raises(TypeError, match=r"contact_angle must be a real number"):
        check_contact_angle(theta)


@pytest.mark.parametrize("name", ["hertz", "Willett", "", "laplace-young"])
def test_unknown_model_lists_valid_ones(name):
    with pytest.raises(ValueError, match=rf"name must be one of 'laplace_young', 'willett', "
                                         rf"'rabinovich', got '{name}'"):
        bridge_model(name)


@pytest.mark.parametrize("mode", ["pressure", "Volume", "", None])
def test_unknown_mode_lists_valid_ones(mode):
    with pytest.raises(ValueError, match=rf"mode must be one of 'suction', 'volume', got {mode!r}"):
        bridge_model("willett", mode=mode)


@pytest.mark.parametrize("name, options, match", [
    ("willett", {"cache": False}, r"the 'willett' model takes no options, got 'cache'"),
    ("laplace_young", {"grid": 3}, r"unknown option 'grid' of the 'laplace_young' model; valid: 'cache'"),
])
def test_unknown_option(name, options, match):
    with pytest.raises(ValueError, match=match):
        bridge_model(name, **options)


@pytest.mark.parametrize("name", ["willett", "rabinovich", "laplace_young"])
@pytest.mark.parametrize("mode, x, match", [
    ("volume", 0.0, r"volume V/R1\^3.*got 0\.0: a liquid volume that cannot form a pendular bridge"),
    ("volume", -1e-3, r"volume V/R1\^3.*got -0\.001: a liquid volume that cannot form"),
    ("volume", 0.5, r"volume V/R1\^3.*got 0\.5: a liquid volume that cannot form"),
    ("suction", 0.0, r"suction Pc R1/gamma.*got 0\.0: a liquid suction that cannot form"),
    ("suction", 1e7, r"suction Pc R1/gamma.*got 10000000\.0: a liquid suction that cannot form"),
])
def test_x_outside_model_range(name, mode, x, match):
    model = bridge_model(name, contact_angle=0.0, mode=mode)
    with pytest.raises(ValueError, match=match):
        model.force(0.0, [x], 1.0)


@pytest.mark.parametrize("ratio", [-0.1, 1.5, math.nan])
def test_ratio_outside_unit_interval(ratio):
    model = bridge_model("willett", mode="volume")
    with pytest.raises(ValueError, match=rf"ratio \(R1/R2.*must lie in \[0, 1\], got {ratio}"):
        model.force(0.0, 1e-3, ratio)


def test_nan_separation():
    with pytest.raises(ValueError, match=r"s must not be nan, got nan"):
        bridge_model("willett", mode="volume").force([0.0, math.nan], 1e-3)


@pytest.mark.parametrize("volume, exc, match", [
    (0.0, ValueError, r"volume_star must be finite and > 0, got 0\.0"),
    (-1.0, ValueError, r"volume_star must be finite and > 0, got -1\.0"),
    ("1e-3", TypeError, r"volume_star must be a real number"),
])
def test_lian_volume_that_cannot_form_a_bridge(volume, exc, match):
    with pytest.raises(exc, match=match):
        rupture_distance_lian(volume, 0.0)


def test_lian_contact_angle():
    with pytest.raises(ValueError, match=r"contact_angle must lie in \[0, pi/2\).*1\.6"):
        rupture_distance_lian(1e-3, 1.6)


@pytest.mark.parametrize("gamma, match", [
    (-0.072, r"surface_tension must be finite and > 0 N/m, got -0\.072"),
    (0.0, r"surface_tension must be finite and > 0 N/m, got 0\.0"),
    (math.inf, r"surface_tension must be finite and > 0 N/m, got inf"),
])
def test_negative_surface_tension(gamma, match):
    with pytest.raises(ValueError, match=match):
        check_surface_tension(gamma)


def test_cache_option_not_a_bool():
    with pytest.raises(TypeError, match=r"cache must be True or False, got 'yes'"):
        bridge_model("laplace_young", mode="volume", cache="yes")

