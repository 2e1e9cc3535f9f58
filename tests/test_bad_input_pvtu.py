"""Bad input to the .pvtu writer (coupling.io.pvtu): clear errors naming the value."""
import pytest

from coupling.io import pvtu_arrays, write_pvtu

pytestmark = pytest.mark.bad_input

GOOD = {"radius": ("float64", 1)}


@pytest.mark.parametrize("pieces, point_arrays, error, match", [
    ([], GOOD, ValueError, r"pieces must name at least one"),
    ("a_0.vtu", GOOD, TypeError, r"pieces must be a sequence.*'a_0.vtu'"),
    ([""], GOOD, ValueError, r"pieces must be non-empty file names, got ''"),
    (["a_0.vtu"], {"radius": ("complex128", 1)}, ValueError, r"'radius'.*complex128.*valid: int8"),
    (["a_0.vtu"], {"radius": ("float64", 0)}, ValueError, r"'radius'.*n_components.*got 0"),
    (["a_0.vtu"], {"radius": ("float64", True)}, ValueError, r"'radius'.*n_components.*got True"),
    (["a_0.vtu"], {"radius": "float64"}, TypeError, r"point_arrays\['radius'\].*'float64'"),
    (["a_0.vtu"], [("radius", "float64")], TypeError, r"point_arrays must map.*list"),
    (["a_0.vtu"], {"": ("float64", 1)}, ValueError, r"names must be non-empty.*''"),
])
def test_write_pvtu_refuses(tmp_path, pieces, point_arrays, error, match):
    with pytest.raises(error, match=match):
        write_pvtu(tmp_path / "a.pvtu", pieces, point_arrays)


@pytest.mark.parametrize("folder", ["missing_folder"])
def test_write_pvtu_missing_folder(tmp_path, folder):
    with pytest.raises(FileNotFoundError, match=folder):
        write_pvtu(tmp_path / folder / "a.pvtu", ["a_0.vtu"], GOOD)


@pytest.mark.parametrize("value", [[[[1.0]]]])
def test_pvtu_arrays_refuses_3d(value):
    import numpy as np
    with pytest.raises(ValueError, match=r"'v' must have shape \(n,\) or \(n, k\), got \(1, 1, 1\)"):
        pvtu_arrays({"v": np.asarray(value)})
