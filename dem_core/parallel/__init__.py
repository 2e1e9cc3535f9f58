"""dem_core.parallel — the DEM on several MPI ranks by spatial domain decomposition.

The scene is cut into one box per rank (:func:`rcb_partition`, recursive
coordinate bisection); each rank runs the serial kernels on the spheres it owns
plus ghost copies of its neighbours' spheres within the interaction range.
The communicator comes from :func:`world`: mpi4py's ``COMM_WORLD`` when it is
installed, a one-rank :class:`SerialComm` otherwise, so one script runs
serially or under ``mpiexec -n 8 python script.py``. MPI itself is the extra
``pip install 'multigrain[mpi]'`` (mpi4py and an MPI library wheel).
"""
from ._mpi import INSTALL_HINT, SerialComm, reduce_op, require_mpi, under_mpiexec, world
from .partition import Partition, rcb_partition

__all__ = ["INSTALL_HINT", "Partition", "SerialComm", "rcb_partition", "reduce_op", "require_mpi",
           "under_mpiexec", "world"]
