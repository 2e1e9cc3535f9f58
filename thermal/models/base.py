r"""What a contact conductance model and a contact radius model are, and the
registry that holds them by name.

Contract
--------
A *contact radius model* (:class:`RadiusModel`) gives the squared radius
:math:`a^2` [m²] of the contact disc of two overlapping spheres through one
compiled function ``radius_squared(r_i, r_j, delta, d, inv_d)``: radii
:math:`r_i, r_j` [m], overlap :math:`\delta = r_i + r_j - d > 0` [m], centre
distance :math:`d` [m] and its inverse ``inv_d`` [1/m] in, :math:`a^2` out.

A *contact conductance model* (:class:`ConductanceModel`) gives the
conductance :math:`G` [W/K] of one solid contact through one compiled function
``conductance(k_s, a2, d, inv_d, r_i, r_j)``: the series conductivity
:math:`k_s = 2 k_i k_j/(k_i + k_j)` [W/(m K)] of the two solids (the mixing
rule shared by every model, :func:`thermal.kernels.series_conductivity`), the
squared contact radius ``a2`` [m²] of the radius model, the centre distance
:math:`d` [m], its inverse and the radii [m] in, :math:`G` out.

A radius model may take the contact radius from the contact normal force instead of
the overlap (``RadiusModel.normal_force``, a NumPy function
``normal_force(f_n, r_i, r_j, E_i, E_j, nu_i, nu_j) -> a2`` of arrays per contact:
normal force [N], radii [m], Young's moduli [Pa], Poisson ratios); its
``radius_squared`` then returns nan, and the conductances of such a model are
computed per contact in NumPy and handed to the loops as given values.

``inv_d`` is :math:`1/d` (:math:`d` clamped at 1e-300 m), computed once per contact:
multiply by it rather than divide by :math:`d` (a division costs as much as the rest
of a contact in the loops).

Both functions are ``@njit`` functions of floats (compile them with
:data:`coupling._jit.JIT_VECTOR`: they are inlined in the contact loops of
:mod:`thermal.kernels`, which are compiled with Numba's "numpy" error model,
so a division by zero gives inf/nan instead of raising and must be selected
away). They are called only for touching pairs (:math:`\delta > 0`); a
non-touching pair conducts 0 through the solid. The same function serves the
kernel loops and the NumPy functions of :mod:`thermal.conductance`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from numba.extending import is_jitted

__all__ = ["ConductanceModel", "RadiusModel", "Registry"]


def _check_function(kind, name, attribute, function):
    if not isinstance(name, str) or not name:
        raise TypeError(f"{kind} name must be a non-empty str, got {name!r}")
    if not is_jitted(function):
        raise TypeError(f"{kind} {name!r}: {attribute} must be an @njit function, got "
                        f"{type(function).__name__}")


@dataclass(frozen=True)
class ConductanceModel:
    """A contact conductance model (see the module docstring).

    Attributes
    ----------
    name : str
        The name it is selected by (``ThermalParticipant(contact_model=name)``).
    conductance : numba dispatcher
        ``conductance(k_s, a2, d, inv_d, r_i, r_j) -> G`` [W/K].
    reference : str
        The source of the model.
    """
    name: str
    conductance: Any
    reference: str = ""

    def __post_init__(self):
        _check_function("contact conductance model", self.name, "conductance", self.conductance)


@dataclass(frozen=True)
class RadiusModel:
    """A contact radius model (see the module docstring).

    Attributes
    ----------
    name : str
        The name it is selected by (``ThermalParticipant(contact_radius=name)``).
    radius_squared : numba dispatcher
        ``radius_squared(r_i, r_j, delta, d, inv_d) -> a2`` [m²] (nan for a model
        with ``normal_force``).
    reference : str
        The source of the model.
    normal_force : callable or None
        For a model whose radius follows from the contact normal force:
        ``normal_force(f_n, r_i, r_j, E_i, E_j, nu_i, nu_j) -> a2`` [m²] on arrays
        (see the module docstring); None (default): the radius follows from the
        overlap.
    """
    name: str
    radius_squared: Any
    reference: str = ""
    normal_force: Any = None

    def __post_init__(self):
        _check_function("contact radius model", self.name, "radius_squared",
                        self.radius_squared)
        if self.normal_force is not None and not callable(self.normal_force):
            raise TypeError(f"contact radius model {self.name!r}: normal_force must be "
                            f"callable or None, got {type(self.normal_force).__name__}")


class Registry:
    """Models of one kind (``cls``) by name, in the order registered."""

    def __init__(self, kind: str, cls: type):
        self.kind = kind
        self.cls = cls
        self._models: dict[str, Any] = {}

    def register(self, model):
        """Add ``model`` under ``model.name`` and return it.

        Registering the same model again does nothing.

        Raises
        ------
        TypeError
            ``model`` is not a ``cls``.
        ValueError
            Another model is registered under that name.
        """
        if not isinstance(model, self.cls):
            raise TypeError(f"a {self.kind} must be a thermal.models.{self.cls.__name__}, got "
                            f"{type(model).__name__}")
        known = self._models.get(model.name)
        if known is not None and known is not model:
            raise ValueError(f"a {self.kind} named {model.name!r} is already registered; "
                             f"choose another name")
        self._models[model.name] = model
        return model

    def get(self, name):
        """The model registered under ``name``.

        Raises
        ------
        ValueError
            No model of that name; the message lists the registered names.
        """
        model = self._models.get(name) if isinstance(name, str) else None
        if model is None:
            raise ValueError(f"unknown {self.kind} {name!r}; registered: "
                             f"{', '.join(map(repr, self._models))}")
        return model

    def unregister(self, name):
        """Remove the model registered under ``name`` and return it.

        Raises
        ------
        ValueError
            No model of that name (the message lists the registered names).
        """
        model = self.get(name)
        del self._models[name]
        return model

    def names(self) -> tuple:
        """Names of the registered models, in the order registered."""
        return tuple(self._models)
