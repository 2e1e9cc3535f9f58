r"""Thermo-hydro-mechanical coupling through the coupling manager: the DEM, a transient
(compressible) flow participant and the heat network, meeting only through routes.

Set-up (every test): 27 spheres of radius 1 mm on a jittered 3 x 3 x 3 lattice in a
rigid walled box, slightly overlapping (the DEM settles them first), water of bulk
modulus :math:`K_f = 2.2` GPa and expansion :math:`\beta_f = 2.1\times10^{-4}` 1/K in a
sealed pore network (no face condition), grains with linear expansion
:math:`\alpha = 10^{-5}` 1/K. Particles and pores are heated by sources proportional to
their heat capacities, so every node warms by the same :math:`\Delta T` (uniform
temperature, no conduction).

Reference: undrained thermal pressurisation of a rigid box. The fluid expands by
:math:`\beta_f \Delta T V_f` and the grains take :math:`3\alpha\Delta T V_s` of the void;
with the fluid compressibility :math:`\Delta p = K_f \Delta V / V_f`,

.. math:: \Delta p = K_f\,\Delta T\,\big(\beta_f + 3\alpha (1 - n)/n\big),

:math:`n = V_f / (V_f + V_s)` the network porosity (e.g. McTigue 1986, J. Geophys. Res.
91:9533, for the undrained limit; the rigid box and incompressible grains make the
skeleton terms vanish). The pressure is uniform to a few 1e-6 (pressure diffusion over
a few millimetres of a water-saturated packing takes microseconds), and rearranging
spheres in a rigid box leaves the total void unchanged, so the DEM's pore volume rates
are not routed to the flow (the velocity of a window end would stand for the whole
window, a window-size effect of the rate coupling that these tests are not about).
"""
import warnings

import numpy as np
import pytest

from coupling import CouplingManager
from coupling.io.checkpoint import check_tree, read_checkpoint, write_checkpoint
from dem_core import Material, Scene
from flow import FlowParticipant
from thermal import Fluid, ThermalParticipant, routes_with_dem, routes_with_flow
from thermal.participant import FLOW_FIELDS

R = 1e-3
KF, ALPHA, BETA, DTEMP = 2.2e9, 1e-5, 2.1e-4, 2.0
K_DEM = 2                      # DEM steps per small window
SPLIT = 64                     # small windows per window W


def _packing():
    rng = np.random.default_rng(5)
    g = R + 1.96 * R * np.arange(3)
    c = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    c += rng.uniform(-0.03 * R, 0.03 * R, c.shape)       # no co-spherical sets
    return c, np.full(len(c), R), np.zeros(3), np.full(3, 5.92 * R)


def _routes():
    return ([("dem", "position", "flow", "position"),
             ("flow", "fluid_force", "dem", "external_force")]
            + routes_with_flow() + routes_with_dem(temperature=False))


def _build():
    """DEM settled in its box, flow (sealed, transient) and heat; one small serial
    window builds the network and hands it to the thermal participant. Returns the
    participants and the window W [s]."""
    c, r, lo, hi = _packing()
    grain = Material(young=5e6, poisson=0.25, density=2600.0, friction=0.3)
    dem = Scene(gravity=(0, 0, 0), damping=0.7)
    dem.add_spheres(c, r, grain)
    dem.add_box(lo, hi, grain)
    dem.dt = 0.5 * dem.critical_dt()
    dem.run(1000, progress=False)
    x = dem.exchange.read("position")
    flow = FlowParticipant(x, r, lo, hi, bulk_modulus=KF, displacement_tolerance=float("inf"))
    heat = ThermalParticipant(x, r, lo, hi, density=2600.0, heat_capacity=800.0,
                              conductivity=2.0, temperature=300.0, expansion=ALPHA,
                              fluid=Fluid(expansion=BETA), contacts="exchange",
                              scheme="implicit")
    window = SPLIT * K_DEM * dem.dt
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")             # porosity warning of a small packing
        CouplingManager([dem, flow, heat], _routes(), window=window / SPLIT,
                        substeps={"dem": K_DEM}).run(n_windows=1, progress=False)
    assert heat.network_version == flow.network_version == 1
    return dem, flow, heat, window


def _heat(heat, duration):
    """Sources warming every particle and pore by DTEMP over ``duration`` [s]."""
    heat.exchange.write("heat_source", heat.capacity_particles * DTEMP / duration)
    heat.exchange.write("pore_heat_source", heat.pore_heat_capacity() * DTEMP / duration)


def _undrained(heat):
    n = heat.pores.porosity
    return KF * DTEMP * (BETA + 3 * ALPHA * (1 - n) / n)


@pytest.mark.slow
def test_implicit_window_matches_explicit_small_windows_and_undrained_pressure():
    r"""Heating over 5 windows W: an implicit coupling (serial-implicit, Aitken, tol
    1e-10) against the explicit serial run at W/64.

    The implicit window iterates the backward routes (thermal volume and radii, fluid
    forces): the flow must receive the volume of the window being computed, exactly
    once. Tolerances: the explicit run hands the volume over one small window late,
    so its pressure at the end of heating lacks 1/320 of the rise (0.3 %): pressures
    agree within 1 % of each other and of :math:`\Delta p`; the implicit one, which
    has no lag, within 1e-3 of :math:`\Delta p` (it matches to about 1e-5). Temperatures
    follow the imposed sources; only the advection of the small internal fluxes of the
    sealed network differs (by the lag): 1e-4 K on particles, 2e-3 K on pores (0.1 %
    of the rise; observed 1e-6 and 5e-4 K). The residual of the manager is over the
    floating-point iterated values (the radii dominate the norm; the integer network
    version is not relaxed): 1e-10 resolves the radius change of a window (2e-8 m)
    and the fluid forces; the volume handed to the flow
    agrees with the thermal one to 1e-4 per pore at convergence (checked; observed
    4e-5).
    """
    n_heat = 5
    results = {}
    for scheme in ("serial", "implicit"):
        dem, flow, heat, w = _build()
        if scheme == "serial":
            m = CouplingManager([dem, flow, heat], _routes(), window=w / SPLIT,
                                substeps={"dem": K_DEM})
            n_windows = n_heat * SPLIT
        else:
            m = CouplingManager([dem, flow, heat], _routes(), window=w, scheme="implicit",
                                tol=1e-10, max_iterations=30, on_nonconvergence="raise",
                                substeps={"dem": K_DEM * SPLIT})
            n_windows = n_heat
        _heat(heat, n_heat * w)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m.run(n_windows=n_windows, progress=False)
        results[scheme] = dict(p=flow.solver.mean_pressure(), t=heat.temperature.copy(),
                               tf=heat.pore_temperature.copy(), m=m,
                               expected=_undrained(heat), flow=flow, heat=heat)
    ex, im = results["serial"], results["implicit"]
    assert all(e["iterations"] > 1 and e["converged"] for e in im["m"].convergence)
    assert len(im["m"].convergence) == n_heat
    written = im["flow"].exchange.array("fluid_volume_added")
    np.testing.assert_allclose(written, im["heat"].exchange.read("fluid_volume_added"),
                               rtol=1e-4)
    expected = ex["expected"]
    assert im["expected"] == expected                    # the same network in both runs
    assert im["p"] == pytest.approx(expected, rel=1e-3)
    assert ex["p"] == pytest.approx(expected, rel=0.01)
    assert im["p"] == pytest.approx(ex["p"], rel=0.01)
    assert np.abs(im["t"] - 300.0 - DTEMP).max() < 1e-4
    assert np.abs(im["t"] - ex["t"]).max() < 1e-4
    assert np.abs(im["tf"] - ex["tf"]).max() < 2e-3


def _fields(participants):
    """Every readable exchange field, and the flow fields stored by the thermal one."""
    out = {}
    for p in participants:
        for name, f in p.exchange.fields.items():
            if "r" in f.access:
                out[f"{p.name}.{name}"] = p.exchange.read(name)
    heat = participants[-1]
    for name in FLOW_FIELDS:
        out[f"{heat.name}.written.{name}"] = heat.exchange.array(name).copy()
    flow = participants[1]
    out["flow.pressure"] = flow.pressure.copy()
    out["flow.written.fluid_volume_added"] = flow.exchange.array("fluid_volume_added").copy()
    out["thermal.pore_temperature"] = heat.pore_temperature.copy()
    return out


def test_checkpoint_mid_pressurisation_continues_bit_for_bit(tmp_path):
    r"""A coupled checkpoint after window 5 of 10 during heating (the thermal volume of
    the last window written but not yet applied by the flow), restored into freshly
    built participants, continues bit for bit: every exchange field, the pressures and
    the temperatures equal those of the uninterrupted run. The pressure reached 9/10 of
    :math:`\Delta p` (the explicit hand-over lags one window; within 1e-3, as above)."""
    path = tmp_path / "thm_checkpoint"

    def manager(parts, w):
        return CouplingManager(list(parts), _routes(), window=w, substeps={"dem": K_DEM * 8})

    dem, flow, heat, w = _build()
    m = manager((dem, flow, heat), w / 8)
    _heat(heat, 10 * w / 8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m.run(n_windows=5, progress=False)
        m.checkpoint(path)
        pending = heat.exchange.read("fluid_volume_added") - flow.exchange.array(
            "fluid_volume_added")
        m.run(n_windows=5, progress=False)
    assert np.abs(pending).max() > 0.0          # a volume in transit at the checkpoint
    reference = _fields((dem, flow, heat))
    # explicit serial: the flow applies the thermal volume one window late, 9 of 10
    assert flow.solver.mean_pressure() == pytest.approx(0.9 * _undrained(heat), rel=1e-3)

    parts = _build()[:3]
    m = manager(parts, w / 8)
    m.restore(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m.run(n_windows=5, progress=False)
    again = _fields(parts)
    assert again.keys() == reference.keys()
    for key, value in reference.items():
        assert np.array_equal(again[key], value), key


def test_thermal_state_is_a_tree_and_continues_bit_for_bit_from_hdf5(tmp_path):
    """The thermal participant's state (with its network, pressure and cumulative
    volume) is a state tree; written to HDF5, read back and loaded into a fresh
    participant it continues bit for bit."""
    dem, flow, heat, w = _build()
    _heat(heat, 10 * w)
    flow.step(w)
    for name in FLOW_FIELDS:
        heat.exchange.write(name, flow.exchange.read(name))
    heat.step(w)
    state = heat.save_state()
    check_tree(state)
    write_checkpoint(tmp_path / "thermal.h5", state, kind="thermal")
    fresh = _build()[2]
    fresh.load_state(read_checkpoint(tmp_path / "thermal.h5", kind="thermal"))
    for p in (heat, fresh):
        p.step(w)
        p.step(w)
    for name in ("temperature", "pore_temperature", "radius", "fluid_volume_added",
                 "fluid_volume_source", "fluid_volume_version"):
        assert np.array_equal(fresh.exchange.read(name), heat.exchange.read(name)), name
    assert heat.exchange.read("fluid_volume_added").sum() > 0.0
    assert fresh.energy() == heat.energy()
