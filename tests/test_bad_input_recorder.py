"""Bad input to the recorder (:class:`coupling.io.Recorder`), its plots and ``multigrain plot``.

Reference: the error contract of the project style guide (section *Errors*):
the API validates its arguments and raises ``ValueError`` (bad value) or
``TypeError`` (bad type) whose message names the parameter or column and the
offending value; numbers are never coerced from strings, booleans or complex
numbers. A recorder never overwrites a file that is not a recorder file. NaN is
a legitimate value (*missing*), and so is an infinity with ``allow_inf=True``.
The command line exits with status 2 and says what is wrong; unknown columns
are listed with the valid ones.
"""
import math
import os
import re

import h5py
import numpy as np
import pytest

pytestmark = pytest.mark.bad_input

from coupling.io import Recorder, plot_record, read_record, write_checkpoint
from multigrain.cli import main


@pytest.fixture(autouse=True)
def no_display(monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    import matplotlib

    matplotlib.use("Agg", force=True)


@pytest.fixture
def recorded(tmp_path):
    """A closed recorder file with columns t, a, b and 5 rows."""
    path = tmp_path / "r.h5"
    with Recorder(path) as rec:
        for k in range(5):
            rec.add(t=float(k), a=k * 2.0, b=-k)
    return path


# ------------------------------------------------------------------ constructor
@pytest.mark.parametrize("kwargs, error, pattern", [
    (dict(flush_every=0), ValueError, r"flush_every must be >= 1, got 0"),
    (dict(flush_every=-3), ValueError, r"flush_every must be >= 1, got -3"),
    (dict(flush_every=1.5), TypeError, r"flush_every must be an integer, got 1\.5"),
    (dict(flush_every="2"), TypeError, r"flush_every must be an integer, got '2'"),
    (dict(flush_every=True), TypeError, r"flush_every must be an integer, got True"),
    (dict(mode="r"), ValueError, r"mode must be one of 'w', 'a', got 'r'"),
    (dict(mode="append"), ValueError, r"mode must be one of 'w', 'a', got 'append'"),
    (dict(allow_inf="yes"), TypeError, r"allow_inf must be True or False, got 'yes'"),
    (dict(fsync=2), TypeError, r"fsync must be True or False, got 2"),
    (dict(units=["s"]), TypeError, r"units must be a mapping .*got \['s'\]"),
    (dict(units={"time": 1}), TypeError, r"unit of column 'time' must be a str, got 1"),
    (dict(units={"a/b": "s"}), ValueError, r"column name must be .*got 'a/b'"),
])
def test_bad_constructor_arguments(tmp_path, kwargs, error, pattern):
    with pytest.raises(error, match=pattern):
        Recorder(tmp_path / "r.h5", **kwargs)
    assert not (tmp_path / "r.h5").exists()


@pytest.mark.parametrize("where, error, pattern", [
    ("missing/r.h5", FileNotFoundError, r"folder .*missing.* does not exist"),
    ("file.txt/r.h5", NotADirectoryError, r"file\.txt.* is not a folder"),
    ("folder", IsADirectoryError, r"recorder file .*folder.* is a folder"),
])
def test_bad_paths(tmp_path, where, error, pattern):
    (tmp_path / "file.txt").write_text("x")
    (tmp_path / "folder").mkdir()
    with pytest.raises(error, match=pattern):
        Recorder(tmp_path / where)


@pytest.mark.parametrize("path", [3, None, b"r.h5"])
def test_path_not_a_file_name(path):
    with pytest.raises(TypeError, match=rf"recorder path must be a file name .*got {path!r}"):
        Recorder(path)


@pytest.mark.parametrize("mode", ["w", "a"])
@pytest.mark.parametrize("content, pattern", [
    ("text", r"exists and is not an HDF5 file"),
    ("hdf5", r"is an HDF5 file, not a recorder file"),
    ("checkpoint", r"is a multigrain-checkpoint file, not a recorder file"),
])
def test_other_files_are_never_overwritten(tmp_path, mode, content, pattern):
    """A path holding something else (a text file, another HDF5 file, a checkpoint) is
    refused in both modes and left byte for byte as it was."""
    path = tmp_path / "r.h5"
    if content == "text":
        path.write_text("time,energy\n0,1\n")
    elif content == "hdf5":
        with h5py.File(path, "w") as f:
            f["x"] = np.arange(3)
    else:
        write_checkpoint(str(path), {"x": np.arange(3.0)}, kind="test")
    before = path.read_bytes()
    with pytest.raises(ValueError, match=pattern + r".*choose another file name"):
        Recorder(path, mode=mode)
    assert path.read_bytes() == before


# ------------------------------------------------------------------ rows
@pytest.mark.parametrize("value, error, pattern", [
    ("1.0", TypeError, r"column 'e' must be a real number, got '1\.0' \(a string"),
    (b"1", TypeError, r"column 'e' must be a real number, got b'1'"),
    (1 + 2j, TypeError, r"column 'e' must be a real number, got \(1\+2j\) .*imaginary"),
    (True, TypeError, r"column 'e' must be a real number, got True \(a bool\).*int\(flag\)"),
    (np.bool_(False), TypeError, r"column 'e' must be a real number, got False \(a bool\)"),
    (None, TypeError, r"column 'e' must be a real number, got None; pass nan"),
    ([1.0, 2.0], TypeError, r"column 'e' takes one real number per row, got an array of "
                            r"shape \(2,\)"),
    (np.zeros(3), TypeError, r"column 'e' takes one real number per row, got an array of "
                             r"shape \(3,\)"),
    (np.zeros((1, 1)), TypeError, r"shape \(1, 1\)"),
    (math.inf, ValueError, r"column 'e' must be finite \(or nan for a missing value\), got "
                           r"inf; .*allow_inf=True"),
    (-np.inf, ValueError, r"column 'e' must be finite .*got -inf"),
    (10 ** 400, ValueError, r"column 'e': 1000.* is beyond the float64 range"),
])
def test_bad_values_name_their_column(tmp_path, value, error, pattern):
    """The bad row is refused as a whole: the valid columns of it are not stored either."""
    with Recorder(tmp_path / "r.h5") as rec:
        rec.add(t=0.0, e=1.0)
        with pytest.raises(error, match=pattern):
            rec.add(t=1.0, e=value)
        assert rec.n_rows == 1
    assert read_record(tmp_path / "r.h5")["t"].tolist() == [0.0]


@pytest.mark.parametrize("value", [math.nan, np.float32("nan"), np.array(2.5), np.int64(3),
                                   np.float16(1.5)])
def test_legitimate_values(tmp_path, value):
    """NaN (missing), 0-d arrays and NumPy scalars are recorded as the float they hold."""
    with Recorder(tmp_path / "r.h5") as rec:
        rec.add(e=value)
    np.testing.assert_array_equal(read_record(tmp_path / "r.h5")["e"], [float(value)])


def test_inf_allowed_when_asked(tmp_path):
    with Recorder(tmp_path / "r.h5", allow_inf=True) as rec:
        rec.add(e=-math.inf)
    assert read_record(tmp_path / "r.h5")["e"].tolist() == [-math.inf]


@pytest.mark.parametrize("name, error", [
    ("", ValueError), ("a/b", ValueError), ("/a", ValueError), (".", ValueError),
    ("..", ValueError), (" a", ValueError), ("a\0b", ValueError), (3, TypeError),
    (("a",), TypeError),
])
def test_bad_column_names(tmp_path, name, error):
    with Recorder(tmp_path / "r.h5") as rec:
        with pytest.raises(error, match=r"column name must be .*got " + re.escape(repr(name))):
            rec.callback(lambda obj: {name: 1.0})(None)
        if isinstance(name, str):
            with pytest.raises(error, match=r"column name must be"):
                rec.add(**{name: 1.0})


def test_empty_row(tmp_path):
    with Recorder(tmp_path / "r.h5") as rec:
        with pytest.raises(ValueError, match=r"row needs at least one named scalar"):
            rec.add()


def test_add_after_close(tmp_path):
    rec = Recorder(tmp_path / "r.h5")
    rec.close()
    rec.close()                                   # harmless
    with pytest.raises(ValueError, match=r"recorder .*r\.h5' is closed"):
        rec.add(t=1.0)


@pytest.mark.parametrize("func", [None, 3, "energy"])
def test_callback_not_callable(tmp_path, func):
    with Recorder(tmp_path / "r.h5") as rec:
        with pytest.raises(TypeError, match=rf"callback needs a callable .*got {re.escape(repr(func))}"):
            rec.callback(func)


@pytest.mark.parametrize("returned", [3.0, [("a", 1.0)], "a=1"])
def test_callback_returning_no_mapping(tmp_path, returned):
    def row(obj):
        return returned

    with Recorder(tmp_path / "r.h5") as rec:
        with pytest.raises(TypeError, match=r"callback 'row' must return a mapping .*got "
                                            + re.escape(repr(returned))):
            rec.callback(row)(None)


# ------------------------------------------------------------------ reading and plots
@pytest.mark.parametrize("what, error, pattern", [
    ("missing", FileNotFoundError, r"recorder file not found: .*missing\.h5"),
    ("folder", IsADirectoryError, r"recorder file .*folder.* is a folder"),
    ("text", ValueError, r"is not an HDF5 file, not a recorder file"),
    ("empty", ValueError, r"is not an HDF5 file, not a recorder file"),
    ("hdf5", ValueError, r"is an HDF5 file, not a recorder file"),
])
def test_read_record_of_other_files(tmp_path, what, error, pattern):
    paths = {"missing": tmp_path / "missing.h5", "folder": tmp_path / "folder",
             "text": tmp_path / "t.txt", "empty": tmp_path / "e.h5", "hdf5": tmp_path / "o.h5"}
    paths["folder"].mkdir()
    paths["text"].write_text("t,a\n0,1\n")
    paths["empty"].write_bytes(b"")
    with h5py.File(paths["hdf5"], "w") as f:
        f["t"] = np.arange(3.0)
    with pytest.raises(error, match=pattern):
        read_record(paths[what])


@pytest.mark.parametrize("columns, error, pattern", [
    (("t", "c"), ValueError, r"unknown column 'c'; the columns of .*: 't', 'a', 'b'"),
    (("x", "a", "zz"), ValueError, r"unknown columns 'x', 'zz'; the columns"),
    (("t",), ValueError, r"plot needs at least one y column to draw against 't'"),
    (("t", 3), TypeError, r"plot column y must be a column name \(str\), got 3"),
    ((None, "a"), TypeError, r"plot column x must be a column name \(str\), got None"),
])
def test_plot_bad_columns(recorded, columns, error, pattern):
    rec = Recorder(recorded, mode="a")
    with pytest.raises(error, match=pattern):
        rec.plot(*columns)
    with pytest.raises(error, match=pattern):
        plot_record(recorded, *columns)
    rec.close()


@pytest.mark.parametrize("out, error, pattern", [
    ("missing/p.png", FileNotFoundError, r"folder .*missing.* does not exist"),
    ("p.bmpx", ValueError, r"out must end with a picture extension matplotlib writes \(.*\.png"),
    ("p", ValueError, r"out must end with a picture extension .*got '.*p'"),
    ("folder.png", IsADirectoryError, r"cannot write the plot .*folder\.png.* is a folder"),
])
def test_plot_bad_out(recorded, out, error, pattern):
    (recorded.parent / "folder.png").mkdir()
    with pytest.raises(error, match=pattern):
        plot_record(recorded, "t", "a", out=recorded.parent / out)


def test_plot_without_rows_and_bad_interval(tmp_path):
    with Recorder(tmp_path / "r.h5") as rec:
        with pytest.raises(ValueError, match=r"nothing to plot: recorder .* holds no rows yet"):
            rec.plot("t", "a")
        with pytest.raises(ValueError, match=r"interval must be finite and > 0 s, got 0"):
            rec.plot("t", "a", live=True, interval=0)
        with pytest.raises(TypeError, match=r"live must be True or False, got 'yes'"):
            rec.plot("t", "a", live="yes")


def test_live_plot_warns_about_columns_never_recorded(tmp_path):
    rec = Recorder(tmp_path / "r.h5")
    rec.plot("t", "energy", "typo", live=True, out=tmp_path / "p.png")
    rec.add(t=0.0, energy=1.0)
    with pytest.warns(UserWarning, match=r"column\(s\) \['typo'\] were never recorded"):
        rec.close()


@pytest.mark.parametrize("data, pattern", [
    ({"a": np.zeros((2, 2))}, r"CSV columns must be 1-d and of one length"),
    ({"a": np.zeros(2), "b": np.zeros(3)}, r"CSV columns must be 1-d and of one length"),
])
def test_csv_bad_columns(tmp_path, data, pattern):
    from coupling.io import write_record_csv

    with pytest.raises(ValueError, match=pattern):
        write_record_csv(data, tmp_path / "x.csv")


def test_csv_bad_path(recorded):
    rec = Recorder(recorded, mode="a")
    with pytest.raises(FileNotFoundError, match=r"folder .*nowhere.* does not exist"):
        rec.to_csv(recorded.parent / "nowhere" / "x.csv")
    with pytest.raises(IsADirectoryError, match=r"it is a folder"):
        rec.to_csv(recorded.parent)
    rec.close()


# ------------------------------------------------------------------ command line
@pytest.mark.parametrize("args, pattern", [
    (["{dir}/missing.h5", "t", "a"], r"recorder file not found: .*missing\.h5"),
    (["{dir}/notes.txt", "t", "a"], r"notes\.txt' is not an HDF5 file, not a recorder file"),
    (["{dir}/other.h5", "t", "a"], r"other\.h5' is an HDF5 file, not a recorder file"),
    (["{dir}", "t", "a"], r"is a folder"),
    (["{file}", "t", "energy"], r"unknown column 'energy'; the columns of .*r\.h5': t, a, b"),
    (["{file}", "T", "A"], r"unknown columns 'T', 'A'; the columns of .*: t, a, b"),
    (["{file}", "t"], r"give the column X and at least one column Y \(got 't' only\); the "
                      r"columns of .*: t, a, b"),
    (["{file}"], r"give the column X .*\(got none\); the columns of .*: t, a, b"),
    (["{file}", "t", "a", "--out", "{dir}/p.xyz"], r"argument --out: out must end with a "
                                                   r"picture extension"),
    (["{file}", "t", "a", "--out", "{dir}/no/p.png"], r"argument --out: .*does not exist"),
    (["{file}", "t", "a", "--csv", "{dir}/no/p.csv"], r"argument --csv: .*does not exist"),
    (["{empty}", "t", "a"], r"unknown columns 't', 'a'; the columns of .*: none"),
])
def test_cli_plot_errors_exit_2(recorded, capsys, args, pattern):
    folder = recorded.parent
    (folder / "notes.txt").write_text("t a\n0 1\n")
    with h5py.File(folder / "other.h5", "w") as f:
        f["t"] = np.arange(2.0)
    Recorder(folder / "empty.h5").close()
    fill = dict(dir=str(folder), file=str(recorded), empty=str(folder / "empty.h5"))
    with pytest.raises(SystemExit) as exit_info:
        main(["plot", *(a.format(**fill) for a in args)])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert re.search(pattern, err), err
    assert not (folder / "p.png").exists()


def test_cli_plot_of_a_file_without_rows_exit_2(tmp_path, capsys):
    path = tmp_path / "r.h5"
    rec = Recorder(path, flush_every=10)
    rec.add(t=0.0, a=1.0)
    rec.flush()                                   # one row on disk
    rec.close()
    with h5py.File(path, "a") as f:               # as if killed before the first row
        f.attrs["n_rows"] = 0
    with pytest.raises(SystemExit) as exit_info:
        main(["plot", str(path), "t", "a"])
    assert exit_info.value.code == 2
    assert "holds no complete rows yet" in capsys.readouterr().err
