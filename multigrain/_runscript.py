"""``python -m multigrain._runscript SCRIPT``: one run of a batch, in its own process.

Runs SCRIPT as ``__main__`` (``sys.argv == [SCRIPT]``, its folder first on
``sys.path``, as ``python SCRIPT`` does). An exception leaving the script
(``SystemExit`` with a non-zero code included) is printed to stderr and
written to ``traceback.txt`` in the working directory (the run folder; frames
of this runner left out), and the process exits with status 1 (or the
``SystemExit`` code). A watchdog thread ends the process, and its process
group when it leads one, as soon as its parent process is gone (the batch was
killed), so no run outlives its batch.
"""
from __future__ import annotations

import os
import runpy
import signal
import sys
import threading
import time
import traceback

#: seconds between two checks that the parent process is alive
_WATCH_EVERY = 0.25
TRACEBACK_FILE = "traceback.txt"


def _watch_parent() -> None:
    parent = os.getppid()

    def watch():
        while True:
            time.sleep(_WATCH_EVERY)
            if os.getppid() != parent:
                if hasattr(os, "killpg") and os.getpgrp() == os.getpid():
                    try:
                        os.killpg(os.getpgrp(), signal.SIGKILL)
                    except OSError:
                        pass
                os._exit(137)

    threading.Thread(target=watch, name="multigrain-batch-watchdog", daemon=True).start()


def _record(exc: BaseException) -> None:
    tb = exc.__traceback__
    skip = {__file__, runpy.__file__, runpy.run_path.__code__.co_filename}   # "<frozen runpy>"
    while tb is not None and tb.tb_frame.f_code.co_filename in skip:
        tb = tb.tb_next
    text = "".join(traceback.format_exception(type(exc), exc, tb))
    sys.stderr.write(text)
    sys.stderr.flush()
    try:
        from coupling.io.atomic import write_text

        write_text(TRACEBACK_FILE, text)
    except Exception:                              # noqa: BLE001 - the log still has it
        with open(TRACEBACK_FILE, "w", encoding="utf-8") as handle:
            handle.write(text)


def main(argv: list[str]) -> int:
    """Run the script ``argv[0]``; return the exit status (see the module docstring)."""
    if len(argv) != 1:
        sys.stderr.write("usage: python -m multigrain._runscript SCRIPT\n")
        return 2
    script = argv[0]
    _watch_parent()
    sys.argv = [script]
    sys.path[0] = os.path.dirname(os.path.abspath(script))    # -m put the working directory there
    try:
        runpy.run_path(script, run_name="__main__")
    except SystemExit as exc:
        code = exc.code
        if code is None or code == 0:
            return 0
        _record(exc)
        return code if isinstance(code, int) else 1
    except BaseException as exc:                   # noqa: BLE001 - recorded, then status 1
        _record(exc)
        return 1
    return 0


if __name__ == "__main__":
    status = main(sys.argv[1:])
    sys.stdout.flush()
    sys.stderr.flush()
    sys.exit(status)
