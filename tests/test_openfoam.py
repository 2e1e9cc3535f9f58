"""OpenFOAM coupling (coupling.openfoam): drag laws, cloud files, and DPMFoam runs.

Tests marked ``needs_openfoam`` run a real DPMFoam (Debian's ``openfoam``
package, which ``.ci/run`` installs); they skip only when OpenFOAM is absent.
"""
import logging
import math
import os

import numpy as np
import pytest

from coupling import CouplingManager
from coupling.openfoam import (OpenFOAMError, OpenFOAMNotFoundError, OpenFOAMParticipant, drag_coefficient,
                               ergun_pressure_gradient, find_project_dir, openfoam_available, run_openfoam)
from coupling.openfoam.lagrangian import read_field, read_positions, write_cloud
from multigrain.validation.openfoam_cases import fixed_bed as _fixed_bed, settling

needs_openfoam = pytest.mark.skipif(not openfoam_available(), reason="OpenFOAM (DPMFoam + WM_PROJECT_DIR) is not "
                                    "installed; CI installs it with apt-get install -y openfoam")

AIR = dict(density=1.2, viscosity=1.8e-5)


# ------------------------------------------------------------------ drag laws (no OpenFOAM)
@pytest.mark.parametrize("eps", [0.4, 0.45, 0.6])
@pytest.mark.parametrize("us", [0.01, 0.1, 0.5])
def test_ergun_wen_yu_sums_to_ergun_gradient(eps, us):
    """(1 - eps)/V_p particles per m^3 at interstitial speed U_s/eps give Ergun's gradient (Ergun 1952).

    Tolerance 1e-12 (the identity is algebraic).
    """
    d = 1e-3
    vp = math.pi / 6 * d ** 3
    u = us / eps
    k = drag_coefficient("ergun_wen_yu", eps, u, d, **AIR)
    assert (1 - eps) / vp * k * u == pytest.approx(ergun_pressure_gradient(us, eps, d, **AIR), rel=1e-12)


@pytest.mark.parametrize("re", [0.1, 10.0, 500.0])
def test_wen_yu_single_particle_is_schiller_naumann(re):
    """eps -> 1: F = C_D rho u^2/2 pi d^2/4 with C_D = 24/Re (1 + 0.15 Re^0.687) (Schiller & Naumann 1933)."""
    d, rho, mu = 1e-3, 1000.0, 1e-3
    u = re * mu / (rho * d)
    cd = 24 / re * (1 + 0.15 * re ** 0.687)
    f = drag_coefficient("wen_yu", 1.0, u, d, rho, mu) * u
    assert f == pytest.approx(cd * 0.5 * rho * u * u * math.pi * d * d / 4, rel=1e-12)


def test_di_felice_voidage_function():
    """K(eps)/K(1) = eps^(1 - chi), chi = 3.7 - 0.65 exp(-(1.5 - log10 Re_s)^2/2), at equal Re_s (Di Felice 1994)."""
    d, rho, mu, eps = 1e-3, 1000.0, 1e-3, 0.6
    re_s = 20.0
    u = re_s * mu / (rho * d * eps)          # interstitial slip giving Re_s = eps Re
    chi = 3.7 - 0.65 * math.exp(-0.5 * (1.5 - math.log10(re_s)) ** 2)
    k = drag_coefficient("di_felice", eps, u, d, rho, mu)
    k1 = drag_coefficient("di_felice", 1.0, re_s * mu / (rho * d), d, rho, mu)
    assert k / k1 == pytest.approx(eps ** (1 - chi), rel=1e-12)
    cd = (0.63 + 4.8 / math.sqrt(re_s)) ** 2   # Dallavalle at eps = 1
    u1 = re_s * mu / (rho * d)
    assert k1 * u1 == pytest.approx(cd * 0.5 * rho * u1 ** 2 * math.pi * d * d / 4, rel=1e-12)


def test_unknown_drag_law_named():
    with pytest.raises(ValueError, match="stokes"):
        drag_coefficient("stokes", 1.0, 1.0, 1e-3, 1.0, 1e-3)


# ------------------------------------------------------------------ cloud files (no OpenFOAM)
def test_cloud_files_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    x = rng.normal(size=(7, 3))
    v = rng.normal(size=(7, 3))
    d = rng.uniform(1e-4, 1e-3, 7)
    os.makedirs(tmp_path / "0.5")
    folder = write_cloud(tmp_path / "0.5", x, v, d)
    pos, cell = read_positions(os.path.join(folder, "positions"))
    assert np.allclose(pos, x, rtol=1e-11, atol=0) and np.all(cell == -1)
    assert np.allclose(read_field(os.path.join(folder, "U")), v, rtol=1e-11, atol=0)
    assert np.allclose(read_field(os.path.join(folder, "d")), d, rtol=1e-11, atol=0)
    props = (tmp_path / "0.5" / "uniform" / "lagrangian" / "kinematicCloud" / "cloudProperties").read_text()
    assert "geometry        positions;" in props


def test_positions_parser_reads_openfoam_layout_and_rejects_bad_counts(tmp_path):
    text = """/* header */
FoamFile { version 2.0; format ascii; class Cloud<basicKinematicParcel>; object positions; }
// comment
3
(
(0.1 -2e-3 3) 5
(1.5e+1 .25 -0) 7
(0 0 0) -1
)
"""
    path = tmp_path / "positions"
    path.write_text(text)
    pos, cell = read_positions(path)
    assert np.array_equal(pos, [[0.1, -2e-3, 3], [15, 0.25, 0], [0, 0, 0]])
    assert cell.tolist() == [5, 7, -1]
    path.write_text(text.replace("\n3\n", "\n4\n"))
    with pytest.raises(ValueError, match="declares 4 positions but holds 3"):
        read_positions(path)


# ------------------------------------------------------------------ missing OpenFOAM
def test_missing_openfoam_is_a_clear_error(tmp_path):
    with pytest.raises(OpenFOAMNotFoundError, match="etc/controlDict"):
        find_project_dir(str(tmp_path))
    with pytest.raises(OpenFOAMNotFoundError, match="NoSuchFoam.*not found on PATH"):
        run_openfoam(tmp_path, "NoSuchFoam")
    with pytest.raises(OpenFOAMNotFoundError):
        OpenFOAMParticipant(tmp_path / "case", 1, box=((0, 0, 0), (1, 1, 1)), cells=(1, 1, 1),
                            project_dir=str(tmp_path))


# ------------------------------------------------------------------ real OpenFOAM

@needs_openfoam
@pytest.mark.parametrize("dp", [20.0, 80.0, 200.0])
def test_fixed_bed_pressure_drop_vs_ergun(tmp_path, dp):
    """Air through a fixed bed of 1 mm spheres (eps = 0.45): Delta p within 5 % of Ergun (1952) at the
    measured superficial velocity, and the fluid force on the particles = Delta p x area within 1 %.

    The bed fills the column (2 x 2 x 6 cells of 1 cm, slip walls), driven by the inlet pressure;
    U_s is the interstitial velocity x fluid fraction read back from OpenFOAM.
    """
    d, h, nz = 1e-3, 0.01, 6
    x, eps = _fixed_bed(d, 0.45, h, nz)
    of = OpenFOAMParticipant(tmp_path / "bed", len(x), box=((0, 0, 0), (2 * h, 2 * h, nz * h)), cells=(2, 2, nz),
                             inlet_pressure=dp, cfd_dt=1e-3, gravity=(0, 0, -9.81), **AIR)
    of.exchange.write("position", x)
    of.exchange.write("radius", np.full(len(x), d / 2))
    of.step(0.03)
    alpha = of.exchange.read("porosity")
    assert np.allclose(alpha, eps, rtol=1e-9)
    us = float(np.mean(of.exchange.read("fluid_velocity")[:, 2] * alpha))
    ergun = ergun_pressure_gradient(us, eps, d, **AIR) * nz * h
    assert ergun == pytest.approx(dp, rel=0.05)
    drag = of.exchange.read("drag_force").sum(axis=0)
    area = (2 * h) ** 2
    assert drag[2] == pytest.approx(dp * area, rel=0.01)
    assert np.abs(drag[:2]).max() < 1e-6 * drag[2]
    # buoyancy: rho_f V_p g per particle, upwards
    buoy = of.exchange.read("pressure_gradient_force")[:, 2]
    assert np.allclose(buoy, AIR["density"] * math.pi / 6 * d ** 3 * 9.81, rtol=1e-12)
    # hydrostatic pressure added: the bottom cells are rho g H + dp above the outlet
    p = of.exchange.read("pressure")
    assert p.max() - 101325.0 == pytest.approx(dp * (1 - 0.5 / nz) + AIR["density"] * 9.81 * (nz - 0.5) * h,
                                               rel=0.01)


def _settling(tmp_path, law, windows, **kw):
    """The settling bead of :func:`multigrain.validation.openfoam_cases.settling`."""
    return settling(tmp_path, law, windows, **kw)


@needs_openfoam
@pytest.mark.parametrize("law", ["wen_yu", "di_felice"])
def test_single_particle_terminal_velocity_vs_drag_law(tmp_path, law):
    """A 0.5 mm glass bead settling in water (Re ~ 35) reaches the drag law's terminal velocity within 3 %.

    DEM (sub-cycled, ~20 steps per 4 ms window) and DPMFoam through the CouplingManager, two-way
    coupled; cells 40 x the diameter so the bead's own wake in its cell stays small. After 16 windows
    (5 relaxation times) the transient is below 0.1 %.
    """
    scene, of, vt = _settling(tmp_path, law, 16)
    assert scene.step_count > 16 * 10  # sub-cycling: ~20 DEM steps per window
    assert -scene.particles.velocity[0, 2] == pytest.approx(vt, rel=0.03)
    assert of.timing["windows"] == 16


@needs_openfoam
def test_particle_leaving_the_mesh_is_dropped_and_logged(tmp_path, caplog):
    of = OpenFOAMParticipant(tmp_path / "c", 3, box=((0, 0, 0), (0.01, 0.01, 0.02)), cells=(1, 1, 2), **AIR)
    of.exchange.write("position", [[0.005, 0.005, 0.005], [0.005, 0.005, 0.03], [-1.0, 0.0, 0.0]])
    of.exchange.write("velocity", [[0.0, 0.0, -0.1]] * 3)
    of.exchange.write("radius", np.full(3, 5e-4))
    with caplog.at_level(logging.WARNING, logger="coupling.openfoam"):
        of.step(0.002)
    assert "2 particle(s) outside the mesh" in caplog.text
    assert of.exchange.read("inside").tolist() == [1.0, 0.0, 0.0]
    f = of.exchange.read("fluid_force")
    assert np.all(f[1:] == 0) and f[0, 2] > 0  # falling through still air: drag and buoyancy upwards
    assert of.dropped[0][1].tolist() == [1, 2]


@needs_openfoam
def test_solver_crash_raises_with_log_and_rolls_back(tmp_path):
    of = OpenFOAMParticipant(tmp_path / "c", 1, box=((0, 0, 0), (0.01, 0.01, 0.02)), cells=(1, 1, 2), **AIR)
    of.exchange.write("position", [[0.005, 0.005, 0.005]])
    of.exchange.write("radius", [5e-4])
    of.step(0.002)
    before = sorted(os.listdir(of.case))
    schemes = os.path.join(of.case, "system", "fvSchemes")
    with open(schemes) as f:
        text = f.read()
    with open(schemes, "w") as f:
        f.write(text.replace("div(alphaPhi.air,U.air) Gauss linearUpwindV grad(U.air);", ""))
    with pytest.raises(OpenFOAMError, match="FOAM FATAL") as info:
        of.step(0.002)
    assert "div(alphaPhi.air,U.air)" in str(info.value)
    assert sorted(os.listdir(of.case)) == before and of.time == pytest.approx(0.002)
    with open(schemes, "w") as f:
        f.write(text)
    of.step(0.002)  # the case is still usable
    assert of.time == pytest.approx(0.004)


@needs_openfoam
def test_timeout_is_an_error(tmp_path):
    of = OpenFOAMParticipant(tmp_path / "c", 1, box=((0, 0, 0), (0.01, 0.01, 0.02)), cells=(1, 1, 2), **AIR)
    of.timeout = 1e-3
    with pytest.raises(OpenFOAMError, match="did not finish within"):
        of.step(0.002)


@needs_openfoam
def test_binary_format_pruning_foam_file_and_state_round_trip(tmp_path):
    """Binary OpenFOAM output is read back; old time folders are pruned; a reloaded window repeats exactly."""
    x, _ = _fixed_bed(1e-3, 0.6, 0.01, 2)
    results = {}
    for fmt in ("ascii", "binary"):
        of = OpenFOAMParticipant(tmp_path / fmt, len(x), box=((0, 0, 0), (0.02, 0.02, 0.02)), cells=(2, 2, 2),
                                 inlet_velocity=(0, 0, 0.2), write_format=fmt, keep_times=1, **AIR)
        of.exchange.write("position", x)
        of.exchange.write("radius", np.full(len(x), 5e-4))
        for _ in range(3):
            of.step(0.002)
        names = sorted(n for n in os.listdir(of.case) if n[0].isdigit())
        assert names == ["0", "0.006"]
        assert os.path.exists(os.path.join(of.case, f"{fmt}.foam"))
        state = of.save_state()
        of.step(0.002)
        first = of.exchange.read("fluid_force")
        of.load_state(state)
        assert of.time == pytest.approx(0.006)
        of.step(0.002)
        assert np.array_equal(of.exchange.read("fluid_force"), first)
        results[fmt] = first
    assert np.allclose(results["binary"], results["ascii"], rtol=1e-9, atol=1e-15)


@pytest.fixture(scope="module")
def deposited_column(tmp_path_factory):
    """1500 glass beads (d = 1 mm) settled in a 12 x 12 mm column, saved for the fluidisation runs."""
    from dem_core import Material, Scene
    from dem_core.packing import random_cloud
    from dem_core.preparation import gravity_deposition

    if not openfoam_available():
        pytest.skip("OpenFOAM (DPMFoam + WM_PROJECT_DIR) is not installed")
    d, side, height, n = 1e-3, 0.012, 0.048, 1500
    glass = Material(5e6, 0.25, 2500.0, 0.3, law="linear")
    wall = Material(5e6, 0.25, 2500.0, 0.0, law="linear")
    centers, radii = random_cloud(np.zeros(3), np.array([side, side, 0.04]), n=n, radius=d / 2, seed=3)
    scene = Scene(gravity=(0.0, 0.0, -9.81), damping=0.5)
    scene.add_spheres(centers, radii, glass)
    scene.add_box(np.zeros(3), np.array([side, side, height]), wall)
    summary = gravity_deposition(scene, max_steps=150_000, progress=False)
    scene.damping = 0.0
    path = str(tmp_path_factory.mktemp("column") / "bed.h5")
    scene.save(path)
    eps = 1 - n * math.pi / 6 * d ** 3 / (side * side * summary["bed_height"])
    return path, eps, (side, height)


@needs_openfoam
@pytest.mark.slow
@pytest.mark.parametrize("factor", [0.9, 1.1])
def test_bed_lifts_at_ergun_minimum_fluidisation_velocity(tmp_path, deposited_column, factor):
    """Air fed at 0.9 U_mf leaves the bed in place; at 1.1 U_mf it lifts (U_mf from Ergun, Gidaspow 1994).

    U_mf solves Ergun's gradient = (1 - eps)(rho_p - rho_f) g with the settled bed's mean porosity;
    the CFD has one cell across the column (24 rows of 2 mm) so the cell porosity is the section
    average. Lifting: the 95th percentile of the particle heights rises by more than 1.5 d within
    0.1 s; staying: by less than 0.3 d, with the fluid force carrying 0.8-1.0 of the buoyant weight.
    Together: the bed lifts at U_mf within 10 %.
    """
    from coupling.openfoam import ergun_minimum_fluidisation_velocity
    from dem_core import Scene

    path, eps, (side, height) = deposited_column
    scene = Scene.load(path)
    d, rp = 1e-3, 2500.0
    u_mf = ergun_minimum_fluidisation_velocity(eps, d, rp, AIR["density"], AIR["viscosity"])
    of = OpenFOAMParticipant(tmp_path / "fl", scene.particles.n, box=((0, 0, 0), (side, side, height)),
                             cells=(1, 1, 24), inlet_velocity=(0, 0, factor * u_mf), cfd_dt=5e-4, **AIR)
    couplings = [("dem", "position", "openfoam", "position"), ("dem", "velocity", "openfoam", "velocity"),
                 ("dem", "radius", "openfoam", "radius"), ("openfoam", "fluid_force", "dem", "external_force")]
    m = CouplingManager([scene, of], couplings, window=2e-3)
    weight = scene.particles.n * math.pi / 6 * d ** 3 * (rp - AIR["density"]) * 9.81
    top0 = np.percentile(scene.particles.position[:, 2], 95)
    rise, carried = [], []
    for _ in range(5):
        m.run(n_windows=10, progress=False)
        rise.append(np.percentile(scene.particles.position[:, 2], 95) - top0)
        carried.append(of.exchange.read("fluid_force")[:, 2].sum() / weight)
    assert of.exchange.read("inside").all()
    if factor < 1:
        assert max(rise) < 0.3 * d
        assert 0.8 < np.mean(carried) < 1.0
    else:
        assert max(rise) > 1.5 * d


@needs_openfoam
def test_users_existing_case_is_driven_as_is(tmp_path):
    """A DPMFoam case made elsewhere (here by the template writer, without a mesh) is meshed and run."""
    from coupling.openfoam import write_template_case

    case = tmp_path / "mine"
    write_template_case(case, (0, 0, 0), (0.01, 0.01, 0.02), (1, 1, 2), inlet_velocity=(0, 0, 0.1), **AIR)
    of = OpenFOAMParticipant(case, 1, **AIR)
    assert of.n_cells == 2 and os.path.isdir(case / "constant" / "polyMesh")
    of.exchange.write("position", [[0.005, 0.005, 0.015]])
    of.exchange.write("radius", [5e-4])
    of.step(0.002)
    # still air pushed upwards at 0.1 m/s: the drag on the bead points up
    assert of.exchange.read("drag_force")[0, 2] > 0
    with pytest.raises(ValueError, match="not a DPMFoam case"):
        OpenFOAMParticipant(tmp_path, 1)


@pytest.mark.parametrize("kwargs, match", [
    (dict(n_particles=-1), "n_particles"),
    (dict(drag="stokes"), "stokes"),
    (dict(write_format="hdf5"), "write_format"),
    (dict(side_walls="sticky"), "side_walls"),
    (dict(flow_axis=3), "flow_axis"),
    (dict(keep_times=0), "keep_times"),
], ids=["n_particles", "drag", "write_format", "side_walls", "flow_axis", "keep_times"])
def test_bad_parameters_are_named(tmp_path, kwargs, match):
    args = dict(n_particles=1, box=((0, 0, 0), (1, 1, 1)), cells=(1, 1, 1))
    args.update(kwargs)
    n = args.pop("n_particles")
    with pytest.raises(ValueError, match=match):
        OpenFOAMParticipant(tmp_path / "c", n, **args)


@needs_openfoam
@pytest.mark.parametrize("kwargs, match", [
    (dict(box=((0, 0, 0), (1, -1, 1))), "lo < hi"),
    (dict(cells=(1, 0, 1)), "cells"),
    (dict(box=None), "both box and cells"),
    (dict(density=-1.0), "density"),
    (dict(cfd_dt=float("nan")), "cfd_dt"),
], ids=["box", "cells", "box_without_cells", "density", "cfd_dt"])
def test_bad_case_parameters_are_named(tmp_path, kwargs, match):
    args = dict(box=((0, 0, 0), (1, 1, 1)), cells=(1, 1, 1))
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        OpenFOAMParticipant(tmp_path / "c", 1, **args)


@needs_openfoam
def test_existing_case_folder_is_not_overwritten_silently(tmp_path):
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "keep.txt").write_text("user data")
    with pytest.raises(ValueError, match="overwrite=True"):
        OpenFOAMParticipant(tmp_path / "c", 1, box=((0, 0, 0), (1, 1, 1)), cells=(1, 1, 1))
    assert (tmp_path / "c" / "keep.txt").exists()
