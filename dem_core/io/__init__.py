"""Output and restart files of multigrain.

Contract
--------
Functions take plain NumPy arrays (the attributes of :mod:`dem_core.state`),
never scene objects, and every file is replaced atomically with the shared
writer :func:`coupling.io.atomic.atomic_write`: it is written to a temporary
file ``<name>.tmp-<pid>`` in the same folder and renamed over the target, so
readers and restarts see the previous complete file or the new one, and the
temporary files of killed writers are removed by the next write in the folder.

- :mod:`dem_core.io.vtk`: VTU files of particles, walls and contacts, and
  ``.pvd`` time series, for ParaView.

Checkpoints are state trees in the one format of :mod:`coupling.io.checkpoint`
(:meth:`dem_core.Scene.save` / :meth:`dem_core.Scene.load`);
:class:`CheckpointError` (from there) is what a file that cannot be restored
raises.
"""
from coupling.io.checkpoint import CheckpointError

from .vtk import (
    PVDSeries,
    plane_box_polygon,
    wall_polygon,
    write_contacts_vtu,
    write_facets_vtu,
    write_particles_vtu,
    write_walls_vtu,
)

__all__ = [
    "CheckpointError",
    "PVDSeries",
    "plane_box_polygon",
    "wall_polygon",
    "write_contacts_vtu",
    "write_facets_vtu",
    "write_particles_vtu",
    "write_walls_vtu",
]
