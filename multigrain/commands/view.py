"""``multigrain view FILE``: a 3-D window on a VTK file, series or scene checkpoint.

``FILE`` is a ``.vtu`` (or ``.vtk``, ``.vtp``) file or a ``.pvd`` series
written by multigrain's VTK writers (``Scene.write_vtk``, the flow network
series, ...) or a scene checkpoint (``Scene.save``, ``.h5``). A particle file
(``particles.pvd``, ``particles_NNNNNN.vtu``) is drawn as spheres with their
radii, with the walls and facets of the same frame when their files lie beside
it. Where a display exists a window opens (:func:`multigrain.render.view`);
with ``--screenshot OUT.png`` the picture is rendered off-screen instead
(:func:`multigrain.render.snapshot`), which needs no display. Without a
display and without ``--screenshot`` the command fails with a message that
suggests it. Errors (missing or unreadable file, unknown ``--color-by``
array, no display) exit with status 2 and a message on stderr.
"""
from __future__ import annotations

import argparse

COMMAND = "view"
HELP = "3-D view of a .vtu/.pvd file or a scene checkpoint (window, or --screenshot PNG)"
DESCRIPTION = (
    "Open an interactive 3-D window on FILE: a .vtu/.vtk/.vtp file or .pvd series of "
    "multigrain's VTK writers (spheres drawn with their radii, walls and facets of the same "
    "frame beside it), or a scene checkpoint (.h5). With --screenshot OUT.png render "
    "off-screen to a picture instead (no display needed)."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE",
                        help=".vtu/.vtk/.vtp file, .pvd series or scene checkpoint (.h5)")
    parser.add_argument("--screenshot", metavar="OUT.png", default=None,
                        help="render off-screen to this picture (.png, .jpg, .bmp, .tif) "
                             "instead of opening a window")
    parser.add_argument("--color-by", metavar="NAME", default=None,
                        help="array to colour by: a point or cell array of the file (vectors "
                             "as their magnitude), or for a checkpoint a sphere field such as "
                             "velocity, force, stress, temperature")
    parser.add_argument("--time", type=float, metavar="T", default=None,
                        help="frame of a .pvd series: the first at or after T seconds "
                             "(default the last)")
    parser.add_argument("--window-size", type=int, nargs=2, metavar=("W", "H"),
                        default=(1024, 768), help="window or picture size in pixels "
                                                  "(default 1024 768)")
    parser.add_argument("--camera", default="iso",
                        choices=("iso", "xy", "xz", "yz", "yx", "zx", "zy"),
                        help="view direction (default iso)")
    parser.add_argument("--zoom", type=float, default=1.0, help="zoom factor (default 1)")
    parser.add_argument("--cmap", default="viridis", help="colour map (default viridis)")


def main(parser: argparse.ArgumentParser, namespace: argparse.Namespace) -> int:
    from multigrain import render

    options = dict(color_by=namespace.color_by, time=namespace.time,
                   window_size=tuple(namespace.window_size), camera=namespace.camera,
                   zoom=namespace.zoom, cmap=namespace.cmap)
    if namespace.time is not None and not namespace.file.lower().endswith(".pvd"):
        parser.error(f"argument --time: only a .pvd series has frames, got {namespace.file!r}")
    try:
        if namespace.screenshot is not None:
            render.snapshot(namespace.file, namespace.screenshot, **options)
        else:
            render.view(namespace.file, **options)
    except render.NoDisplayError:
        parser.error(f"no display to open a window on (DISPLAY is not set); render "
                     f"off-screen instead: multigrain view {namespace.file} --screenshot OUT.png")
    except (ValueError, TypeError, OSError, ImportError, render.OffscreenUnavailableError) \
            as error:
        parser.error(str(error))
    return 0
