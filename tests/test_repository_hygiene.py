"""Repository conventions that a grep can check.

* Library code does not print: it logs (:mod:`logging`, one logger per
  package) or shows a progress bar; only the command line
  (``multigrain/cli.py``) writes to stdout.
* No global side effects: nothing outside ``examples/`` switches the
  matplotlib backend.
* ``psutil`` is a benchmark dependency (the ``bench`` extra): imported only in
  ``bench/``.
* Code, docstrings and the README describe the code, not its history: no
  issue numbers, no dates or UTC times, no paths of a development machine.

Calls and imports are found in the syntax tree (a docstring that mentions
``print(`` is not a call); the history check reads the text.
"""
import ast
import os
import re
import tomllib

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LIBRARY = ("dem_core", "flow", "thermal", "fem", "coupling", "multigrain")
MAY_PRINT = {os.path.join("multigrain", "cli.py"), os.path.join("multigrain", "commands", "validate.py")}
SKIP_DIRS = {"__pycache__", "results", "build", "dist", "node_modules"}
THIS = os.path.relpath(os.path.abspath(__file__), ROOT)

MONTHS = "Jan|Feb|Mar|Apr|May|Jun|Jul|Aug|Sep|Sept|Oct|Nov|Dec"
HISTORY = {
    "an issue number": re.compile(r"\bissues?[ -]?#?\d+", re.IGNORECASE),
    "a date": re.compile(rf"\b\d{{1,2}} (?:{MONTHS})[a-z]*\.? \d{{4}}\b"
                         rf"|\b(?:{MONTHS})[a-z]*\.? \d{{1,2}},? \d{{4}}\b"
                         r"|\b20\d\d-[01]\d-[0-3]\d\b"),
    "a UTC time": re.compile(r"\b\d{1,2}:\d\d(?:[–-]\d{1,2}:\d\d)? ?UTC\b|\bUTC\b"),
    "a path of the development machine": re.compile(r"/work/"),
}


def _files(top, ext):
    """Paths relative to ROOT of the files under ``top`` whose names end in ``ext``."""
    out = []
    for folder, dirs, names in os.walk(os.path.join(ROOT, top)):
        dirs[:] = sorted(d for d in dirs if not d.startswith(".") and d not in SKIP_DIRS
                         and not d.endswith(".egg-info"))
        out += [os.path.relpath(os.path.join(folder, n), ROOT) for n in sorted(names) if n.endswith(ext)]
    return out


def _tree(path):
    with open(os.path.join(ROOT, path), encoding="utf-8") as f:
        return ast.parse(f.read(), filename=path)


def _dotted(node):
    """``a.b.c`` of a Name/Attribute chain, else None."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        return ".".join([node.id, *reversed(parts)])
    return None


def _calls(path, name):
    """Line numbers of the calls of ``name`` (dotted) in ``path``."""
    return [n.lineno for n in ast.walk(_tree(path))
            if isinstance(n, ast.Call) and _dotted(n.func) == name]


def _imports(path, module):
    """Line numbers of the imports of ``module`` (or a submodule) in ``path``."""
    lines = []
    for n in ast.walk(_tree(path)):
        if isinstance(n, ast.Import):
            names = [a.name for a in n.names]
        elif isinstance(n, ast.ImportFrom) and n.level == 0:
            names = [n.module or ""]
        else:
            continue
        if any(m == module or m.startswith(module + ".") for m in names):
            lines.append(n.lineno)
    return lines


LIBRARY_FILES = [p for top in LIBRARY for p in _files(top, ".py")]
ALL_PY = _files("", ".py")


def test_the_scan_sees_the_packages():
    """The walk finds the library (a check that finds no files cannot fail)."""
    assert os.path.join("coupling", "manager.py") in LIBRARY_FILES
    assert os.path.join("multigrain", "cli.py") in LIBRARY_FILES
    assert THIS in ALL_PY


def test_library_code_does_not_print():
    """No ``print(...)`` in the library packages; the CLI may print."""
    found = [f"{p}:{line}" for p in LIBRARY_FILES if p not in MAY_PRINT for line in _calls(p, "print")]
    assert not found, "print in library code (use logging): " + ", ".join(found)


def test_no_matplotlib_backend_switch_outside_examples():
    """``matplotlib.use`` changes the backend of the whole process: scripts only."""
    found = [f"{p}:{line}" for p in ALL_PY if not p.startswith("examples" + os.sep)
             for name in ("matplotlib.use", "mpl.use", "plt.switch_backend", "pyplot.switch_backend")
             for line in _calls(p, name)]
    assert not found, "backend switched outside examples/: " + ", ".join(found)


def test_psutil_is_imported_only_in_bench():
    """``psutil`` is the ``bench`` extra, not a dependency of the library or the tests."""
    found = [f"{p}:{line}" for p in ALL_PY if not p.startswith("bench" + os.sep)
             for line in _imports(p, "psutil")]
    assert not found, "psutil imported outside bench/: " + ", ".join(found)
    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as f:
        project = tomllib.load(f)["project"]
    assert not any(re.match(r"psutil\b", d) for d in project["dependencies"])
    assert project["optional-dependencies"]["bench"] == ["psutil"]


def test_no_work_log_in_code_and_readme():
    """No issue numbers, dates, UTC times or development-machine paths in *.py and README.md."""
    found = []
    for path in [p for p in ALL_PY if p != THIS] + ["README.md"]:
        with open(os.path.join(ROOT, path), encoding="utf-8") as f:
            lines = f.read().splitlines()
        found += [f"{path}:{k}: {what}: {line.strip()}" for k, line in enumerate(lines, 1)
                  for what, pattern in HISTORY.items() if pattern.search(line)]
    assert not found, "\n".join(found)


@pytest.mark.parametrize("line", ["see issue 4", "Issue-4 targets", "13 Dec 2026", "2026-12-13",
                                  "17:20–17:29 UTC", "../../work/shared/STYLE.md"])
def test_the_history_patterns_match(line):
    """Each kind of work-log remark the check is meant to catch is caught."""
    assert any(pattern.search(line) for pattern in HISTORY.values())


@pytest.mark.parametrize("line", ["tissue 4", "Guo & Zhao 2014", "Johnson (1985)", "re-issued",
                                  "10 000 spheres", "t = 12:00 s"])
def test_the_history_patterns_spare_descriptions(line):
    """Words and figures of a description are not taken for history."""
    assert not any(pattern.search(line) for pattern in HISTORY.values())
