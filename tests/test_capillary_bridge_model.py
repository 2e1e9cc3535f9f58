"""Capillary bridge models (dem_core.capillary): our Laplace-Young tables, the closed forms.

The tables are checked against an independent Laplace-Young solution written here: the
meridian as a graph r(z) from the neck (r'' = (1 + r'^2)^(3/2) dp + (1 + r'^2)/r), both halves
integrated by scipy's DOP853 to the contact lines, the neck radius found by brentq; the
package integrates the meridian in arc length from the contact line on sphere 1 and
continues whole families of bridges.

References
----------
Lian, G., Thornton, C., Adams, M. J. (1993). J. Colloid Interface Sci. 161, 138-147.
Willett, C. D. et al. (2000). Langmuir 16, 9396-9405 (eq. 12 force, eq. 15 rupture).
Rabinovich, Y. I. et al. (2005). Langmuir 21, 10992-10997.
Israelachvili, J. N. (2011). Intermolecular and Surface Forces, 3rd ed., section 17.7:
touching limits 2 pi R gamma cos(theta) (equal spheres) and 4 pi R gamma cos(theta)
(sphere and plane) of a vanishing bridge.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from dem_core.capillary import bridge_lookup, bridge_model, rupture_distance_lian
from dem_core.capillary import tables
from dem_core.capillary import young_laplace as yl

CLOSED = ("willett", "rabinovich")


# --- the independent Laplace-Young solution ------------------------------------------------

def _half(r_n, dp, theta, kappa, forward):
    """r(z) from the neck (z = 0, r = r_n, r' = 0) to the contact line on sphere 2
    (forward; radius 1/kappa, a plane for kappa = 0) or on sphere 1 (radius 1):
    (z, r, integral of pi r^2 |dz|), or None."""
    sign = 1.0 if forward else -1.0

    def rhs(z, y):
        r, p, _ = y
        q = 1.0 + p * p
        return [p, q ** 1.5 * dp + q / r, sign * math.pi * r * r]

    def contact(z, y):
        r, p, _ = y
        if forward:      # slope angle = pi/2 - theta - beta2, sin(beta2) = kappa r
            return math.atan(p) + math.asin(min(kappa * r, 1.0)) + theta - 0.5 * math.pi
        return math.atan(p) - math.asin(min(r, 1.0)) - theta + 0.5 * math.pi
    contact.terminal = True
    sol = solve_ivp(rhs, (0.0, sign * 4.0), [r_n, 0.0, 0.0], events=contact, method="DOP853",
                    rtol=1e-10, atol=1e-13)
    if sol.status != 1:
        return None
    z, (r, _, v) = sol.t_events[0][0], sol.y_events[0][0]
    return z, r, v


def neck_bridge(r_n, dp, theta, kappa):
    """(s*, V*, F*) of the bridge of neck radius r_n at suction dp (gorge force
    2 pi r_n + pi r_n^2 dp), or None."""
    front = _half(r_n, dp, theta, kappa, True)
    back = _half(r_n, dp, theta, kappa, False)
    if front is None or back is None or back[1] >= 1.0:
        return None
    zf, rf, vf = front
    zb, rb, vb = back
    c1 = math.sqrt(1.0 - rb * rb)
    c2 = math.sqrt(1.0 - (kappa * rf) ** 2)
    h1, h2 = 1.0 - c1, kappa * rf * rf / (1.0 + c2)          # cap heights
    s = (zf - h2) - (zb + h1)
    caps = math.pi * h1 * h1 * (3.0 - h1) / 3.0 + math.pi * h2 * rf * rf / (1.0 + c2) \
        - math.pi * h2 ** 3 / 3.0
    return s, vf + vb - caps, 2.0 * math.pi * r_n + math.pi * r_n * r_n * dp


def stable_bridge(dp, s, theta, kappa):
    """(F*, V*) of the stable bridge at suction dp and separation s: the neck radius on the
    touching side of the largest separation (a scan brackets it, brentq refines it)."""
    necks = np.geomspace(1e-3, 0.9, 24)
    seps = np.array([np.nan if (b := neck_bridge(r, dp, theta, kappa)) is None else b[0]
                     for r in necks])
    i = int(np.nanargmax(seps))
    j = i
    while j + 1 < necks.size and seps[j + 1] > s:
        j += 1
    assert seps[i] > s and j + 1 < necks.size and np.isfinite(seps[j + 1])
    r = brentq(lambda q: neck_bridge(q, dp, theta, kappa)[0] - s, necks[j], necks[j + 1],
               xtol=1e-15, rtol=1e-13)
    _, volume, force = neck_bridge(r, dp, theta, kappa)
    return force, volume


# --- Laplace-Young tables ------------------------------------------------------------------

#: (kappa, dp*, s*/s_c): equal spheres, unequal, nearly a plane; small and large bridges
SUCTION_POINTS = [(1.0, 3.0, 0.0), (0.6, 13.0, 0.8), (0.3, 400.0, 0.3), (1.0, 40.0, 0.5)]


@pytest.mark.parametrize("kappa, dp, frac", SUCTION_POINTS[:3])
def test_laplace_young_suction_table_vs_independent_integration(kappa, dp, frac):
    """The tabulated force and volume at constant suction agree with the independent
    solution within 1 % (the issue's bound; measured below 0.1 % away from rupture)."""
    model = bridge_model("laplace_young", contact_angle=0.0, mode="suction")
    s = frac * float(model.force(0.0, dp, kappa)[2])
    f, v, _ = model.force(s, dp, kappa)
    f_ref, v_ref = stable_bridge(dp, s, 0.0, kappa)
    assert float(f) == pytest.approx(f_ref, rel=0.01)
    assert float(v) == pytest.approx(v_ref, rel=0.01)


@pytest.mark.parametrize("kappa, dp, frac", [(0.5, 20.0, 0.6)])
def test_laplace_young_volume_table_vs_independent_integration(kappa, dp, frac):
    """At constant volume: the independent bridge at (dp, s) has some V; the volume table at
    (V, s) gives its force and suction within 1 %."""
    model = bridge_model("laplace_young", contact_angle=0.0, mode="suction")
    s = frac * float(model.force(0.0, dp, kappa)[2])
    f_ref, v_ref = stable_bridge(dp, s, 0.0, kappa)
    f, dp_table, s_c = bridge_model("laplace_young", contact_angle=0.0, mode="volume").force(
        s, v_ref, kappa)
    assert s < float(s_c)
    assert float(f) == pytest.approx(f_ref, rel=0.01)
    assert float(dp_table) == pytest.approx(dp, rel=0.01)


@pytest.mark.slow
@pytest.mark.parametrize("theta_deg", [30.0, 60.0])
@pytest.mark.parametrize("kappa, dp, frac", SUCTION_POINTS + [(0.0, 10.0, 0.5)])
def test_laplace_young_tables_vs_independent_integration_wetting(theta_deg, kappa, dp, frac):
    """As above at contact angles 30 and 60 degrees (both modes), within 1 %."""
    theta = math.radians(theta_deg)
    suction = bridge_model("laplace_young", contact_angle=theta, mode="suction")
    s = frac * float(suction.force(0.0, dp, kappa)[2])
    f, v, _ = suction.force(s, dp, kappa)
    f_ref, v_ref = stable_bridge(dp, s, theta, kappa)
    assert float(f) == pytest.approx(f_ref, rel=0.01)
    assert float(v) == pytest.approx(v_ref, rel=0.01)
    f, dp_table, _ = bridge_model("laplace_young", contact_angle=theta, mode="volume").force(
        s, v_ref, kappa)
    assert float(f) == pytest.approx(f_ref, rel=0.01)
    assert float(dp_table) == pytest.approx(dp, rel=0.01)


@pytest.mark.slow
@pytest.mark.parametrize("kappa, dp, frac", [(1.0, 3.0, 0.5), (0.5, 50.0, 0.9), (1.0, 500.0, 0.0)])
def test_laplace_young_tables_vs_independent_integration_80_degrees(kappa, dp, frac):
    """Both tables at a contact angle of 80 degrees (thin bridges, negative suction at
    constant volume near rupture; measured within 0.3 %), within 1 %."""
    theta = math.radians(80.0)
    model = bridge_model("laplace_young", contact_angle=theta, mode="suction")
    s = frac * float(model.force(0.0, dp, kappa)[2])
    f, v, _ = model.force(s, dp, kappa)
    f_ref, v_ref = stable_bridge(dp, s, theta, kappa)
    assert float(f) == pytest.approx(f_ref, rel=0.01)
    assert float(v) == pytest.approx(v_ref, rel=0.01)
    f, dp_table, _ = bridge_model("laplace_young", contact_angle=theta, mode="volume").force(
        s, v_ref, kappa)
    assert float(f) == pytest.approx(f_ref, rel=0.01)
    assert float(dp_table) == pytest.approx(dp, rel=0.01)


@pytest.mark.parametrize("theta_deg", [0.0, 30.0, 60.0])
@pytest.mark.parametrize("kappa", [1.0, 0.0])
def test_laplace_young_touching_limit_israelachvili(theta_deg, kappa):
    """A vanishing bridge between touching bodies pulls with 2 pi R_D gamma cos(theta):
    2 pi R gamma cos(theta) between equal spheres, 4 pi R gamma cos(theta) on a plane. At
    V* = 1e-12 (filling angle 1e-3) the solver is within 0.1 % (Fisher's toroidal
    correction, about half the filling angle); the table's smallest volumes, extrapolated
    in V^(1/4) (the filling angle), within 1 %."""
    theta = math.radians(theta_deg)
    limit = 2.0 * math.pi * (2.0 / (1.0 + kappa)) * math.cos(theta)
    beta, dp = yl.volume_touching(1e-12, theta, kappa)
    code, s, volume, force = yl.bridge_profile(dp, beta, theta, kappa, 1.0)[:4]
    assert code == yl.OK and abs(s) < 1e-12 and volume == pytest.approx(1e-12, rel=1e-9)
    assert force == pytest.approx(limit, rel=1e-3)
    model = bridge_model("laplace_young", contact_angle=theta, mode="volume")
    v1, v2 = 1e-8, 1e-7
    f1, f2 = (float(model.force(0.0, v, kappa)[0]) for v in (v1, v2))
    q = (v2 / v1) ** 0.25
    assert (q * f1 - f2) / (q - 1.0) == pytest.approx(limit, rel=0.01)


def test_profile_force_is_a_first_integral():
    """The axial force 2 pi r cos(psi) + pi r^2 dp is the same at both contact lines (surface
    tension plus pressure on each wetted cap): its difference measures the integration error,
    to 1e-9 relative; a symmetric bridge wets both spheres alike."""
    for dp, beta, theta, kappa in [(10.0, 0.3, 0.5, 1.0), (1.0, 0.4, 0.2, 0.0),
                                   (3.0, 0.2, 1.0, 0.3), (0.5, 0.5, 0.3, 0.7)]:
        code, s, v, f, f_end, beta2, neck, length = yl.bridge_profile(dp, beta, theta, kappa, 4.0)
        assert code == yl.OK
        assert f_end == pytest.approx(f, rel=1e-9)
        if kappa == 1.0:
            assert beta2 == pytest.approx(beta, rel=1e-9)


@pytest.mark.parametrize("theta_deg", [0.0, 30.0])
def test_rupture_distance_vs_lian_and_willett(theta_deg):
    """Rupture separation of the constant-volume table between equal spheres: within 6 % of
    Lian's (1 + theta/2) V^(1/3) (itself a fit, said to hold within a few %; measured 0.4-5 %,
    largest at V* = 0.1), within 3 % of Willett's eq. 15 (1 + theta/2)(V^(1/3) + 0.1 V^(2/3))
    (a fit of the Laplace-Young rupture), and growing as V^(1/3) (log slope 0.32-0.35 over
    1e-8 <= V* <= 1e-3)."""
    theta = math.radians(theta_deg)
    model = bridge_model("laplace_young", contact_angle=theta, mode="volume")
    volumes = np.array([1e-8, 1e-6, 1e-4, 1e-3, 1e-2, 0.1])
    _, _, s_c = model.force(0.0, volumes, 1.0)
    lian = np.array([rupture_distance_lian(v, theta) for v in volumes])
    np.testing.assert_allclose(s_c, lian, rtol=0.06)
    willett = (1.0 + 0.5 * theta) * (volumes ** (1 / 3) + 0.1 * volumes ** (2 / 3))
    np.testing.assert_allclose(s_c, willett, rtol=0.03)
    slope = np.polyfit(np.log(volumes[:4]), np.log(s_c[:4]), 1)[0]
    assert 0.32 < slope < 0.35


def test_constant_suction_rupture_and_force_decrease():
    """At constant suction the force falls with the separation and the bridge drains
    (to under a third of its touching volume at rupture; it first gains a little, under
    0.5 %, as the gap opens) until the rupture, where the lookup gives 0; touching is s* = 0."""
    model = bridge_model("laplace_young", contact_angle=0.0, mode="suction")
    for kappa in (1.0, 0.5, 0.0):
        s_c = float(model.force(0.0, 20.0, kappa)[2])
        s = np.linspace(0.0, 0.999 * s_c, 50)
        f, v, _ = model.force(s, 20.0, kappa)
        assert np.all(np.diff(f) < 0.0)
        assert v.max() < 1.005 * v[0] and v[-1] < v[0] / 3.0
        assert model.force(-0.1, 20.0, kappa)[0] == model.force(0.0, 20.0, kappa)[0]
        assert bridge_lookup(model.packed, s_c * 1.001, 20.0, kappa)[:2] == (0.0, 0.0)


def test_lookup_matches_vectorised_force_and_range():
    """bridge_lookup (the kernel) and BridgeModel.force agree; x outside the table gives
    (0, 0, -1) in the kernel."""
    model = bridge_model("laplace_young", contact_angle=0.0, mode="volume")
    lo, hi = model.x_range
    assert (lo, hi) == tables.VOLUME_RANGE
    for s, v, k in [(0.0, 1e-3, 1.0), (0.02, 3e-4, 0.4), (0.1, 0.05, 0.0)]:
        assert bridge_lookup(model.packed, s, v, k) == tuple(float(a) for a in model.force(s, v, k))
    assert bridge_lookup(model.packed, 0.0, 0.5 * lo, 1.0) == (0.0, 0.0, -1.0)
    assert bridge_lookup(model.packed, 0.0, 2.0 * hi, 1.0) == (0.0, 0.0, -1.0)


def test_table_cache_written_once_and_reread(tmp_path, monkeypatch):
    """The table is written to the cache folder and read back; a damaged file is rebuilt."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(tables, "_MEMORY", {})
    theta = math.radians(20.0)
    packed = tables.packed_table(theta, "suction")
    path = tables.cache_path(theta, "suction")
    assert path.parent == tmp_path / "multigrain-capillary" and path.is_file()
    monkeypatch.setattr(tables, "_MEMORY", {})
    np.testing.assert_array_equal(tables.packed_table(theta, "suction"), packed)
    path.write_bytes(b"not a table")
    monkeypatch.setattr(tables, "_MEMORY", {})
    np.testing.assert_array_equal(tables.packed_table(theta, "suction"), packed)


# --- closed forms --------------------------------------------------------------------------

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


@pytest.mark.parametrize("name, theta_deg, tolerance", [
    ("willett", 0.0, 0.04), ("willett", 30.0, 0.04),
    ("rabinovich", 0.0, 0.04), ("rabinovich", 30.0, 0.07)])
def test_closed_forms_vs_laplace_young_table(name, theta_deg, tolerance):
    """Within their range (small bridges, theta < 50 degrees; separations up to
    S+ = (s/2) sqrt(R_D/V) = 0.5, where the force has fallen to about a third) the closed
    forms follow our Laplace-Young table for every ratio: measured Willett within 3 %,
    Rabinovich within 2.5 % at theta = 0 and 6 % at 30 degrees, where its filling-angle term
    2 pi R sin(alpha) sin(theta + alpha) overshoots (both err by a few % at contact from
    V* = 1e-5, neglecting the fall of the touching force with the filling angle)."""
    theta = math.radians(theta_deg)
    table = bridge_model("laplace_young", contact_angle=theta, mode="volume")
    closed = bridge_model(name, contact_angle=theta, mode="volume")
    for volume in (1e-7, 1e-6, 1e-5):
        for kappa in (1.0, 0.5, 0.0):
            s = 2.0 * np.array([0.0, 0.1, 0.25, 0.5]) * math.sqrt(volume * (1.0 + kappa) / 2.0)
            np.testing.assert_allclose(closed.force(s, volume, kappa)[0],
                                       table.force(s, volume, kappa)[0], rtol=tolerance)


@pytest.mark.parametrize("name", CLOSED)
def test_closed_forms_suction_mode_thin_gap_volume(name):
    """At constant suction a closed form holds the thin-gap volume
    V = (pi R_D / 2)(4 cos^2(theta)/dp^2 - s^2) and breaks where Lian's criterion meets it."""
    theta = math.radians(20.0)
    model = bridge_model(name, contact_angle=theta, mode="suction")
    for kappa in (1.0, 0.3, 0.0):
        rd = 2.0 / (1.0 + kappa)
        f, v, s_c = model.force([0.0, 0.01], 30.0, kappa)
        expected = 0.5 * math.pi * rd * (4.0 * math.cos(theta) ** 2 / 900.0 - np.array([0.0, 1e-4]))
        np.testing.assert_allclose(v, expected, rtol=1e-12)
        v_c = 0.5 * math.pi * rd * (4.0 * math.cos(theta) ** 2 / 900.0 - s_c[0] ** 2)
        assert s_c[0] == pytest.approx(rupture_distance_lian(v_c, theta), rel=1e-9)
        volume_model = bridge_model(name, contact_angle=theta, mode="volume")
        np.testing.assert_allclose(f, volume_model.force([0.0, 0.01], v, kappa)[0], rtol=1e-12)
