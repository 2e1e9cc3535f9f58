"""YADE parity of the heat network: ThermalEngine's contact conductances on YADE's own
conduction rod, its Ranz--Marshall particle--fluid exchange, and the thermal boundary
conditions and probes a ported YADE script needs.

References: the YADE 2023.02a numbers in ``tests/data/yade/conduction_rod/`` and
``tests/data/yade/particle_fluid_exchange/`` (their READMEs give the setups and the
commands); Carslaw & Jaeger (1959), Conduction of Heat in Solids, §3.3 (the Fourier
series of a rod whose ends are held at :math:`T_B` from a uniform :math:`T_0`); Ranz &
Marshall (1952) (:math:`\\mathrm{Nu} = 2 + 0.6\\,\\mathrm{Re}^{1/2}\\mathrm{Pr}^{1/3}`).
"""
import json
import math
import pathlib

import numpy as np
import pytest

from flow import PoreNetwork
from multigrain.validation.thermal_cases import yade_rod
from thermal import Fluid, ThermalParticipant, models
from thermal.conductance import (contact_conductance, ranz_marshall_nusselt, tavassoli_nusselt,
                                 wakao_kaguei_nusselt, yade_hertz_contact_radius)

DATA = pathlib.Path(__file__).parent / "data" / "yade"
ROD = json.loads((DATA / "conduction_rod" / "results.json").read_text())
SETUP = ROD["setup"]
T0, TB = SETUP["T_initial"], SETUP["T_boundary_xfaces"]
SPACING, N = SETUP["centre_spacing"], SETUP["N"]
LENGTH = (N - 1) * SPACING                       # between the centres of the end spheres
RADIUS = SETUP["radius"]
CAPACITY = SETUP["rho"] * SETUP["cp"] * 4 / 3 * math.pi * RADIUS ** 3
#: the times of YADE's default snapshots [s]
TIMES = sorted(float(t) for t in ROD["models"]["default"]["snapshots"])


def rod(**kw):
    """YADE's rod: 166 spheres in the 1 x 0.008 x 0.008 m box, at 400 K, the end spheres
    held at 300 K (YADE holds them: its x faces touch no sphere, the ends are 2 mm away);
    :func:`multigrain.validation.thermal_cases.yade_rod`."""
    return yade_rod(**kw)[0]


def fourier(t, diffusivity, terms=400):
    """Rod of length L, ends held at T_B, uniform T_0 at t = 0, at the sphere centres."""
    x = np.arange(N) * SPACING
    n = np.arange(1, 2 * terms, 2)[:, None]
    series = (4 / (n * math.pi) * np.sin(n * math.pi * x / LENGTH)
              * np.exp(-diffusivity * (n * math.pi / LENGTH) ** 2 * t)).sum(axis=0)
    return TB + (T0 - TB) * series


def test_nearest_layer_holds_the_end_spheres_of_the_rod():
    """The x faces touch no sphere; ``nearest=True`` holds the first and last sphere
    only, as YADE does (its ``fixed_spheres``)."""
    th = rod()
    th.step(1.0)
    held = np.flatnonzero(th._op["fixed"][:N])
    assert held.tolist() == ROD["models"]["default"]["fixed_spheres"] == [0, N - 1]
    assert np.all(th.temperature[held] == TB)


@pytest.mark.parametrize("model, radius, yade", [
    ("sphere_prism", "intersection", "default"),
    ("contact_prism", "intersection", "kern"),
])
def test_contact_conductance_is_yades(model, radius, yade):
    """Per-contact conductance of the rod (the public ``contact_conductances``) against
    the one inferred from YADE's first step. ``sphere_prism`` is YADE's
    :math:`2(k_1+k_2) r_1 r_2/(r_1+r_2-\\delta)`, ``contact_prism`` with the intersection
    radius YADE's Kern variant :math:`2(k_1+k_2) a^2/(r_1+r_2-\\delta)`. Tolerance 1e-7
    relative: YADE's value is inferred from a step change of 1.9e-5 K (Kern) of a 400 K
    temperature stored to 5.7e-14 K (3e-9 relative), and both codes compute the overlap
    :math:`10^{-8}` m from 6 mm centre distances (1e-8 relative in :math:`a^2`)."""
    th = rod(contact_model=model, contact_radius=radius)
    pairs, g = th.contact_conductances()
    assert sorted(pairs.tolist()) == [[i, i + 1] for i in range(N - 1)]
    ref = ROD["models"][yade]["conductance_per_contact_W_per_K_inferred_from_step1"]
    np.testing.assert_allclose(g, ref, rtol=1e-7)


def test_yade_hertz_variant_is_reproduced_from_its_contact_radius():
    """YADE's ``useHertzMethod``: ``contact_cylinder_undeformed`` with the contact radius
    of ``yade_hertz_contact_radius`` at YADE's normal force 3e-5 N, E = 1e6 Pa,
    nu = 0.5 gives YADE's inferred 5.076e-6 W/K (1e-7 relative, as above); the physical
    Hertz radius of the same force, :math:`(3 F R^*/(4E^*))^{1/3}`, is about half."""
    hertz = ROD["models"]["hertz"]
    f = hertz["contact_normal_force_N"]
    a = yade_hertz_contact_radius(f, RADIUS, RADIUS, 1e6, 1e6, 0.5, 0.5)
    g = contact_conductance(a, SPACING, SETUP["k"], SETUP["k"], "contact_cylinder_undeformed",
                            RADIUS, RADIUS)
    assert g == pytest.approx(hertz["conductance_per_contact_W_per_K_inferred_from_step1"],
                              rel=1e-7)
    physical = (3 * f * RADIUS / 2 / (4 * 1e6 / 0.75)) ** (1 / 3)
    assert 0.3 < physical / a < 0.7


def coupled_hertz_rod(contact_radius="yade_hertz_force"):
    r"""YADE's rod as a coupled run: a DEM scene of the rod spheres (YADE's FrictMat,
    E = 1e6 Pa, nu = 0.5: the linear law's :math:`k_n = E r` = 3000 N/m gives
    :math:`F_n = k_n \delta` = 3e-5 N at :math:`\delta` = 1e-8 m, as YADE's README says),
    every DOF blocked (YADE's ``dynamic=False``), and the thermal participant reading
    positions, pairs, overlaps and normal forces through ``routes_with_dem``; windows of
    YADE's dt = 1 s, one DEM step each. The blocked spheres' mass does not enter the
    forces, so the DEM density is raised until the DEM's critical step (3 s) exceeds
    the window."""
    from coupling.manager import CouplingManager
    from dem_core import Material, Scene
    from thermal import routes_with_dem

    xyz = np.loadtxt(DATA / "conduction_rod" / "rod_spheres.txt")
    dem = Scene(gravity=(0.0, 0.0, 0.0))
    dem.add_spheres(xyz[:, :3], xyz[:, 3], Material(young=1e6, poisson=0.5, density=1e12,
                                                    friction=0.5))
    dem.block(np.arange(N), "xyzrxryrz")
    dem.dt = 1.0
    dem.name = "dem"
    th = rod(contacts="exchange", contact_model="contact_cylinder_undeformed",
             contact_radius=contact_radius, young=1e6, poisson=0.5)
    manager = CouplingManager([dem, th], routes_with_dem(temperature=False, normal_force=True),
                              window=1.0)
    return manager, th


def test_yade_hertz_rod_in_a_coupled_run_reproduces_yade():
    r"""YADE's ``useHertzMethod`` by name in a coupled run: ``contact_cylinder_undeformed``
    with the radius ``"yade_hertz_force"`` from the DEM's normal forces gives YADE's
    inferred 5.076e-6 W/K on every contact (1e-7 relative, as the standalone check: the
    inference, and the overlap :math:`10^{-8}` m of 6 mm centre distances entering
    :math:`F_n^{4/3}`, 1.3e-8 relative), and YADE's 1000 s snapshot (1000 steps of 1 s):
    the temperature drop of each sphere to 1e-6 of that of the first free sphere
    (2.4 K), as the Kern variant. The physical Hertz radius from the overlap
    (``"hertz"``, :math:`a^2 = R^*\delta`) gives a conductance 323 times smaller (YADE's
    squared force), the ratio of the two :math:`a^2` (1e-6 relative)."""
    manager, th = coupled_hertz_rod()
    manager.run(1, progress=False)
    pairs, g = th.contact_conductances()
    assert sorted(pairs.tolist()) == [[i, i + 1] for i in range(N - 1)]
    hertz = ROD["models"]["hertz"]
    np.testing.assert_allclose(g, hertz["conductance_per_contact_W_per_K_inferred_from_step1"],
                               rtol=1e-7)
    manager.run(999, progress=False)
    assert th.time == pytest.approx(1000.0, rel=1e-12)
    yade = np.array(hertz["snapshots"]["1000"]["T_K"])
    drop = T0 - yade
    assert drop[1] > 1.0
    np.testing.assert_allclose(T0 - th.temperature, drop, rtol=0, atol=1e-6 * drop[1])
    physical = rod(contact_model="contact_cylinder_undeformed", contact_radius="hertz")
    a2 = yade_hertz_contact_radius(hertz["contact_normal_force_N"], RADIUS, RADIUS, 1e6, 1e6,
                                   0.5, 0.5) ** 2
    ratio = a2 / (RADIUS / 2 * (2 * RADIUS - SPACING))
    assert ratio > 300
    assert g.mean() / physical.contact_conductances()[1].mean() == pytest.approx(ratio, rel=1e-6)


def test_stable_step_is_the_explicit_limit_yades_estimate_is_not():
    """Our explicit limit ``max_dt`` is :math:`m c_p / \\sum G` = 8.70 s (1e-12
    relative). YADE's ``getMaxTimeStep`` with ``tsSafetyFactor=0.8`` is 3/(4r) = 250
    times that (1e-9): it takes the mass as :math:`\\rho \\pi r^2` (an explicit step
    that long diverges: the rod is run at YADE's dt = 1 s)."""
    th = rod()
    g = th.contact_conductances()[1]
    assert th.max_dt() == pytest.approx(CAPACITY / (2 * g.mean()), rel=1e-12)
    yade = ROD["default_tsSafetyFactor_0.8"]["getMaxTimeStep"]
    assert yade / th.max_dt() == pytest.approx(3 / (4 * RADIUS), rel=1e-9)


def test_default_rod_reproduces_yades_snapshots_and_the_fourier_series():
    """The default model on YADE's rod with YADE's explicit step dt = 1 s: every sphere
    temperature equals YADE's snapshot at 1000 ... 50000 s to 1e-8 K (both codes do the
    same forward Euler updates with the same conductance; round-off of ~1e-13 K per
    step over 5e4 steps), and the Fourier series with
    :math:`\\alpha = G S^2/(m c_p)` to 2 % of the 100 K span (measured 0.022 K at most,
    at 1000 s, where the profile is steepest on the lattice)."""
    th = rod()
    alpha = float(th.contact_conductances()[1].mean()) * SPACING ** 2 / CAPACITY
    assert alpha == pytest.approx(ROD["models"]["default"]["effective_diffusivity_G_S2_over_m_cp"],
                                  rel=1e-9)
    for t in TIMES:
        while th.time < t - 0.5:
            th.step(1.0)
        yade = np.array(ROD["models"]["default"]["snapshots"][str(int(t))]["T_K"])
        np.testing.assert_allclose(th.temperature, yade, rtol=0, atol=1e-8, err_msg=f"t = {t}")
        assert np.abs(th.temperature - fourier(th.time, alpha)).max() < 0.02 * (T0 - TB)


def test_kern_rod_reproduces_yades_snapshot():
    """``contact_prism`` with the intersection radius (YADE's ``useKernMethod``) for
    YADE's 1000 steps of 1 s: the temperature drop of each sphere equals YADE's to 1e-6
    of that of the first free sphere (1.9e-2 K: the drops are tiny differences of
    400 K temperatures, stored to 5.7e-14 K)."""
    th = rod(contact_model="contact_prism")
    for _ in range(1000):
        th.step(1.0)
    yade = np.array(ROD["models"]["kern"]["snapshots"]["1000"]["T_K"])
    drop = T0 - yade
    assert drop[1] > 1e-2
    np.testing.assert_allclose(T0 - th.temperature, drop, rtol=0, atol=1e-6 * drop[1])


@pytest.mark.parametrize("model", [
    "sphere_prism", "contact_prism",
    pytest.param("contact_cylinder_undeformed", marks=pytest.mark.slow),   # each compiles
    pytest.param("contact_cylinder", marks=pytest.mark.slow),              # the contact loops
    pytest.param("disc_spreading", marks=pytest.mark.slow)])               # again (~8 s)
def test_rod_follows_fourier_with_the_diffusivity_of_its_model(model):
    """Every conductance model on the rod follows the Fourier series with its own
    effective diffusivity :math:`G S^2/(m c_p)` (G from ``contact_conductances``), to
    2 % of the span at four times (the times of YADE's snapshots scaled by the ratio
    of the diffusivities, Fourier numbers 2e-3 to 5e-2), with explicit steps of a
    tenth of the stability limit."""
    th = rod(contact_model=model)
    alpha = float(th.contact_conductances()[1].mean()) * SPACING ** 2 / CAPACITY
    alpha_yade = ROD["models"]["default"]["effective_diffusivity_G_S2_over_m_cp"]
    dt = 0.2 * th.max_dt()
    for t in TIMES[:4]:
        t_end = t * alpha_yade / alpha
        while th.time < t_end * (1 - 1e-12):
            th.step(min(dt, t_end - th.time))
        err = np.abs(th.temperature - fourier(th.time, alpha)).max()
        assert err < 0.02 * (T0 - TB), (t, err)


# -- particle--fluid exchange --------------------------------------------------------------
PFE = json.loads((DATA / "particle_fluid_exchange" / "results.json").read_text())


def _packing_participant(nusselt, reynolds):
    path = DATA / "permeability_walls" / "packing_N100.txt"
    box = [float(v) for v in path.read_text().splitlines()[1].split("=")[1].split()]
    xyz = np.loadtxt(path)
    lo, hi = np.array(box[:3]), np.array(box[3:])
    st = PFE["settings"]
    fluid = Fluid(density=st["fluidRho"], heat_capacity=st["fluidCp"], conductivity=st["fluidK"],
                  viscosity=st["viscosity"])
    th = ThermalParticipant(xyz[:, :3], xyz[:, 3], lo, hi, density=st["particleDensity"],
                            heat_capacity=st["particleCp"], conductivity=st["particleK"],
                            temperature=st["particleT0"], fluid=fluid, nusselt=nusselt,
                            uniform_reynolds=reynolds)
    th.set_flow(PoreNetwork.from_packing(xyz[:, :3], xyz[:, 3], lo, hi))
    return th, fluid


def _sum_ha(th):
    op = th._assemble()
    return float(op["links"][0][2].sum())          # the particle--pore links


def test_ranz_marshall_sum_ha_ratios_are_yades():
    """``nusselt="ranz_marshall"`` at a uniform Reynolds number: the total
    particle--fluid conductance over its Re = 0 value equals YADE's
    ``sum_hA_ratio_to_Re0`` (Re = 0.01 ... 100) to 1e-5 relative (YADE raises Pr to
    0.33333 instead of 1/3: 6.6e-6 relative in Pr^(1/3) at Pr = 7.2). Our Prandtl number
    is YADE's :math:`\\mu c_f/k_f`."""
    base, fluid = _packing_participant("ranz_marshall", 0.0)
    assert fluid.prandtl == pytest.approx(PFE["Prandtl_mu_cp_over_k"], rel=1e-12)
    g0 = _sum_ha(base)
    for key, ratio in PFE["sum_hA_ratio_to_Re0"].items():
        if float(key) <= 0.0:
            continue
        th, _ = _packing_participant("ranz_marshall", float(key))
        assert _sum_ha(th) / g0 == pytest.approx(ratio, rel=1e-5), key


def test_nusselt_correlations_follow_their_formulas():
    """Ranz--Marshall :math:`2 + 0.6 Re^{1/2} Pr^{1/3}`, Wakao--Kaguei
    :math:`2 + 1.1 Re^{0.6} Pr^{1/3}`, Tavassoli et al. (2015), written out (1e-14
    relative), and YADE's
    ``ranz_marshall_Nu`` of the stored runs."""
    re = np.array([0.0, 0.01, 1.0, 10.0, 100.0])
    pr = 7.2
    np.testing.assert_allclose(ranz_marshall_nusselt(re, pr), 2 + 0.6 * re ** 0.5 * pr ** (1 / 3),
                               rtol=1e-14)
    np.testing.assert_allclose(wakao_kaguei_nusselt(re, pr), 2 + 1.1 * re ** 0.6 * pr ** (1 / 3),
                               rtol=1e-14)
    phi = 0.4
    np.testing.assert_allclose(tavassoli_nusselt(re, pr, phi),
                               (7 - 10 * phi + 5 * phi ** 2) * (1 + 0.1 * re ** 0.2 * pr ** (1 / 3))
                               + (1.33 - 2.19 * phi + 1.15 * phi ** 2) * re ** 0.7 * pr ** (1 / 3),
                               rtol=1e-14)
    for run in PFE["runs"].values():
        if run["ranz_marshall_Nu"] is not None:
            assert ranz_marshall_nusselt(run["uniformReynolds"], PFE["Prandtl_mu_cp_over_k"]) == \
                pytest.approx(run["ranz_marshall_Nu"], rel=1e-12)


def test_tavassoli_correlation_is_yades_default():
    """YADE's default ``uniformReynolds=-1`` with the fluid at rest: every particle
    exchanges 1.714833 times its Ranz--Marshall (Nu = 2) value, which is Tavassoli et
    al.'s :math:`7 - 10\\phi + 5\\phi^2` over 2 at YADE's scene porosity (1e-12 relative:
    the same closed form). The participant with ``nusselt="tavassoli"`` applies it at
    its network porosity (the ratio of the total exchange to Ranz--Marshall's, 1e-12),
    which for this walled packing is 0.4641, YADE's 0.4653."""
    ref = json.loads((DATA / "nusselt_default" / "results.json").read_text())
    phi = ref["utils_porosity"]
    assert tavassoli_nusselt(0.0, PFE["Prandtl_mu_cp_over_k"], phi) / 2 == pytest.approx(
        ref["sum_hA_ratio_default_to_Re0"], rel=1e-12)
    rm, _ = _packing_participant("ranz_marshall", 0.0)
    tv, _ = _packing_participant("tavassoli", 0.0)
    ours = tv.pores.porosity
    assert abs(ours - phi) < 0.005
    assert _sum_ha(tv) / _sum_ha(rm) == pytest.approx((7 - 10 * ours + 5 * ours ** 2) / 2,
                                                        rel=1e-12)


def test_interior_spheres_exchange_on_their_whole_surface():
    """At Re = 0 (Nu = 2) an interior sphere exchanges :math:`4\\pi r^2 \\cdot 2 k_f/(2r)`,
    YADE's ``area_fraction`` 1 for its 22 interior spheres: ours to 1e-9 relative
    (the solid angles of a sphere's cells sum to 4 pi)."""
    th, fluid = _packing_participant("ranz_marshall", 0.0)
    lines = [ln for ln in (DATA / "particle_fluid_exchange" / "hA_N100.csv").read_text()
             .splitlines() if not ln.startswith("#")]
    table = np.array([ln.split(",") for ln in lines[1:]], dtype=float)
    fraction = table[:, lines[0].split(",").index("area_fraction")]
    interior = table[np.abs(fraction - 1.0) < 1e-6, 0].astype(int)
    assert interior.size == 22
    op = th._assemble()
    part, _, g = op["links"][0]
    ha = np.bincount(part, g, th.n_particles)
    r = th.radius0
    full = 4 * math.pi * r ** 2 * 2 * fluid.conductivity / (2 * r)
    np.testing.assert_allclose(ha[interior], full[interior], rtol=1e-9)


# -- boundaries and probes ------------------------------------------------------------------
def test_face_temperature_on_an_untouched_face_is_refused():
    th = rod()
    th.set_face_temperature("x_lo", TB)               # nearest=False: nothing touches x_lo
    with pytest.raises(ValueError, match=r"face x_lo, but no sphere touches x_lo \(the nearest "
                                         r"sphere, 0, is 0\.002.* m from it\)"):
        th.step(1.0)


def test_temperature_probe_and_public_conductances_on_the_rod():
    th = rod()
    th.step(1.0)
    assert th.temperature_at([SPACING + th.position[0, 0], 0.004, 0.004]) == th.temperature[1]
    assert th.node_at(th.position[7] + [0, 0, 0.9 * RADIUS]) == ("particle", 7)
    with pytest.raises(ValueError, match=r"lies in no sphere and no pore network is held"):
        th.temperature_at([0.5, 0.0005, 0.0005])
    pairs, g = th.contact_conductances()
    assert pairs.shape == (N - 1, 2) and g.shape == (N - 1,)


def test_fluid_face_temperature_holds_the_boundary_pores_only():
    """``set_fluid_face_temperature``: the boundary pores of the face take its value,
    the particles touching it stay free; the probe in a pore reads the pore."""
    th, _ = _packing_participant("ranz_marshall", 0.0)
    th.set_fluid_face_temperature("x_lo", 350.0)
    th.step(1e-4)
    n = th.n_particles
    on = th.pores.boundary[:, 0]
    assert on.any() and np.all(th.pore_temperature[on] == 350.0)
    assert not th._op["fixed"][:n].any()
    assert not np.any(th.pore_temperature[~on] == 350.0)      # the others are free
    # points in the void: the centroids of the tetrahedra of four sphere centres lie in
    # their own pore (each cell is one tetrahedron of the triangulation)
    pf = th.pores
    found = 0
    for j in np.flatnonzero(np.bincount(pf.link_pairs[:, 1], minlength=pf.n_pores) == 4)[:40]:
        point = th.position[pf.link_pairs[pf.link_pairs[:, 1] == j, 0]].mean(axis=0)
        if (((th.position - point) ** 2).sum(axis=1) < th.radius0 ** 2).any():
            continue                                    # the centroid is inside a sphere
        assert th.node_at(point) == ("pore", j)
        assert th.temperature_at(point) == th.pore_temperature[j]
        found += 1
    assert found >= 30
