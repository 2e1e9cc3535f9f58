"""Shared I/O of multigrain: what every package writes files with.

Contract
--------
:mod:`coupling.io.atomic` is the one atomic writer: a file is written to a
temporary ``<name>.tmp-<pid>`` next to it and renamed over it once complete,
so readers and restarts see the previous complete file or the new one, and
each write removes the temporary files that killed writers left in its folder.
The physics packages import it as they import the coupling protocol
(:mod:`coupling.field`); it imports nothing from multigrain.

:mod:`coupling.io.checkpoint` is the one checkpoint format: a *state tree*
(nested dicts of arrays, scalars, strings and lists; what every participant's
``save_state()`` returns) in an HDF5 file that h5py alone reads, with no pickle.

:mod:`coupling.io.pvd` is the one ParaView ``.pvd`` series writer
(:class:`~coupling.io.pvd.PVDSeries`): resumed after a restart, later entries
dropped, rewritten atomically.

:mod:`coupling.io.recorder` is the one recorder of named scalar series
(:class:`~coupling.io.recorder.Recorder`, ``yade.plot`` style): rows appended to
an HDF5 file in place, columns that may appear later, CSV export and
matplotlib plots (:func:`~coupling.io.recorder.plot_record`), read back with
:func:`~coupling.io.recorder.read_record`.

:mod:`coupling.io.pvtu` is the one ``.pvtu`` writer (:func:`~coupling.io.pvtu.write_pvtu`):
the ``.vtu`` pieces of several MPI ranks opened in ParaView as one data set.
"""
from .atomic import (atomic_write, check_folder, remove_stale_temporaries, stale_temporary,
                     temporary_path, write_bytes, write_text)

from .checkpoint import (CheckpointError, check_tree, read_checkpoint, read_tree,
                         write_checkpoint, write_tree)
from .pvd import PVDSeries, write_vtu
from .pvtu import pvtu_arrays, write_pvtu
from .recorder import Recorder, plot_record, read_record, write_record_csv

__all__ = ["CheckpointError", "PVDSeries", "check_tree", "read_checkpoint", "read_tree", "write_checkpoint", "write_vtu",
           "write_tree", "atomic_write", "check_folder", "remove_stale_temporaries", "stale_temporary",
           "temporary_path", "write_bytes", "write_text", "Recorder", "plot_record", "read_record",
           "write_record_csv", "pvtu_arrays", "write_pvtu"]
