"""The .pvtu index (coupling.io.pvtu): pieces that VTK opens as one data set.

Reference: VTK file formats, parallel XML (PUnstructuredGrid): the reader
appends the pieces' points and arrays in the order of the Piece entries.
"""
import os

import numpy as np
import pytest

from coupling.io import PVDSeries, pvtu_arrays, write_pvtu
from dem_core.io import vtk

pv = pytest.importorskip("pyvista")


def _pieces(folder, sizes, seed=0):
    rng = np.random.default_rng(seed)
    names, points, ids = [], [], []
    for rank, n in enumerate(sizes):
        x = rng.random((n, 3))
        data = {"velocity": rng.random((n, 3)), "id": np.arange(n, dtype=np.float64) + 100 * rank,
                "contact": rng.random(n) < 0.5}
        name = f"particles_000000_{rank}.vtu"
        vtk.write_particles_vtu(os.path.join(folder, name), x, np.full(n, 0.01 * (rank + 1)), data)
        names.append(name)
        points.append(x)
        ids.append(data["id"])
    decl = pvtu_arrays({"radius": np.zeros(1), **data})
    return names, np.concatenate(points), np.concatenate(ids), decl


def test_pvtu_opens_as_one_dataset_with_every_piece(tmp_path):
    """Three pieces (5, 0 and 7 spheres: a rank may own none) read back through VTK's
    parallel reader as one grid of 12 points, in piece order, arrays intact."""
    names, points, ids, decl = _pieces(tmp_path, (5, 0, 7))
    assert decl["velocity"] == ("float64", 3) and decl["contact"] == ("uint8", 1)
    write_pvtu(tmp_path / "particles_000000.pvtu", names, decl)
    grid = pv.read(tmp_path / "particles_000000.pvtu")
    assert grid.n_points == 12
    assert np.array_equal(np.asarray(grid.points), points)
    assert np.array_equal(grid.point_data["id"], ids)
    assert grid.point_data["velocity"].shape == (12, 3)
    assert np.array_equal(grid.point_data["radius"], np.r_[np.full(5, 0.01), np.full(7, 0.03)])
    assert not [f for f in os.listdir(tmp_path) if ".tmp-" in f]     # atomic: no temporary left


def test_pvtu_in_a_pvd_series_and_absolute_pieces(tmp_path):
    """Absolute piece paths are written relative to the .pvtu folder; a .pvd series of
    .pvtu files resolves them from its own folder."""
    sub = tmp_path / "frames"
    sub.mkdir()
    names, points, _, decl = _pieces(sub, (3, 4), seed=1)
    write_pvtu(tmp_path / "p_000000.pvtu", [str(sub / n) for n in names], decl)
    text = (tmp_path / "p_000000.pvtu").read_text()
    assert 'Source="frames/particles_000000_0.vtu"' in text
    series = PVDSeries(tmp_path / "particles.pvd")
    series.add(0.0, "p_000000.pvtu")
    reader = pv.get_reader(tmp_path / "particles.pvd")
    assert reader.read()[0].n_points == 7


def test_pvtu_declares_vtk_type_names(tmp_path):
    """NumPy and VTK spellings of a type give the same declaration; cell arrays go to PCellData."""
    write_pvtu(tmp_path / "a.pvtu", ["a_0.vtu"], {"t": ("float32", 1), "u": ("Int64", 2)},
               {"c": ("int32", 1)})
    text = (tmp_path / "a.pvtu").read_text()
    assert '<PDataArray type="Float32" Name="t" NumberOfComponents="1"' in text
    assert '<PDataArray type="Int64" Name="u" NumberOfComponents="2"' in text
    assert "<PCellData>" in text and 'Name="c"' in text
