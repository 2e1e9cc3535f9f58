"""Commands of ``multigrain`` beyond ``run``, ``info`` and ``permeability``, one module each.

Each module defines ``COMMAND`` (the command's name), ``HELP`` (one line for
``multigrain --help``), ``DESCRIPTION`` (for ``multigrain COMMAND --help``),
``add_arguments(parser)`` and ``main(parser, namespace) -> int`` (the exit
status; command-line errors go through ``parser.error``, exit status 2).
:mod:`multigrain.cli` finds them here; a module whose name starts with ``_`` is
not a command. Keep the module's top-level imports light (argparse, the
standard library): import the physics packages, Dask or matplotlib in ``main``.
"""
