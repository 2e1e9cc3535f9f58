"""Bad input of ``multigrain validate`` and of the validation-case registry.

The command line refuses, with exit status 2 and a message naming the bad value (as every
``argparse`` error), an unknown case name (listing the valid ones), an ``--out`` that is a
file, an empty one or one whose parent folder does not exist, before any case runs. The
registry refuses a case that is not a :class:`~multigrain.validation.Case`, a bad name, a
bad tolerance and a name already taken; an unknown name lists the registered ones.
"""
import re

import pytest

from multigrain import validation
from multigrain.cli import main
from multigrain.validation import Case, report

pytestmark = pytest.mark.bad_input


def _run(quick):
    raise AssertionError("a bad command line must not run any case")


@pytest.fixture
def file_path(tmp_path):
    path = tmp_path / "report.txt"
    path.write_text("not a folder\n")
    return path


@pytest.mark.parametrize("args, message", [
    (["--case", "no_such_case"], r"argument --case: unknown case 'no_such_case'; valid: .*hertz_impact"),
    (["--case", "hertz_impact", "Hertz_Impact"], r"unknown case 'Hertz_Impact'"),
    (["--out", "{file}"], r"argument --out: '.*report\.txt' exists and is not a folder"),
    (["--out", "{missing}/sub"], r"argument --out: the parent folder of '.*missing/sub' does not exist"),
    (["--out", ""], r"argument --out: expected a folder, got an empty string"),
    (["--case"], r"argument --case: expected at least one argument"),
    (["--quick=yes"], r"argument --quick: ignored explicit argument 'yes'"),
])
def test_bad_command_line_exits_2_naming_the_value(args, message, file_path, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(report, "run_cases", _run, raising=True)
    args = [a.format(file=file_path, missing=tmp_path / "missing") for a in args]
    with pytest.raises(SystemExit) as error:
        main(["validate", *args])
    assert error.value.code == 2
    assert re.search(message, capsys.readouterr().err)


def _case(**kw):
    fields = dict(name="ok_case", package="numpy", model="m", reference="r", citation="c", compared="e",
                  tolerance=1e-3, run=lambda quick: None)
    fields.update(kw)
    return Case(**fields)


@pytest.mark.parametrize("case, error, message", [
    ("hertz_impact", TypeError, r"case must be a multigrain\.validation\.Case, got str"),
    (_case(name="Bad Name"), ValueError, r"case name must match .*, got 'Bad Name'"),
    (_case(name=""), ValueError, r"case name must match .*, got ''"),
    (_case(tolerance=-1.0), ValueError, r"tolerance must be a finite number >= 0, got -1\.0"),
    (_case(tolerance=float("nan")), ValueError, r"tolerance must be a finite number >= 0, got nan"),
    (_case(tolerance=True), ValueError, r"tolerance must be a finite number >= 0, got True"),
    (_case(run="not callable"), TypeError, r"run must be callable, got 'not callable'"),
    (_case(name="hertz_impact"), ValueError, r"a validation case named 'hertz_impact' is already registered"),
])
def test_bad_case_is_refused_naming_the_value(case, error, message):
    with pytest.raises(error, match=message):
        validation.register(case)


@pytest.mark.parametrize("call", [validation.get, validation.unregister])
def test_unknown_case_name_lists_the_valid_ones(call):
    with pytest.raises(ValueError, match=r"no validation case named 'nope'; .*hertz_impact.*terzaghi"):
        call("nope")
