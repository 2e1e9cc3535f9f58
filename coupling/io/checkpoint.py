"""The one checkpoint format: a *state tree* in an HDF5 file, readable by h5py alone.

Contract
--------
A **state tree** is what every participant's ``save_state()`` returns and
``load_state()`` takes, and what :func:`write_checkpoint` stores: a ``dict``
with ``str`` keys (non-empty, no ``/``, not starting with ``__``) whose values
are

* NumPy arrays of a numeric, boolean or fixed-length bytes dtype (``biufcS``;
  any shape, including empty ones), stored bit for bit with dtype and shape;
* scalars: ``bool``, ``int`` (int64 range), ``float``, ``complex``, NumPy
  scalars of those kinds, ``str`` and ``None``;
* nested state trees (``dict``), and ``list``/``tuple`` of any of these (a
  tuple comes back a tuple).

Nothing else: no dataclass, no object, no pickle. :func:`check_tree` says
which item breaks this rule. Loading a checkpoint therefore never executes
code, and any HDF5 reader sees the whole state.

On disk, a dict or a sequence is an HDF5 group (a sequence carries the
attribute ``__sequence__`` = ``"list"`` or ``"tuple"`` and items ``"0"``,
``"1"``, ...), an array is a dataset (chunked with a Fletcher-32 checksum
when it has at least one element and one dimension), and a scalar is an
attribute of its group; strings are fixed-length UTF-8, and the names of the
``None`` items are listed in the group attribute ``__none__``. The root
carries ``format = "multigrain-checkpoint"``, ``format_version``
(:data:`FORMAT_VERSION`) and ``kind`` (who wrote it, e.g. ``"dem.scene"``,
``"coupling.manager"``). Files use the HDF5 1.10 format, whose metadata carry
checksums, the chunk indexes of the arrays included (the B-trees of the 1.8
format have none: a flipped bit in a chunk's offset reads that chunk as zeros):
a bit flipped on disk makes the file unreadable instead of silently wrong.
Checkpoints of format version 1 (root groups of arrays and root
attributes, some JSON-encoded) are read as the tree they describe.

:func:`write_checkpoint` writes through :func:`coupling.io.atomic.atomic_write`
(temporary file, ``fsync``, rename): a crash while saving leaves the previous
checkpoint intact. :func:`write_tree` and :func:`read_tree` store a tree in an
open :class:`h5py.Group`, for files that hold more than a checkpoint.
"""
from __future__ import annotations

import json
import numbers
import os
from collections.abc import Mapping
from typing import Any

import h5py
import numpy as np

from .atomic import atomic_write

#: value of the root attribute ``format``
FORMAT = "multigrain-checkpoint"
#: newest ``format_version`` this module reads, and the one it writes
FORMAT_VERSION = 2
#: array dtype kinds a state tree may hold
ARRAY_KINDS = "biufcS"
_SEQUENCE = "__sequence__"
_NONE = "__none__"
_JSON_V1 = "json_attrs"
_ROOT_ATTRS = ("format", "format_version", "kind")
#: what h5py raises on a damaged file (a corrupted size can also ask for absurd memory)
_HDF5_ERRORS = (OSError, RuntimeError, KeyError, ValueError, TypeError, IndexError,
                OverflowError, SystemError, MemoryError)


class CheckpointError(ValueError):
    """A file that is not a valid multigrain checkpoint: not HDF5, truncated or
    corrupted, another format, a newer version, another kind, or values out of range
    (the message names the file and what is wrong)."""


# ----------------------------------------------------------------------------- trees
def _check_key(where: str, key: Any) -> str:
    if not isinstance(key, str) or not key or "/" in key or key.startswith("__") \
            or key in (".", ".."):
        raise ValueError(f"state tree key {where}{key!r} must be a non-empty string without "
                         f"'/' that does not start with '__'")
    return key


def _is_scalar(value: Any) -> bool:
    if value is None or isinstance(value, (bool, str, np.bool_)):
        return True
    if isinstance(value, np.generic):
        return value.dtype.kind in "biufc"
    return isinstance(value, numbers.Number) and isinstance(value, (int, float, complex))


def check_tree(tree: Mapping[str, Any], where: str = "") -> None:
    """Raise unless `tree` is a state tree (see the module docstring).

    Parameters
    ----------
    tree : dict
        Candidate state tree.
    where : str, optional
        Path of `tree` inside a larger tree, shown in messages (``"a/b/"``).

    Raises
    ------
    TypeError
        Naming the path of the first item that is neither an array of a
        supported dtype, a scalar, a sequence nor a dict (e.g. a dataclass).
    ValueError
        Naming a key that is empty, contains ``/`` or starts with ``__``, or an
        int that does not fit in int64.
    """
    if not isinstance(tree, Mapping):
        raise TypeError(f"state tree {where or '(root)'} must be a dict, got "
                        f"{type(tree).__name__}")
    for key, value in tree.items():
        _check_key(where, key)
        _check_value(f"{where}{key}", value)


def _check_value(path: str, value: Any) -> None:
    if isinstance(value, Mapping):
        check_tree(value, path + "/")
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            _check_value(f"{path}/{i}", item)
    elif isinstance(value, np.ndarray):
        if value.dtype.kind not in ARRAY_KINDS:
            raise TypeError(f"state tree item {path!r} is an array of unsupported dtype "
                            f"{value.dtype} (numeric, boolean or bytes only)")
    elif _is_scalar(value):
        if isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)) \
                and not -2**63 <= int(value) < 2**63:
            raise ValueError(f"state tree item {path!r} does not fit in int64: {value}")
    else:
        raise TypeError(f"state tree item {path!r} is a {type(value).__name__}; a state tree "
                        f"holds only arrays, scalars, strings, None, lists and dicts")


def _fixed_string(text: str) -> Any:
    """`text` as a fixed-length UTF-8 HDF5 string (stored in the checksummed object
    header, not in the unchecksummed global heap of variable-length strings)."""
    if "\x00" in text:
        return text           # fixed-length strings drop trailing NULs: keep it variable-length
    return np.bytes_(text.encode("utf-8"))


def _write_items(group: h5py.Group, items: list[tuple[str, Any]]) -> None:
    nones = []
    for key, value in items:
        if isinstance(value, Mapping):
            _write_items(group.create_group(key), list(value.items()))
        elif isinstance(value, (list, tuple)):
            sub = group.create_group(key)
            sub.attrs[_SEQUENCE] = _fixed_string("tuple" if isinstance(value, tuple) else "list")
            _write_items(sub, [(str(i), v) for i, v in enumerate(value)])
        elif isinstance(value, np.ndarray):
            if value.ndim and value.size:        # chunked, so it can carry a checksum
                group.create_dataset(key, data=value, chunks=True, fletcher32=True)
            else:
                group.create_dataset(key, data=value)
        elif value is None:
            nones.append(key)
        elif isinstance(value, str):
            group.attrs[key] = _fixed_string(value)
        else:
            group.attrs[key] = value.item() if isinstance(value, np.generic) else value
    if nones:
        group.attrs[_NONE] = _fixed_string(json.dumps(nones))


def write_tree(group: h5py.Group, tree: Mapping[str, Any]) -> None:
    """Store the state tree `tree` in the open, empty HDF5 `group` (checked first).

    Raises
    ------
    TypeError, ValueError
        As :func:`check_tree`; nothing is written then.
    """
    check_tree(tree)
    _write_items(group, list(tree.items()))


def _decode(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.generic):
        return value.item()
    return value


def read_tree(group: h5py.Group) -> dict[str, Any]:
    """The state tree stored in `group` by :func:`write_tree` (arrays are copies)."""
    tree = _read_items(group)
    if not isinstance(tree, dict):
        raise CheckpointError(f"HDF5 group {group.name!r} holds a sequence, not a state tree")
    return tree


def _read_items(group: h5py.Group) -> Any:
    attrs = {name: group.attrs[name] for name in group.attrs}
    kind = _decode(attrs.pop(_SEQUENCE, None))
    nones = json.loads(_decode(attrs.pop(_NONE, "[]")))
    json_names = set(json.loads(_decode(attrs.pop(_JSON_V1, "[]"))))
    out: dict[str, Any] = {}
    for name, value in attrs.items():
        value = _decode(value)
        out[name] = json.loads(value) if name in json_names else value
    for name in nones:
        out[name] = None
    for name, item in group.items():
        if isinstance(item, h5py.Group):
            out[name] = _read_items(item)
        elif isinstance(item, h5py.Dataset):
            out[name] = np.array(item[...], copy=True)
        elif item is None:
            raise CheckpointError(f"HDF5 group {group.name!r}: item {name!r} cannot be opened "
                                  f"(a dangling link)")
        else:
            raise CheckpointError(f"unexpected HDF5 object {group.name.rstrip('/')}/{name}")
    if kind is None:
        return out
    if kind not in ("list", "tuple"):
        raise CheckpointError(f"HDF5 group {group.name!r}: unknown sequence kind {kind!r}")
    try:
        items = [out[str(i)] for i in range(len(out))]
    except KeyError:
        raise CheckpointError(f"HDF5 group {group.name!r}: sequence items are not 0..n-1: "
                              f"{sorted(out)}") from None
    return tuple(items) if kind == "tuple" else items


# ----------------------------------------------------------------------------- files
def write_checkpoint(path: str | os.PathLike, tree: Mapping[str, Any], *, kind: str) -> None:
    """Write the state tree `tree` to the checkpoint file `path`, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Output file, normally ``*.h5``; its folder must exist.
    tree : dict
        A state tree (see the module docstring), e.g. ``scene.save_state()``.
    kind : str
        Who wrote it, stored as the root attribute ``kind`` and checked by
        :func:`read_checkpoint` (e.g. ``"dem.scene"``).

    Raises
    ------
    FileNotFoundError
        Naming the folder, if the folder of `path` does not exist.
    IsADirectoryError
        If `path` is a folder.
    TypeError, ValueError
        As :func:`check_tree` (naming the offending item); nothing is written.

    Notes
    -----
    Nothing is written at `path` until the complete file exists: the data go to
    ``path + ".tmp-<pid>"``, which is closed, flushed with ``os.fsync`` and
    renamed over `path`. On any error an existing file at `path` is unchanged.
    """
    if not isinstance(kind, str) or not kind:
        raise ValueError(f"checkpoint kind must be a non-empty string, got {kind!r}")
    if os.path.isdir(path):
        raise IsADirectoryError(f"cannot write checkpoint {os.fspath(path)!r}: it is a folder")
    check_tree(tree)
    reserved = sorted(set(tree) & set(_ROOT_ATTRS))
    if reserved:
        raise ValueError(f"state tree keys {reserved} are reserved at the root of a checkpoint")
    with atomic_write(path, fsync=True) as tmp:
        with h5py.File(tmp, "w", libver=("v110", "v110")) as f:
            f.attrs["format"] = FORMAT     # a plain string for other readers; if damaged: refused
            f.attrs["format_version"] = FORMAT_VERSION
            f.attrs["kind"] = _fixed_string(kind)
            _write_items(f, list(tree.items()))


def read_checkpoint(path: str | os.PathLike, kind: str | None = None) -> dict[str, Any]:
    """Read the state tree of a checkpoint written by :func:`write_checkpoint`.

    Parameters
    ----------
    path : str or os.PathLike
        Checkpoint file.
    kind : str, optional
        Expected writer (root attribute ``kind``); another kind is refused.
        Version-1 files have no kind and are accepted for any.

    Returns
    -------
    dict
        The state tree, without the root attributes ``format``,
        ``format_version`` and ``kind``.

    Raises
    ------
    FileNotFoundError
        If `path` does not exist.
    CheckpointError
        A ``ValueError`` naming `path`, if it is not an HDF5 file, is truncated
        or corrupted (the HDF5 library's error is chained as ``__cause__``), is
        not a multigrain checkpoint, is of a newer ``format_version`` than
        :data:`FORMAT_VERSION`, or of another `kind`.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"checkpoint {path!r} does not exist")
    if os.path.isdir(path):
        raise CheckpointError(f"{path!r} is a folder, not a multigrain checkpoint")
    try:
        is_hdf5 = h5py.is_hdf5(path)
    except _HDF5_ERRORS as error:
        raise CheckpointError(f"{path!r} is corrupted or not a multigrain checkpoint: cannot "
                              f"read it ({type(error).__name__}: {error})") from error
    if not is_hdf5:
        raise CheckpointError(f"{path!r} is corrupted or not a multigrain checkpoint: not a valid "
                              f"HDF5 file (truncated, damaged on disk, or another format)")
    try:
        with h5py.File(path, "r") as f:
            _check_format(path, f.attrs, kind)
            tree = _read_items(f)
    except CheckpointError as error:
        if path in str(error):
            raise
        raise CheckpointError(f"{path!r} is corrupted or not a multigrain checkpoint: "
                              f"{error}") from error
    except _HDF5_ERRORS as error:
        raise CheckpointError(f"{path!r} is corrupted or not a multigrain checkpoint: not a valid "
                              f"HDF5 file (truncated, damaged on disk, or written by something "
                              f"else; HDF5 reports {type(error).__name__}: {error})") from error
    for name in _ROOT_ATTRS:
        tree.pop(name, None)
    return tree


def checkpoint_kind(path: str | os.PathLike) -> str | None:
    """The ``kind`` of the checkpoint at `path` (None for version-1 files)."""
    path = os.fspath(path)
    try:
        with h5py.File(path, "r") as f:
            return _check_format(path, f.attrs, None)
    except CheckpointError:
        raise
    except _HDF5_ERRORS as error:
        raise CheckpointError(f"{path!r} is corrupted or not a multigrain checkpoint "
                              f"({type(error).__name__}: {error})") from error


def _check_format(path: str, attrs: Mapping[str, Any], kind: str | None) -> str | None:
    """Refuse a file that is not a multigrain checkpoint of a supported version and kind."""
    fmt = _decode(attrs.get("format"))
    if not isinstance(fmt, str) or fmt != FORMAT:
        raise CheckpointError(f"{path!r} is not a multigrain checkpoint "
                              f"(root attribute format={fmt!r})")
    version = _decode(attrs.get("format_version"))
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise CheckpointError(f"{path!r}: invalid checkpoint format_version {version!r} "
                              f"(supported: 1 to {FORMAT_VERSION})")
    if version > FORMAT_VERSION:
        raise CheckpointError(f"{path!r} has checkpoint format_version {version}, newer than "
                              f"{FORMAT_VERSION} supported by this multigrain; upgrade multigrain")
    found = _decode(attrs.get("kind")) if version >= 2 else None
    if version >= 2 and not isinstance(found, str):
        raise CheckpointError(f"{path!r}: checkpoint has no valid root attribute kind "
                              f"({found!r})")
    if kind is not None and found is not None and found != kind:
        raise CheckpointError(f"{path!r} is a {found!r} checkpoint, not a {kind!r} one")
    return found
