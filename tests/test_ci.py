"""The CI script and its constraints file agree with pyproject.toml and the README.

``.ci/constraints.txt`` records the versions the tests last passed with, for
``pip install -c``; CI itself installs unpinned. These checks keep the file usable:
every requirement of ``multigrain[test,cholmod,openfoam,mpi]`` is pinned there exactly
once, and to a version that pyproject.toml allows (otherwise ``pip install -c`` fails
to resolve, or silently tests another version than the one recorded).
"""
import pathlib
import re
import tomllib

import pytest
from packaging.requirements import Requirement

ROOT = pathlib.Path(__file__).resolve().parents[1]
EXTRAS = ("test", "cholmod", "openfoam", "mpi")


def _name(text):
    return re.sub(r"[-_.]+", "-", text).lower()


def _pins():
    pins = {}
    for k, line in enumerate((ROOT / ".ci" / "constraints.txt").read_text().splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"([A-Za-z0-9][A-Za-z0-9._-]*)==([0-9][A-Za-z0-9.+!-]*)", line)
        assert m, f"constraints.txt line {k} is not 'name==version': {line!r}"
        key = _name(m.group(1))
        assert key not in pins, f"constraints.txt pins {m.group(1)} twice"
        pins[key] = m.group(2)
    return pins


def _requirements():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = list(project["dependencies"])
    for extra in EXTRAS:
        reqs += project["optional-dependencies"][extra]
    return [Requirement(r) for r in reqs]


@pytest.mark.parametrize("requirement", _requirements(), ids=str)
def test_constraints_pin_every_requirement_to_an_allowed_version(requirement):
    pins = _pins()
    version = pins.get(_name(requirement.name))
    assert version is not None, f"{requirement.name} is not pinned in .ci/constraints.txt"
    assert requirement.specifier.contains(version, prereleases=True), (
        f".ci/constraints.txt pins {requirement.name}=={version}, outside {requirement}")


def test_constraints_do_not_pin_multigrain_itself():
    assert "multigrain" not in _pins()    # the editable project is never a constraint


def test_ci_runs_the_readme_test_command_unpinned():
    """CI runs the Quick start's test line as written, and no install line of it pins."""
    readme = (ROOT / "README.md").read_text()
    line = 'pip install -e ".[test]" && python -m pytest -q'
    assert line in readme
    script = (ROOT / ".ci" / "run").read_text()
    assert line in script
    for cmd in re.findall(r"^\s*pip install .*$", script, flags=re.M):
        assert " -c " not in cmd and "--constraint" not in cmd and "==" not in cmd, cmd


def test_ci_installs_the_mpi_extra_and_fails_without_it():
    """CI installs mpi4py + the mpich wheel and sets CI, so tests/mpi_run.py fails (not skips)
    the mpiexec tests if they are missing."""
    script = (ROOT / ".ci" / "run").read_text()
    assert 'pip install -e ".[test,cholmod,openfoam,mpi]"' in script
    assert re.search(r"^export CI=", script, flags=re.M)
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    names = {_name(Requirement(r).name) for r in project["project"]["optional-dependencies"]["mpi"]}
    assert names == {"mpi4py", "mpich"}
    assert any(m.startswith("mpi:") for m in project["tool"]["pytest"]["ini_options"]["markers"])
