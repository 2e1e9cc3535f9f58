"""The one ``.pvd`` series writer (:mod:`coupling.io.pvd`) and the time series built on it.

Every time-series output has a ``.pvd`` collection (ParaView's time series): the
flow's pores *and* throats, the thermal particles, the DEM and FEM outputs; and
every series resumes after a restart, keeping the entries before the restart
time and dropping the later ones (the run writes them again), with the files
it lists on disk.
"""
import os
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from coupling.io.pvd import PVDSeries


def _listed(pvd):
    """``(time, file)`` of the DataSets of the .pvd file `pvd`, parsed from the XML."""
    root = ET.parse(pvd).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]


def _all_listed_exist(pvd):
    folder = os.path.dirname(pvd)
    return all(os.path.exists(os.path.join(folder, f)) for _, f in _listed(pvd))


def test_rewind_drops_entries_at_and_after_the_restart_time(tmp_path):
    series = PVDSeries(tmp_path / "a.pvd")
    for k, t in enumerate((0.0, 1.0, 2.0, 3.0)):
        assert series.frame_name("a") == f"a_{k:06d}.vtu"
        series.add(t, series.frame_name("a"))
    resumed = PVDSeries(tmp_path / "a.pvd")              # a new process resumes the file
    assert len(resumed) == 4
    resumed.rewind(2.0)                                   # restart from a checkpoint at t = 2 s
    assert [e[0] for e in resumed.entries] == [0.0, 1.0]
    assert resumed.frame_name("a") == "a_000002.vtu"      # numbering follows the kept entries
    resumed.add(2.0, resumed.frame_name("a"))
    assert _listed(tmp_path / "a.pvd") == [(0.0, "a_000000.vtu"), (1.0, "a_000001.vtu"),
                                           (2.0, "a_000002.vtu")]
    before = (tmp_path / "a.pvd").stat().st_mtime_ns
    resumed.rewind(5.0)                                   # nothing later: file untouched
    assert (tmp_path / "a.pvd").stat().st_mtime_ns == before
    resumed.rewind(0.0)                                   # a new run at t = 0 starts afresh
    assert len(PVDSeries(tmp_path / "a.pvd")) == 0
    with pytest.raises(ValueError, match="nan"):
        resumed.rewind(float("nan"))


def test_dem_io_reexports_the_shared_series():
    from dem_core.io import PVDSeries as dem_series
    assert dem_series is PVDSeries


@pytest.fixture(scope="module")
def network():
    from dem_core.packing import random_cloud
    from flow import PoreNetwork, StokesSolver
    side = 1e-2
    c, r = random_cloud((0, 0, 0), (side,) * 3, n=40, radius=8e-4, seed=5)
    net = PoreNetwork.from_packing(c, r, (0, 0, 0), (side,) * 3)
    solver = StokesSolver(net)
    solver.set_face_pressure("y_lo", 1.0)
    solver.set_face_pressure("y_hi", 0.0)
    return net, solver.solve()


def test_throat_series_has_pvd_and_resumes(tmp_path, network):
    """Pores and throats each get a .pvd; a second series object in the same folder (a
    restarted process) at t = 1 s keeps the frame at 0 s and drops those at 1 and 2 s."""
    from flow.vtk import NetworkSeries
    net, p = network
    series = NetworkSeries(tmp_path, "network")
    for t in (0.0, 1.0, 2.0):
        series.write(t, net, p * (1.0 + t))
    pores, throats = tmp_path / "network.pvd", tmp_path / "network_throats.pvd"
    assert [t for t, _ in _listed(throats)] == [0.0, 1.0, 2.0]
    assert [f for _, f in _listed(throats)] == [f"network_{k:06d}_throats.vtu" for k in range(3)]
    assert _all_listed_exist(pores) and _all_listed_exist(throats)

    restarted = NetworkSeries(tmp_path, "network")
    assert [t for t, _ in restarted.frames] == [0.0, 1.0, 2.0]
    path = restarted.write(1.0, net, 3.0 * p)
    assert os.path.basename(path) == "network_000001.vtu"
    for pvd in (pores, throats):
        assert [t for t, _ in _listed(pvd)] == [0.0, 1.0]
        assert _all_listed_exist(pvd)
    import meshio
    throat_file = tmp_path / _listed(throats)[1][1]
    flux = meshio.read(throat_file).cell_data["flux"][0]
    t = net.throats
    # the file holds g (3p_a - 3p_b): equal to 3 g (p_a - p_b) up to rounding
    np.testing.assert_allclose(flux, net.conductance * 3.0 * (p[t[:, 0]] - p[t[:, 1]]), rtol=1e-12,
                               atol=1e-15 * np.abs(flux).max())
    assert not [f for f in os.listdir(tmp_path) if ".tmp-" in f]


def test_thermal_series_has_pvd_and_resumes_after_load_state(tmp_path):
    """ThermalParticipant.write_vtk lists its files in thermal_particles.pvd; after
    load_state to an earlier time the next frame replaces the later entries."""
    from thermal import ThermalParticipant
    radius, spacing, n = 1e-3, 1.98e-3, 6
    x = np.column_stack([spacing * np.arange(n) + radius, np.full(n, radius), np.full(n, radius)])
    hi = [spacing * (n - 1) + 2 * radius, 2 * radius, 2 * radius]
    th = ThermalParticipant(x, radius, [0, 0, 0], hi, temperature=300.0, density=2500.0,
                            heat_capacity=800.0, conductivity=1.0)
    th.set_face_temperature("x_lo", 400.0)
    dt = th.max_dt()
    th.write_vtk(tmp_path)
    th.step(dt)
    saved, saved_time = th.save_state(), th.time
    th.write_vtk(tmp_path)
    th.step(dt)
    th.write_vtk(tmp_path)
    pvd = tmp_path / "thermal_particles.pvd"
    assert [t for t, _ in _listed(pvd)] == [0.0, saved_time, th.time]
    th.load_state(saved)
    files = th.write_vtk(tmp_path)
    assert [t for t, _ in _listed(pvd)] == [0.0, saved_time]
    assert os.path.basename(files[0]) == _listed(pvd)[-1][1] == "thermal_particles_000001.vtu"
    assert _all_listed_exist(pvd)
