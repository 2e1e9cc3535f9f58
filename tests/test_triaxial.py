"""Rigid-wall triaxial cell and the drained triaxial test."""
import csv

import h5py
import numpy as np
import pytest

from dem_core import Material, Scene
from dem_core.packing import random_cloud
from dem_core.preparation import isotropic_compression
from dem_core.triaxial import TriaxialCell, set_friction, triaxial_test

YOUNG, DENSITY = 1e7, 2600.0
SIGMA3 = 1e4   # [Pa]


def _box_sample(n, side, friction, seed):
    c, r = random_cloud((0, 0, 0), (side,) * 3, n=n, radius_range=(0.8e-3, 1.2e-3), seed=seed)
    grain = Material(young=YOUNG, poisson=0.3, density=DENSITY, friction=friction, name="grain")
    wall = Material(young=YOUNG, poisson=0.3, density=DENSITY, friction=0.0, name="wall")
    s = Scene(gravity=(0, 0, 0), damping=0.2)
    s.add_spheres(c, r, grain)
    s.add_box((0, 0, 0), (side,) * 3, wall)
    return s


@pytest.fixture(scope="module")
def small():
    s = _box_sample(300, 0.0158, 0.3, seed=5)
    isotropic_compression(s, SIGMA3, max_steps=100_000, progress=False)
    return s


def test_per_axis_servo_reaches_and_holds_anisotropic_targets(small):
    """Three different stress targets, each reached within 1 % and held (means over 100 steps)."""
    import copy

    s = copy.deepcopy(small)
    cell = TriaxialCell(s)
    targets = np.array([-1.0e4, -1.2e4, -1.4e4])    # sin(phi_mobilised) = 0.17: far from failure
    for a in range(3):
        cell.set_stress(a, targets[a])
    for _ in range(100):                 # reach
        cell.step(100)
        err = np.abs(cell.mean_stress() / targets - 1.0)
        if err.max() < 0.01:
            break
    assert err.max() < 0.01, err
    held = []
    for _ in range(10):                  # hold
        cell.step(100)
        held.append(np.abs(cell.mean_stress() / targets - 1.0).max())
    assert max(held) < 0.01, held
    assert np.all(s.walls.velocity == 0.0)     # walls stop when step() returns
    st = cell.state()
    assert st["strain"][2] < st["strain"][1] < st["strain"][0] and 0.3 < st["porosity"] < 0.5


def test_strain_rate_axis_moves_walls_exactly(small):
    """A strain-rate axis changes its length by rate * L * t (walls at -rate L / 2 each)."""
    import copy

    s = copy.deepcopy(small)
    cell = TriaxialCell(s)
    rate = -0.5
    cell.set_strain_rate(0, rate)
    cell.set_stress(1, -SIGMA3)
    cell.set_stress(2, -SIGMA3)
    length0 = cell.size()[0]
    dt = s._default_dt()
    cell.step(10, dt)
    # each step the walls move by v dt with v = -rate L_current / 2 (servo_every = 10: L of the update)
    assert cell.size()[0] == pytest.approx(length0 * (1 + rate * 10 * dt), rel=1e-9)


def test_triaxial_test_writes_outputs(tmp_path):
    """Short run of the helper: CSV, HDF5 and PNG written with the recorded columns."""
    s = _box_sample(300, 0.0158, 0.1, seed=6)
    out = triaxial_test(s, SIGMA3, friction=0.5, axial_strain=0.01, inertial_number=2e-3,
                        record_every=100, output=str(tmp_path / "tri"))
    files = out["files"]
    with open(files["csv"]) as f:
        rows = list(csv.reader(f))
    assert rows[0][:4] == ["step", "time", "axial_strain", "volumetric_strain"]
    assert len(rows) - 1 == len(out["path"]["q"]) >= 3
    assert float(rows[-1][2]) >= 0.01
    with h5py.File(files["hdf5"]) as f:
        np.testing.assert_allclose(f["q"][:], out["path"]["q"])
    with open(files["png"], "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    assert out["peak_q"] > 0 and out["consolidation"]["converged"]
    assert s.materials[s.particles.material[0]].friction == 0.5


def test_triaxial_png_leaves_the_matplotlib_backend_alone(tmp_path, monkeypatch):
    """Writing the PNG uses its own Agg canvas: the process's backend is the same afterwards."""
    import matplotlib

    from dem_core.triaxial import _write_outputs

    monkeypatch.setitem(matplotlib.rcParams, "backend", "svg")   # a backend that is not Agg
    before = matplotlib.get_backend()
    columns = {"axial_strain": [0.0, 0.01], "q": [0.0, 1e3], "volumetric_strain": [0.0, -1e-3]}
    summary = {"confining_pressure": SIGMA3, "peak_friction_angle_deg": 20.0}
    files = _write_outputs(str(tmp_path / "tri"), columns, summary)
    assert matplotlib.get_backend() == before == "svg"
    with open(files["png"], "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_dense_triaxial_friction_and_dilatancy_in_published_range(tmp_path):
    r"""Drained triaxial compression of ~1000 dense polydisperse spheres, mu = 0.5.

    Sample: random cloud, r in [0.8, 1.2] mm (1:1.5), compacted frictionless to
    sigma3 = 10 kPa (sigma3 / E = 1e-3) between frictionless walls (porosity
    ~0.41 including the wall layers), then sheared with mu = 0.5 at an inertial
    number 3e-4 (quasi-static, GDR MiDi 2004).

    Reference range: DEM triaxial tests on dense random packings of frictional
    spheres without rolling resistance at mu ~ 0.5 report peak friction angles
    of about 25°–35° and dilatancy angles at peak of about 5°–20°
    (Thornton 2000, Géotechnique 50(1) 43–53; Goncu & Luding 2013, Acta
    Geotechnica 8, 629–643; Huang, Hanley, O'Sullivan & Kwok 2014, Int. J.
    Numer. Anal. Meth. Geomech. 38, 1276–1297). Accepted here: phi_peak in
    [24°, 38°], psi in [3°, 25°] (a 1000-sphere sample with wall layers scatters
    by a few degrees). The servo holds sigma3 within 1 % (record means over
    200 steps) after 0.5 % axial strain.
    """
    s = _box_sample(1000, 0.0237, 0.0, seed=4)
    out = triaxial_test(s, SIGMA3, friction=0.5, axial_strain=0.05, inertial_number=3e-4, record_every=200,
                        output=str(tmp_path / "dense"))
    phi = out["peak_friction_angle_deg"]
    psi = out["max_dilatancy_angle_deg"]
    assert 24.0 <= phi <= 38.0, phi
    assert 3.0 <= psi <= 25.0, psi
    assert out["sigma3_max_relative_error"] <= 0.01, out["sigma3_max_relative_error"]
    ev = np.asarray(out["path"]["volumetric_strain"])
    assert ev.max() > 0 and ev[-1] < 0          # contraction first, then dilation (dense)
    assert out["final_porosity"] > out["initial_porosity"]


def test_bad_triaxial_input(small):
    cell = TriaxialCell(small)
    with pytest.raises(ValueError, match="tension positive"):
        cell.set_stress(0, 1e4)
    with pytest.raises(ValueError, match="axis"):
        cell.set_stress(3, -1e4)
    with pytest.raises(ValueError, match="strain rate"):
        cell.set_strain_rate(0, float("nan"))
    with pytest.raises(ValueError, match="compression positive"):
        triaxial_test(small, -1e4)
    with pytest.raises(TypeError):
        triaxial_test(small, "1e4")
    with pytest.raises(ValueError, match="axial_strain"):
        triaxial_test(small, 1e4, axial_strain=0.9)
    with pytest.raises(ValueError, match="friction"):
        set_friction(small, -0.1)
    with pytest.raises(ValueError, match="gain"):
        TriaxialCell(small, gain=2.0)
    no_box = Scene(gravity=(0, 0, 0))
    no_box.add_spheres([[0, 0, 0]], 1e-3, Material(young=1e7, poisson=0.3, density=2600.0, friction=0.5))
    with pytest.raises(ValueError, match="no box"):
        TriaxialCell(no_box)
    heavy = Scene()
    heavy.add_spheres([[0.5, 0.5, 0.5]], 0.1, Material(young=1e7, poisson=0.3, density=2600.0, friction=0.5))
    heavy.add_box((0, 0, 0), (1, 1, 1), Material(young=1e7, poisson=0.3, density=2600.0, friction=0.5))
    with pytest.raises(ValueError, match="gravity"):
        triaxial_test(heavy, 1e4)


class _Stop(Exception):
    pass


def _intercept(monkeypatch, seen):
    """triaxial_test with a stand-in consolidation (records its kwargs, leaves the spheres
    moving) stopped at the first servo set-up of the shear."""
    import dem_core.triaxial as triaxial

    def consolidation(scene, pressure, **kwargs):
        seen["consolidation"] = kwargs
        scene.particles.velocity[:] = 1e-3
        scene.particles.angular_velocity[:] = 0.5
        return {}

    def stop(self, axis, rate):
        seen["velocity"] = self.scene.particles.velocity.copy()
        seen["angular_velocity"] = self.scene.particles.angular_velocity.copy()
        raise _Stop

    monkeypatch.setattr(triaxial, "isotropic_compression", consolidation)
    monkeypatch.setattr(triaxial.TriaxialCell, "set_strain_rate", stop)


def test_triaxial_consolidation_uses_the_gain(small, monkeypatch):
    """The gain passed to triaxial_test reaches the consolidation servo."""
    import copy

    seen = {}
    _intercept(monkeypatch, seen)
    with pytest.raises(_Stop):
        triaxial_test(copy.deepcopy(small), SIGMA3, gain=0.8)
    assert seen["consolidation"]["gain"] == 0.8


@pytest.mark.parametrize("zero", [False, True])
def test_triaxial_shears_the_consolidated_state_unless_asked_to_zero_velocities(small, monkeypatch, zero):
    """Velocities after consolidation reach the shear unchanged; zero_velocities=True zeroes them."""
    import copy

    seen = {}
    _intercept(monkeypatch, seen)
    with pytest.raises(_Stop):
        triaxial_test(copy.deepcopy(small), SIGMA3, zero_velocities=zero)
    assert np.all(seen["velocity"] == (0.0 if zero else 1e-3))
    assert np.all(seen["angular_velocity"] == (0.0 if zero else 0.5))


def test_triaxial_strain_rate_ramp(small):
    """With a ramp over the axial strain e_r, the rate rises linearly in time over
    T = 2 e_r / rate, so the axial strain is e_r (t / T)^2 during the ramp (checked at T/2 and
    at T; rel 2 %: the rate acts on the current length and records fall between steps)."""
    import copy

    s = copy.deepcopy(small)
    out = triaxial_test(s, SIGMA3, friction=0.3, axial_strain=0.004, strain_rate=2.0, ramp_strain=0.002,
                        record_every=20, max_steps=20_000)
    t = np.asarray(out["path"]["time"]) - out["path"]["time"][0]
    ea = np.asarray(out["path"]["axial_strain"])
    ramp = 2 * 0.002 / 2.0
    k = int(np.searchsorted(t, ramp))
    assert ea[k] == pytest.approx(0.002 * (t[k] / ramp) ** 2 if t[k] < ramp else 0.002 + 2.0 * (t[k] - ramp),
                                  rel=0.02)
    j = max(1, k // 2)
    assert ea[j] == pytest.approx(0.002 * (t[j] / ramp) ** 2, rel=0.02)
