"""The Numba cache of :mod:`coupling._jit`: a second process loads, an edit recompiles.

Each check runs fresh Python processes (``NUMBA_CACHE_DIR`` in a temporary
folder, one Numba thread) and reads the dispatchers' ``stats``: the first
process must compile (``cache_misses``), the second must load every
specialisation from disk (``cache_hits`` and no ``cache_misses``).

The law-taking kernels use :class:`coupling._jit.StableFunctionCache`, built on
Numba's private caching API: if a Numba release changes it, these tests fail
(``kernel()`` then falls back to plain caching, correct but recompiling such
kernels in every process).
"""
import json
import os
import pathlib
import shutil
import subprocess
import sys
import textwrap

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _run(script, tmp_path, cache="numba", extra_path=(), env=None):
    """Run `script` in a new interpreter; return its last stdout line as JSON."""
    environ = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    environ.update(NUMBA_NUM_THREADS="1",
                   PYTHONPATH=os.pathsep.join([*map(str, extra_path), str(ROOT)]))
    if cache is not None:
        environ["NUMBA_CACHE_DIR"] = str(tmp_path / cache)
    environ.update(env or {})
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(script)], cwd=tmp_path,
                          env=environ, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


STATS = """
def stats(d):
    return {"hits": sum(d.stats.cache_hits.values()),
            "misses": sum(d.stats.cache_misses.values()),
            "overloads": len(d.overloads)}
"""

PACKAGE_KERNELS = STATS + """
import json
import numpy as np
from flow.geometry import _solid_angle_rows
from thermal.kernels import stored_heat, touching_faces

u = np.array([[1.0, 0.0, 0.0]]); v = np.array([[0.0, 1.0, 0.0]]); w = np.array([[0.0, 0.0, 1.0]])
out = np.empty(1)
_solid_angle_rows(u, v, w, out)
heat = stored_heat(np.array([300.0, 310.0]), np.array([2.0, 3.0]), np.array([False, True]))
faces = np.zeros((1, 6), np.bool_)
touching_faces(np.array([[0.5, 0.5, 0.5]]), np.array([0.6]), np.zeros(3), np.ones(3), faces)
print(json.dumps({"solid_angle": out[0], "heat": heat, "faces": faces.tolist(),
                  "flow": stats(_solid_angle_rows), "thermal": [stats(stored_heat),
                                                               stats(touching_faces)]}))
"""


def test_second_process_loads_flow_and_thermal_kernels(tmp_path):
    first = _run(PACKAGE_KERNELS, tmp_path)
    second = _run(PACKAGE_KERNELS, tmp_path)
    for run in (first, second):   # octant solid angle pi/2 [sr]; sum C T over free nodes [J]
        assert run["solid_angle"] == pytest.approx(0.5 * 3.141592653589793, rel=1e-14)
        assert run["heat"] == 600.0
        assert run["faces"] == [[True] * 6]
    for kernel in [first["flow"], *first["thermal"]]:
        assert kernel["misses"] == 1 and kernel["hits"] == 0
    for kernel in [second["flow"], *second["thermal"]]:
        assert kernel == {"hits": 1, "misses": 0, "overloads": 1}


CACHE_FOLDER = """
import json, numba
import coupling._jit
print(json.dumps(numba.config.CACHE_DIR))
"""


def test_cache_folder_follows_dem_flow_thermal_sources(tmp_path):
    """The cache folder is named after the sources of every package with kernels:
    editing a file of dem_core, flow or thermal moves it (no stale kernel can load),
    editing the manager does not."""
    tree = tmp_path / "tree"
    for name in ("coupling", "dem_core", "flow", "thermal"):
        shutil.copytree(ROOT / name, tree / name, ignore=shutil.ignore_patterns("__pycache__"))
    env = {"XDG_CACHE_HOME": str(tmp_path / "xdg"), "PYTHONPATH": str(tree)}

    def folder():
        return _run(CACHE_FOLDER, tmp_path, cache=None, env=env)

    base = folder()
    assert pathlib.Path(base).parent == tmp_path / "xdg" / "multigrain"
    assert pathlib.Path(base).is_dir()
    seen = {base}
    for edited in ("dem_core/kernels/forces.py", "flow/geometry.py", "thermal/kernels.py",
                   "thermal/participant.py"):
        path = tree / edited
        text = path.read_text()
        path.write_text(text + "\n# edited\n")
        moved = folder()
        assert moved not in seen, edited
        seen.add(moved)
        path.write_text(text)
    assert folder() == base
    manager = tree / "coupling" / "manager.py"
    manager.write_text(manager.read_text() + "\n# edited\n")
    assert folder() == base


LAWS = """
from coupling._jit import JIT, JIT_VECTOR, njit

@njit(**JIT)
def square(x):
    return x * x

@njit(**JIT_VECTOR)
def cube(x):
    return x * x * x

def scaled(k):
    @njit(**JIT)
    def law(x):
        return k * x
    return law

half, triple = scaled(0.5), scaled(3.0)
"""

KERNELS = """
import collections
from coupling._jit import kernel, prange

Laws = collections.namedtuple("Laws", ["first", "second"])

@kernel()
def apply(law, x, out):
    for i in range(x.size):
        out[i] = law(x[i])

@kernel(parallel=True)
def apply_both(laws, x, out):
    for i in prange(x.size):
        out[i] = laws.first(x[i]) + laws.second(x[i])
"""

LAW_RUN = STATS + """
import json
import numpy as np
import laws
from law_kernels import Laws, apply, apply_both

x = np.arange(1.0, 5.0)
results = {}
for name in ORDER:
    out = np.empty_like(x)
    for _ in range(2):    # the second call must reuse the loaded overload
        apply(getattr(laws, name), x, out)
    results[name] = out.tolist()
both = np.empty_like(x)
apply_both(Laws(laws.square, laws.half), x, both)
results["both"] = both.tolist()
print(json.dumps({"results": results, "apply": stats(apply),
                  "apply_both": stats(apply_both)}))
"""


def _write_modules(tmp_path):
    (tmp_path / "laws.py").write_text(textwrap.dedent(LAWS))
    (tmp_path / "law_kernels.py").write_text(textwrap.dedent(KERNELS))


def _law_run(tmp_path, order):
    return _run(LAW_RUN.replace("ORDER", repr(order)), tmp_path, extra_path=[tmp_path])


def test_law_taking_kernel_loads_from_cache_in_second_process(tmp_path):
    from coupling import _jit
    assert _jit.StableFunctionCache is not None, (
        "numba.core.caching.FunctionCache._index_key is gone: update StableFunctionCache "
        "for this Numba release")
    _write_modules(tmp_path)
    x = [1.0, 2.0, 3.0, 4.0]
    expected = {"square": [v * v for v in x], "cube": [v ** 3 for v in x],
                "half": [0.5 * v for v in x], "triple": [3.0 * v for v in x],
                "both": [v * v + 0.5 * v for v in x]}
    first = _law_run(tmp_path, ["square", "cube", "half", "triple"])
    assert first["results"] == expected
    assert first["apply"] == {"hits": 0, "misses": 4, "overloads": 4}
    assert first["apply_both"] == {"hits": 0, "misses": 1, "overloads": 1}
    # Another order: each law must find its own entry (closures differ by their cells).
    second = _law_run(tmp_path, ["triple", "half", "cube", "square"])
    assert second["results"] == expected
    assert second["apply"] == {"hits": 4, "misses": 0, "overloads": 4}
    assert second["apply_both"] == {"hits": 1, "misses": 0, "overloads": 1}


def test_editing_a_law_recompiles_the_kernel_taking_it(tmp_path):
    """The law lives in another file than the kernel: Numba's own check (the
    kernel file's time stamp) does not see the edit; the stable key does."""
    _write_modules(tmp_path)
    path = tmp_path / "laws.py"
    first = _law_run(tmp_path, ["square"])
    assert first["results"]["square"] == [1.0, 4.0, 9.0, 16.0]
    path.write_text(textwrap.dedent(LAWS).replace("return x * x\n", "return x * x + 1.0\n", 1))
    edited = _law_run(tmp_path, ["square"])
    assert edited["results"]["square"] == [2.0, 5.0, 10.0, 17.0]
    assert edited["apply"]["misses"] == 1 and edited["apply"]["hits"] == 0


THERMAL_MODEL = """
import numpy as np
from coupling._jit import JIT_VECTOR, njit
from thermal import models

@njit(**JIT_VECTOR)
def doubled_pipe(ks, a2, d, inv_d, ri, rj):
    return 2.0 * ks * np.pi * a2 * inv_d

models.register(models.ConductanceModel("doubled_pipe", doubled_pipe))
"""

THERMAL_RUN = STATS + """
import json
import numpy as np
import thermal_model
from thermal import kernels, models

radius = np.full(4, 1e-3)
pi, pj = np.array([0, 2], PAIR_DTYPE), np.array([1, 3], PAIR_DTYPE)
overlap = np.array([2e-5, -1e-5])
conductivity, temperature = np.ones(4), np.array([300.0, 310.0, 300.0, 310.0])
intersection = models.get_radius("intersection").radius_squared
results = {}
for name in ("contact_cylinder", "doubled_pipe"):
    rate, diagonal, g = np.zeros(4), np.zeros(4), np.empty(2)
    kernels.call(kernels.contact_rates, temperature, pi, pj, overlap, None, radius,
                 conductivity, None, models.get(name).conductance, intersection, rate, diagonal)
    kernels.call(kernels.contact_conductances, pi, pj, overlap, radius, conductivity,
                 models.get(name).conductance, intersection, g)
    results[name] = [rate.tolist(), g.tolist()]
print(json.dumps({"results": results, "rates": stats(kernels.contact_rates),
                  "conductances": stats(kernels.contact_conductances)}))
"""


def test_second_process_loads_thermal_kernels_taking_conductance_models(tmp_path):
    """The contact kernels of ``thermal`` with a built-in model and with one defined in
    another file: compiled by the first process, loaded by the second; a third process
    with other argument types compiles them again around the models (their inner
    helpers are compiled into them, not loaded on their own)."""
    (tmp_path / "thermal_model.py").write_text(textwrap.dedent(THERMAL_MODEL))

    def run(dtype):
        return _run(THERMAL_RUN.replace("PAIR_DTYPE", dtype), tmp_path, extra_path=[tmp_path])

    first, second, third = run("np.int64"), run("np.int64"), run("np.int32")
    assert first["results"] == second["results"] == third["results"]
    pipe, doubled = first["results"]["contact_cylinder"], first["results"]["doubled_pipe"]
    assert pipe[1][0] > 0.0 and pipe[1][1] == 0.0
    assert doubled[1][0] == 2.0 * pipe[1][0]
    assert pipe[0][0] == 10.0 * pipe[1][0]                  # G (T_1 - T_0)
    for kernel in ("rates", "conductances"):
        assert first[kernel] == {"hits": 0, "misses": 2, "overloads": 2}
        assert second[kernel] == {"hits": 2, "misses": 0, "overloads": 2}
        assert third[kernel] == {"hits": 0, "misses": 2, "overloads": 2}
