"""Checkpoint files of state trees (:mod:`coupling.io.checkpoint`): exact arrays, the
format attributes, damaged and foreign files refused naming the file, atomic replacement."""
import os

import h5py
import numpy as np
import pytest

from coupling.io import checkpoint
from coupling.io.checkpoint import read_checkpoint, write_checkpoint
from dem_core.state import ContactState, ParticleState, WallState


def _no_temp_files(folder):
    return [name for name in os.listdir(folder) if ".tmp-" in name] == []


def _state_groups(n=5, seed=0):
    """Checkpoint groups of a small random scene, with empty contacts and walls."""
    rng = np.random.default_rng(seed)
    particles = ParticleState()
    values = {name: rng.random((n, *array.shape[1:])).astype(array.dtype)
              for name, array in particles.arrays().items()}
    values["material"] = rng.integers(0, 4, n).astype(np.int32)
    values["blocked"] = rng.integers(0, 64, n).astype(np.uint8)
    values["group_mask"] = np.full(n, 0xFFFFFFFF, dtype=np.uint32)
    particles.append(**values)
    return {"particles": particles.arrays(), "walls": WallState().arrays(),
            "contacts": ContactState().arrays()}


def save_checkpoint(path, groups, attrs=None):
    """A tree of the groups of arrays `groups` and the scalars and lists `attrs`."""
    write_checkpoint(path, {**groups, **(attrs or {})}, kind="test")


def load_checkpoint(path):
    """``(groups, attrs)``: the dicts of arrays of the tree, and the other items."""
    tree = read_checkpoint(path, kind="test")
    groups = {k: v for k, v in tree.items()
              if isinstance(v, dict) and all(isinstance(a, np.ndarray) for a in v.values())}
    return groups, {k: v for k, v in tree.items() if k not in groups}


def _assert_identical(groups, loaded):
    assert loaded.keys() == groups.keys()
    for group, members in groups.items():
        assert loaded[group].keys() == members.keys()
        for name, array in members.items():
            got = loaded[group][name]
            assert got.dtype == array.dtype, (group, name)
            assert got.shape == array.shape, (group, name)
            assert np.array_equal(got, array), (group, name)      # bit-identical


def test_round_trip_keeps_dtype_shape_and_bits(tmp_path):
    groups = _state_groups()
    groups["extra"] = {
        "flags": np.array([True, False, True]),
        "scalar": np.array(2.5),
        "empty_int": np.zeros(0, dtype=np.int64),
        "big_endian": np.arange(4, dtype=">f8"),
        "float32": np.linspace(0, 1, 7, dtype=np.float32),
        "tiny": np.array([np.nextafter(0.0, 1.0), -0.0, np.inf]),
    }
    attrs = {"time": 1.25e-3, "step": 42, "name": "column", "restart": True,
             "params": [0.0, 0.0, -9.81, "hertz_mindlin"],
             "numpy_int": np.int64(7), "numpy_float": np.float64(0.1)}
    path = tmp_path / "checkpoint.h5"
    save_checkpoint(path, groups, attrs)
    loaded, loaded_attrs = load_checkpoint(path)

    _assert_identical(groups, loaded)
    assert loaded["walls"]["point"].shape == (0, 3)
    assert loaded["contacts"]["pair_i"].dtype == np.int32
    assert loaded_attrs == {**attrs, "numpy_int": 7, "numpy_float": 0.1}
    assert type(loaded_attrs["step"]) is int and type(loaded_attrs["restart"]) is bool
    assert _no_temp_files(tmp_path)


def test_root_format_attributes(tmp_path):
    path = tmp_path / "c.h5"
    save_checkpoint(path, {"g": {"a": np.ones(2)}}, {})
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == "multigrain-checkpoint"
        assert f.attrs["format_version"] == checkpoint.FORMAT_VERSION
        assert f.attrs["kind"] == b"test"


def test_loaded_arrays_are_copies(tmp_path):
    path = tmp_path / "c.h5"
    save_checkpoint(path, {"g": {"a": np.ones(3)}})
    first, _ = load_checkpoint(path)
    first["g"]["a"][:] = 0.0
    second, _ = load_checkpoint(path)
    assert np.array_equal(second["g"]["a"], np.ones(3))
    assert first["g"]["a"].flags.writeable


def test_truncated_file_is_rejected(tmp_path):
    path = tmp_path / "c.h5"
    save_checkpoint(path, _state_groups(n=2000))
    data = path.read_bytes()
    for size in (len(data) // 2, 1000, 10):
        truncated = tmp_path / f"truncated_{size}.h5"
        truncated.write_bytes(data[:size])
        with pytest.raises(ValueError, match=f"truncated_{size}.h5.*not a valid HDF5 file"):
            load_checkpoint(truncated)


def test_foreign_hdf5_is_rejected(tmp_path):
    path = tmp_path / "foreign.h5"
    with h5py.File(path, "w") as f:
        f["x"] = np.arange(3)
    with pytest.raises(ValueError, match="foreign.h5.*not a multigrain checkpoint"):
        load_checkpoint(path)


def test_text_file_is_rejected(tmp_path):
    path = tmp_path / "notes.h5"
    path.write_text("this is not HDF5\n")
    with pytest.raises(ValueError, match="notes.h5.*not a valid HDF5 file"):
        load_checkpoint(path)


def test_newer_format_version_is_rejected(tmp_path):
    path = tmp_path / "future.h5"
    save_checkpoint(path, {"g": {"a": np.ones(1)}})
    with h5py.File(path, "a") as f:
        f.attrs["format_version"] = checkpoint.FORMAT_VERSION + 1
    with pytest.raises(ValueError, match="future.h5.*newer"):
        load_checkpoint(path)


def test_missing_file_and_missing_folder(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "absent.h5")
    with pytest.raises(FileNotFoundError, match="no_such_folder"):
        save_checkpoint(tmp_path / "no_such_folder" / "c.h5", {"g": {"a": np.ones(1)}})


def test_bad_names_and_values(tmp_path):
    path = tmp_path / "c.h5"
    with pytest.raises(ValueError, match="reserved"):
        save_checkpoint(path, {}, {"format": "mine"})
    with pytest.raises(ValueError, match="'a/b'"):
        save_checkpoint(path, {"a/b": {"x": np.ones(1)}})
    with pytest.raises(TypeError, match="g/x"):
        save_checkpoint(path, {"g": {"x": np.array(["text"])}})
    with pytest.raises(TypeError, match="'when'"):
        save_checkpoint(path, {}, {"when": object()})
    assert not path.exists()
    assert _no_temp_files(tmp_path)


def test_crash_while_writing_keeps_previous_checkpoint(tmp_path, monkeypatch):
    path = tmp_path / "c.h5"
    before = _state_groups(seed=1)
    save_checkpoint(path, before, {"step": 1})
    original = path.read_bytes()

    calls = []

    def failing_create_dataset(self, name, *args, **kwargs):
        calls.append(name)
        if len(calls) == 3:
            raise OSError("simulated crash while writing")
        return original_create_dataset(self, name, *args, **kwargs)

    original_create_dataset = h5py.Group.create_dataset
    monkeypatch.setattr(h5py.Group, "create_dataset", failing_create_dataset)
    with pytest.raises(OSError, match="simulated crash"):
        save_checkpoint(path, _state_groups(seed=2), {"step": 2})
    monkeypatch.undo()

    assert len(calls) == 3
    assert path.read_bytes() == original
    loaded, attrs = load_checkpoint(path)
    _assert_identical(before, loaded)
    assert attrs == {"step": 1}
    assert _no_temp_files(tmp_path)


def test_overwrite_replaces_checkpoint(tmp_path):
    path = tmp_path / "c.h5"
    save_checkpoint(path, _state_groups(seed=1), {"step": 1})
    after = _state_groups(seed=3)
    save_checkpoint(path, after, {"step": 2})
    loaded, attrs = load_checkpoint(path)
    _assert_identical(after, loaded)
    assert attrs == {"step": 2}
