"""VTK output of the pore network (flow.vtk): readable by meshio, data round-trip,
cells that tile the box."""
import meshio
import numpy as np
import pytest
from scipy.spatial import ConvexHull

from dem_core.packing import random_cloud
from flow import PoreNetwork, StokesSolver
from flow.vtk import pore_cells, write_network_vtu

SIDE = 1e-2                                  # box side [m]


@pytest.fixture(scope="module")
def solved():
    centers, radii = random_cloud((0, 0, 0), (SIDE,) * 3, n=120, radius=6e-4, seed=3)
    net = PoreNetwork.from_packing(centers, radii, (0, 0, 0), (SIDE,) * 3)
    solver = StokesSolver(net)
    solver.set_face_pressure("y_lo", 1.0)
    solver.set_face_pressure("y_hi", 0.0)
    return net, solver, solver.solve()


def _by_pore(mesh, name):
    order = np.concatenate(mesh.cell_data["pore"])
    values = np.concatenate(mesh.cell_data[name])
    out = np.empty_like(values)
    out[order] = values
    return out


def test_vtu_round_trip(solved, tmp_path):
    """Every pore and throat is written once; arrays come back exactly (binary VTU)."""
    net, solver, p = solved
    pores, throats = write_network_vtu(tmp_path / "net.vtu", net, p)
    assert throats == str(tmp_path / "net_throats.vtu")
    mesh = meshio.read(pores)
    assert {b.type for b in mesh.cells} <= {"tetra", "wedge", "hexahedron"}
    assert sum(len(b.data) for b in mesh.cells) == net.n_pores
    np.testing.assert_array_equal(np.sort(np.concatenate(mesh.cell_data["pore"])),
                                  np.arange(net.n_pores))
    np.testing.assert_array_equal(_by_pore(mesh, "pressure"), p)
    np.testing.assert_array_equal(_by_pore(mesh, "void_volume"), net.void_volume)
    # the inflow from outside is the solver's L p (to round-off of the flux sums)
    inflow = _by_pore(mesh, "inflow")
    np.testing.assert_allclose(inflow, solver.pore_inflow(), rtol=0, atol=1e-12 * abs(inflow).max())
    porosity = _by_pore(mesh, "porosity")
    assert np.all((porosity >= 0) & (porosity <= 1))
    lines = meshio.read(throats)
    assert lines.cells[0].type == "line" and len(lines.cells[0].data) == net.n_throats
    np.testing.assert_array_equal(np.concatenate(lines.cell_data["flux"]), solver.throat_flux())
    np.testing.assert_array_equal(np.concatenate(lines.cell_data["conductance"]), net.conductance)
    centre = net.geometry["centre"][net.cells]
    seg = lines.points[lines.cells[0].data]
    np.testing.assert_allclose(seg[:, 0], centre[net.throats[:, 0]], rtol=0, atol=1e-15)
    assert not list(tmp_path.glob("*.tmp-*"))            # atomic: no temporary left


def test_cells_are_the_pore_regions_and_tile_the_box(solved):
    """The convex hull of each written cell has the pore's volume (flow.geometry) to
    1e-9 relative, and the cells fill the box (round-off only)."""
    net, _, _ = solved
    volume = net.geometry["volume"][net.cells]
    hull = np.zeros(net.n_pores)
    for _, sel, pts in pore_cells(net.triangulation, net.cells):
        hull[sel] = [ConvexHull(x).volume for x in pts]
    np.testing.assert_allclose(hull, volume, rtol=1e-9, atol=1e-12 * SIDE ** 3)
    assert hull.sum() == pytest.approx(SIDE ** 3, rel=1e-9)


def test_pore_velocity_averages_to_darcy_velocity(solved, tmp_path):
    """Sum of V_void * u over the pores = integral of u over the box ~ (Q / A) * V_box;
    within 15 % (facet and wall centroids are vertex means, not exact centroids)."""
    net, solver, p = solved
    mesh = meshio.read(write_network_vtu(tmp_path / "n.vtu", net, p)[0])
    u = np.concatenate(mesh.cell_data["velocity"])
    vv = np.concatenate(mesh.cell_data["void_volume"])
    darcy = solver.face_fluxes()["y_lo"] / SIDE ** 2
    mean = (u * vv[:, None]).sum(axis=0) / SIDE ** 3
    assert mean[1] == pytest.approx(darcy, rel=0.15)
    assert abs(mean[0]) < 0.15 * darcy and abs(mean[2]) < 0.15 * darcy
    np.testing.assert_allclose(np.concatenate(mesh.cell_data["velocity_magnitude"]),
                               np.linalg.norm(u, axis=1))


def test_bad_input(solved, tmp_path):
    net, _, p = solved
    with pytest.raises(ValueError, match="pressure must have shape"):
        write_network_vtu(tmp_path / "a.vtu", net, p[:-1])
    with pytest.raises(ValueError, match="flux must have shape"):
        write_network_vtu(tmp_path / "a.vtu", net, p, flux=np.zeros(3))
    with pytest.raises(FileNotFoundError, match="does not exist"):
        write_network_vtu(tmp_path / "missing" / "a.vtu", net, p)
