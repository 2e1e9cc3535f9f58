"""The one checkpoint format: state trees round-trip through HDF5 bit for bit,
objects are refused, and damaged or foreign files give a CheckpointError."""
import h5py
import numpy as np
import pytest

from coupling.io.checkpoint import (CheckpointError, FORMAT_VERSION, check_tree,
                                    checkpoint_kind, read_checkpoint, write_checkpoint)


def _tree():
    rng = np.random.default_rng(3)
    return {
        "position": rng.random((5, 3)),
        "empty": np.zeros((0, 3)),
        "pairs": np.arange(6, dtype=np.int64).reshape(3, 2),
        "mask": np.array([True, False]),
        "blob": np.frombuffer(b"abc\x00def", dtype=np.uint8).copy(),
        "scalar0d": np.array(2.5),
        "t": 0.1 + 0.2, "n": 7, "flag": True, "name": "hertz", "nothing": None,
        "nan": float("nan"),
        "nested": {"a": {"b": np.array([1.0, np.nan, -0.0])}, "empty": {}},
        "items": [1, "two", {"three": np.ones(2)}, None],
        "pair": (0.5, 2),
    }


def _equal(a, b):
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), (a, b)
        for k in a:
            _equal(a[k], b[k])
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b)
        for x, y in zip(a, b):
            _equal(x, y)
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape
        assert a.tobytes() == b.tobytes()
    elif isinstance(a, float) and np.isnan(a):
        assert isinstance(b, float) and np.isnan(b)
    else:
        assert type(a) is type(b) and a == b, (a, b)


def test_tree_round_trips_bit_for_bit(tmp_path):
    tree = _tree()
    path = tmp_path / "c.h5"
    write_checkpoint(path, tree, kind="test.kind")
    _equal(tree, read_checkpoint(path, kind="test.kind"))
    assert checkpoint_kind(path) == "test.kind"
    with h5py.File(path, "r") as f:       # plain h5py sees the whole state
        assert f.attrs["format_version"] == FORMAT_VERSION
        assert f["nested/a/b"].shape == (3,)


@pytest.mark.parametrize("bad, where", [
    ({"obj": object()}, "obj"),
    ({"a": {"b": [1, object()]}}, "a/b/1"),
    ({"s": np.array(["x"], dtype=object)}, "s"),
    ({"u": np.array(["text"])}, "u"),
    ({"big": 2**70}, "big"),
    ({"": 1}, "''"),
    ({"a/b": 1}, "a/b"),
    ({"__x": 1}, "__x"),
])
def test_items_that_are_not_state_are_refused(tmp_path, bad, where):
    with pytest.raises((TypeError, ValueError), match=where.replace("/", "/")):
        check_tree(bad)
    path = tmp_path / "c.h5"
    with pytest.raises((TypeError, ValueError)):
        write_checkpoint(path, bad, kind="k")
    assert not path.exists()


def test_another_kind_and_damaged_files_are_refused(tmp_path):
    path = tmp_path / "c.h5"
    write_checkpoint(path, {"x": np.ones(1000)}, kind="dem.scene")
    with pytest.raises(CheckpointError, match="'dem.scene' checkpoint, not a 'flow' one"):
        read_checkpoint(path, kind="flow")
    data = bytearray(path.read_bytes())
    (tmp_path / "t.h5").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="t.h5"):
        read_checkpoint(tmp_path / "t.h5")
    (tmp_path / "n.h5").write_bytes(b"not hdf5")
    with pytest.raises(CheckpointError, match="not a valid HDF5"):
        read_checkpoint(tmp_path / "n.h5")
    with h5py.File(tmp_path / "o.h5", "w") as f:
        f["x"] = 1
    with pytest.raises(CheckpointError, match="not a multigrain checkpoint"):
        read_checkpoint(tmp_path / "o.h5")
    with pytest.raises(ValueError, match="reserved"):
        write_checkpoint(path, {"kind": 1}, kind="k")


def _write_version_one(path, groups, attrs, json_attrs):
    """A file in the layout of format version 1: groups of arrays, root attributes, the
    names of the JSON-encoded ones in the root attribute ``json_attrs``."""
    import json
    with h5py.File(path, "w") as f:
        f.attrs["format"] = "multigrain-checkpoint"
        f.attrs["format_version"] = 1
        f.attrs["json_attrs"] = np.bytes_(json.dumps(sorted(json_attrs)).encode())
        for name, value in attrs.items():
            f.attrs[name] = np.bytes_(json.dumps(value).encode()) if name in json_attrs else value
        for group, arrays in groups.items():
            for name, array in arrays.items():
                f[f"{group}/{name}"] = array


def test_version_one_files_read_as_trees(tmp_path):
    path = tmp_path / "v1.h5"
    _write_version_one(path, {"particles": {"radius": np.ones(3)}}, {"time": 1.5, "meta": {"a": [1]}},
                       {"meta"})
    tree = read_checkpoint(path)
    assert tree["time"] == 1.5 and tree["meta"] == {"a": [1]}
    assert np.array_equal(tree["particles"]["radius"], np.ones(3))
