"""The MPI communicator of a run: mpi4py's when it is there, a serial stand-in otherwise.

Contract
--------
:func:`world` is the one place :mod:`dem_core.parallel` gets its communicator
from. A script that runs serially without mpi4py installed gets a
:class:`SerialComm` (rank 0 of 1, the collectives as identities), so the same
script runs serially or under ``mpiexec``. What must never happen is that every
rank of an ``mpiexec`` launch silently runs the whole serial problem: when the
launcher's environment says there are several ranks (:func:`under_mpiexec`) and
mpi4py does not import, :func:`world` raises the ImportError of
:func:`require_mpi` instead.

Only the lower-case (pickle-based) mpi4py methods are mirrored by
:class:`SerialComm`; reduction operators are taken by :func:`reduce_op` so
code that passes one runs without mpi4py too.
"""
from __future__ import annotations

import logging
import os
import pickle

__all__ = ["INSTALL_HINT", "SerialComm", "reduce_op", "require_mpi", "under_mpiexec", "world"]

logger = logging.getLogger("dem_core.parallel")

#: The install line every "MPI is missing" message shows.
INSTALL_HINT = "pip install 'multigrain[mpi]'"

# Launcher variables holding the number of ranks: MPICH/Hydra and Intel MPI
# (PMI_SIZE, MPI_LOCALNRANKS), Open MPI (OMPI_COMM_WORLD_SIZE), PMIx
# launchers (PMIX_SIZE), Slurm's srun (SLURM_NTASKS only with SLURM_STEP_ID,
# i.e. inside a job step, not a bare allocation), MVAPICH (MV2_COMM_WORLD_SIZE).
_SIZE_VARIABLES = ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE", "MV2_COMM_WORLD_SIZE",
                   "MPI_LOCALNRANKS")


def require_mpi():
    """The ``mpi4py.MPI`` module.

    Returns
    -------
    module
        ``mpi4py.MPI`` (importing it initialises MPI).

    Raises
    ------
    ImportError
        mpi4py or its MPI library is missing; the message gives the install
        line (``pip install 'multigrain[mpi]'``) and is chained to the
        original error.
    """
    try:
        from mpi4py import MPI
    except ImportError as err:
        raise ImportError(f"running on several MPI ranks needs mpi4py and an MPI library: "
                          f"{INSTALL_HINT} (import failed: {err})") from err
    return MPI


def _launcher_size(environ) -> int:
    for name in _SIZE_VARIABLES:
        text = environ.get(name)
        if text:
            try:
                return int(text)
            except ValueError:
                logger.debug("launcher variable %s=%r is not an integer", name, text)
    if environ.get("SLURM_STEP_ID") is not None and environ.get("SLURM_NTASKS"):
        try:
            return int(environ["SLURM_NTASKS"])
        except ValueError:
            pass
    return 1


def under_mpiexec(environ=None) -> bool:
    """Whether the launcher's environment says this process is one of several MPI ranks.

    Parameters
    ----------
    environ : mapping, optional
        Environment to read (default ``os.environ``).

    Returns
    -------
    bool
        True when a launcher variable (``PMI_SIZE``, ``OMPI_COMM_WORLD_SIZE``,
        ``PMIX_SIZE``, ``MV2_COMM_WORLD_SIZE``, ``MPI_LOCALNRANKS``, Slurm's
        ``SLURM_NTASKS`` inside a job step) gives a size > 1. ``mpiexec -n 1``
        is not "several ranks".
    """
    return _launcher_size(os.environ if environ is None else environ) > 1


def _copy(obj):
    # mpi4py's lower-case methods pickle; a serial run gets the same copy semantics.
    return pickle.loads(pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL))


class SerialComm:
    """A one-rank communicator with the lower-case mpi4py methods' serial semantics.

    Rank 0 of size 1; each collective returns what it would on a one-rank
    ``MPI.COMM_WORLD``: a (pickled) copy of the value, lists of one item for
    the gathers. The ``op`` arguments are accepted and ignored (a reduction
    over one rank is its value).
    """

    rank = 0
    size = 1

    def Get_rank(self) -> int:
        """0."""
        return 0

    def Get_size(self) -> int:
        """1."""
        return 1

    def barrier(self) -> None:
        """Nothing to wait for."""
        return None

    def Barrier(self) -> None:
        """Nothing to wait for."""
        return None

    def bcast(self, obj, root: int = 0):
        """A copy of `obj` (root must be 0)."""
        self._root(root)
        return _copy(obj)

    def allreduce(self, sendobj, op=None):
        """A copy of `sendobj` (the reduction of one value)."""
        return _copy(sendobj)

    def reduce(self, sendobj, op=None, root: int = 0):
        """A copy of `sendobj` (root must be 0)."""
        self._root(root)
        return _copy(sendobj)

    def allgather(self, sendobj) -> list:
        """``[copy of sendobj]``."""
        return [_copy(sendobj)]

    def gather(self, sendobj, root: int = 0) -> list:
        """``[copy of sendobj]`` (root must be 0)."""
        self._root(root)
        return [_copy(sendobj)]

    def scatter(self, sendobj, root: int = 0):
        """A copy of the one item of `sendobj` (root must be 0)."""
        self._root(root)
        if sendobj is None or len(sendobj) != 1:
            raise ValueError(f"scatter on one rank needs a sequence of 1 item, got "
                             f"{None if sendobj is None else len(sendobj)}")
        return _copy(sendobj[0])

    def alltoall(self, sendobj) -> list:
        """``[copy of sendobj[0]]``."""
        if len(sendobj) != 1:
            raise ValueError(f"alltoall on one rank needs a sequence of 1 item, got {len(sendobj)}")
        return [_copy(sendobj[0])]

    def Abort(self, errorcode: int = 1):
        """Exit the process with `errorcode` (``SystemExit``)."""
        raise SystemExit(errorcode)

    def __repr__(self) -> str:
        return "SerialComm(rank=0, size=1)"

    @staticmethod
    def _root(root) -> None:
        if root != 0:
            raise ValueError(f"root must be 0 on a one-rank communicator, got {root!r}")


def world(comm=None):
    """The communicator to run on.

    Parameters
    ----------
    comm : communicator, optional
        Returned as it is when given (an mpi4py ``Comm`` or a :class:`SerialComm`).

    Returns
    -------
    communicator
        `comm`; else ``MPI.COMM_WORLD`` when mpi4py imports; else a
        :class:`SerialComm`.

    Raises
    ------
    ImportError
        mpi4py does not import although the process was launched as one of
        several ranks (:func:`under_mpiexec`): otherwise each rank would run
        the whole problem on its own.
    """
    if comm is not None:
        return comm
    try:
        mpi = require_mpi()
    except ImportError:
        if under_mpiexec():
            raise
        return SerialComm()
    return mpi.COMM_WORLD


def reduce_op(name: str):
    """The mpi4py reduction operator ``name`` (``"sum"``, ``"max"``, ``"min"``, ...).

    Without mpi4py the name itself is returned (what :class:`SerialComm` ignores).
    """
    key = str(name).upper()
    try:
        from mpi4py import MPI
    except ImportError:
        return key
    try:
        return getattr(MPI, key)
    except AttributeError:
        raise ValueError(f"no MPI reduction operator {name!r}; valid: sum, prod, max, min, land, "
                         f"lor, band, bor, maxloc, minloc") from None
