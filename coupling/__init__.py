"""Staggered coupling of multigrain solvers.

Contract
--------
A :class:`~coupling.manager.CouplingManager` advances a set of participants
through time windows. It sees each participant only through its ``step(dt)``
method, its ``max_dt()`` stability limit, ``save_state()`` / ``load_state()``
for implicit iterations and restarts, and its ``exchange`` (named fields with a
location, shape, unit, access mode and an extensive/intensive flag; see
:mod:`coupling.field`). Participants are run one after the other within a
window (explicit serial or parallel staggering, or implicit with Aitken
relaxation), and data are passed between them through user mappings (identity
by default; a mapping should conserve the sums of extensive fields such as
forces and heat rates and interpolate intensive ones such as pressure and
temperature); several sources into one extensive field (forces, heat rates)
are summed. The manager also schedules HDF5 time series (appended in place,
:mod:`coupling.io.timeseries`), VTK output and checkpoints (one HDF5 state tree
of the manager and every participant, :mod:`coupling.io.checkpoint`, no
pickle), and times each participant. :mod:`coupling.io` is the shared I/O of
all packages (the one atomic file writer, the PVD series, the checkpoint format,
the time series), :mod:`coupling.box` their names of axes and box faces,
:mod:`coupling.checks` their argument checks. This package imports no physics
package.

An OpenFOAM participant (:mod:`coupling.openfoam`) is one more
participant behind the same interface: DPMFoam restarted once per window by
file exchange (needs OpenFOAM and foamlib; imported on demand, not here).

Importing the package loads only the protocol (:mod:`coupling.field`,
:mod:`coupling.exchange`), which physics packages use; the manager's names are
loaded on first use (``coupling.CouplingManager``), so ``import dem_core`` or
``import flow`` never imports :mod:`coupling.manager`.
"""
from .exchange import ArrayExchange, Exchange
from .field import ExchangeProtocol, Field, Participant

_MANAGER_NAMES = ("Coupling", "CouplingConvergenceError", "CouplingConvergenceWarning",
                  "CouplingManager", "CouplingWindowWarning")


def __getattr__(name):
    if name in _MANAGER_NAMES:
        from . import manager
        return getattr(manager, name)
    raise AttributeError(f"module 'coupling' has no attribute {name!r}")


__all__ = ["ArrayExchange", "Coupling", "CouplingConvergenceError", "CouplingConvergenceWarning",
           "CouplingManager", "CouplingWindowWarning", "Exchange", "ExchangeProtocol", "Field",
           "Participant"]
