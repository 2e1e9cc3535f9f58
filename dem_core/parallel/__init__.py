"""dem_core.parallel — the DEM on several MPI ranks by spatial domain decomposition.

The scene is cut into one box per rank (:func:`rcb_partition`, recursive
coordinate bisection); each rank runs the serial kernels on the spheres it owns
plus ghost copies of its neighbours' spheres within the interaction range.
The communicator comes from :func:`world`: mpi4py's ``COMM_WORLD`` when it is
installed, a one-rank :class:`SerialComm` otherwise, so one script runs
serially or under ``mpiexec -n 8 python script.py``. MPI itself is the extra
``pip install 'multigrain[mpi]'`` (mpi4py and an MPI library wheel).

:func:`distribute` turns the serial scene every rank built into a
:class:`DistributedScene` (on one rank: the scene itself). Its checkpoints are
serial checkpoints (:meth:`DistributedScene.save`, :meth:`DistributedScene.load`
on any number of ranks) and its VTK output is one piece per rank under a
``.pvtu`` index (:meth:`DistributedScene.write_vtk`), both in
:mod:`dem_core.parallel.io`.
"""
from ._mpi import INSTALL_HINT, SerialComm, reduce_op, require_mpi, under_mpiexec, world
from .partition import Partition, rcb_partition
from .scene import DistributedScene, distribute
from . import io as _io

_io.attach(DistributedScene)

__all__ = ["INSTALL_HINT", "DistributedScene", "Partition", "SerialComm", "distribute", "rcb_partition",
           "reduce_op", "require_mpi", "under_mpiexec", "world"]
