"""Every example runs to completion in smoke mode and prints what it shows.

Smoke mode (``MULTIGRAIN_SMOKE=1``) runs a few spheres for a few steps: an example
says so, prints no meaningless physics (no ``nan``), and every file or folder it
names under ``results/`` (and every frame of a ``.pvd`` series) exists when it ends,
with no temporary file left behind.
"""
import os
import pathlib
import re
import subprocess
import sys

import pytest

_EXAMPLES_DIR = pathlib.Path(__file__).parents[1] / "examples"
#: the examples, including those in sub-folders (``examples/yade/``: YADE's cases in our words)
EXAMPLES = sorted(p for p in _EXAMPLES_DIR.rglob("*.py") if not p.name.startswith("_"))
#: examples that print nothing to show when an optional program is missing (OpenFOAM)
OPTIONAL = {"fluidised_bed"}


def announced_paths(stdout):
    """Paths under ``results/`` named in an example's output (``wrote X``, ``VTK: X, Y`` ...)."""
    return [p.rstrip(".") for p in re.findall(r"results/[^\s,;:()'\"]+", stdout)]


@pytest.mark.parametrize("script", EXAMPLES,
                         ids=[p.relative_to(_EXAMPLES_DIR).with_suffix("").as_posix() for p in EXAMPLES])
def test_example_runs(script, tmp_path):
    root = str(pathlib.Path(__file__).parents[1])
    # the checkout under test, not whichever copy happens to be installed
    env = dict(os.environ, MULTIGRAIN_SMOKE="1",
               PYTHONPATH=os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")])))
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = proc.stdout
    assert out.strip(), "an example must print what it shows"
    if script.stem not in OPTIONAL:
        assert "smoke run" in out, "a smoke run must say it is one"
    assert not re.search(r"\bnan\b", out, re.IGNORECASE), f"meaningless physics printed:\n{out}"
    missing = [p for p in announced_paths(out) if not (tmp_path / p).exists()]
    assert not missing, f"announced but not written: {missing}"
    for pvd in tmp_path.rglob("*.pvd"):         # every frame a series lists exists
        frames = re.findall(r'file="([^"]+)"', pvd.read_text())
        absent = [f for f in frames if not (pvd.parent / f).exists()]
        assert not absent, f"{pvd.relative_to(tmp_path)} lists missing frames {absent}"
    leftovers = [str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")
                 if re.search(r"\.tmp\b|\.tmp-\d+", p.name)]
    assert not leftovers, f"temporary files left behind: {leftovers}"
