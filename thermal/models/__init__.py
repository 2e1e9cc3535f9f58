r"""Contact conductance and contact radius models of the heat network, by name.

Contract
--------
One model, one file: a model module holds its ``@njit`` function, its
equation and its reference, and a ``MODEL`` record (:mod:`thermal.models.base`
says what the functions take and return). The contact loops of
:mod:`thermal.kernels` take the compiled functions of the models named by
:class:`thermal.ThermalParticipant` (``contact_model``, ``contact_radius``);
the NumPy functions :func:`thermal.contact_conductance` and
:func:`thermal.contact_radius` call the same functions.

Registered here (conductance models named after what they compute; the module
in brackets, YADE's ThermalEngine setting after the colon):

=================================  ========================================================
name                               model
=================================  ========================================================
``"sphere_prism"`` (default)       :math:`G = 4 k_s r_i r_j / d` (:mod:`.sphere_prism`):
                                   YADE's default
``"contact_prism"``                :math:`G = 4 k_s a^2 / d` (:mod:`.contact_prism`):
                                   ``useKernMethod``
``"contact_cylinder_undeformed"``  :math:`G = k_s \pi a^2 / (r_i + r_j)`
                                   (:mod:`.contact_cylinder_undeformed`): the geometry
                                   of ``useHertzMethod``
``"contact_cylinder"``             :math:`G = k_s \pi a^2 / d` (:mod:`.contact_cylinder`)
``"disc_spreading"``               :math:`G = 2 k_s a`, Batchelor & O'Brien 1977
                                   (:mod:`.batchelor_obrien_1977`)
``"intersection"``                 radius: circle where the sphere surfaces meet
                                   (:mod:`.sphere_intersection`)
``"hertz"``                        radius: :math:`a^2 = R^*\delta`, Hertz 1882
                                   (:mod:`.hertz_1882`)
``"yade_hertz_force"``             radius: :math:`a^3 = 3 F_n^2 (1/r_i + 1/r_j)/(4E^*)`
                                   from the contact normal force
                                   (:mod:`.yade_hertz_force`): ``useHertzMethod``
=================================  ========================================================

(:math:`k_s` the series conductivity of the two solids, :math:`a` the contact
radius of the radius model, :math:`d` the centre distance, :math:`r_i, r_j` the
radii.)

A new conductance model is a :class:`ConductanceModel` passed to
:func:`register` (a radius model: :class:`RadiusModel` and
:func:`register_radius`), after which its name is accepted wherever a model
is named. Example, in a user's file::

    import numpy as np
    from coupling._jit import JIT_VECTOR, njit
    from thermal import models

    @njit(**JIT_VECTOR)
    def one_side(ks, a2, d, inv_d, ri, rj):   # the spreading resistance of one side only
        return 4.0 * ks * np.sqrt(a2)

    models.register(models.ConductanceModel("one_side", one_side, "my notes"))
"""

from __future__ import annotations

from . import (batchelor_obrien_1977, contact_cylinder, contact_cylinder_undeformed, contact_prism,
               hertz_1882, sphere_intersection, sphere_prism, yade_hertz_force)
from .base import ConductanceModel, RadiusModel, Registry

__all__ = ["ConductanceModel", "RadiusModel", "get", "get_radius", "names", "radius_names",
           "register", "register_radius", "unregister", "unregister_radius"]

_CONDUCTANCE = Registry("contact conductance model", ConductanceModel)
_RADIUS = Registry("contact radius model", RadiusModel)


def register(model: ConductanceModel) -> ConductanceModel:
    """Register a contact conductance model under ``model.name`` (returns it).

    Raises
    ------
    TypeError
        ``model`` is not a :class:`ConductanceModel`.
    ValueError
        Another model has that name.
    """
    return _CONDUCTANCE.register(model)


def get(name: str) -> ConductanceModel:
    """The contact conductance model named ``name``.

    Raises
    ------
    ValueError
        Unknown name; the message lists the registered names.
    """
    return _CONDUCTANCE.get(name)


def names() -> tuple:
    """Names of the registered contact conductance models."""
    return _CONDUCTANCE.names()


def unregister(name: str) -> ConductanceModel:
    """Remove the contact conductance model named ``name`` (returns it); ValueError
    listing the registered names if unknown."""
    return _CONDUCTANCE.unregister(name)


def register_radius(model: RadiusModel) -> RadiusModel:
    """Register a contact radius model under ``model.name`` (returns it); errors as
    :func:`register`."""
    return _RADIUS.register(model)


def get_radius(name: str) -> RadiusModel:
    """The contact radius model named ``name``; ValueError listing the registered
    names if unknown."""
    return _RADIUS.get(name)


def unregister_radius(name: str) -> RadiusModel:
    """Remove the contact radius model named ``name`` (returns it); ValueError listing
    the registered names if unknown."""
    return _RADIUS.unregister(name)


def radius_names() -> tuple:
    """Names of the registered contact radius models."""
    return _RADIUS.names()


for _module in (sphere_prism, contact_prism, contact_cylinder_undeformed, contact_cylinder,
                batchelor_obrien_1977):
    register(_module.MODEL)
for _module in (sphere_intersection, hertz_1882, yade_hertz_force):
    register_radius(_module.MODEL)
del _module
