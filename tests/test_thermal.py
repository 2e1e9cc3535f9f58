"""Heat transport (``thermal``): analytical and energy checks.

References: the Fourier series of the 1D heat equation with fixed end
temperatures (Carslaw & Jaeger 1959, §3.3); energy conservation of the
discrete balance; Schumann (1929) for a fluid flowing through a packed bed
(advection + particle--fluid exchange, no conduction); thermal expansion
:math:`\\Delta V/V = 3\\alpha\\Delta T`; undrained thermal pressurisation of a
rigid skeleton :math:`\\Delta p = K_f \\Delta T (\\beta_f + 3\\alpha_s (1-n)/n)`;
Batchelor & O'Brien (1977) for the near-contact limit.
"""
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import i0e

from flow import PoreNetwork, StokesSolver, TransientSolver
from thermal import Fluid, ThermalParticipant, contact_conductance, contact_radius, gap_conductance
from thermal import kernels, models

R = 1e-3
SOLID = dict(density=2500.0, heat_capacity=800.0, conductivity=1.0)


def chain(n=40, spacing=1.98e-3):
    x = np.column_stack([spacing * np.arange(n) + R, np.full(n, R), np.full(n, R)])
    return x, [0, 0, 0], [spacing * (n - 1) + 2 * R, 2 * R, 2 * R]


def overlapping_packing(seed=1):
    from dem_core.packing import random_cloud
    lo, hi = np.zeros(3), np.array([0.012, 0.012, 0.012])
    c, r = random_cloud(lo, hi, porosity=0.7, radius_range=(0.7e-3, 1.0e-3), seed=seed)
    return c, 1.12 * r, lo, hi


def test_chain_transient_vs_fourier_series():
    n, d = 40, 1.98e-3
    x, lo, hi = chain(n, d)
    T0, T1 = 300.0, 400.0
    th = ThermalParticipant(x, R, lo, hi, temperature=T0, **SOLID)
    th.set_face_temperature("x_lo", T1)
    th.set_face_temperature("x_hi", T0)
    # effective diffusivity of the chain from its own conductance and capacity
    a = contact_radius(np.array([2 * R - d]), np.array([R]), np.array([R]))
    g = float(contact_conductance(a, np.array([d]), np.array([1.0]), np.array([1.0]),
                                  radius_i=R, radius_j=R)[0])
    cap = 2500.0 * 800.0 * 4 / 3 * np.pi * R ** 3
    diff, length = g * d * d / cap, (n - 1) * d
    xs = np.arange(n) * d
    dt = th.max_dt()
    for t_check in (0.02, 0.08, 0.3):
        t_end = t_check * length ** 2 / diff
        while th.time < t_end - 1e-9 * t_end:
            th.step(min(dt, t_end - th.time))
        k = np.arange(1, 400)[:, None]
        series = (2 / (k * np.pi) * np.sin(k * np.pi * xs / length)
                  * np.exp(-(k * np.pi) ** 2 * diff * th.time / length ** 2)).sum(axis=0)
        exact = T0 + (T1 - T0) * (1 - xs / length - series)
        # 5 % of the imposed difference (the discretisation error of a 40-node chain is < 1 %)
        assert np.abs(th.temperature - exact).max() < 0.05 * (T1 - T0), t_check


def test_chain_steady_profile_is_linear_implicit():
    x, lo, hi = chain()
    th = ThermalParticipant(x, R, lo, hi, temperature=300.0, scheme="implicit", **SOLID)
    th.set_face_temperature("x_lo", 400.0)
    th.set_face_temperature("x_hi", 300.0)
    assert th.max_dt() == math.inf
    for _ in range(30):
        th.step(1e5)
    lin = 400.0 - 100.0 * (x[:, 0] - x[0, 0]) / (x[-1, 0] - x[0, 0])
    assert np.abs(th.temperature - lin).max() < 0.01 * 100.0


@pytest.mark.parametrize("scheme", ["explicit", "implicit"])
def test_energy_conserved_with_adiabatic_faces(scheme):
    c, r, lo, hi = overlapping_packing()
    t = 300.0 + 50.0 * np.random.default_rng(0).random(r.size)
    th = ThermalParticipant(c, r, lo, hi, temperature=t, scheme=scheme, **SOLID)
    e0 = th.energy()["stored"]
    dt = th.stable_dt() if scheme == "explicit" else 10 * th.stable_dt()
    for _ in range(200):
        th.step(dt)
    e = th.energy()
    assert np.std(th.temperature) < 0.9 * np.std(t)          # heat did move
    assert abs(e["stored"] - e0) < 1e-10 * e0


def saturated_column(pressure_drop=3.0, seed=3):
    from dem_core.packing import random_cloud
    lo, hi = np.zeros(3), np.array([0.03, 0.006, 0.006])
    c, r = random_cloud(lo, hi, porosity=0.65, radius_range=(0.4e-3, 0.6e-3), seed=seed)
    net = PoreNetwork.from_packing(c, r, lo, hi)
    s = StokesSolver(net)
    s.set_face_pressure("x_lo", pressure_drop)
    s.set_face_pressure("x_hi", 0.0)
    return c, r, lo, hi, net, s.solve(), s.face_fluxes()["x_lo"]


@pytest.mark.parametrize("scheme", ["explicit", "implicit"])
def test_energy_balance_with_fluxes_sources_and_flow(scheme):
    c, r, lo, hi, net, p, _ = saturated_column()
    th = ThermalParticipant(c, 1.05 * r, lo, hi, temperature=300.0, fluid=Fluid(),
                            scheme=scheme, **SOLID)
    th.set_flow(net, p)
    th.set_inlet_temperature("x_lo", 330.0)
    th.set_face_flux("y_lo", 2e3)
    th.set_face_temperature("z_hi", 280.0)
    th.exchange.write("heat_source", np.where(np.arange(r.size) < 5, 1e-3, 0.0))
    dt = th.stable_dt() if scheme == "explicit" else 0.05
    for _ in range(100):
        th.step(dt)
    e = th.energy()
    terms = [e["boundary_in"], e["source_in"], e["advected_in"], e["advected_out"]]
    assert all(abs(v) > 0 for v in terms)
    assert abs(e["balance_error"]) < 1e-8 * abs(e["stored_change"])


def schumann(xi, tau):
    """Fluid and solid temperatures of Schumann's packed bed (unit inlet step)."""
    if tau <= 0:
        return 0.0, 0.0
    f = lambda t: math.exp(-xi - t + 2 * math.sqrt(xi * t)) * i0e(2 * math.sqrt(xi * t))
    s = quad(f, 0, tau, limit=200)[0]
    return f(tau) + s, s


def test_warm_fluid_through_cold_packing_vs_schumann():
    c, r, lo, hi, net, p, q = saturated_column()
    fluid = Fluid()
    t0, tin = 300.0, 350.0
    th = ThermalParticipant(c, r, lo, hi, temperature=t0, fluid=fluid, uniform_reynolds=0.0,
                            pore_conduction=False, scheme="implicit",
                            density=2500.0, heat_capacity=800.0, conductivity=0.0)
    th.set_flow(net, p)
    th.set_inlet_temperature("x_lo", tin)
    op = th._assemble()
    vol, area, length = np.prod(hi - lo), np.prod(hi[1:] - lo[1:]), hi[0] - lo[0]
    ha = sum(g.sum() for _, _, g in op["links"]) / vol      # exchange per bed volume [W/(m³K)]
    rcu = fluid.density * fluid.heat_capacity * q / area       # rho_f c_f u_s
    cs = th.capacity_particles.sum() / vol
    cf = op["capacity"][th.n_particles:].sum() / vol
    xi = ha * length / rcu
    assert 3 < xi < 8
    outlet = net.boundary[:, 1]
    out_q = -th.pore_inflow()[outlet]
    dt, err_s, half = 0.02, [], {}
    for k in range(1, 601):
        th.step(dt)
        if k % 20:
            continue
        tt = th.time
        tout = (out_q * th.pore_temperature[outlet]).sum() / out_q.sum()
        theta_out = (tout - t0) / (tin - t0)
        xs = np.linspace(0, length, 101)
        ref_s = np.trapezoid([schumann(ha * x / rcu, ha * (tt - cf * x / rcu) / cs)[1] for x in xs],
                             xs) / length
        theta_s = (th.temperature.mean() - t0) / (tin - t0)
        err_s.append(abs(theta_s - ref_s))
        ref_out = schumann(xi, ha * (tt - cf * length / rcu) / cs)[0]
        for key, val, ref in (("out", theta_out, ref_out), ("solid", theta_s, ref_s)):
            half.setdefault(key, [None, None])
            if val >= 0.5 and half[key][0] is None:
                half[key][0] = tt
            if ref >= 0.5 and half[key][1] is None:
                half[key][1] = tt
    e = th.energy()
    # energy balance: exact to round-off
    assert abs(e["balance_error"]) < 1e-10 * e["stored_change"]
    # shape: the network disperses the front (fast paths, upwind), so the mean solid temperature
    # follows Schumann within 0.15 (Tin - T0) and its half-heating time within 10 %; the outlet
    # half-breakthrough time within 15 %
    assert max(err_s) < 0.15
    assert abs(half["solid"][0] - half["solid"][1]) < 0.10 * half["solid"][1]
    assert abs(half["out"][0] - half["out"][1]) < 0.15 * half["out"][1]


def test_undrained_heating_pore_pressure_rise():
    c, r, lo, hi, net, _, _ = saturated_column()
    fluid = Fluid(expansion=2.1e-4)
    alpha, kf, dtemp = 1e-5, 2.2e9, 2.0
    th = ThermalParticipant(c, r, lo, hi, temperature=300.0, fluid=fluid, expansion=alpha,
                            scheme="implicit", **SOLID)
    th.set_flow(net, None)
    flow = TransientSolver(net, kf)          # sealed: no face condition
    n_steps, dt = 20, 0.01
    for _ in range(n_steps):                 # uniform heating: sources proportional to capacity
        th.exchange.write("heat_source", th.capacity_particles * dtemp / (n_steps * dt))
        th.exchange.write("pore_heat_source", th.pore_heat_capacity() * dtemp / (n_steps * dt))
        th.step(dt)
        flow.step(dt, source=th.exchange.read("fluid_volume_source"))
    assert np.allclose(th.temperature, 302.0, rtol=1e-9)
    n = net.porosity()
    expected = kf * dtemp * (fluid.expansion + 3 * alpha * (1 - n) / n)
    assert abs(flow.mean_pressure() - expected) < 0.01 * expected


def test_free_packing_expands_by_three_alpha_delta_t():
    r"""A static frictionless packing held at a constant isotropic stress (servo walls,
    sigma/E = 1e-3) and heated by dT in 4 increments expands by
    :math:`(1 + \alpha\Delta T)^3 - 1 \approx 3\alpha\Delta T` in volume, to 1 %.

    Why: the radii grow by :math:`\lambda = 1 + \alpha\Delta T`. With linear contacts
    (:math:`k_n = E r`) the packing scaled by :math:`\lambda` (centres, radii, box) is
    again in equilibrium at the same stress: overlaps and stiffnesses scale by
    :math:`\lambda`, forces and face areas by :math:`\lambda^2`. Without friction there
    is no tangential history to break that similarity, so a packing relaxed before and
    after heating has expanded by :math:`\lambda^3`.

    Both states are relaxed to a converged criterion, not a step count: every axis
    stress within ``tol`` = 2e-4 of the target and an unbalanced force below 1e-3.
    (With 5e-3 and 1e-2 the box was measured while the packing still crept: on
    further relaxation some seeds compacted by another 30 % of the expansion.) Error
    budget, in units of :math:`3\alpha\Delta T`: the servo resolution
    :math:`2\,\mathrm{tol}\; C`, with :math:`C = -d\ln V / d\ln\sigma` measured
    below (about 0.15 %); and a metastable packing, kicked by the radius increments,
    rearranges slightly and compacts by 0.0-0.25 % (24 trajectories: 16 seeds, and 8
    with numpy's AVX2/AVX-512 code paths disabled, which changes the round-off as
    another CPU does). The 1 % tolerance is four times that scatter. Frictional
    spheres are not used: there the kick slides contacts and compacts the packing
    by 1-5 % depending on the seed (the thermal ratcheting of granular packings).
    """
    from dem_core import Material, Scene
    from dem_core.packing import random_cloud
    from dem_core.preparation import isotropic_compression
    lo, hi = np.zeros(3), np.full(3, 0.0065)
    c, r = random_cloud(lo, hi, n=150, radius_range=(0.4e-3, 0.6e-3), seed=4)
    s = Scene(gravity=(0, 0, 0), damping=0.3)
    s.add_spheres(c, r, Material(young=1e8, poisson=0.25, density=2500, friction=0.0))
    s.add_box(lo, hi, Material(young=1e8, poisson=0.25, density=2500, friction=0.0))
    stress, tol = 1e5, 2e-4

    def relax(target=stress):
        isotropic_compression(s, target, max_steps=100_000, tolerance=tol, unbalanced=1e-3,
                              progress=False)
        lo_, hi_ = s.box_bounds(0)
        return float(np.prod(hi_ - lo_))

    v0 = relax()
    l0, h0 = s.box_bounds(0)
    alpha, dtemp, n_inc = 1e-5, 100.0, 4
    th = ThermalParticipant(s.exchange.read("position"), s.exchange.read("radius"), l0, h0,
                            temperature=300.0, expansion=alpha, scheme="implicit", **SOLID)
    for _ in range(n_inc):
        th.exchange.write("heat_source", th.capacity_particles * dtemp / n_inc / 1.0)
        th.step(1.0)                          # uniform heating by dT / n_inc
        s.exchange.write("radius", th.exchange.read("radius"))
        v1 = relax()
    assert np.allclose(th.temperature, 300.0 + dtemp, rtol=1e-9)
    np.testing.assert_allclose(s.exchange.read("radius"), r * (1 + alpha * dtemp), rtol=1e-12)
    expected = (1 + alpha * dtemp) ** 3 - 1
    assert abs(v1 / v0 - 1 - expected) < 0.01 * expected, (v1 / v0 - 1) / expected
    # the servo resolution is at most half the tolerance: C from a 1 % stress probe
    compliance = math.log(v1 / relax(1.01 * stress)) / math.log(1.01)
    assert 0.0 < 2 * tol * compliance < 0.5 * 0.01 * expected, compliance


def test_expansion_radii_reach_the_dem_through_the_manager():
    from coupling import CouplingManager
    from dem_core import Material, Scene
    from dem_core.packing import regular_lattice
    alpha, dtemp = 1e-5, 100.0
    c, r = regular_lattice([0, 0, 0], [6 * R, 6 * R, 6 * R], R)
    s = Scene(gravity=(0, 0, 0), damping=0.7)
    s.add_spheres(c, r, Material(young=1e8, poisson=0.25, density=2500, friction=0.3))
    th = ThermalParticipant(c, r, [-1, -1, -1], [1, 1, 1], temperature=300.0, expansion=alpha,
                            contacts="exchange", scheme="implicit", **SOLID)
    w = 50 * s.max_dt()
    n_ramp = 100
    th.exchange.write("heat_source", th.capacity_particles * dtemp / (n_ramp * w))
    m = CouplingManager([s, th], [("thermal", "radius", "dem", "radius"),
                                  ("dem", "position", "thermal", "position"),
                                  ("dem", "contact_pairs", "thermal", "contact_pairs"),
                                  ("dem", "contact_overlap", "thermal", "contact_overlap")],
                        window=w, scheme="serial")
    m.run(n_windows=n_ramp, progress=False)
    assert np.allclose(th.temperature, 300.0 + dtemp, rtol=1e-9)
    solid = (s.exchange.read("radius") ** 3).sum() / (r ** 3).sum() - 1
    assert abs(solid - 3 * alpha * dtemp) < 0.02 * 3 * alpha * dtemp
    assert np.allclose(s.exchange.read("mass"), 2500 * 4 / 3 * np.pi * R ** 3)


def test_exchange_contacts_match_detected_contacts():
    from dem_core import Material, Scene
    c, r, lo, hi = overlapping_packing()
    s = Scene(gravity=(0, 0, 0))
    s.add_spheres(c, r, Material(young=1e7, poisson=0.25, density=2500, friction=0.3))
    a = ThermalParticipant(c, r, lo, hi, **SOLID)
    b = ThermalParticipant(c, r, lo, hi, contacts="exchange", **SOLID)
    b.exchange.write("contact_pairs", s.exchange.read("contact_pairs"))
    b.exchange.write("contact_overlap", s.exchange.read("contact_overlap"))
    assert a.stable_dt() == pytest.approx(b.stable_dt(), rel=1e-12)


def test_kernel_conductance_matches_reference_and_gap_limit():
    rng = np.random.default_rng(2)
    n = 50
    rad = rng.uniform(0.5e-3, 1e-3, 2 * n)
    pi, pj = np.arange(n), np.arange(n, 2 * n)
    ov = rng.uniform(0, 1e-4, n)
    k = rng.uniform(0.5, 3, 2 * n)
    for model in ("sphere_prism", "contact_cylinder", "disc_spreading"):
        for rmodel in ("intersection", "hertz"):
            out = np.empty(n)
            kernels.contact_conductances(pi, pj, ov, rad, k, models.get(model).conductance,
                                         models.get_radius(rmodel).radius_squared, out)
            a = contact_radius(ov, rad[pi], rad[pj], rmodel)
            ref = contact_conductance(a, rad[pi] + rad[pj] - ov, k[pi], k[pj], model,
                                      rad[pi], rad[pj])
            assert np.allclose(out, ref, rtol=1e-12)
    # intersection radius of equal spheres: a^2 = r delta - delta^2 / 4 (exact)
    d = 1e-5
    assert contact_radius([d], [R], [R])[0] ** 2 == pytest.approx(R * d - d * d / 4, rel=1e-10)
    # Batchelor & O'Brien near contact: G -> pi k_f r ln(r/h) as h -> 0 (relative error O(1/ln))
    h = 1e-9 * R
    g = gap_conductance([h], [R], [R], 0.6, min_gap_ratio=1e-12)[0]
    assert g == pytest.approx(np.pi * 0.6 * R * np.log(R / h), rel=0.05)


def test_bad_input_is_refused():
    x, lo, hi = chain(5)
    with pytest.raises(ValueError, match="conductivity"):
        ThermalParticipant(x, R, lo, hi, density=2500, heat_capacity=800, conductivity=-1)
    with pytest.raises(ValueError, match="heat_capacity"):
        ThermalParticipant(x, R, lo, hi, density=2500, heat_capacity=0, conductivity=1)
    with pytest.raises(ValueError, match="temperature"):
        ThermalParticipant(x, R, lo, hi, temperature=0.0, **SOLID)
    th = ThermalParticipant(x, R, lo, hi, **SOLID)
    with pytest.raises(ValueError, match="temperature"):
        th.set_face_temperature("x_lo", -5.0)
    with pytest.raises(ValueError, match="stability limit"):
        th.step(1.5 * th.stable_dt())
    with pytest.raises(ValueError, match="dt"):
        th.step(float("nan"))
    with pytest.raises(ValueError, match="read-only"):
        th.exchange.write("temperature", 300.0)
    with pytest.raises(ValueError, match="contact_pairs"):
        ThermalParticipant(x, R, lo, hi, contacts="exchange", **SOLID).exchange.write(
            "contact_pairs", [[0, 99]])


def test_vtk_output_holds_temperatures(tmp_path):
    import meshio
    c, r, lo, hi, net, p, _ = saturated_column()
    th = ThermalParticipant(c, r, lo, hi, temperature=310.0, fluid=Fluid(), **SOLID)
    th.set_flow(net, p)
    files = th.write_vtk(tmp_path)
    assert len(files) == 2
    mesh = meshio.read(files[1])
    assert np.allclose(mesh.point_data["temperature"], 310.0)


def test_energy_series_in_hdf5_through_the_manager(tmp_path):
    import h5py
    from coupling import CouplingManager
    x, lo, hi = chain(10)
    th = ThermalParticipant(x, R, lo, hi, temperature=300.0, **SOLID)
    th.set_face_flux("x_lo", 1e3)
    m = CouplingManager([th], [], window=3 * th.max_dt())
    m.record(tmp_path / "series.h5", fields=["thermal.temperature"], scalars=th.energy_scalars(),
             every=1)
    m.run(n_windows=4, progress=False)
    with h5py.File(tmp_path / "series.h5") as f:
        stored = f["scalars/thermal.stored_change"][...]
        src = f["scalars/thermal.source_in"][...]
        assert f["fields/thermal/temperature"].shape == (4, 10)
    # flux q over the face area, 3 explicit steps per window
    area = (2 * R) ** 2
    assert np.allclose(src, 1e3 * area * m.window * np.arange(1, 5), rtol=1e-12)
    assert np.allclose(stored, src, rtol=1e-10)


def test_save_and_load_state_continue_bit_for_bit():
    c, r, lo, hi, net, p, _ = saturated_column()
    th = ThermalParticipant(c, 1.05 * r, lo, hi, temperature=300.0, fluid=Fluid(), **SOLID)
    th.set_flow(net, p)
    th.set_inlet_temperature("x_lo", 330.0)
    dt = th.max_dt()
    th.step(dt)
    s = th.save_state()
    for _ in range(3):
        th.step(dt)
    first = th.temperature.copy(), th.pore_temperature.copy(), th.energy()
    th.load_state(s)
    th.set_flow(net, 2 * p)                  # a different pressure in between ...
    th.load_state(s)                         # ... is undone by the state
    for _ in range(3):
        th.step(dt)
    assert np.array_equal(th.temperature, first[0])
    assert np.array_equal(th.pore_temperature, first[1])
    assert th.energy() == first[2]


def test_gap_conduction_between_close_spheres_and_fixed_particles():
    # two spheres 1 % of R apart conduct only through the fluid gap
    x = np.array([[R, R, R], [3.01 * R, R, R]])
    lo, hi = [0, 0, 0], [4.01 * R, 2 * R, 2 * R]
    dry = ThermalParticipant(x, R, lo, hi, **SOLID)
    assert dry.stable_dt() == math.inf                        # no contact: nothing conducts
    wet = ThermalParticipant(x, R, lo, hi, fluid=Fluid(conductivity=0.6), gap_conduction=0.05,
                             temperature=[350.0, 300.0], **SOLID)
    g = gap_conductance([0.01 * R], [R], [R], 0.6)[0]
    cap = 2500.0 * 800.0 * 4 / 3 * np.pi * R ** 3
    assert wet.stable_dt() == pytest.approx(cap / g, rel=1e-12)
    # hold sphere 0: after one explicit step sphere 1 gained G (T0 - T1) dt
    wet.fix_particles([0], 350.0)
    dt = wet.max_dt()
    wet.step(dt)
    assert wet.temperature[0] == 350.0
    assert wet.temperature[1] == pytest.approx(300.0 + g * 50.0 * dt / cap, rel=1e-12)
    assert wet.energy()["boundary_in"] == pytest.approx(g * 50.0 * dt, rel=1e-12)


def test_balance_holds_when_particles_reach_a_fixed_temperature_face():
    x, lo, hi = chain(10)
    th = ThermalParticipant(x, R, lo, hi, temperature=300.0, **SOLID)
    th.set_face_temperature("x_lo", 400.0)
    dt = th.max_dt()
    for _ in range(5):
        th.step(dt)
    moved = x.copy()
    moved[1, 0] = 0.9 * R                     # sphere 1 now touches x_lo too
    th.exchange.write("position", moved)
    for _ in range(5):
        th.step(th.max_dt())
    e = th.energy()
    assert e["remap"] < 0.0                    # sphere 1 left the free set with its heat
    assert abs(e["balance_error"]) < 1e-10 * e["stored"]


def test_undrained_heating_through_the_coupling_manager():
    """The same undrained heating as above with a transient FlowParticipant, the network,
    pressure and the thermal volume travelling only through the manager's routes
    (:func:`thermal.routes_with_flow`)."""
    from coupling import CouplingManager
    from flow import FlowParticipant
    from thermal import routes_with_flow
    c, r, lo, hi, net, _, _ = saturated_column()
    kf, alpha, dtemp, w, n_heat = 2.2e9, 1e-5, 2.0, 0.01, 5
    flow = FlowParticipant(c, r, lo, hi, bulk_modulus=kf)          # sealed, transient
    fluid = Fluid(expansion=2.1e-4)
    th = ThermalParticipant(c, r, lo, hi, temperature=300.0, fluid=fluid, expansion=alpha,
                            scheme="implicit", **SOLID)
    m = CouplingManager([flow, th], routes_with_flow(), window=w)
    m.run(n_windows=1, progress=False)                             # builds the network
    assert th.network_version == flow.network_version == 1
    for k in range(n_heat + 1):                                    # flow lags one window
        on = k < n_heat
        th.exchange.write("heat_source", th.capacity_particles * dtemp / (n_heat * w) * on)
        th.exchange.write("pore_heat_source", th.pore_heat_capacity() * dtemp / (n_heat * w) * on)
        m.run(n_windows=1, progress=False)
    assert flow.n_triangulations == 1
    # (the small pressure-driven flows between pores mix the fluid a little)
    assert np.allclose(th.temperature, 302.0, atol=1e-3)
    n = flow.network.porosity()
    expected = kf * dtemp * (fluid.expansion + 3 * alpha * (1 - n) / n)
    assert flow.solver.mean_pressure() == pytest.approx(expected, rel=0.01)
    assert np.array_equal(th.pressure, flow.pressure)              # flow ran first


def test_implicit_iterative_solve_matches_the_direct_one():
    c, r, lo, hi, net, p, _ = saturated_column()
    out = []
    for limit in (10**9, 0):                  # sparse LU, then Jacobi-BiCGSTAB
        th = ThermalParticipant(c, 1.05 * r, lo, hi, temperature=300.0, fluid=Fluid(),
                                scheme="implicit", **SOLID)
        th.direct_limit = limit
        th.set_flow(net, p)
        th.set_inlet_temperature("x_lo", 330.0)
        th.set_face_temperature("z_hi", 280.0)
        for _ in range(10):
            th.step(0.05)
        e = th.energy()
        assert abs(e["balance_error"]) < 1e-8 * abs(e["stored_change"])
        out.append(np.concatenate([th.temperature, th.pore_temperature]))
    assert np.abs(out[0] - out[1]).max() < 1e-8 * 50.0


def jittered_lattice(k=6, radius=0.5e-3, seed=0):
    """Simple cubic lattice (overlap 1 % of r, jitter 0.2 % of r): nearly co-spherical
    vertices, so its triangulation cuts every cubic void into sliver tetrahedra."""
    from dem_core.packing import regular_lattice
    c, r = regular_lattice(np.zeros(3), np.full(3, 2 * k * radius), radius)
    c = c * 0.995 + np.random.default_rng(seed).uniform(-1, 1, c.shape) * 2e-3 * radius
    return c, r, np.zeros(3), np.full(3, 2 * k * radius * 0.995)


@pytest.mark.slow
def test_stiff_sliver_pores_integrated_implicitly_conserve_energy_and_match_implicit():
    c, r, lo, hi = jittered_lattice()
    net = PoreNetwork.from_packing(c, r, lo, hi)
    s = StokesSolver(net)
    s.set_face_pressure("x_lo", 10.0)
    s.set_face_pressure("x_hi", 0.0)
    p = s.solve()
    void = net.void_volume
    sliver = void < 0.01 * np.median(void)
    assert sliver.mean() > 0.1                        # the lattice is full of slivers

    def participant(**kw):
        th = ThermalParticipant(c, r, lo, hi, temperature=300.0, fluid=Fluid(), **SOLID, **kw)
        th.set_flow(net, p)
        th.set_inlet_temperature("x_lo", 350.0)
        return th
    raw = participant(stiff_pores=0.0)
    th = participant()
    # reference: the explicit step of the particles and the non-sliver pores
    op = th._assemble()
    _, _, diag, _, _ = th._rates(op)
    n = th.n_particles
    other = ~op["fixed"] & (diag > 0)
    other[n:] &= ~sliver
    ref = float((op["capacity"][other] / diag[other]).min())
    # all explicit, the slivers set a step > 100 times below it; with the stiff pores
    # implicit, the step is within a factor 10 of it
    assert raw.stable_dt() < 1e-2 * ref
    assert th.stable_dt() > 0.1 * ref
    # at the reported step: bounded by the inlet and initial temperatures (both parts are
    # monotone), the energy balance closes to round-off, and the result matches the
    # backward-Euler solution at a 10 times smaller step within 1 % of Tin - T0 (both are
    # first-order in time; the difference is their time discretisation error)
    dt = th.max_dt()
    imp = participant(scheme="implicit")
    for _ in range(200):
        th.step(dt)
        for _ in range(10):
            imp.step(dt / 10)
    t_all = np.concatenate([th.temperature, th.pore_temperature])
    assert t_all.min() >= 300.0 - 1e-9 and t_all.max() <= 350.0 + 1e-9
    assert th.pore_temperature.mean() > 300.5                  # the warm front did enter
    e = th.energy()
    assert abs(e["balance_error"]) < 1e-10 * abs(e["stored_change"])
    assert np.abs(th.pore_temperature - imp.pore_temperature).max() < 0.01 * 50.0
    assert np.abs(th.temperature - imp.temperature).max() < 0.01 * 50.0


@pytest.mark.parametrize("threads", [1, 2])
def test_step_kernels_match_reference_sums_with_one_and_two_threads(threads):
    """The fused step kernels against plain numpy sums (reference: the heat-rate
    definition ``sum_j G_ij (T_j - T_i)`` and the CSR product), with the contacts cut
    into 1, 2 and 3 parallel chunks and the given thread count; equal to round-off."""
    import numba
    if threads > numba.config.NUMBA_NUM_THREADS:
        pytest.skip("needs 2 Numba threads")
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        rng = np.random.default_rng(5)
        n, m = 300, 2000
        pi = rng.integers(0, n - 1, m)
        pj = np.minimum(pi + rng.integers(1, 40, m), n - 1)
        order = np.lexsort((pj, pi))
        pi, pj = pi[order].astype(np.int32), pj[order].astype(np.int32)
        rad = rng.uniform(0.5e-3, 1e-3, n)
        ov = rng.uniform(-1e-5, 1e-4, m)
        k = rng.uniform(0.5, 3.0, n)
        temp = rng.uniform(290.0, 310.0, n)
        g = np.empty(m)
        pipe, intersection = models.get("contact_cylinder").conductance, \
            models.get_radius("intersection").radius_squared
        kernels.contact_conductances(pi, pj, ov, rad, k, pipe, intersection, g)
        h = g * (temp[pj] - temp[pi])
        ref_rate = np.bincount(pi, h, n) - np.bincount(pj, h, n)
        ref_diag = np.bincount(pi, g, n) + np.bincount(pj, g, n)
        scale = np.abs(h).max()
        for chunks in (1, 2, 3):
            rate, diag = np.zeros(n), np.zeros(n)
            args = (temp, pi, pj, ov, None, rad, k, None, pipe, intersection, rate, diag)
            if chunks == 1:
                kernels.contact_rates(*args)
            else:
                kernels.contact_rates_parallel(*args, np.empty((chunks, n)), np.empty((chunks, n)))
            assert np.abs(rate - ref_rate).max() < 1e-12 * scale * 40
            assert np.allclose(diag, ref_diag, rtol=1e-12)
        # network part: CSR rows against scipy's product
        import scipy.sparse as sparse
        a = sparse.random(n, n, density=0.03, random_state=1, format="csr")
        fixed = rng.random(n) < 0.1
        base, dstat, dfix, outflow = (rng.random(n) for _ in range(4))
        rate, diag, totals = np.empty(n), np.empty(n), np.zeros(4)
        kernels.network_rates(temp, fixed, a.indptr.astype(np.int64), a.indices.astype(np.uint32),
                              a.data, dstat, base, dfix, outflow, rate, diag, totals)
        ref = np.where(fixed, 0.0, base + a @ temp - dstat * temp)
        assert np.allclose(rate, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
        assert totals[0] == pytest.approx(-(dfix * temp)[~fixed].sum(), rel=1e-12)
        assert totals[3] == pytest.approx((outflow * temp)[~fixed].sum(), rel=1e-12)
    finally:
        numba.set_num_threads(before)
