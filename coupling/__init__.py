"""Staggered coupling of multigrain solvers (not implemented yet; see issue 4).

Contract
--------
A ``CouplingManager`` advances a set of participants through time windows. It
sees each participant only through its ``step(dt)`` method, its ``max_dt()``
stability limit, ``save_state()`` / ``load_state()`` for implicit iterations
and restarts, and its ``exchange`` (named fields with a location, shape, unit,
access mode and an extensive/intensive flag). Participants are run one after the
other within a window (staggered, explicit or implicit with relaxation), and
data are mapped between them so that extensive fields (forces, heat rates)
conserve their sums and intensive fields (pressure, temperature) are
interpolated. This package imports no physics package.

An OpenFOAM participant (``coupling.openfoam``) is one more participant behind
the same interface (not implemented yet; see issue 7).
"""
