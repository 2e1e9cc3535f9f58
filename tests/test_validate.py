"""``multigrain validate``: the case registry and the report machinery (:mod:`multigrain.validation`).

The report is checked on toy cases registered through :func:`multigrain.validation.register`
(the trapezoid rule on exp over [0, 1] against e - 1, whose error falls as h^2: an exact
reference), one of them with an impossible tolerance (0: the run fails, exit status 1), one
that cannot run here and one that crashes, and on one cheap built-in case. Every built-in
case at its quick size runs in CI's ``multigrain validate --quick`` stage, not here.
"""
import csv
import math

import numpy as np
import pytest

from multigrain import validation
from multigrain.cli import main
from multigrain.validation import Case, Curve, NotRun, Result

PNG = b"\x89PNG\r\n\x1a\n"


def _trapezoid(quick):
    """exp on [0, 1] by the trapezoid rule with n = 2 ... 16 intervals, against e - 1."""
    sizes, errors = [2, 4, 8, 16], []
    for n in sizes:
        x = np.linspace(0.0, 1.0, n + 1)
        errors.append(abs(np.trapezoid(np.exp(x), x) / (math.e - 1.0) - 1.0))
    grid = np.linspace(0, 1, 50)
    return Result(errors[-1], sizes, errors, "intervals",
                  [Curve(grid, np.exp(grid), "exp", reference=True), Curve(grid[::5], np.exp(grid[::5]), "nodes")],
                  "x", "exp(x)", "toy case")


def _not_here(quick):
    raise NotRun("not run: ToyFoam not on PATH")


def _crash(quick):
    raise RuntimeError("toy case crashed on purpose")


TOYS = [
    Case("toy_trapezoid", "numpy", "trapezoid rule", "e - 1", "calculus", "rel. error", 1e-3, _trapezoid),
    Case("toy_impossible", "numpy", "trapezoid rule", "e - 1", "calculus", "rel. error", 0.0, _trapezoid),
    Case("toy_not_run", "numpy", "toy solver", "none", "none", "rel. error", 1e-3, _not_here),
    Case("toy_crash", "numpy", "toy solver", "none", "none", "rel. error", 1e-3, _crash),
]


@pytest.fixture
def toys():
    for case in TOYS:
        validation.register(case)
    yield
    for case in TOYS:
        validation.unregister(case.name)


def _csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_built_in_cases_cover_every_package():
    """At least 8 cases; every physics package and the OpenFOAM participant have one; each
    names its reference with a citation and a positive tolerance."""
    cases = validation.cases()
    assert len(cases) >= 8
    assert {"dem_core", "flow", "thermal", "fem", "coupling.openfoam"} <= {c.package for c in cases}
    for c in cases:
        assert c.citation and c.reference and c.compared and c.tolerance > 0, c.name
    assert {"hertz_impact", "terzaghi_consolidation", "permeability_yade",
            "dem8_penetration"} <= set(validation.names())


def test_report_files_table_and_passing_exit_status(toys, tmp_path, capsys):
    """A passing case: exit 0, report.md/.html/validation.csv and the case's PNG written, the
    table printed with its columns; the CSV holds the value, tolerance and convergence."""
    out = tmp_path / "report"
    assert main(["validate", "--case", "toy_trapezoid", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    header = printed.splitlines()[0].split()
    assert header[:3] == ["case", "model", "reference"] and "tolerance" in header and "verdict" in header
    assert "toy_trapezoid" in printed and "1 passed, 0 failed" in printed
    for name in ("report.md", "report.html", "validation.csv"):
        assert (out / name).is_file()
    assert (out / "toy_trapezoid.png").read_bytes()[:8] == PNG
    md = (out / "report.md").read_text()
    assert "| case | model | reference | value | tolerance | verdict | wall time [s] |" in md
    assert "![toy_trapezoid](toy_trapezoid.png)" in md
    assert "<img src='toy_trapezoid.png'" in (out / "report.html").read_text()
    (row,) = _csv(out / "validation.csv")
    assert row["verdict"] == "pass" and float(row["tolerance"]) == 1e-3
    errors = [float(e) for e in row["errors"].split()]
    assert float(row["value"]) == errors[-1] and errors == sorted(errors, reverse=True)


def test_failing_error_and_not_run_cases(toys, tmp_path, capsys):
    """Tolerance 0 fails and a crash is an error (exit status 1, the traceback in the report);
    a case that cannot run is "not run", neither a pass nor a failure; the others still run."""
    out = tmp_path / "r"
    status = main(["validate", "--out", str(out), "--case", "toy_impossible", "toy_crash",
                   "--case", "toy_not_run", "toy_trapezoid"])
    assert status == 1
    printed = capsys.readouterr().out
    assert "1 passed, 2 failed, 1 not run" in printed
    rows = {r["case"]: r for r in _csv(out / "validation.csv")}
    assert [r["verdict"] for r in rows.values()] == ["fail", "error", "not run", "pass"]
    assert "ToyFoam not on PATH" in rows["toy_not_run"]["message"]
    md = (out / "report.md").read_text()
    assert "RuntimeError: toy case crashed on purpose" in md and "Traceback" in md
    assert not (out / "toy_crash.png").exists() and (out / "toy_impossible.png").is_file()
    assert main(["validate", "--out", str(out), "--case", "toy_not_run"]) == 0


def test_cheap_built_in_case_passes(tmp_path, capsys):
    """The periodic Hertz lattice at its quick size passes, and its error falls with the
    strain increment (secant -> tangent modulus)."""
    out = tmp_path / "lattice"
    assert main(["validate", "--quick", "--out", str(out), "--case", "periodic_lattice_modulus"]) == 0
    (row,) = _csv(out / "validation.csv")
    errors = [float(e) for e in row["errors"].split()]
    assert row["verdict"] == "pass" and errors == sorted(errors, reverse=True)
    assert (out / "periodic_lattice_modulus.png").read_bytes()[:8] == PNG


def test_list_names_every_case_and_runs_none(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["validate", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == validation.names()
    assert "dem8_penetration" in validation.names()
    assert not (tmp_path / "validation").exists()


def test_secondary_curve_is_drawn(tmp_path, capsys):
    """A curve with ``secondary=True`` goes on the right axis of the curves' panel: the PNG
    is written (a failed plot is logged and leaves none)."""
    def run(quick):
        r = _trapezoid(quick)
        grid = np.linspace(0, 1, 50)
        r.curves.append(Curve(grid, 1e-3 * grid, "difference", secondary=True))
        r.y2label = "difference [-]"
        return r

    case = Case("toy_secondary", "numpy", "trapezoid rule", "e - 1", "calculus", "rel. error", 1e-3, run)
    validation.register(case)
    try:
        assert main(["validate", "--case", "toy_secondary", "--out", str(tmp_path)]) == 0
    finally:
        validation.unregister(case.name)
    assert (tmp_path / "toy_secondary.png").read_bytes()[:8] == PNG


@pytest.mark.slow
def test_dem8_penetration_quick_case_passes(tmp_path):
    """DEM8 case 3 on the stored bed (3 000 grains) against YADE 2023.02a's stored z(t), quick
    size (1 ms, 2 000 steps): passes, the compared times are 0.1 ... 1 ms, the plot holds
    YADE's curve, ours and their depth difference, and the value is the depth difference at
    1 ms over its bound, recomputed here from the curves: 0.2 % of YADE's depth and 2 % of the
    depth YADE's bed took from the free flight (the bounds of tests/test_bench_dem8.py)."""
    from multigrain.validation import penetration
    from multigrain.validation.report import run_cases, write_report

    (outcome,) = run_cases([validation.get("dem8_penetration")], quick=True, progress=False)
    assert outcome.verdict == "pass", outcome.message
    result = outcome.result
    assert 0.0 <= result.value <= 1.0 and result.value == result.errors[-1]
    assert list(result.sizes) == [0.1, 0.2, 0.5, 1.0]
    yade, ours, difference = result.curves
    assert yade.reference and not ours.reference and difference.secondary
    ty, zy = penetration.yade_penetration()
    k = int(np.argmin(np.abs(ty - 1e-3)))
    assert yade.x[-1] == pytest.approx(1.0) and yade.y[-1] == pytest.approx(1e3 * zy[k])
    assert ours.x[-1] == pytest.approx(1.0) and ours.y[0] == pytest.approx(1e3 * zy[0])
    depth, depth_yade = 1e-3 * (ours.y[0] - ours.y[-1]), zy[0] - zy[k]
    lost_yade = penetration.free_flight_depth(ty[k], 5.0, 9.81) - depth_yade
    bound = min(2e-3 * depth_yade, 2e-2 * lost_yade)
    assert result.value == pytest.approx(abs(depth - depth_yade) / bound, rel=1e-6, abs=1e-6)
    assert difference.y[-1] == pytest.approx(1e6 * (depth - depth_yade), rel=1e-6, abs=1e-6)

    write_report([outcome], str(tmp_path), quick=True, total_time=outcome.wall_time)
    (row,) = _csv(tmp_path / "validation.csv")
    assert row["case"] == "dem8_penetration" and row["package"] == "dem_core"
    assert (tmp_path / "dem8_penetration.png").read_bytes()[:8] == PNG


def test_dem8_penetration_without_stored_run_is_not_run(tmp_path, monkeypatch):
    """An installed copy without the repository's tests/data: the case is "not run", naming
    the missing file."""
    from multigrain.validation import penetration
    from multigrain.validation.report import run_cases

    monkeypatch.setattr(penetration, "DATA", tmp_path)
    (outcome,) = run_cases([validation.get("dem8_penetration")], quick=True, progress=False)
    assert outcome.verdict == "not run" and "yade_z.csv" in outcome.message
