"""Capillary bridge models (dem_core.capillary) against YADE 2023.02a
(tests/data/yade/capillary_bridge: the ViscElCap contact law and YADE's Laplace-Young
example solver).

References: Willett et al. (2000) Langmuir 16, 9396; Rabinovich et al. (2005) Langmuir 21,
10992; Lian et al. (1993) J. Colloid Interface Sci. 161, 138; Duriez & Wan (2017) Acta
Geotech. 12 (YADE's solveLiqBridge.py).
"""
import math
import pathlib

import numpy as np
import pytest

from dem_core.capillary import bridge_model, rupture_distance_lian

DATA = pathlib.Path(__file__).parent / "data" / "yade" / "capillary_bridge"
#: YADE's name and ours of the closed forms that are the same formulas
SAME_FORMS = {"Willett_analytic": "willett", "Rabinovich": "rabinovich"}
#: ours and YADE's evaluate the same closed form in double precision; the CSV keeps
#: 12 significant digits, so 1e-9 is round-off with a wide margin
ROUND_OFF = 1e-9


def viscelcap():
    return np.genfromtxt(DATA / "viscelcap.csv", delimiter=",", names=True, dtype=None,
                         encoding="utf-8", skip_header=1)


def rows(d, model, theta_deg, geometry="sphere_sphere", ratio=None):
    sel = (d["model"] == model) & (d["theta_deg"] == theta_deg) & (d["geometry"] == geometry)
    if ratio is not None:
        sel &= d["ratio"] == ratio
    return d[sel & (d["exists"] == 1)]


@pytest.mark.parametrize("yade_name", sorted(SAME_FORMS))
@pytest.mark.parametrize("theta_deg", [0.0, 30.0])
@pytest.mark.parametrize("ratio", [1.0, 0.5, 1e-4])
def test_closed_forms_match_yade_viscelcap(yade_name, theta_deg, ratio):
    """Willett's eq. 12 and Rabinovich's eqs. 19-20 between two spheres: YADE applies both
    with the Derjaguin radius 2 R1 R2 / (R1 + R2), as ours, so the forces agree to round-off
    wherever both bridges exist (V* = 1e-3, 1e-2, 5e-2; 16 separations up to YADE's rupture)."""
    d = rows(viscelcap(), yade_name, theta_deg, ratio=ratio)
    model = bridge_model(SAME_FORMS[yade_name], contact_angle=math.radians(theta_deg), mode="volume")
    f, _, s_c = model.force(d["separation_star"], d["volume_star"], ratio)
    both = d["separation_star"] < s_c
    assert both.sum() >= 40                    # 45 YADE rows; ours break a little earlier
    np.testing.assert_allclose(f[both], d["force_star"][both], rtol=ROUND_OFF)


@pytest.mark.parametrize("theta_deg", [0.0, 30.0])
def test_rupture_distance_is_lian_plus_willett_second_term(theta_deg):
    """YADE breaks every ViscElCap bridge at Willett's eq. 15,
    s_c = (1 + θ/2)(V^(1/3) + 0.1 V^(2/3)/R_D), R_D = 2 R1 R2/(R1 + R2) (R1 for a wall);
    ours is Lian's (1 + θ/2) V^(1/3). Removing the second term from YADE's value gives ours
    to round-off; the term adds 0.1 (V/R_D³)^(1/3) relative (1-4 % here)."""
    d = viscelcap()
    theta = math.radians(theta_deg)
    sel = (d["model"] == "Willett_analytic") & (d["theta_deg"] == theta_deg)
    for v, rd, s_yade, geometry in {(float(a), float(b), float(c), str(g)) for a, b, c, g in zip(
            d["volume_star"][sel], d["R_yade_star"][sel], d["s_crit_star"][sel], d["geometry"][sel])}:
        second = (1.0 + 0.5 * theta) * 0.1 * (v / rd ** 3) ** (2.0 / 3.0) * rd
        assert s_yade - second == pytest.approx(rupture_distance_lian(v, theta), rel=ROUND_OFF), geometry
        assert 0.004 < second / (s_yade - second) < 0.04


@pytest.mark.parametrize("theta_deg", [0.0, 30.0])
@pytest.mark.parametrize("yade_name", sorted(SAME_FORMS))
def test_yade_sphere_wall_is_the_equal_sphere_force(yade_name, theta_deg):
    """Sphere–wall: YADE's ViscElCap takes R = R1 (the sphere radius), so its wall force is
    its equal-sphere force, bit for bit; ours takes the Derjaguin limit R_D = 2 R1 of a plane
    (touching force 4π R1 γ cos θ, Israelachvili 2011, 17.7), which YADE's sphere pair
    with R2 = 1e4 R1 reproduces to 1e-4 (the ratio; 2e-4 allowed). Willett's touching
    force on a plane is so twice YADE's wall force."""
    d = viscelcap()
    wall = rows(d, yade_name, theta_deg, "sphere_wall")
    equal = rows(d, yade_name, theta_deg, ratio=1.0)
    np.testing.assert_array_equal(wall["force_star"], equal["force_star"])
    near_plane = rows(d, yade_name, theta_deg, ratio=1e-4)
    model = bridge_model(SAME_FORMS[yade_name], contact_angle=math.radians(theta_deg), mode="volume")
    f, _, s_c = model.force(near_plane["separation_star"], near_plane["volume_star"], 0.0)
    both = near_plane["separation_star"] < s_c
    np.testing.assert_allclose(f[both], near_plane["force_star"][both], rtol=2e-4)
    if yade_name == "Willett_analytic":
        # touching: 2 pi R_D gamma cos(theta), so ours on a plane is twice YADE's wall
        # (YADE's smallest separation is 1e-6 of its rupture distance: 1e-6 relative)
        touch = wall["separation_star"] < 1e-5
        f0, _, _ = model.force(0.0, wall["volume_star"][touch], 0.0)
        np.testing.assert_allclose(f0 / wall["force_star"][touch], 2.0, rtol=1e-5)


# --- Laplace-Young: our tables against YADE's example solver (solveLaplace_uc.py) ---------

#: YADE's profile integration (Lian's finite differences, deltaZ = 2e-6 of R2, halved until
#: the neck is reached) is accurate to well below 1e-3 on these bridges; the issue asks for 1 %
LY_TOLERANCE = 0.01


def laplace_young_rows(theta_deg, r_ratio):
    """YADE's stable bridges of one (θ, R2/R1), each with `fold`: the largest separation of
    its suction (the constant-suction rupture, YADE's last stable bridge)."""
    d = np.genfromtxt(DATA / "laplace_young.csv", delimiter=",", names=True, skip_header=2)
    d = d[(d["theta_deg"] == theta_deg) & (d["rRatio"] == r_ratio)]
    fold = {u: s for u, s in zip(d["yade_uStar"][d["is_rupture"] == 1],
                                 d["s_star"][d["is_rupture"] == 1])}
    return d, np.array([fold[u] for u in d["yade_uStar"]])


def laplace_young(theta_deg, mode):
    return bridge_model("laplace_young", contact_angle=math.radians(theta_deg), mode=mode)


#: bridges closer than this fraction of their constant-suction rupture separation are left
#: out: at that fold dF/ds is infinite, so F there depends on where exactly each solver puts
#: the fold (YADE's to its filling-angle grid, 0.5 or 0.05 degree)
FOLD_MARGIN = 0.95


def compared(theta_deg, r_ratio, mode, volume_min=0.0):
    model = laplace_young(theta_deg, mode)
    d, fold = laplace_young_rows(theta_deg, r_ratio)
    x = d["dp_star"] if mode == "suction" else d["V_star"]
    lo, hi = model.x_range
    keep = (x >= lo) & (x <= hi) & (d["s_star"] < FOLD_MARGIN * fold) & (d["V_star"] >= volume_min)
    d, x = d[keep], x[keep]
    f, y, s_c = model.force(d["s_star"], x, 1.0 / r_ratio)
    both = d["s_star"] < s_c
    return d[both], f[both], y[both]


@pytest.mark.parametrize("theta_deg", [0.0, 30.0])
@pytest.mark.parametrize("r_ratio", [1.0, 2.0])
def test_laplace_young_suction_mode_matches_yade_solver(theta_deg, r_ratio):
    """At YADE's stable bridges (given suction Δp* and separation s*; Δp* = 1 ... 1000 R1/R2,
    V* from 3e-7 to 0.2), our tabulated Laplace–Young force F* and volume V* agree with
    YADE's solver within 1 % (0.8 % measured, at the smallest bridges), away from the
    constant-suction fold (FOLD_MARGIN)."""
    d, f, v = compared(theta_deg, r_ratio, "suction")
    assert len(d) >= 200
    np.testing.assert_allclose(f, d["F_star"], rtol=LY_TOLERANCE)
    np.testing.assert_allclose(v, d["V_star"], rtol=LY_TOLERANCE)


@pytest.mark.parametrize("theta_deg", [0.0, 30.0])
@pytest.mark.parametrize("r_ratio", [1.0, 2.0])
def test_laplace_young_volume_mode_matches_yade_solver(theta_deg, r_ratio):
    """The same bridges given by their volume V* and separation s*: our F* and Δp* within
    1 % of YADE's, away from the fold (0.7 % and 0.5 % measured)."""
    d, f, dp = compared(theta_deg, r_ratio, "volume")
    assert len(d) >= 200
    np.testing.assert_allclose(f, d["F_star"], rtol=LY_TOLERANCE)
    np.testing.assert_allclose(dp, d["dp_star"], rtol=LY_TOLERANCE)


@pytest.mark.parametrize("theta_deg", [0.0, 30.0])
@pytest.mark.parametrize("r_ratio", [1.0, 2.0])
def test_laplace_young_rupture_at_constant_suction_matches_yade(theta_deg, r_ratio):
    """Rupture separation at constant suction (the fold of the bridge family): ours against
    YADE's largest stable separation, within 1 %. YADE's value is the largest on its
    filling-angle grid, so at most the true fold: ours is not below it by more than 1e-3."""
    model = laplace_young(theta_deg, "suction")
    d, _ = laplace_young_rows(theta_deg, r_ratio)
    d = d[(d["is_rupture"] == 1) & (d["dp_star"] >= model.x_range[0]) & (d["dp_star"] <= model.x_range[1])]
    assert len(d) >= 8
    _, _, s_c = model.force(0.0, d["dp_star"], 1.0 / r_ratio)
    np.testing.assert_allclose(s_c, d["s_star"], rtol=0.01)
    assert np.all(s_c >= d["s_star"] * (1 - 1e-3))
