"""dem_core — a compact Numba discrete-element engine for spheres and planar walls.

State is a structure of arrays (:mod:`dem_core.state`), kernels are plain jitted
functions over arrays (:mod:`dem_core.kernels`), and :class:`Scene` is the thin
object users script: it exposes ``step(dt)`` and an :class:`~coupling.exchange.Exchange`
of named fields for coupled solvers (``Exchange`` and ``Field`` are the coupling
protocol's, re-exported here). Nothing here knows about flow, heat or FEM.
"""
from coupling.exchange import Exchange
from coupling.field import Field

from .bonds import BondParameters
from .capillary_bridges import CapillaryParameters
from .materials import Material
from .scene import NonFiniteStateError, Scene

__all__ = ["BondParameters", "CapillaryParameters", "Exchange", "Field", "Material", "NonFiniteStateError", "Scene"]
