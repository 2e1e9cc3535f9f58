"""Bad input to ``multigrain batch``: a clear error (exit status 2) before any run starts.

Every case checks that the message names the offending value and that no
output folder was written (no run started).
"""
import os
import re
import socket
import threading

import pytest

from multigrain.cli import main

pytestmark = pytest.mark.bad_input

SCRIPT = "import multigrain\np = multigrain.params(seed=1, mu=0.3, smooth=False)\n"

#: (id, script text or None for a missing script, table name, table text, options, regex)
CASES = [
    ("undeclared-column", SCRIPT, "t.csv", "seed,frobnicate\n1,2\n", [],
     r"t\.csv:2: column 'frobnicate' is not a parameter of script .*declares \['seed', 'mu', 'smooth'\]"),
    ("no-declaration", "print('no params')\n", "t.csv", "seed\n1\n", [],
     r"column 'seed' is not a parameter .*declares none \(no multigrain\.params"),
    ("missing-script", None, "t.csv", "seed\n1\n", [], r"script not found: '.*nope\.py'"),
    ("malformed-row", SCRIPT, "t.csv", "seed,mu\n1,0.1\n2,0.2,9\n", [],
     r"t\.csv:3: 3 fields, but the header has 2 \(seed, mu\): '2,0\.2,9'"),
    ("bad-quote", SCRIPT, "t.csv", 'seed,mu\n1,"0.1\n', [], r"t\.csv:\d+: malformed CSV"),
    ("duplicate-header", SCRIPT, "t.csv", "seed,seed\n1,2\n", [],
     r"t\.csv:1: column 'seed' appears twice"),
    ("duplicate-name", SCRIPT, "t.csv", "name,seed\na,1\nb,2\nA,3\n", [],
     r"t\.csv:4: duplicate run name 'A' \(also at .*t\.csv:2\)"),
    ("unsafe-name", SCRIPT, "t.csv", "name,seed\n../up,1\n", [],
     r"t\.csv:2: run name '\.\./up' is not a safe folder name"),
    ("int-not-converting", SCRIPT, "t.csv", "seed\nabc\n", [],
     r"t\.csv:2: parameter 'seed': 'abc' does not convert to int \(the type of its default 1\)"),
    ("float-not-converting", SCRIPT, "t.csv", "mu\n0.3x\n", [],
     r"t\.csv:2: parameter 'mu': '0\.3x' does not convert to float"),
    ("bool-not-converting", SCRIPT, "t.csv", "smooth\nmaybe\n", [],
     r"parameter 'smooth': 'maybe' does not convert to bool"),
    ("toml-not-converting", SCRIPT, "t.toml", "[[run]]\nseed = 1.5\n", [],
     r"t\.toml: run 1: parameter 'seed': 1\.5 does not convert to int"),
    ("toml-array", SCRIPT, "t.toml", "[[run]]\nmu = [1, 2]\n", [],
     r"t\.toml: run 1: 'mu' = \[1, 2\] is not a number, bool or string"),
    ("toml-top-level", SCRIPT, "t.toml", "mu = 1\n", [], r"t\.toml.*top-level key\(s\) \['mu'\]"),
    ("toml-malformed", SCRIPT, "t.toml", "[[run]\n", [], r"t\.toml.*malformed TOML"),
    ("empty-table", SCRIPT, "t.csv", "seed,mu\n", [], r"table '.*t\.csv' has no runs"),
    ("bad-extension", SCRIPT, "t.xlsx", "seed\n1\n", [], r"expected a \.csv or \.toml file, got extension '\.xlsx'"),
    ("missing-table", SCRIPT, None, None, [], r"table not found: '.*absent\.csv'"),
    ("non-literal-default", "import multigrain\nN = 3\np = multigrain.params(n=N)\n", "t.csv",
     "n\n1\n", [], r"s\.py:3: the default of parameter 'n' must be a literal .*got 'N'"),
    ("list-default", "import multigrain\np = multigrain.params(n=[1])\n", "t.csv", "n\n1\n", [],
     r"s\.py:2: parameter 'n': the default must be an int, float, bool or str, got \[1\]"),
    ("name-parameter", "import multigrain\np = multigrain.params(name='x')\n", "t.csv", "name\na\n",
     [], r"declares a parameter 'name'"),
    ("syntax-error", "import multigrain\np = multigrain.params(n=\n", "t.csv", "n\n1\n", [],
     r"script '.*s\.py' does not parse"),
    ("zero-workers", SCRIPT, "t.csv", "seed\n1\n", ["--workers", "0"],
     r"--workers: expected an integer >= 1, got '0'"),
    ("negative-timeout", SCRIPT, "t.csv", "seed\n1\n", ["--timeout=-1"],
     r"--timeout: expected a number of seconds > 0, got '-1'"),
    ("threads-per-run", SCRIPT, "t.csv", "seed\n1\n", ["--threads-per-run", "x"],
     r"--threads-per-run: expected an integer >= 1, got 'x'"),
    ("bad-address", SCRIPT, "t.csv", "seed\n1\n", ["--scheduler", "localhost:8786"],
     r"scheduler: expected an address like 'tcp://host:8786', got 'localhost:8786'"),
]


def _run(tmp_path, capsys, script, table_name, table, options):
    script_path = tmp_path / ("s.py" if script is not None else "nope.py")
    if script is not None:
        script_path.write_text(script)
    table_path = tmp_path / (table_name or "absent.csv")
    if table is not None:
        table_path.write_text(table)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as excinfo:
        main(["batch", str(script_path), str(table_path), "--out", str(out), *options])
    assert excinfo.value.code == 2
    assert not out.exists(), "an output folder was written before the error"
    return capsys.readouterr().err


@pytest.mark.parametrize("script, table_name, table, options, pattern",
                         [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_batch_input_is_refused_before_any_run(tmp_path, capsys, script, table_name, table,
                                                    options, pattern):
    err = _run(tmp_path, capsys, script, table_name, table, options)
    assert re.search(pattern, err), err


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_is_refused(tmp_path, capsys):
    port = _free_port()
    err = _run(tmp_path, capsys, SCRIPT, "t.csv", "seed\n1\n",
               ["--scheduler", f"tcp://127.0.0.1:{port}", "--connect-timeout", "2"])
    assert re.search(rf"cannot reach the Dask scheduler at 'tcp://127\.0\.0\.1:{port}' within "
                     r"2 s: nothing listens there \(connection refused\)", err), err


def test_silent_scheduler_times_out(tmp_path, capsys):
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)                                 # accepts, never answers
    accepted = []
    stop = threading.Event()

    def accept():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                accepted.append(server.accept()[0])
            except OSError:
                continue

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    port = server.getsockname()[1]
    try:
        err = _run(tmp_path, capsys, SCRIPT, "t.csv", "seed\n1\n",
                   ["--scheduler", f"tcp://127.0.0.1:{port}", "--connect-timeout", "0.5"])
    finally:
        stop.set()
        thread.join()
        for conn in accepted:
            conn.close()
        server.close()
    assert re.search(rf"cannot reach the Dask scheduler at 'tcp://127\.0\.0\.1:{port}' within "
                     r"0\.5 s: it accepts connections but gave no Dask handshake", err), err


def test_a_folder_in_use_by_a_live_batch_is_refused(tmp_path, capsys):
    (tmp_path / "s.py").write_text(SCRIPT)
    (tmp_path / "t.csv").write_text("seed\n1\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / ".batch-lock").write_text(f"{os.getppid()}\n")      # a live process
    with pytest.raises(SystemExit) as excinfo:
        main(["batch", str(tmp_path / "s.py"), str(tmp_path / "t.csv"), "--out", str(out)])
    assert excinfo.value.code == 2
    assert re.search(rf"another multigrain batch \(process {os.getppid()}\) is writing to",
                     capsys.readouterr().err)
    assert sorted(p.name for p in out.iterdir()) == [".batch-lock"]
