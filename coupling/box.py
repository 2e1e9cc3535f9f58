"""Names of the axes and of the faces of an axis-aligned box, shared by every package.

Contract
--------
* An axis is ``"x"``, ``"y"`` or ``"z"`` (:data:`AXES`), or its index 0, 1, 2.
* A face of the box ``[lo, hi]`` is ``"x_lo"``, ``"x_hi"``, ``"y_lo"``,
  ``"y_hi"``, ``"z_lo"`` or ``"z_hi"`` (:data:`FACES`), or its index 0..5:
  face ``2 a`` is the low end of axis ``a``, face ``2 a + 1`` its high end.
  :data:`FACE_NORMALS` holds the outward unit normal of each face.
* :class:`FaceList` holds one item per face (e.g. the six wall ids of a DEM
  box) and is indexed by face name as well as by position.

Every API of ``dem_core``, ``flow``, ``thermal`` and the OpenFOAM participant
that takes an axis or a face reads it with :func:`axis_index` or
:func:`face_index`, so the same spellings work everywhere. Python and NumPy
integers are accepted; a bool, a float (even ``1.0``) or another type raises
``TypeError``, a name not in the list or an integer out of range
``ValueError``; the message names the parameter, lists the valid values and
shows the value given.
"""
from __future__ import annotations

import numbers

import numpy as np

__all__ = ["AXES", "FACES", "FACE_NORMALS", "FaceList", "axis_index", "face_index", "face_axis", "face_name"]

#: axis names, in index order
AXES = ("x", "y", "z")
#: face names of a box, in index order: low then high end of x, y, z
FACES = ("x_lo", "x_hi", "y_lo", "y_hi", "z_lo", "z_hi")
#: outward unit normal of every face, shape (6, 3)
FACE_NORMALS = np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]],
                        dtype=np.float64)

_AXES_VALID = "'x', 'y', 'z' or an integer 0, 1, 2"
_FACES_VALID = f"one of {FACES} or an integer 0..5"


def _index(value, names, name, valid):
    if isinstance(value, (str, np.str_)):
        if str(value) not in names:
            raise ValueError(f"{name} must be {valid}, got {value!r}")
        return names.index(str(value))
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be {valid}, got {value!r} ({type(value).__name__})")
    if not 0 <= int(value) < len(names):
        raise ValueError(f"{name} must be {valid}, got {value!r}")
    return int(value)


def axis_index(axis, name: str = "axis") -> int:
    """Index 0, 1, 2 of an axis given as ``"x"``, ``"y"``, ``"z"`` or an integer 0..2.

    Parameters
    ----------
    axis : str or int
        Axis name (:data:`AXES`) or index.
    name : str
        Parameter name shown in the message.

    Raises
    ------
    TypeError
        Not a string or an integer (floats such as ``1.0`` and bools included).
    ValueError
        Another name or an integer out of 0..2.
    """
    return _index(axis, AXES, name, _AXES_VALID)


def face_index(face, name: str = "face") -> int:
    """Index 0..5 of a box face given as ``"x_lo"`` ... ``"z_hi"`` (:data:`FACES`) or an
    integer 0..5; errors as :func:`axis_index` (``name`` is the parameter in the message)."""
    return _index(face, FACES, name, _FACES_VALID)


def face_axis(face) -> int:
    """Index 0..2 of the axis a face is normal to (``"y_hi"`` -> 1)."""
    return face_index(face) // 2


def face_name(face) -> str:
    """Name of a face given by name or index (``5`` -> ``"z_hi"``)."""
    return FACES[face_index(face)]


class FaceList(list):
    """Six items in face order (:data:`FACES`), indexed by face name or by position.

    A ``list`` in every other respect (iteration, ``len``, slices, equality
    with a plain list, JSON), so code indexing it with 0..5 keeps working;
    ``walls["z_hi"]`` is ``walls[5]``.

    Examples
    --------
    >>> walls = FaceList([10, 11, 12, 13, 14, 15])
    >>> walls["y_lo"], walls[2], walls.by_face()["z_hi"]
    (12, 12, 15)
    """

    def __init__(self, items=()):
        super().__init__(items)
        if len(self) != len(FACES):
            raise ValueError(f"a FaceList holds one item per face ({len(FACES)}), got {len(self)}")

    def __getitem__(self, key):
        if isinstance(key, (str, np.str_, bool, np.bool_)):
            return super().__getitem__(face_index(key))
        return super().__getitem__(key)

    def by_face(self) -> dict:
        """The items as a dict ``{"x_lo": ..., ..., "z_hi": ...}``."""
        return dict(zip(FACES, self))

    def __repr__(self) -> str:
        return f"FaceList({list.__repr__(self)})"
