"""ParaView ``.pvtu`` index: several ``.vtu`` pieces opened as one data set.

Contract
--------
A run on several MPI ranks writes one ``.vtu`` piece per rank (each with
:func:`coupling.io.pvd.write_vtu`) and one ``.pvtu`` file (:func:`write_pvtu`)
that lists the pieces and declares the arrays they all hold, the
``PUnstructuredGrid`` of the VTK XML formats [1]_. ParaView (and VTK's
``vtkXMLPUnstructuredGridReader``, e.g. through pyvista) opens the ``.pvtu`` as
one unstructured grid with the points of every piece; a ``.pvd`` series
(:class:`coupling.io.pvd.PVDSeries`) lists the ``.pvtu`` files of the steps.

Every piece must hold the declared point (and cell) arrays with the declared
type and number of components, and its points with the declared type, as the
reader checks them. :func:`pvtu_arrays` derives the declaration from the
arrays a piece is written with. The ``.pvtu`` is written atomically
(:func:`coupling.io.atomic.write_text`).

This module imports nothing from multigrain but :mod:`coupling.io.atomic`.

References
----------
.. [1] Kitware (2023). VTK file formats: parallel XML formats (PUnstructuredGrid).
   https://docs.vtk.org/en/latest/design_documents/VTKFileFormats.html
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence

import numpy as np

from .atomic import check_folder, write_text

__all__ = ["pvtu_arrays", "write_pvtu"]

#: NumPy dtype name -> VTK XML type name
VTK_TYPES = {"int8": "Int8", "uint8": "UInt8", "int16": "Int16", "uint16": "UInt16",
             "int32": "Int32", "uint32": "UInt32", "int64": "Int64", "uint64": "UInt64",
             "float32": "Float32", "float64": "Float64"}


def _vtk_type(name: str, dtype) -> str:
    if isinstance(dtype, str) and dtype in VTK_TYPES.values():
        return dtype
    try:
        key = np.dtype(dtype).name
    except TypeError:
        key = None
    if key == "bool":
        key = "uint8"                   # the piece writers store booleans as uint8
    if key not in VTK_TYPES:
        raise ValueError(f"array {name!r}: dtype {dtype!r} has no VTK type; valid: "
                         f"{', '.join(VTK_TYPES)} (or {', '.join(VTK_TYPES.values())})")
    return VTK_TYPES[key]


def _declarations(kind: str, arrays) -> list[tuple[str, str, int]]:
    if arrays is None:
        return []
    if not isinstance(arrays, Mapping):
        raise TypeError(f"{kind} must map each array name to (dtype, n_components), got "
                        f"{type(arrays).__name__}")
    out = []
    for name, spec in arrays.items():
        if not isinstance(name, str) or not name:
            raise ValueError(f"{kind}: array names must be non-empty strings, got {name!r}")
        try:
            dtype, n_components = spec
        except (TypeError, ValueError):
            raise TypeError(f"{kind}[{name!r}] must be (dtype, n_components), got {spec!r}") from None
        if isinstance(n_components, bool) or not isinstance(n_components, (int, np.integer)) \
                or n_components < 1:
            raise ValueError(f"{kind}[{name!r}]: n_components must be an integer >= 1, got "
                             f"{n_components!r}")
        out.append((name, _vtk_type(name, dtype), int(n_components)))
    return out


def pvtu_arrays(data: Mapping[str, np.ndarray] | None) -> dict[str, tuple[str, int]]:
    """The ``{name: (dtype, n_components)}`` declaration of the arrays of a piece.

    Parameters
    ----------
    data : dict of str to ndarray
        Point (or cell) arrays as a piece is written with them, each ``(n,)``
        or ``(n, k)``.

    Returns
    -------
    dict
        ``{name: (dtype name, 1 or k)}`` (booleans declared ``uint8``, as the
        piece writers store them).
    """
    out = {}
    for name, value in (data or {}).items():
        arr = np.asarray(value)
        if arr.ndim not in (1, 2):
            raise ValueError(f"array {name!r} must have shape (n,) or (n, k), got {arr.shape}")
        dtype = "uint8" if arr.dtype == bool else arr.dtype.name
        out[name] = (dtype, 1 if arr.ndim == 1 else int(arr.shape[1]))
    return out


def write_pvtu(path: str | os.PathLike, pieces: Sequence[str], point_arrays: Mapping,
               cell_arrays: Mapping | None = None, *, points_dtype: str = "float64") -> None:
    """Write a ``.pvtu`` file that opens the ``.vtu`` `pieces` as one data set.

    Parameters
    ----------
    path : str or os.PathLike
        Output ``.pvtu`` file; its folder must exist.
    pieces : sequence of str
        The pieces' ``.vtu`` file names relative to the folder of `path`
        (an absolute path is made relative to it), at least one.
    point_arrays : dict
        ``{name: (dtype, n_components)}`` of the point data every piece holds;
        dtype a NumPy name (``"float64"``) or a VTK one (``"Float64"``).
    cell_arrays : dict, optional
        The same for cell data.
    points_dtype : str, optional
        Type of the pieces' point coordinates (default float64).

    Raises
    ------
    ValueError
        No piece, an empty piece name, a dtype without VTK type, a component
        count < 1.
    TypeError
        The declarations are not ``{name: (dtype, n_components)}``.
    FileNotFoundError
        If the folder of `path` does not exist.
    """
    path = check_folder(path)
    folder = os.path.dirname(os.path.abspath(path))
    if isinstance(pieces, (str, bytes)) or not isinstance(pieces, Sequence):
        raise TypeError(f"pieces must be a sequence of file names, got {pieces!r}")
    names = []
    for piece in pieces:
        name = os.fspath(piece)
        if not isinstance(name, str) or not name:
            raise ValueError(f"pieces must be non-empty file names, got {piece!r}")
        if os.path.isabs(name):
            name = os.path.relpath(name, folder)
        names.append(name.replace(os.sep, "/"))
    if not names:
        raise ValueError("pieces must name at least one .vtu file, got none")
    points = _vtk_type("points", points_dtype)
    root = ET.Element("VTKFile", type="PUnstructuredGrid", version="1.0",
                      byte_order="LittleEndian", header_type="UInt64")
    grid = ET.SubElement(root, "PUnstructuredGrid", GhostLevel="0")
    for tag, kind, arrays in (("PPointData", "point_arrays", point_arrays),
                              ("PCellData", "cell_arrays", cell_arrays)):
        declared = _declarations(kind, arrays)
        if declared:
            section = ET.SubElement(grid, tag)
            for name, vtk_type, n_components in declared:
                ET.SubElement(section, "PDataArray", type=vtk_type, Name=name,
                              NumberOfComponents=str(n_components))
    ppoints = ET.SubElement(grid, "PPoints")
    ET.SubElement(ppoints, "PDataArray", type=points, Name="Points", NumberOfComponents="3")
    for name in names:
        ET.SubElement(grid, "Piece", Source=name)
    tree = ET.ElementTree(root)
    ET.indent(tree)
    text = '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
    write_text(path, text)
