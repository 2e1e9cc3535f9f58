"""Every public function and class of the physics and coupling packages has a docstring, and
every documented numerical parameter and return value states its unit.

What is public: the names in the ``__all__`` of each package and of each module under it
(``dem_core``, ``flow``, ``thermal``, ``fem``, ``coupling`` and their submodules, except
modules and packages whose name starts with ``_`` and the compiled ``kernels`` modules, which
are called through the public wrappers); a module without ``__all__`` exports the functions
and classes it defines whose names do not start with ``_``. For a class, its own public
methods and properties count too.

The unit rule (STYLE.md "Units": units in brackets in docstrings, as in
``Radius [m], > 0.``): in the numpydoc sections ``Parameters``, ``Other Parameters`` and
``Returns`` of these docstrings, an entry whose type is numerical (it names ``float``,
``ndarray``, ``array_like``, ``array``, ``number`` or a shape such as ``(n, 3)``) states
its unit in square brackets in its type or description: ``[m]``, ``[Pa s]``, ``[m³/s]``,
``[1/K]``, and ``[-]`` for a dimensionless number. Exempt by rule:

- entries whose type is not numerical: ``int`` (counts, indices, seeds), ``bool``, ``str``,
  callables, mappings, objects; arrays ``of bool`` or ``of int`` (masks, indices);
- entries whose description says what dimensionless quantity they are, with one of the
  words of :data:`DIMENSIONLESS` ("ratio", "fraction", "factor", "coefficient",
  "porosity", ...), unless it also says "rate" or "per" (a strain rate has a unit);
- a single return value whose unit the summary line states (``Fluid force on every
  sphere [N].``);
- ``dict`` returns (their keys are described in the text; the units there follow the same
  bracket convention but are not parsed).

A bracket holding an interval (``in [0, 1)``) or a citation (``[1]_``) is not a unit.
"""
from __future__ import annotations

import importlib
import inspect
import pkgutil
import re

import pytest

PACKAGES = ("dem_core", "flow", "thermal", "fem", "coupling")

#: words that name a dimensionless quantity in a parameter description
DIMENSIONLESS = ("ratio", "fraction", "factor", "coefficient", "porosity", "strain", "tolerance",
                 "gain", "multiplier", "saturation", "exponent", "relative", "probability",
                 "dimensionless", "number", "share", "restitution", "poisson", "weight",
                 "count", "index", "indices", "void ratio", "omega", "relaxation", "safety",
                 "damping", "efficiency", "fabric", "anisotropy", "quantile", "percentile")

_SECTIONS = ("Parameters", "Other Parameters", "Returns")
_DIM = r"(\d+|n|m|k|dim|n_\w+|\.\.\.)"
_NUMERIC = re.compile(r"\b(float\w*|ndarray|array_like|array|number|real)\b"
                      rf"|\(\s*{_DIM}\s*,(\s*{_DIM}\s*,)*\s*{_DIM}?\s*\)")
_NOT_NUMERIC = re.compile(r"\b(array|ndarray|array_like|sequence|list|tuple)\s+of\s+"
                          r"(bool|int\w*|str|indices|index)\b|\bdtype\s*=?\s*(bool|int)"
                          r"|\bint\w*\s+array")
_CALLABLE = re.compile(r"callable\s*(\([^)]*\))?(\s*->\s*[\w.]+)?")
_UNIT = re.compile(r"\[([^\[\],]{1,40})\](?!_)")


def _is_unit(text: str) -> bool:
    """Whether the bracket contents ``text`` are a unit (not a citation number, not an interval)."""
    text = text.strip()
    if not text:
        return False
    if text == "-" or text == "1":
        return True
    if re.fullmatch(r"[-+]?\d+(\.\d+)?", text):     # a citation [2] or a lone number
        return False
    return bool(re.fullmatch(r"[A-Za-zµ°Ω0-9²³⁻¹·/*^()\s.%-]+", text)) and bool(re.search(r"[A-Za-zµ°%]", text))


def _has_unit(text: str) -> bool:
    return any(_is_unit(m.group(1)) for m in _UNIT.finditer(text))


def _module_names():
    """Public modules of the packages (no ``_`` component, no ``kernels``)."""
    names = []
    for package in PACKAGES:
        names.append(package)
        pkg = importlib.import_module(package)
        for info in pkgutil.walk_packages(pkg.__path__, package + "."):
            parts = info.name.split(".")
            if any(p.startswith("_") for p in parts) or "kernels" in parts:
                continue
            names.append(info.name)
    return sorted(names)


def _import(name):
    try:
        return importlib.import_module(name)
    except ImportError as error:      # an optional component (foamlib, scikit-fem, dask) is missing
        pytest.skip(f"{name} needs an optional component: {error}")


def _public(module):
    """``(name, object)`` of the public functions and classes of ``module``."""
    if hasattr(module, "__all__"):
        items = [(n, getattr(module, n)) for n in module.__all__]
    else:
        items = [(n, o) for n, o in vars(module).items()
                 if not n.startswith("_") and getattr(o, "__module__", None) == module.__name__]
    out = []
    for name, obj in items:
        func = getattr(obj, "py_func", obj)          # a Numba dispatcher documents its Python function
        if inspect.isclass(obj) or inspect.isfunction(func):
            out.append((name, obj))
    return out


def _members(cls):
    """Own public methods and properties of ``cls``: ``(name, docstring source)``; an override
    without a docstring of its own documents itself by the method it overrides."""
    out = []
    for name, value in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(value, (staticmethod, classmethod)):
            value = value.__func__
        if isinstance(value, property):
            out.append((name, value))
        elif inspect.isfunction(value):
            out.append((name, getattr(cls, name)))
    return out


def _canonical(obj) -> str:
    """``module.qualname`` where ``obj`` is defined (one name for every re-export)."""
    obj = getattr(obj, "py_func", obj)
    return f"{obj.__module__}.{obj.__qualname__}"


def _objects(module):
    """``(name, object)`` of everything whose docstring is checked in ``module``, named where
    it is defined."""
    out = []
    for _, obj in _public(module):
        if getattr(obj, "__module__", module.__name__).split(".")[0] not in PACKAGES:
            continue                                  # re-exported from elsewhere (e.g. a dataclass helper)
        label = _canonical(obj)
        out.append((label, obj))
        if inspect.isclass(obj):
            for member, value in _members(obj):
                out.append((f"{label}.{member}", value))
    return out


def _doc(obj) -> str | None:
    obj = getattr(obj, "py_func", obj)
    doc = inspect.getdoc(obj)
    if inspect.isclass(obj) and obj.__doc__ is None:
        return None                                  # not the inherited docstring of a base class
    return inspect.cleandoc(doc) if doc else None


def _entries(doc: str):
    """``(section, name, type, description)`` of the numpydoc sections of ``doc``."""
    lines = doc.splitlines()
    out = []
    k = 0
    while k < len(lines):
        title = lines[k].strip()
        if title in _SECTIONS and k + 1 < len(lines) and set(lines[k + 1].strip()) == {"-"}:
            k += 2
            entry = None
            while k < len(lines):
                line = lines[k]
                if k + 1 < len(lines) and lines[k + 1].strip() and set(lines[k + 1].strip()) == {"-"} \
                        and not line.startswith(" "):
                    break                            # the next section
                if line.strip() and not line.startswith(" "):
                    if entry is not None:
                        out.append(entry)
                    head = line.strip()
                    if " : " in head or head.endswith(" :"):
                        name, _, kind = head.partition(" :")
                        entry = [title, name.strip(), kind.strip(), ""]
                    elif title == "Returns":
                        entry = [title, "", head, ""]
                    else:
                        entry = [title, head, "", ""]
                elif entry is not None:
                    entry[3] += " " + line.strip()
                k += 1
            if entry is not None:
                out.append(entry)
            continue
        k += 1
    return [tuple(e) for e in out]


def _numeric(kind: str) -> bool:
    kind = _CALLABLE.sub("", kind.lower())            # a callable's signature is not the entry's type
    if _NOT_NUMERIC.search(kind):
        return False
    if kind.startswith("dict") or kind.startswith("mapping"):
        return False
    return bool(_NUMERIC.search(kind))


def _dimensionless(description: str) -> bool:
    text = description.lower()
    if re.search(r"\brate\b|\bper\b", text):
        return False
    return any(re.search(rf"\b{re.escape(w)}", text) for w in DIMENSIONLESS)


def missing_units(doc: str):
    """Entries of ``doc`` that are numerical and state no unit: ``[(section, name, type)]``."""
    bad = []
    entries = _entries(doc)
    single_return = sum(section == "Returns" for section, *_ in entries) == 1
    summary = doc.strip().split("\n\n", 1)[0]
    for section, name, kind, description in entries:
        if not _numeric(kind):
            continue
        if _has_unit(kind) or _has_unit(description) or _dimensionless(description):
            continue
        if section == "Returns" and single_return and _has_unit(summary):
            continue                                  # "Fluid force on every sphere [N]."
        bad.append((section, name, kind))
    return bad


MODULES = _module_names()


def _gaps(module, kind):
    """``label: detail`` of the gaps of ``kind`` ("docstring" or "unit") in ``module``."""
    out = []
    for label, obj in _objects(module):
        doc = _doc(obj)
        if kind == "docstring" and not doc:
            out.append(label)
        elif kind == "unit" and doc:
            out += [f"{label}: {section} {name or '(return)'} : {kind_}"
                    for section, name, kind_ in missing_units(doc)]
    return out


@pytest.mark.parametrize("module_name", MODULES)
def test_public_names_have_docstrings(module_name):
    """Every public function, class, method and property of the module has a docstring."""
    module = _import(module_name)
    assert module.__doc__, f"module {module_name} has no docstring"
    missing = [g for g in _gaps(module, "docstring")]
    assert not missing, "no docstring: " + ", ".join(missing)


@pytest.mark.parametrize("module_name", MODULES)
def test_numerical_parameters_state_units(module_name):
    """Every numerical parameter and return value documented in the module states its unit."""
    module = _import(module_name)
    bad = [g for g in _gaps(module, "unit")]
    assert not bad, "no unit in brackets (or [-]):\n  " + "\n  ".join(bad)


@pytest.mark.parametrize("doc, expected", [
    ("Parameters\n----------\nradius : float\n    Radius [m], > 0.\n", []),
    ("Parameters\n----------\nradius : float\n    Radius, > 0.\n", [("Parameters", "radius", "float")]),
    ("Parameters\n----------\nx : float\n    Position in [0, 1).\n", [("Parameters", "x", "float")]),
    ("Parameters\n----------\nx : float\n    See [1]_.\n", [("Parameters", "x", "float")]),
    ("Parameters\n----------\nmu : float\n    Friction coefficient.\n", []),
    ("Parameters\n----------\nrate : float\n    Strain rate.\n", [("Parameters", "rate", "float")]),
    ("Parameters\n----------\nn : int\n    Count.\nmask : ndarray of bool\n    Mask.\n", []),
    ("Returns\n-------\nfloat\n    Permeability [m²].\n", []),
    ("Returns\n-------\nfloat\n    Time step.\n", [("Returns", "", "float")]),
    ("Returns\n-------\ndict\n    Everything.\n", []),
    ("Force [N].\n\nReturns\n-------\nndarray\n    On each sphere.\n", []),
    ("Force.\n\nReturns\n-------\nndarray\n    On each sphere.\n", [("Returns", "", "ndarray")]),
    ("Parameters\n----------\nf : callable(ndarray) -> ndarray\n    A map.\n", []),
    ("Returns\n-------\n(str, str)\n    Two paths.\n", []),
    ("Parameters\n----------\nk : float\n    Conductivity [W/(m K)].\n", []),
    ("Parameters\n----------\nd : float\n    Value [-].\n", []),
])
def test_unit_rule(doc, expected):
    """The unit rule on hand-written docstrings: units, intervals, citations, exemptions."""
    assert missing_units(doc) == expected
