"""ParaView ``.pvd`` time series: the one series writer of multigrain.

Contract
--------
A :class:`PVDSeries` is a ParaView collection file listing the data files of
one kind (``particles.pvd``, ``network_throats.pvd``, ``gauss.pvd``, ...) with
their times. Every time-series output of multigrain (DEM particles, walls,
contacts, facets and bonds; flow pores and throats; thermal particles and
pores; FEM mesh and Gauss points) goes through it.

* **Resumed**: opening a series whose file exists loads its entries, so a
  restarted run continues the series of the run it restarts.
* **Rewound**: a frame at time ``t`` supersedes every entry at or after ``t``
  (:meth:`PVDSeries.rewind`): a run restarted from a checkpoint at ``t`` keeps
  the entries before ``t`` and drops the later ones, a new run writing into an
  old folder at ``t = 0`` starts a new series. The data files themselves are
  not deleted (they are overwritten when the frame numbers come round again).
* **Atomic**: the ``.pvd`` file is rewritten after every change with
  :func:`coupling.io.atomic.atomic_write`, so ParaView can open it at any time
  during a run and a killed run leaves the previous complete file.

A writer of frames numbers its files by the length of its series after
rewinding (:meth:`PVDSeries.frame_name`), so the files of a restarted series
follow on from the kept entries::

    series = PVDSeries(os.path.join(folder, "network.pvd"))   # resumes
    series.rewind(time)                                       # restart: later entries dropped
    name = series.frame_name("network")                       # "network_000003.vtu"
    write_network_vtu(os.path.join(folder, name), ...)
    series.add(time, name)

The frames themselves are written with :func:`write_vtu` (binary VTU through
meshio, atomically).

This module imports nothing from multigrain but :mod:`coupling.io.atomic`.
"""
from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET

from .atomic import atomic_write, check_folder

__all__ = ["PVDSeries", "write_vtu"]


class PVDSeries:
    """A ParaView ``.pvd`` collection: data files with their times.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.pvd`` file; its folder must exist. If the file exists, its
        entries are loaded and the series continues it (restarts).

    Attributes
    ----------
    path : str
        The ``.pvd`` file.

    Raises
    ------
    ValueError
        If an existing file at `path` is not a ParaView collection.
    FileNotFoundError
        If the folder of `path` does not exist.

    Notes
    -----
    The file is rewritten atomically after every change, so ParaView can open
    it at any time during a run. Entries are kept in time order: after a
    restart from a checkpoint at time ``t``, call :meth:`rewind` with ``t``
    before writing the frame at ``t`` (or :meth:`truncate` to keep the entry
    at ``t`` itself).

    Examples
    --------
    >>> series = PVDSeries("results/particles.pvd")          # doctest: +SKIP
    >>> write_particles_vtu("results/particles_000001.vtu", x, r)  # doctest: +SKIP
    >>> series.add(1e-3, "particles_000001.vtu")              # doctest: +SKIP
    """

    def __init__(self, path: str | os.PathLike):
        self.path = check_folder(path)
        self._entries: list[tuple[float, str, int]] = []
        if os.path.exists(self.path):
            self._entries = self._read()

    @property
    def entries(self) -> list[tuple[float, str, int]]:
        """``(time, file, part)`` of every data set, in time order (a copy)."""
        return list(self._entries)

    @property
    def folder(self) -> str:
        """Folder of the ``.pvd`` file, which its data files are relative to."""
        return os.path.dirname(os.path.abspath(self.path))

    def __len__(self) -> int:
        return len(self._entries)

    def frame_name(self, stem: str, extension: str = ".vtu") -> str:
        """File name of the next frame: ``f"{stem}_{len(self):06d}{extension}"``.

        Call it after :meth:`rewind`, so a restarted series numbers its new
        files after the entries it kept.
        """
        return f"{stem}_{len(self._entries):06d}{extension}"

    def add(self, time: float, relative_file: str | os.PathLike, part: int = 0) -> None:
        """Append a data file at `time` and rewrite the ``.pvd`` file.

        Parameters
        ----------
        time : float
            Simulation time [s], >= the time of the last entry. An entry with
            the same time and part is replaced.
        relative_file : str or os.PathLike
            Data file, relative to the folder of the ``.pvd`` file (an absolute
            path is made relative to it).
        part : int, optional
            ParaView part number, for several blocks at one time (default 0).

        Raises
        ------
        ValueError
            If `time` is not finite or is earlier than the last entry (call
            :meth:`rewind` first after a restart).
        """
        time = float(time)
        if not math.isfinite(time):
            raise ValueError(f"time must be finite, got {time}")
        file = os.fspath(relative_file)
        if os.path.isabs(file):
            file = os.path.relpath(file, self.folder)
        file = file.replace(os.sep, "/")
        part = int(part)
        if self._entries and time < self._entries[-1][0]:
            raise ValueError(
                f"time {time!r} s is earlier than the last entry of {self.path!r} "
                f"({self._entries[-1][0]!r} s); call rewind() or truncate() after a restart"
            )
        self._entries = [e for e in self._entries if (e[0], e[2]) != (time, part)]
        self._entries.append((time, file, part))
        self._write()

    def truncate(self, time: float) -> None:
        """Drop the entries later than `time` [s] and rewrite the ``.pvd`` file.

        The data files themselves are not deleted.

        Raises
        ------
        ValueError
            If `time` is NaN.
        """
        time = self._time(time)
        self._entries = [e for e in self._entries if e[0] <= time]
        self._write()

    def rewind(self, time: float) -> None:
        """Drop the entries at or later than `time` [s], before a frame at `time`.

        What a writer calls before each frame: in a running series nothing is
        dropped; after a restart from a checkpoint at `time` (or a
        ``load_state`` to it) the entries the restored run will write again
        are dropped; a new run at ``t = 0`` in an old folder starts afresh.
        The ``.pvd`` file is rewritten only if an entry was dropped; the data
        files are not deleted.

        Raises
        ------
        ValueError
            If `time` is NaN.
        """
        time = self._time(time)
        kept = [e for e in self._entries if e[0] < time]
        if len(kept) != len(self._entries):
            self._entries = kept
            self._write()

    @staticmethod
    def _time(time: float) -> float:
        time = float(time)
        if math.isnan(time):
            raise ValueError(f"time must be a number, got {time}")
        return time

    def _read(self) -> list[tuple[float, str, int]]:
        try:
            root = ET.parse(self.path).getroot()
        except ET.ParseError as error:
            raise ValueError(f"{self.path!r} is not a valid ParaView .pvd file: {error}") from None
        collection = root.find("Collection")
        if root.tag != "VTKFile" or root.get("type") != "Collection" or collection is None:
            raise ValueError(f"{self.path!r} is not a ParaView .pvd collection")
        entries = []
        for dataset in collection.iter("DataSet"):
            try:
                entries.append((float(dataset.attrib["timestep"]), dataset.attrib["file"],
                                int(dataset.get("part", 0))))
            except (KeyError, ValueError) as error:
                raise ValueError(f"{self.path!r}: invalid DataSet entry "
                                 f"{dataset.attrib}: {error}") from None
        entries.sort(key=lambda e: e[0])
        return entries

    def _write(self) -> None:
        root = ET.Element("VTKFile", type="Collection", version="0.1",
                          byte_order="LittleEndian")
        collection = ET.SubElement(root, "Collection")
        for time, file, part in self._entries:
            ET.SubElement(collection, "DataSet", timestep=repr(time), group="",
                          part=str(part), file=file)
        tree = ET.ElementTree(root)
        ET.indent(tree)
        with atomic_write(self.path) as tmp:
            tree.write(tmp, encoding="utf-8", xml_declaration=True)


def write_vtu(path, mesh, *, compression=None) -> None:
    """Write the :class:`meshio.Mesh` `mesh` as binary VTU to `path`, atomically
    (:func:`coupling.io.atomic.atomic_write`: readers see the previous file or
    the complete new one).

    Parameters
    ----------
    path : str or os.PathLike
        Output ``.vtu`` file; its folder must exist.
    mesh : meshio.Mesh
        The points, cells and data to write.
    compression : {None, "zlib", "lzma"}, optional
        Compression of the data arrays (meshio's; None: uncompressed).
    """
    import meshio

    with atomic_write(path) as tmp:
        meshio.write(tmp, mesh, file_format="vtu", binary=True, compression=compression)
