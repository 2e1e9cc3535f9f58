"""``multigrain plot FILE.h5 X Y1 [Y2 ...] [--out FILE.png] [--csv FILE.csv]``.

Plots columns of a recorder file (:class:`coupling.io.Recorder`) against the
column ``X``, with :func:`coupling.io.plot_record`: to the picture ``--out``
(PNG, or another extension matplotlib writes) when given, else in a window
when a display exists, else to ``FILE.png`` next to ``FILE.h5``. The file may
still be being written: its complete rows are plotted. ``--csv`` also exports
every column to a CSV file. ``--logy`` draws logarithmic vertical axes,
``--subplots`` one panel per Y.

Command-line errors (exit status 2, via ``argparse``): a missing file, a
folder, a file that is not HDF5 or not a recorder file, fewer than two column
names or unknown ones (the message lists the file's columns), a file without
rows, an ``--out`` extension matplotlib does not write, an output folder that
does not exist.
"""
from __future__ import annotations

import argparse
import os

COMMAND = "plot"
HELP = "plot columns of a recorder file (coupling.io.Recorder) to PNG or a window"
DESCRIPTION = (
    "Plot the columns Y1 [Y2 ...] of the recorder file FILE.h5 (written by coupling.io.Recorder) "
    "against the column X: to --out when given, else in a window when a display exists, else "
    "to FILE.png next to FILE.h5. Only the complete rows are read, so a file still being "
    "written can be plotted. --csv also writes every column to a CSV file."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``multigrain plot``."""
    parser.usage = ("%(prog)s [-h] FILE.h5 X Y1 [Y2 ...] [--out FILE.png] [--csv FILE.csv] "
                    "[--logy] [--subplots]")
    parser.add_argument("file", metavar="FILE.h5", help="recorder file (HDF5)")
    parser.add_argument("columns", nargs="*", metavar="COLUMN",
                        help="X, then the Y columns drawn against it (at least one)")
    parser.add_argument("--out", metavar="FILE.png", default=None,
                        help="picture to write (.png, .pdf, .svg ...); default: a window, or "
                             "FILE.png without a display")
    parser.add_argument("--csv", metavar="FILE.csv", default=None,
                        help="also write every column to this CSV file")
    parser.add_argument("--logy", action="store_true", help="logarithmic vertical axes")
    parser.add_argument("--subplots", action="store_true", help="one panel per Y column")


def main(parser: argparse.ArgumentParser, namespace: argparse.Namespace) -> int:
    """Run ``multigrain plot``; command-line errors go through ``parser.error`` (exit 2)."""
    from coupling.io import plot_record, read_record, write_record_csv
    from coupling.io.recorder import check_picture_path, display_available

    path = namespace.file
    try:
        data = read_record(path)
    except (FileNotFoundError, IsADirectoryError, ValueError) as error:
        parser.error(str(error))
    except OSError as error:                 # permission denied, a damaged file ...
        parser.error(f"cannot read recorder file {path!r}: {error.strerror or error}")
    listed = ", ".join(data) if data else "none"
    if len(namespace.columns) < 2:
        got = f"got {namespace.columns[0]!r} only" if namespace.columns else "got none"
        parser.error(f"give the column X and at least one column Y ({got}); the columns of "
                     f"{path!r}: {listed}")
    unknown = [c for c in dict.fromkeys(namespace.columns) if c not in data]
    if unknown:
        parser.error(f"unknown column{'s' if len(unknown) > 1 else ''} "
                     f"{', '.join(map(repr, unknown))}; the columns of {path!r}: {listed}")
    n_rows = next(iter(data.values())).shape[0]
    if n_rows == 0:
        parser.error(f"recorder file {path!r} holds no complete rows yet")
    out = namespace.out
    if out is None and not display_available():
        out = os.path.splitext(path)[0] + ".png"
    bad_path = (FileNotFoundError, NotADirectoryError, IsADirectoryError, ValueError)
    if out is not None:
        try:
            out = check_picture_path(out)
        except bad_path as error:
            parser.error(f"argument --out: {error}")
    if namespace.csv is not None:
        try:
            written = write_record_csv(data, namespace.csv)
        except bad_path as error:
            parser.error(f"argument --csv: {error}")
        print(f"wrote {written} ({n_rows} rows, {len(data)} columns)")
    x, *ys = namespace.columns
    written = plot_record(path, x, *ys, out=out, logy=namespace.logy,
                          subplots=namespace.subplots)
    if written is not None:
        print(f"wrote {written} ({', '.join(ys)} against {x}, {n_rows} rows)")
    return 0
