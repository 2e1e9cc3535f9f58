"""VTK/PVD output of a scene: files ParaView opens, with the fields users expect."""
import xml.etree.ElementTree as ET

import meshio
import numpy as np

from dem_core import Material, Scene


def _scene():
    m = Material(1e7, 0.3, 2500.0, 0.5)
    s = Scene(gravity=(0, 0, -9.81), damping=0.5)
    s.add_spheres([[0.5e-3, 0.5e-3, 1e-3], [0.5e-3, 0.5e-3, 3e-3]], 1e-3, m)  # a stack of two
    s.add_box([-1e-3, -1e-3, 0.0], [4e-3, 2e-3, 4e-3], m)
    return s


def test_write_vtk_series_round_trip(tmp_path):
    s = _scene()
    s.run(50, progress=False)
    s.write_vtk(tmp_path)
    s.run(50, progress=False)
    path = s.write_vtk(tmp_path)
    mesh = meshio.read(path)
    assert mesh.points.shape == (2, 3)
    np.testing.assert_allclose(mesh.points, s.particles.position)
    for name in ("radius", "velocity", "force", "angular_velocity", "temperature"):
        assert name in mesh.point_data
    np.testing.assert_allclose(mesh.point_data["force"], s.particles.force)
    root = ET.parse(tmp_path / "particles.pvd").getroot()
    times = [float(d.get("timestep")) for d in root.iter("DataSet")]
    assert len(times) == 2 and times[1] > times[0]
    walls = meshio.read(tmp_path / "walls_000001.vtu")
    assert len(walls.cells[0].data) == 6
    # the stacked spheres touch: one contact line with a positive normal force
    contacts = meshio.read(tmp_path / "contacts_000001.vtu")
    assert contacts.cell_data["normal_force"][0][0] > 0


def test_new_scene_restarts_the_series(tmp_path):
    s = _scene()
    s.write_vtk(tmp_path)
    s.run(20, progress=False)
    s.write_vtk(tmp_path)
    t = _scene()   # a new run into the same folder replaces the old frames
    t.write_vtk(tmp_path)
    root = ET.parse(tmp_path / "particles.pvd").getroot()
    assert [float(d.get("timestep")) for d in root.iter("DataSet")] == [0.0]
