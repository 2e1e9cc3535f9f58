"""3-D pictures rendered off-screen (multigrain.render, ``multigrain view --screenshot``).

The pictures are checked by their pixels: a picture that is not blank has
many colours; a field drawn with the diverging map ``coolwarm`` shows blue
(low) and red (high) spheres, a uniform colour shows neither. A scalar bar
takes the right-most sixth of the picture, so the spheres are looked for left
of it. Rendering must work headless here: these tests do not skip when
pyvista or the GL libraries are missing (``.ci/run`` installs them), they fail.
"""
import math
import os

import numpy as np
import pytest
from PIL import Image

from dem_core import Material, Scene
from multigrain import render
from multigrain.cli import main

SMALL = dict(window_size=(240, 180), sphere_resolution=8)


def _scene(n_side=3, box=True):
    """``n_side**3`` spheres on a lattice, velocity growing along x (0 .. 1 m/s)."""
    m = Material(1e7, 0.3, 2500.0, 0.5)
    s = Scene(gravity=(0, 0, -9.81))
    r = 1e-3
    g = (np.arange(n_side) + 0.5) * 2.5 * r
    x = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    s.add_spheres(x, r, m)
    if box:
        s.add_box([0, 0, 0], [n_side * 2.5 * r] * 3, m)
    s.particles.velocity[:, 0] = x[:, 0] / x[:, 0].max()
    return s


def _pixels(path, left=0.8):
    """RGB pixels (h, w, 3) of the picture left of the strip of its scalar bar."""
    image = np.asarray(Image.open(path).convert("RGB")).astype(int)
    return image[:, : int(left * image.shape[1])]


def _blue_red(rgb):
    """Fractions of clearly blue and clearly red pixels."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    blue = (b > r + 50) & (b > g + 20)
    red = (r > b + 50) & (r > g + 50)
    return blue.mean(), red.mean()


def test_snapshot_headless_is_not_blank_and_shows_the_colour_map(tmp_path):
    s = _scene()
    out = render.snapshot(s, tmp_path / "v.png", color_by="velocity", cmap="coolwarm", **SMALL)
    assert out == os.fspath(tmp_path / "v.png")
    image = np.asarray(Image.open(out).convert("RGB"))
    assert image.shape == (180, 240, 3)
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 50          # not blank, shaded
    blue, red = _blue_red(_pixels(out))
    assert blue > 0.005 and red > 0.005, (blue, red)                 # low and high spheres
    render.snapshot(s, tmp_path / "plain.png", **SMALL)               # one colour, no bar
    blue, red = _blue_red(_pixels(tmp_path / "plain.png"))
    assert blue < 1e-3 and red < 1e-3, (blue, red)
    assert not [p for p in os.listdir(tmp_path) if ".tmp-" in p]      # atomic: no leftovers


def test_colour_follows_the_field_not_the_geometry(tmp_path):
    """Reversing the field swaps blue and red pixels of the same spheres."""
    s = _scene(box=False)
    speed = np.linalg.norm(s.particles.velocity, axis=1)
    render.snapshot(s, tmp_path / "a.png", color_by=speed, cmap="coolwarm", unit="m/s", **SMALL)
    render.snapshot(s, tmp_path / "b.png", color_by=speed.max() - speed, cmap="coolwarm",
                    **SMALL)
    a, b = _pixels(tmp_path / "a.png"), _pixels(tmp_path / "b.png")
    ra, rb = a[..., 0] > a[..., 2] + 50, b[..., 0] > b[..., 2] + 50
    ba, bb = a[..., 2] > a[..., 0] + 50, b[..., 2] > b[..., 0] + 50
    assert ra.sum() > 100 and bb.sum() > 100
    # where the first picture is red the second is blue (same pixels, outlines aside)
    assert (ra & bb).sum() > 0.8 * ra.sum()
    assert (ba & rb).sum() > 0.8 * ba.sum()


def test_named_fields_and_user_fields(tmp_path):
    s = _scene()
    s.particles.temperature[:] = np.linspace(290.0, 310.0, s.particles.n)
    for field in render.PARTICLE_FIELDS:
        values, title = render._particle_scalars(s, field, None, None)
        assert values.shape == (s.particles.n,) and title
    values, title = render._particle_scalars(s, "temperature", None, None)
    assert title == "temperature [K]"
    np.testing.assert_array_equal(values, s.particles.temperature)
    damage = np.arange(s.particles.n, dtype=float)
    values, title = render._particle_scalars(s, "damage", {"damage": (damage, "-")}, None)
    assert title == "damage [-]"
    np.testing.assert_array_equal(values, damage)
    render.snapshot(s, tmp_path / "t.png", color_by="temperature", **SMALL)
    assert np.ptp(_pixels(tmp_path / "t.png")) > 0


def test_particle_stress_sums_to_the_love_weber_stress():
    """sum_p 3 V_p sigma_p = tr(sum_c f_c x l_c) (Christoffersen et al. 1981).

    Three overlapping spheres without walls, after one step: the per-sphere
    stresses are split over the contact points, their volume-weighted sum is the
    trace of the assembly's Love-Weber stress times its volume. Tolerance 1e-12
    relative: the same sums in another order.
    """
    m = Material(1e7, 0.3, 2500.0, 0.5)
    s = Scene(gravity=(0, 0, 0))
    s.add_spheres([[0, 0, 0], [1.9e-3, 0, 0], [0.9e-3, 1.5e-3, 0.2e-3]], [1e-3, 1e-3, 0.9e-3], m)
    s.run(1, progress=False)
    sigma = render.particle_mean_stress(s)
    assert np.all(sigma < 0)                                         # compressed: negative
    volume = 4.0 / 3.0 * math.pi * s.particles.radius ** 3
    total = float(np.sum(3.0 * volume * sigma))
    love = float(np.trace(s.stress(volume=1.0, kinetic=False)))
    assert love < 0
    assert total == pytest.approx(love, rel=1e-12)


def test_periodic_cell_and_facets_are_drawn(tmp_path):
    """The cell outline (black lines) of a periodic scene and a facet mesh under a
    scene show up: the pictures differ from those without them."""
    from dem_core.cell import PeriodicScene

    m = Material(1e7, 0.3, 2500.0, 0.5)
    p = PeriodicScene(np.diag([6e-3, 6e-3, 6e-3]))
    p.add_spheres([[1.5e-3, 1.5e-3, 1.5e-3], [4e-3, 4e-3, 4e-3]], 1e-3, m)
    render.snapshot(p, tmp_path / "cell.png", color_by="stress", **SMALL)
    rgb = _pixels(tmp_path / "cell.png")
    black = ((rgb.max(axis=2) < 80) & (np.ptp(rgb, axis=2) < 20)).mean()
    assert black > 0.02, black          # the cell's black edges (0.004 without: bar title)
    s = _scene(box=False)
    render.snapshot(s, tmp_path / "no_facets.png", **SMALL)
    s.add_facets([[-2e-3, -2e-3, -1e-3], [1e-2, -2e-3, -1e-3], [-2e-3, 1e-2, -1e-3]],
                 [[0, 1, 2]], m)
    render.snapshot(s, tmp_path / "facets.png", facet_opacity=1.0, **SMALL)
    render.snapshot(s, tmp_path / "hidden.png", facets=False, **SMALL)
    a, b, c = (_pixels(tmp_path / f) for f in ("no_facets.png", "facets.png", "hidden.png"))
    assert np.any(a != b, axis=2).mean() > 0.02
    np.testing.assert_array_equal(a, c)


def test_snapshots_on_the_scene_schedule(tmp_path):
    s = _scene()
    snaps = render.Snapshots(s, tmp_path / "pics", every=3, color_by="velocity", **SMALL)
    s.run(7, progress=False)
    names = sorted(os.listdir(tmp_path / "pics"))
    assert names == ["snapshot_000000.png", "snapshot_000001.png"]
    assert snaps.files == [os.path.join(os.fspath(tmp_path / "pics"), n) for n in names]
    assert snaps.times[1] > snaps.times[0] > 0


def test_snapshots_as_a_coupling_manager_writer(tmp_path):
    from coupling.manager import CouplingManager

    s = _scene()
    manager = CouplingManager([s], [], window=2 * s.max_dt())
    render.Snapshots(s, tmp_path, every=2, manager=manager, prefix="coupled", **SMALL)
    manager.run(n_windows=5, progress=False)
    assert sorted(os.listdir(tmp_path)) == ["coupled_000000.png", "coupled_000001.png"]


def test_network_and_mesh(tmp_path):
    import skfem

    from flow import PoreNetwork

    rng = np.random.default_rng(1)
    lo, hi = np.zeros(3), np.full(3, 4e-3)
    g = (np.arange(3) + 0.5) * 4e-3 / 3
    x = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    x += rng.uniform(-1e-4, 1e-4, x.shape)
    net = PoreNetwork.from_packing(x, np.full(len(x), 5e-4), lo, hi)
    centre = net.geometry["centre"][net.cells]
    pressure = 1e3 * centre[:, 1] / 4e-3
    render.snapshot(None, tmp_path / "net.png", network=net, pressure=pressure,
                    cmap="coolwarm", window_size=(240, 180), pore_size=12)
    blue, red = _blue_red(_pixels(tmp_path / "net.png"))
    assert blue > 1e-3 and red > 1e-3, (blue, red)
    mesh = skfem.MeshTet.init_tensor(*[np.linspace(0, 1, 4)] * 3)
    render.snapshot(mesh, tmp_path / "mesh.png", color_by=mesh.p[0], cmap="coolwarm",
                    window_size=(240, 180))
    blue, red = _blue_red(_pixels(tmp_path / "mesh.png"))
    assert blue > 0.01 and red > 0.01, (blue, red)


def test_cli_view_screenshot_of_a_series_and_a_checkpoint(tmp_path, capsys):
    s = _scene()
    s.write_vtk(tmp_path / "vtk")
    out = tmp_path / "series.png"
    assert main(["view", str(tmp_path / "vtk" / "particles.pvd"), "--screenshot", str(out),
                 "--color-by", "velocity", "--cmap", "coolwarm",
                 "--window-size", "240", "180"]) == 0
    blue, red = _blue_red(_pixels(out))
    assert blue > 0.005 and red > 0.005, (blue, red)
    s.save(tmp_path / "scene.h5")
    out = tmp_path / "checkpoint.png"
    assert main(["view", str(tmp_path / "scene.h5"), "--screenshot", str(out),
                 "--color-by", "height", "--window-size", "240", "180"]) == 0
    assert len(np.unique(_pixels(out).reshape(-1, 3), axis=0)) > 50


def test_offscreen_rendering_works_here():
    """What ``multigrain info`` reports: None means a non-blank picture was rendered."""
    assert render.offscreen_problem() is None
