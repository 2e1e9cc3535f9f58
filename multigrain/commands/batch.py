"""``multigrain batch SCRIPT.py TABLE``: one run of a script per row of a parameter table, on Dask.

See :mod:`multigrain.batch` for the table, the run folders, resuming and the
summary, and :mod:`multigrain.study` for what the script calls
(``multigrain.params``, ``multigrain.output_dir``, ``multigrain.result``).
Bad input (script, table, columns, values, names, options, an unreachable or
silent scheduler) exits with status 2 before any run starts; the exit status
is 1 when a run failed, 0 when every run is ok.
"""
from __future__ import annotations

import argparse
import sys

COMMAND = "batch"
HELP = "run a script once per row of a parameter table (CSV or TOML), on Dask"
DESCRIPTION = (
    "Run SCRIPT once per row of TABLE (.csv with a header row, or .toml with [[run]] tables; "
    "an optional 'name' column names the runs), each run a Python process of its own in "
    "DIR/<name>/ with its log, status and results, on a Dask LocalCluster (--workers) or an "
    "existing scheduler (--scheduler). SCRIPT declares its parameters with literal defaults, "
    "p = multigrain.params(friction=0.3, n=200), and its results with "
    "multigrain.result(porosity=...). Writes DIR/summary.csv and DIR/summary.h5; --resume "
    "skips the runs that are ok and complete. "
    "Exit status 1 if a run failed."
)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def _seconds(text: str) -> float:
    import math

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds > 0, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a number of seconds > 0, got {text!r}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``multigrain batch`` to its sub-parser."""
    parser.add_argument("script", metavar="SCRIPT", help="Python script of one run")
    parser.add_argument("table", metavar="TABLE", help="parameter table, .csv or .toml")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="output folder (default batch-<script stem>)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_positive_int, metavar="N", default=None,
                       help="worker processes of the local Dask cluster, one run at a time "
                            "each (default: usable CPUs / threads per run)")
    where.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="address of an existing Dask scheduler, e.g. tcp://host:8786 "
                            "(workers must see the script and DIR at the same paths)")
    parser.add_argument("--connect-timeout", type=_seconds, metavar="SECONDS", default=10.0,
                        help="seconds the scheduler has to answer (default 10)")
    parser.add_argument("--threads-per-run", type=_positive_int, metavar="N", default=1,
                        help="NUMBA_NUM_THREADS (and OpenMP/BLAS threads) of each run "
                             "(default 1)")
    parser.add_argument("--resume", action="store_true",
                        help="skip the runs that are ok with complete results, run the rest")
    parser.add_argument("--timeout", type=_seconds, metavar="SECONDS", default=None,
                        help="kill a run after this many seconds and record it as failed")


def main(parser: argparse.ArgumentParser, namespace: argparse.Namespace) -> int:
    """Run the batch; print one line per failed run and where the summary is.

    Returns 0 when every run is ok, 1 when one failed, 130 when interrupted;
    bad input goes through ``parser.error`` (exit status 2).
    """
    from multigrain.batch import BatchError, run_batch

    try:
        report = run_batch(namespace.script, namespace.table, namespace.out,
                           workers=namespace.workers, scheduler=namespace.scheduler,
                           connect_timeout=namespace.connect_timeout,
                           threads_per_run=namespace.threads_per_run, resume=namespace.resume,
                           timeout=namespace.timeout)
    except (BatchError, ConnectionError) as error:
        parser.error(str(error))
    except KeyboardInterrupt:
        print(f"{parser.prog}: interrupted; the runs that ended are recorded, "
              f"run again with --resume to finish", file=sys.stderr)
        return 130
    statuses = report.statuses
    n_ok = sum(1 for s in statuses.values() if s and s.get("status") == "ok")
    failed = report.failed
    skipped = f", {len(report.skipped)} skipped as complete" if report.skipped else ""
    print(f"{report.out}: {len(statuses)} runs, {n_ok} ok, {len(failed)} failed{skipped} "
          f"({report.wall_time_s:.1f} s)")
    for name in failed:
        status = statuses.get(name) or {}
        print(f"  failed: {name}: {status.get('error') or 'did not finish'} "
              f"(traceback in {report.out}/{name}/status.json, log in {report.out}/{name}/log.txt)")
    print(f"summary: {report.out}/summary.csv, {report.out}/summary.h5")
    return 1 if failed else 0
