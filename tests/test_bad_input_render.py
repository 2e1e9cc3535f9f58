"""Bad input of the 3-D pictures (multigrain.render, ``multigrain view``): clear errors."""
import re
import sys

import numpy as np
import pytest

from dem_core import Material, Scene
from multigrain import render
from multigrain.cli import main

pytestmark = pytest.mark.bad_input

SMALL = dict(window_size=(64, 48), sphere_resolution=4)


@pytest.fixture(scope="module")
def scene():
    m = Material(1e7, 0.3, 2500.0, 0.5)
    s = Scene()
    s.add_spheres([[0, 0, 0], [3e-3, 0, 0]], 1e-3, m)
    return s


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(color_by="speed"), ValueError,
     r"unknown color_by field 'speed'; valid fields: angular_velocity, coordination, .*velocity"),
    (dict(color_by="damage", fields={"porosity": [1, 2]}), ValueError,
     r"unknown color_by field 'damage'.*porosity"),
    (dict(color_by=[1.0, 2.0, 3.0]), ValueError,
     r"color_by must have one value per sphere \(shape \(2,\).*got shape \(3,\)"),
    (dict(color_by="d", fields={"d": [1.0]}), ValueError,
     r"fields\['d'\] must have one value per sphere.*got shape \(1,\)"),
    (dict(color_by=["a", "b"]), TypeError, r"color_by must be an array of numbers"),
    (dict(fields=[1, 2]), TypeError, r"fields must be a mapping.*list"),
    (dict(window_size=(0, 10)), ValueError, r"window_size must be two integers.*\(0, 10\)"),
    (dict(window_size="big"), ValueError, r"window_size .*'big'"),
    (dict(clim=(1.0, 0.0), color_by="velocity"), ValueError,
     r"clim must be two finite numbers with low < high, got \(1.0, 0.0\)"),
    (dict(camera="top"), ValueError, r"unknown camera 'top'; use 'iso', 'xy'"),
    (dict(camera=[(1, 2), (0, 0, 0)]), ValueError, r"camera must be 'iso'.*\[\(1, 2\)"),
    (dict(cmap="rainbowz"), ValueError, r"unknown colour map cmap='rainbowz'"),
    (dict(zoom=0.0), ValueError, r"zoom"),
    (dict(network=object()), TypeError, r"network must be a flow.PoreNetwork.*object"),
    (dict(mesh=42), TypeError, r"mesh must be a meshio.Mesh.*int"),
])
def test_snapshot_arguments(scene, tmp_path, kwargs, error, match):
    options = {**SMALL, **kwargs}
    with pytest.raises(error, match=match):
        render.snapshot(scene, tmp_path / "out.png", **options)
    assert not list(tmp_path.iterdir())                 # nothing written, no temporary left


@pytest.mark.parametrize("name, error, match", [
    ("out.txt", ValueError, r"picture file '.*out.txt' must end with one of \.png"),
    ("out", ValueError, r"must end with one of .*got 'no extension'"),
    ("missing/out.png", FileNotFoundError, r"folder '.*missing' does not exist"),
])
def test_snapshot_picture_path(scene, tmp_path, name, error, match):
    with pytest.raises(error, match=match):
        render.snapshot(scene, tmp_path / name, **SMALL)


def test_snapshot_picture_path_is_a_folder(scene, tmp_path):
    (tmp_path / "d.png").mkdir()
    with pytest.raises(IsADirectoryError, match=r"d.png': it is a folder"):
        render.snapshot(scene, tmp_path / "d.png", **SMALL)


@pytest.mark.parametrize("source, error, match", [
    ("missing.vtu", FileNotFoundError, r"file not found: '.*missing.vtu'"),
    ("notes.txt", ValueError, r"cannot show '.*notes.txt': expected one of \.vtu"),
    (".", IsADirectoryError, r"is a folder"),
    (3.5, TypeError, r"source must be a dem_core.Scene, a file name.*float"),
])
def test_snapshot_source(tmp_path, monkeypatch, source, error, match):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(error, match=match):
        render.snapshot(source, tmp_path / "out.png", **SMALL)


def test_unknown_array_of_a_file_lists_its_arrays(scene, tmp_path):
    scene.write_vtk(tmp_path)
    with pytest.raises(ValueError, match=r"unknown color_by field 'speed' for file .*valid "
                                         r"fields: angular_velocity, force, id, mass"):
        render.snapshot(tmp_path / "particles.pvd", tmp_path / "out.png", color_by="speed",
                        **SMALL)


def test_a_checkpoint_of_another_kind(tmp_path):
    from coupling.io.checkpoint import write_checkpoint

    write_checkpoint(tmp_path / "other.h5", {"x": 1.0}, kind="flow.participant")
    with pytest.raises(ValueError, match=r"kind 'flow.participant'; only scene checkpoints"):
        render.snapshot(tmp_path / "other.h5", tmp_path / "out.png", **SMALL)
    (tmp_path / "fake.h5").write_bytes(b"not hdf5 at all")
    with pytest.raises(ValueError, match=r"'.*fake.h5' is not an HDF5 file"):
        render.snapshot(tmp_path / "fake.h5", tmp_path / "out.png", **SMALL)


def test_network_pressure_of_the_wrong_length(tmp_path):
    from flow import PoreNetwork

    g = (np.arange(2) + 0.5) * 2e-3
    x = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    x += np.random.default_rng(0).uniform(-1e-4, 1e-4, x.shape)
    net = PoreNetwork.from_packing(x, np.full(8, 4e-4), np.zeros(3), np.full(3, 4e-3))
    with pytest.raises(ValueError, match=rf"pressure must have one value per pore "
                                         rf"\(shape \({net.n_pores},\).*got shape \(3,\)"):
        render.snapshot(None, tmp_path / "out.png", network=net, pressure=[1.0, 2.0, 3.0],
                        **SMALL)


def test_nothing_to_draw(tmp_path):
    with pytest.raises(ValueError, match=r"nothing to draw"):
        render.snapshot(Scene(), tmp_path / "out.png", **SMALL)


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(), ValueError, r"give every \(a picture every N steps of the scene\), got every=None"),
    (dict(every=0), ValueError, r"every"),
    (dict(every=2.5), TypeError, r"every"),
    (dict(interval=1.0, every=1), ValueError, r"interval \(seconds\) needs a manager"),
    (dict(every=1, color_by="speed"), ValueError, r"unknown color_by field 'speed'"),
    (dict(every=1, prefix=""), ValueError, r"prefix must be a non-empty file stem"),
    (dict(every=1, extension=".gif"), ValueError, r"extension must be one of \.png.*'\.gif'"),
    (dict(every=1, colour_by="velocity"), TypeError, r"unknown option 'colour_by' of Snapshots"),
    (dict(manager=object(), every=1), TypeError, r"manager must be a coupling.manager"),
    (dict(every=1, window_size=(1, 1)), ValueError, r"window_size must be two integers"),
    (dict(every=None, manager="m"), TypeError, r"manager must be a coupling.manager"),
])
def test_snapshots_arguments(scene, tmp_path, kwargs, error, match):
    with pytest.raises(error, match=match):
        render.Snapshots(scene, tmp_path / "pics", **kwargs)
    assert not scene._callbacks                          # nothing registered


def test_snapshots_of_not_a_scene(tmp_path):
    with pytest.raises(TypeError, match=r"scene must be a dem_core.Scene, got str"):
        render.Snapshots("scene.h5", tmp_path, every=1)


def test_missing_pyvista_says_how_to_install(scene, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyvista", None)   # import pyvista -> ImportError
    with pytest.raises(ImportError, match=r"3-D pictures need pyvista.*pip install pyvista"):
        render.snapshot(scene, tmp_path / "out.png", **SMALL)


def test_view_without_a_display(scene, monkeypatch):
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(render.NoDisplayError, match=r"no display.*--screenshot OUT.png"):
        render.view(scene)


@pytest.mark.parametrize("args, match", [
    (["view", "{tmp}/missing.pvd", "--screenshot", "{tmp}/o.png"], r"file not found"),
    (["view", "{tmp}/particles.pvd", "--screenshot", "{tmp}/o.gif"], r"must end with one of"),
    (["view", "{tmp}/particles.pvd", "--screenshot", "{tmp}/o.png", "--color-by", "speed"],
     r"unknown color_by field 'speed'.*valid fields: angular_velocity"),
    (["view", "{tmp}/particles_000000.vtu", "--time", "1", "--screenshot", "{tmp}/o.png"],
     r"--time: only a .pvd series has frames"),
    (["view", "{tmp}/particles.pvd", "--time", "5", "--screenshot", "{tmp}/o.png"],
     r"no frame at or after t = 5.0 s"),
    (["view", "{tmp}/particles.pvd"], r"no display to open a window on.*multigrain view "
                                      r".*particles.pvd --screenshot OUT.png"),
])
def test_cli_view(scene, tmp_path, monkeypatch, capsys, args, match):
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    scene.write_vtk(tmp_path)
    with pytest.raises(SystemExit) as exit_info:
        main([a.format(tmp=tmp_path) for a in args])
    assert exit_info.value.code == 2
    message = capsys.readouterr().err
    assert re.search(match, message, re.DOTALL), message


@pytest.mark.parametrize("kwargs, match", [
    (dict(), r"give exactly one of every \(windows\) and interval \(seconds\) with a manager, "
             r"got every=None, interval=None"),
    (dict(every=2, interval=0.1), r"give exactly one of every.*every=2, interval=0.1"),
    (dict(interval=-1.0), r"interval"),
])
def test_snapshots_manager_schedule(tmp_path, kwargs, match):
    from coupling.manager import CouplingManager

    s = Scene()
    s.add_spheres([[0, 0, 0]], 1e-3, Material(1e7, 0.3, 2500.0, 0.5))
    manager = CouplingManager([s], [], window=1e-4)
    with pytest.raises(ValueError, match=match):
        render.Snapshots(s, tmp_path, manager=manager, **kwargs)
    assert not manager.writers


def test_no_offscreen_library_is_a_clear_error(scene, tmp_path, monkeypatch):
    """Without a display and without EGL or OSMesa, an error names the packages (VTK
    itself would crash the process)."""
    monkeypatch.setattr(sys, "platform", "linux")
    for name in ("DISPLAY", "WAYLAND_DISPLAY", "VTK_DEFAULT_OPENGL_WINDOW"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(render, "_OFFSCREEN_WINDOWS",
                        ((("libEGL_missing.so.1",), "vtkEGLRenderWindow"),))
    with pytest.raises(render.OffscreenUnavailableError,
                       match=r"none of the off-screen GL libraries loads \(tried "
                             r"libEGL_missing.so.1\).*apt-get install libegl1 libegl-mesa0"):
        render.snapshot(scene, tmp_path / "out.png", **SMALL)
    assert "OffscreenUnavailableError" in render.offscreen_problem()
