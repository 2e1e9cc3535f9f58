"""Capillary bridge models (dem_core.capillary): closed forms, Laplace-Young tables.

References
----------
Willett et al. (2000) Langmuir 16, 9396; Rabinovich et al. (2005) Langmuir 21, 10992;
Lian et al. (1993) J. Colloid Interface Sci. 161, 138; Israelachvili (2011), Intermolecular
and Surface Forces, section 17.7 (touching limits 2 pi R gamma cos(theta) between equal
spheres, 4 pi R gamma cos(theta) between a sphere and a plane).
"""
import math

import numpy as np
import pytest

from dem_core.capillary import MODELS, bridge_lookup, bridge_model, rupture_distance_lian

CLOSED = ("willett", "rabinovich")


@pytest.mark.parametrize("name", CLOSED)
@pytest.mark.parametrize("theta_deg", [0.0, 30.0])
def test_closed_forms_touching_limits_israelachvili(name, theta_deg):
    """A vanishing bridge at contact pulls with 2 pi R gamma cos(theta) between equal spheres
    and 4 pi R gamma cos(theta) between a sphere and a plane (exact limits; V* = 1e-10 leaves
    the Rabinovich filling-angle term at 1e-3 relative)."""
    theta = math.radians(theta_deg)
    model = bridge_model(name, contact_angle=theta, mode="volume")
    f, _, s_c = model.force(0.0, 1e-10, [1.0, 0.0])
    np.testing.assert_allclose(f, [2 * math.pi * math.cos(theta), 4 * math.pi * math.cos(theta)],
                               rtol=2e-3)
    np.testing.assert_allclose(s_c, rupture_distance_lian(1e-10, theta))


def test_lookup_out_of_range_and_beyond_rupture():
    """x outside the range gives (0, 0, -1); a separation beyond rupture gives zero force."""
    model = bridge_model("willett", contact_angle=0.0, mode="volume")
    assert bridge_lookup(model.packed, 0.0, 1.0, 1.0) == (0.0, 0.0, -1.0)
    assert bridge_lookup(model.packed, 0.0, float("nan"), 1.0) == (0.0, 0.0, -1.0)
    f, y, s_c = bridge_lookup(model.packed, 1.0, 0.01, 1.0)
    assert (f, y) == (0.0, 0.0) and s_c == pytest.approx(0.01 ** (1 / 3))
