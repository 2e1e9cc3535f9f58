"""``multigrain validate [--quick] [--out DIR] [--case NAME ...] [--list]``: the validation report.

Runs the validation cases of :mod:`multigrain.validation` (all, or the named
ones) and writes ``DIR/report.md``, ``DIR/report.html``, ``DIR/validation.csv``
and ``DIR/<case>.png``; prints the table (case, model, reference, value,
tolerance, verdict, wall time). Exit status 0 when no case fails, 1 when one
fails or errs (a case that cannot run here, such as OpenFOAM without its
solver, is reported as not run and does not fail), 2 for a bad command line
(an unknown case name, which lists the valid ones; an ``--out`` that is a file).
``--list`` prints the cases and runs none.
"""
from __future__ import annotations

import os

COMMAND = "validate"
HELP = "run the physics validation cases and write a report (Markdown, HTML, CSV, PNG)"
DESCRIPTION = (
    "Run each package's physics checks against their analytical or published references at "
    "sizes that show convergence, and write DIR/report.md, DIR/report.html, DIR/validation.csv "
    "and one PNG per case. Exit status 1 if any case fails. --quick runs the CI sizes (a few "
    "minutes on two cores).")


def add_arguments(parser) -> None:
    parser.add_argument("--quick", action="store_true",
                        help="the small sizes (CI): a few minutes in all")
    parser.add_argument("--out", metavar="DIR", default="validation",
                        help="output folder (created; default: ./validation)")
    parser.add_argument("--case", metavar="NAME", nargs="+", action="extend", default=None,
                        help="run only these cases (repeatable; --list names them); default: all")
    parser.add_argument("--list", action="store_true",
                        help="list the cases (name, package, reference) and exit")


def main(parser, namespace) -> int:
    import time

    from multigrain import validation
    from multigrain.validation import report

    if namespace.list:
        for case in validation.cases():
            print(f"{case.name:28s} {case.package:18s} {case.reference}")
        return 0
    out = namespace.out
    if not out:
        parser.error("argument --out: expected a folder, got an empty string")
    if os.path.exists(out) and not os.path.isdir(out):
        parser.error(f"argument --out: {out!r} exists and is not a folder")
    parent = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(parent):
        parser.error(f"argument --out: the parent folder of {out!r} does not exist")
    if not os.access(out if os.path.isdir(out) else parent, os.W_OK):
        parser.error(f"argument --out: {out!r} is not writable")
    valid = validation.names()
    if namespace.case:
        unknown = [name for name in namespace.case if name not in valid]
        if unknown:
            parser.error(f"argument --case: unknown case {unknown[0]!r}; valid: {', '.join(valid)}")
        selected = [validation.get(name) for name in dict.fromkeys(namespace.case)]
    else:
        selected = [c for c in validation.cases() if c.quick or not namespace.quick]
    start = time.perf_counter()
    outcomes = report.run_cases(selected, namespace.quick)
    total = time.perf_counter() - start
    files = report.write_report(outcomes, out, quick=namespace.quick, total_time=total)
    print(report.table(outcomes))
    print(f"total wall time {total:.1f} s; wrote {files['md']}, {files['html']}, {files['csv']}")
    return 1 if any(o.failed for o in outcomes) else 0
