"""multigrain: the command line and the distribution's version.

The physics lives in the packages ``dem_core`` (discrete elements), ``flow``
(pore-scale flow), ``thermal`` (heat), ``fem`` (FEM x DEM) and ``coupling``
(fields, exchange, coupling manager, OpenFOAM participant). This package is the
one place that knows all of them: the ``multigrain`` command
(:mod:`multigrain.cli`, also ``python -m multigrain``).

A study script declares its parameters, output folder and result scalars
with :func:`params`, :func:`output_dir` and :func:`result`
(:mod:`multigrain.study`), for ``multigrain batch`` (:mod:`multigrain.batch`).
The submodules :mod:`~multigrain.presets` (coupling route lists),
:mod:`~multigrain.render` (3-D pictures) and :mod:`~multigrain.validation` are
imported on first use (``multigrain.presets.dem_flow(...)`` works after
``import multigrain``).
"""
from __future__ import annotations

import importlib.metadata

try:
    __version__ = importlib.metadata.version("multigrain")
except importlib.metadata.PackageNotFoundError:   # a source tree that is not installed
    __version__ = "unknown"

from .study import Params, output_dir, params, result

__all__ = ["Params", "__version__", "output_dir", "params", "result"]

_LAZY = ("presets", "render", "validation", "batch", "components")


def __getattr__(name):
    """Import the submodules of :data:`_LAZY` on first access (they import the physics)."""
    if name in _LAZY:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

