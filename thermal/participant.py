r"""Heat transport in a packing, with or without pore fluid: the thermal participant.

Contract
--------
:class:`ThermalParticipant` is seen by :class:`coupling.manager.CouplingManager`
through ``name`` (``"thermal"``), ``exchange``, ``max_dt()``, ``step(dt)``,
``save_state()``, ``load_state(s)`` and ``write_vtk(folder)``; it is also used
on its own (a dry packing needs no flow solver). It imports ``flow``'s geometry
functions (the graph Laplacian, the particle--pore links), never ``dem_core`` and
never a flow participant: the pore network, its pressure and fluxes arrive as
exchange fields (routes of the coupling manager, :func:`thermal.routes_with_flow`),
and the thermal volume source leaves as one.

Energy balance of the nodes (particles :math:`p`, pores :math:`f`):

.. math::
    C_p \frac{dT_p}{dt} &= \sum_{q} G^{c}_{pq}(T_q - T_p) + \sum_f G^{sf}_{pf}(T_f - T_p) + s_p,\\
    C_f \frac{dT_f}{dt} &= \sum_{g} G^{ff}_{fg}(T_g - T_f) + \sum_p G^{sf}_{pf}(T_p - T_f)
        + \rho_f c_f \Big(\sum_{g \to f} q_{gf} T_g - \sum_{f \to g} q_{fg} T_f\Big)
        + \rho_f c_f\,(e_f^+ T_{in} - e_f^- T_f) + s_f,

with :math:`C_p = \rho_s c_s \tfrac43\pi r_{p,0}^3` (mass times specific heat,
constant under thermal expansion), :math:`C_f = \rho_f c_f V_f` (void
volume), contact conductances :math:`G^c` (:func:`thermal.conductance.contact_conductance`,
by default YADE's :math:`4 k_s r_i r_j / d`, plus optional gap conduction), particle--fluid
:math:`G^{sf} = h A` with :math:`h` from a Nusselt number (Wakao--Kaguei, Ranz--Marshall or
Tavassoli et al., by name) and
:math:`A = \Omega r^2` the sphere surface in the pore, pore--pore
:math:`G^{ff} = k_f A_t / L_t`, upwind advection with the throat fluxes
:math:`q` of the PFV pressure, external inflow :math:`e^\pm` of the boundary
pores (:math:`(\mathsf L p)_f`) and imposed heat sources :math:`s`.

Boundary conditions and probes
------------------------------
Per box face: an imposed temperature (particles touching the face and its boundary
pores), a heat flux, the inlet temperature of the fluid, or a temperature held on its
boundary pores only (:meth:`~ThermalParticipant.set_fluid_face_temperature`); a face
temperature or flux that nothing receives is refused at the next step unless its
nearest layer of spheres is asked for (``nearest=True``). Particles can be held
(:meth:`~ThermalParticipant.fix_particles`). :meth:`~ThermalParticipant.temperature_at`
reads the temperature at a point (the particle or pore holding it), and
:meth:`~ThermalParticipant.contact_conductances` gives the conducting pairs and their
conductances.

Time integration
----------------
``scheme="explicit"``: forward Euler; the stable (and monotone) step is

.. math:: \Delta t_{max} = \min_{i\ free} C_i / D_i, \qquad D_i = \sum_j G_{ij}
   + \rho_f c_f \Big(\sum_{out} q + e_i^-\Big),

(the diagonal of the operator; Gershgorin gives stability up to twice this,
the bound kept also gives a maximum principle). :meth:`max_dt` reports it;
a larger ``dt`` is refused.

*Stiff pores.* A triangulation of nearly co-spherical spheres (a lattice, a
crystallised region) cuts each void into sliver tetrahedra of tiny void volume
and nearly coincident centres: their fluid heat capacity is tiny and their
throats short and highly conductive (and they carry a large share of the
flux), so :math:`C_f/D_f` falls to :math:`10^{-7}` s where the rest of the
network allows :math:`10^{-4}` s (a jittered cubic lattice of 10 648 spheres:
3e-7 s all explicit, 1.6e-4 s with the default ``stiff_pores``). The free pores :math:`S`
whose own step is below ``stiff_pores`` times the median are integrated by
backward Euler with the other nodes at the start of the step (a sparse LU per
``dt``), the others by forward Euler with the links to :math:`S` evaluated at
its end-of-step temperatures, so that every link carries the same heat for its
two ends (the energy balance stays exact) and both parts stay monotone; the
stable step is that of the nodes outside :math:`S`, at least ``stiff_pores``
times the median pore step. Physics is unchanged: only the time discretisation
of :math:`S` (first order, like the rest; an implicit--explicit splitting, Ascher,
Ruuth & Wetton 1995, SIAM J. Numer. Anal. 32:797). A new network, pressure or
boundary condition refactors the LU of :math:`S` (0.1 s for 10^4 spheres).

``scheme="implicit"``: backward Euler with a
sparse LU of :math:`C/\Delta t + \mathsf A` (the symmetric part is
:func:`flow.network.laplacian` of all links), kept while ``dt`` and the
operator are unchanged; :meth:`max_dt` is ``math.inf``.

Energy bookkeeping (:meth:`energy`): ``stored`` :math:`\sum_{free} C_i T_i`,
and, integrated over the steps, ``boundary_in`` (from imposed-temperature
nodes), ``source_in`` (face fluxes and sources), ``advected_in``,
``advected_out`` (through inflow/outflow pores) and ``remap``: the change of
``stored`` between steps, when nodes enter or leave the free set (a particle
starts or stops touching a fixed-temperature face) or a new network replaces
the old one (pore temperatures carried over by nearest centre). The step terms
are summed link by link, independently of the node update, so
``stored - stored_0 = boundary_in + source_in + advected_in - advected_out + remap``
checks the assembly to round-off (``balance_error``).

Exchanged fields
----------------
========================  ==========  =====  ====  ======  ==============================
name                      location    shape  unit  access  meaning
========================  ==========  =====  ====  ======  ==============================
``position``              particles   (3,)   m     rw      sphere centres (from the DEM)
``radius``                particles   ()     m     r       :math:`r_0 (1 + \alpha (T - T_0))`
``temperature``           particles   ()     K     r       particle temperatures
``heat_source``           particles   ()     W     rw      extra heat into each particle
``contact_pairs``         contacts    (2,)         w       touching pairs (``contacts="exchange"``)
``contact_overlap``       contacts    ()     m     w       their overlaps
``contact_normal_force``  contacts    ()     N     w       their normal forces (force radius models)
``pore_temperature``      pores       ()     K     r       fluid temperatures
``pore_heat_source``      pores       ()     W     rw      extra heat into each pore
``fluid_volume_source``   pores       ()     m³/s  r       thermal volume source of the last step
``fluid_volume_added``    pores       ()     m³    r       cumulative volume added (below)
``fluid_volume_version``  network     ()           r       network version it refers to (int64)
========================  ==========  =====  ====  ======  ==============================

Set sources, contacts and positions through ``exchange.write`` (it marks the
operator for reassembly); assigning into the arrays directly does not.

``fluid_volume_source`` is :math:`\beta_f V_f \dot T_f + \sum_p A_{pf}\dot r_p`
(fluid expansion plus the void lost to the growing spheres), the source
:meth:`flow.transient.TransientSolver.step` takes as ``source``.
``fluid_volume_added`` is its integral :math:`\sum_{steps} s_f\,\Delta t` [m³] over
the steps since the network ``fluid_volume_version`` (the one this participant holds)
arrived; it restarts from 0 with each new network. A transient
:class:`flow.engine.FlowParticipant` reading both applies ``added - seen`` at its step,
so a window repeated after :meth:`~ThermalParticipant.load_state` (an implicit
coupling iteration, a restart) adds nothing twice. Do not also route the expanded
radii to the flow: the source already holds the void lost to the grains.

The pore network arrives written into these stored fields (access ``w``, the flow
participant's read-only fields of the same names, see :mod:`flow.engine`; the
``pores``, ``throats`` and ``pore_links`` counts follow the writes):

======================  ==========  =====  ======  ====  ==================================
name                    location    shape  dtype   unit  meaning
======================  ==========  =====  ======  ====  ==================================
``network_version``     network     ()     int64         1, 2, ... per network (0: none)
``network_porosity``    network     ()     float         void volume / box volume
``pore_pressure``       pores       ()     float   Pa    pore pressure
``pore_inflow``         pores       ()     float   m³/s  inflow from outside the network
``pore_centre``         pores       (3,)   float   m     power centres
``pore_void_volume``    pores       ()     float   m³    void volume
``pore_volume``         pores       ()     float   m³    cell volume
``pore_boundary``       pores       (6,)   int64         1: the pore touches face ``f``
``pore_wall_area``      pores       (6,)   float   m²    its area on each face
``throat_flux``         throats     ()     float   m³/s  flux from pore a to pore b
``throat_pores``        throats     (2,)   int64         the pores a, b
``throat_fluid_area``   throats     ()     float   m²    fluid cross-section
``throat_length``       throats     ()     float   m     length
``pore_link_pairs``     pore_links  (2,)   int64         (sphere, pore)
``pore_link_area``      pore_links  ()     float   m²    sphere surface inside the pore
======================  ==========  =====  ======  ====  ==================================

They are read at the next :meth:`~ThermalParticipant.step` (or ``max_dt``,
``energy``), once all are written: a ``network_version`` other than the one held
rebuilds the pore data from the geometry fields (the pore temperatures carried over
from the nearest old pore centres, the change booked in ``remap``); pressure, inflow or
fluxes other than those held update the advection and the particle--fluid exchange.
:meth:`~ThermalParticipant.set_flow` writes the same fields from a
:class:`~flow.network.PoreNetwork` for stand-alone use.
"""

from __future__ import annotations

import math
import os
from functools import partial

import numpy as np
from scipy.spatial import cKDTree

from coupling.exchange import Exchange
from coupling.field import Field
from flow.triangulation import FACES

from . import kernels, models
from ._checks import broadcast, fraction, option, per_particle, positive_scalar
from .boundary import face_gaps, face_index, face_layers
from .conductance import NUSSELT_MODELS, as_real, check_positive, real_scalar
from .conductance import nusselt as nusselt_numbers
from .contacts import contact_conductances, detect_contacts, touching_faces
from .energy import ENERGY_TERMS, energy_balance, energy_scalars
from .fluid import Fluid
from .implicit import factorize, implicit_matrices, implicit_solve, iterative
from .operator import assemble, pattern, rates, static_operator
from .pores import (GEOMETRY_FIELDS, PoreFields, network_links, pore_fields, pore_inflow,
                    pore_particle_links, pore_reynolds, throat_flux)
from .stiff import stiff_set, stiff_solve

__all__ = ["FLOW_FIELDS", "Fluid", "ThermalParticipant", "VOLUME_FIELDS", "pore_particle_links"]


_FIELDS = (
    Field("position", "particles", (3,), "m", False, "rw"),
    Field("radius", "particles", (), "m", False, "r"),
    Field("temperature", "particles", (), "K", False, "r"),
    Field("heat_source", "particles", (), "W", True, "rw"),
    Field("contact_pairs", "contacts", (2,), "", False, "w", np.int64),
    Field("contact_overlap", "contacts", (), "m", False, "w"),
    Field("contact_normal_force", "contacts", (), "N", False, "w"),
    Field("pore_temperature", "pores", (), "K", False, "r"),
    Field("pore_heat_source", "pores", (), "W", True, "rw"),
    Field("fluid_volume_source", "pores", (), "m³/s", True, "r"),
    Field("fluid_volume_added", "pores", (), "m³", True, "r"),
    Field("fluid_volume_version", "network", (), "", False, "r", np.int64),
)

#: the pore network and its solution, written by a flow participant (stored)
_FLOW_FIELDS = (
    Field("network_version", "network", (), "", False, "w", np.int64),
    Field("network_porosity", "network", (), "", False, "w"),
    Field("pore_pressure", "pores", (), "Pa", False, "w"),
    Field("pore_inflow", "pores", (), "m³/s", True, "w"),
    Field("pore_centre", "pores", (3,), "m", False, "w"),
    Field("pore_void_volume", "pores", (), "m³", True, "w"),
    Field("pore_volume", "pores", (), "m³", True, "w"),
    Field("pore_boundary", "pores", (6,), "", False, "w", np.int64),
    Field("pore_wall_area", "pores", (6,), "m²", True, "w"),
    Field("throat_flux", "throats", (), "m³/s", True, "w"),
    Field("throat_pores", "throats", (2,), "", False, "w", np.int64),
    Field("throat_fluid_area", "throats", (), "m²", False, "w"),
    Field("throat_length", "throats", (), "m", False, "w"),
    Field("pore_link_pairs", "pore_links", (2,), "", False, "w", np.int64),
    Field("pore_link_area", "pore_links", (), "m²", True, "w"),
)

#: names of the fields a flow participant writes into this one
FLOW_FIELDS = tuple(f.name for f in _FLOW_FIELDS)
#: names of the fields this participant writes into a transient flow participant
VOLUME_FIELDS = ("fluid_volume_added", "fluid_volume_version")


def thermal_exchange(owner) -> Exchange:
    """The exchange of a :class:`ThermalParticipant`: its own fields behind getters over
    the participant's state (``owner._get``), writes through ``owner._set`` or, for the
    ``contacts`` location, ``owner._set_contacts``; the flow fields stored by the
    exchange (read by ``owner._sync`` at the next step). The ``contacts``, ``pores``,
    ``throats`` and ``pore_links`` locations have variable counts: a write sets them
    (pairs and overlaps, resp. the fields of one network, must agree in length before a
    step; ``pore_heat_source`` must match the pores held, ``owner._check_pores``).
    Positions written must lie in the box (``owner._check_inside``); a network needs a
    fluid (``owner._check_network``)."""
    get = {f.name: partial(owner._get, f.name) for f in _FIELDS}
    put = {f.name: partial(owner._set_contacts if f.location == "contacts" else owner._set, f.name)
           for f in _FIELDS if "w" in f.access}
    counts = {"particles": owner.n_particles, "pores": None, "throats": None,
              "pore_links": None, "network": 1, "contacts": None}
    check = {"position": owner._check_inside, "pore_heat_source": owner._check_pores,
             "network_version": owner._check_network}
    return Exchange(_FIELDS + _FLOW_FIELDS, counts, get=get, set=put, check=check)


class ThermalParticipant:
    r"""Heat conduction, convection and advection in a packing (YADE's ThermalEngine idea).

    Parameters
    ----------
    centers : array_like, shape (n, 3)
        Sphere centres [m].
    radii : array_like, shape (n,)
        Radii [m] at ``reference_temperature``.
    lo, hi : array_like, shape (3,)
        Box [m] (faces for the boundary conditions); every centre lies in
        ``[lo, hi]`` (a sphere may cross a face: it then touches it).
    density, heat_capacity, conductivity : float or array_like (n,)
        Solid density [kg/m³], specific heat [J/(kg K)] (> 0) and conductivity
        [W/(m K)] (>= 0) per particle (per material: ``values[material_ids]``).
    temperature : float or array_like (n,)
        Initial particle temperatures [K], > 0.
    expansion : float or array_like (n,)
        Linear thermal expansion coefficient :math:`\alpha` [1/K] (0: none).
    reference_temperature : float, optional
        :math:`T_0` [K] at which the radii are ``radii``; default the mean
        initial temperature.
    fluid : Fluid, optional
        Pore fluid; needed with a network (:meth:`set_flow`, or the flow fields
        written through the exchange, :func:`thermal.routes_with_flow`).
    pore_temperature : float, optional
        Initial fluid temperature [K] (default: ``reference_temperature``).
    contacts : {"detect", "exchange"}
        ``"detect"``: touching pairs found from the positions and radii (a
        cell list with a skin, cKDTree; writing ``contact_pairs`` or
        ``contact_overlap`` is then refused); ``"exchange"``: the pairs and
        overlaps written into the exchange (from the DEM's ``contacts``),
        both before the first :meth:`step` (empty arrays when nothing touches).
    contact_model : str
        A contact conductance model of :mod:`thermal.models`
        (:func:`thermal.conductance.contact_conductance`): ``"sphere_prism"``
        (default, YADE's default: :math:`4 k_s r_i r_j/d`, whatever the overlap),
        ``"contact_prism"`` (YADE's ``useKernMethod``), ``"contact_cylinder"``,
        ``"contact_cylinder_undeformed"``, ``"disc_spreading"`` or a registered one.
    contact_radius : str
        A contact radius model of :mod:`thermal.models`: ``"intersection"``,
        ``"hertz"`` (from the overlap, :func:`thermal.conductance.contact_radius`),
        ``"yade_hertz_force"`` (YADE's ``useHertzMethod`` formula from the contact
        normal force, :mod:`thermal.models.yade_hertz_force`; not Hertz's radius)
        or a registered one. A radius from the normal force needs
        ``contacts="exchange"``, the ``contact_normal_force`` field written with the
        pairs (the route of :func:`thermal.routes_with_dem` with ``normal_force=True``)
        and ``young`` and ``poisson``.
    young, poisson : float or array_like (n,), optional
        Young's modulus [Pa] (> 0) and Poisson ratio (in (-1, 0.5]) of the solid per
        particle (as the DEM materials), for a contact radius from the normal force
        (needed then; checked whenever given).
    gap_conduction : float or None
        If given (needs ``fluid``), pairs whose gap is below ``gap_conduction`` [-]
        times the smaller radius conduct through the fluid
        (:func:`thermal.conductance.gap_conductance`). Near pairs are found
        with ``contacts="detect"`` only (the DEM exchange lists touching pairs).
    pore_conduction : bool
        Conduction through the fluid between neighbouring pores (default True).
    uniform_reynolds : float, optional
        Particle Reynolds number used for every pore instead of the estimate
        from the fluxes (see :meth:`reynolds`).
    nusselt : {"wakao_kaguei", "ranz_marshall", "tavassoli"}
        Particle--fluid Nusselt correlation (:data:`thermal.conductance.NUSSELT_MODELS`):
        Wakao & Kaguei's packed bed, :math:`2 + 1.1\,\mathrm{Re}^{0.6}\mathrm{Pr}^{1/3}`
        (default), Ranz & Marshall's single sphere,
        :math:`2 + 0.6\,\mathrm{Re}^{1/2}\mathrm{Pr}^{1/3}` (YADE's ThermalEngine with
        ``uniformReynolds`` set), or Tavassoli et al.'s fixed bed at the network
        porosity (YADE's default, ``uniformReynolds=-1``;
        :func:`thermal.conductance.tavassoli_nusselt`). Each multiplies the sphere
        surface inside each pore.
    stiff_pores : float
        Explicit scheme: the free pores whose own step :math:`C_f/D_f` is below
        ``stiff_pores`` [-] times the median over the free pores are integrated
        implicitly (see *Stiff pores* in the module docstring; 0: none; default
        0.3).
    scheme : {"explicit", "implicit"}
    safety : float
        Fraction of the stable step reported by :meth:`max_dt` (0 < s <= 1).
    name : str

    Raises
    ------
    ValueError
        A centre outside the box (the sphere, its centre and the box are
        named), negative conductivity, non-positive heat capacity or density,
        temperatures <= 0 K, non-finite values, bad shapes or options (the
        message names them and lists the valid options).
    TypeError
        A string, bool, complex number or None where a number is expected
        (NumPy would convert or truncate it silently), a non-str ``name``.

    Attributes
    ----------
    pores : PoreFields or None
        The pore network held (:class:`thermal.pores.PoreFields`), None without.
    network_version : int
        Its version (0: none).
    pressure : ndarray or None
        Its pore pressures [Pa].
    fluid_volume_added : ndarray
        Cumulative thermal volume source [m³] per pore since the network arrived.
    """

    def __init__(self, centers, radii, lo, hi, *, density, heat_capacity, conductivity,
                 temperature=293.15, expansion=0.0, reference_temperature=None, fluid=None,
                 pore_temperature=None, contacts="detect", contact_model="sphere_prism",
                 contact_radius="intersection", gap_conduction=None, pore_conduction=True,
                 uniform_reynolds=None, nusselt="wakao_kaguei", stiff_pores=0.3,
                 scheme="explicit", safety=1.0, name="thermal", young=None, poisson=None):
        x = np.array(as_real("centers", centers, "m"), dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] == 0:
            raise ValueError(f"centers must have shape (n, 3) with n >= 1, got {x.shape}")
        if not np.all(np.isfinite(x)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(x), axis=1))[0])
            raise ValueError(f"centers must be finite, got {x[bad].tolist()} for sphere {bad}")
        n = x.shape[0]
        self.n_particles = n
        self.radius0 = per_particle("radii", radii, n, "m")
        self.lo = as_real("lo", lo, "m").reshape(-1).copy()
        self.hi = as_real("hi", hi, "m").reshape(-1).copy()
        if self.lo.shape != (3,) or self.hi.shape != (3,):
            raise ValueError(f"lo and hi must have 3 components, got {self.lo.shape} and "
                             f"{self.hi.shape}")
        if not (np.all(np.isfinite(self.lo)) and np.all(np.isfinite(self.hi))
                and np.all(self.lo < self.hi)):
            raise ValueError(f"box needs finite lo < hi on every axis, got lo={self.lo.tolist()}, "
                             f"hi={self.hi.tolist()}")
        self._check_inside(x)
        self.density = per_particle("density", density, n, "kg/m^3")
        self.heat_capacity = per_particle("heat_capacity", heat_capacity, n, "J/(kg K)")
        self.conductivity = per_particle("conductivity", conductivity, n, "W/(m K)",
                                          allow_zero=True)
        self.temperature = per_particle("temperature", temperature, n, "K")
        alpha = as_real("expansion", expansion, "1/K")
        if alpha.size and not np.all(np.isfinite(alpha)):
            raise ValueError(f"expansion must be finite, got "
                             f"{float(alpha[~np.isfinite(alpha)].ravel()[0])!r}")
        self.expansion = broadcast("expansion", alpha, n)
        self._expanding = bool(np.any(self.expansion != 0.0))
        t0 = float(self.temperature.mean()) if reference_temperature is None \
            else positive_scalar("reference_temperature", reference_temperature, "K")
        self.reference_temperature = t0
        option("contacts", contacts, ("detect", "exchange"))
        option("contact_model", contact_model, models.names())
        option("contact_radius", contact_radius, models.radius_names())
        self.young = None if young is None else per_particle("young", young, n, "Pa")
        self.poisson = None if poisson is None else self._poisson(poisson, n)
        self._force_radius = models.get_radius(contact_radius).normal_force is not None
        if self._force_radius:
            if contacts != "exchange":
                raise ValueError(f"contact_radius={contact_radius!r} takes the contact radius "
                                 "from the contact normal force, which only the DEM knows: use "
                                 "contacts='exchange' and route contact_normal_force "
                                 "(thermal.routes_with_dem(..., normal_force=True))")
            missing = [k for k, v in (("young", young), ("poisson", poisson)) if v is None]
            if missing:
                raise ValueError(f"contact_radius={contact_radius!r} needs the elastic moduli "
                                 f"of the solid: give {' and '.join(missing)} (per particle or "
                                 "one value, as the DEM materials)")
        option("scheme", scheme, ("explicit", "implicit"))
        option("nusselt", nusselt, tuple(NUSSELT_MODELS))
        safety = fraction("safety", safety, lo_open=True, hi_closed=True)
        if fluid is not None and not isinstance(fluid, Fluid):
            raise TypeError(f"fluid must be a thermal.Fluid, got {type(fluid).__name__}")
        if not isinstance(pore_conduction, (bool, np.bool_)):
            raise TypeError(f"pore_conduction must be True or False, got {pore_conduction!r}")
        if not isinstance(name, str) or not name:
            raise TypeError(f"name must be a non-empty str, got {name!r}")
        if gap_conduction is not None:
            if fluid is None:
                raise ValueError("gap_conduction needs a fluid")
            gap_conduction = positive_scalar("gap_conduction", gap_conduction, "")
        if uniform_reynolds is not None:
            uniform_reynolds = positive_scalar("uniform_reynolds", uniform_reynolds, "",
                                                allow_zero=True)
        self.stiff_pores = fraction("stiff_pores", stiff_pores, lo_open=False, hi_closed=False)
        self.fluid = fluid
        self.contacts = contacts
        self.contact_model = contact_model
        self.contact_radius_model = contact_radius
        self.gap_conduction = gap_conduction
        self.uniform_reynolds = uniform_reynolds
        self.nusselt = nusselt
        self.pore_conduction = bool(pore_conduction)
        self.scheme = scheme
        self.safety = float(safety)
        self.name = name
        self.capacity_particles = self.density * self.heat_capacity * 4.0 / 3.0 * np.pi \
            * self.radius0 ** 3
        self.initial_pore_temperature = t0 if pore_temperature is None else \
            positive_scalar("pore_temperature", pore_temperature, "K")
        self.position = x
        self.heat_source = np.zeros(n)
        self._pair_i = self._pair_j = np.zeros(0, np.int32)
        self.contact_overlap = np.zeros(0)
        self.contact_normal_force = np.zeros(0)
        # network state
        self.pores = None
        self.network_version = 0
        self.pressure = None
        self.pore_temperature = np.zeros(0)
        self.pore_heat_source = np.zeros(0)
        self.fluid_volume_source = np.zeros(0)
        self.fluid_volume_added = np.zeros(0)
        self._net = None
        self._synced = None          # exchange versions of the flow fields last read
        self._standalone = None      # the PoreNetwork of the last set_flow
        # boundary conditions
        self.face_temperature = [None] * 6
        self.face_flux = [None] * 6
        self.face_nearest = [False] * 6
        self.fluid_face_temperature = [None] * 6
        self.inlet_temperature = [None] * 6
        self.fixed_particles = {}
        #: contact fields written through the exchange so far (``contacts="exchange"``)
        self._contacts_written = set()
        self.exchange = thermal_exchange(self)
        self.time = 0.0
        self.step_count = 0
        self._energy = dict.fromkeys(ENERGY_TERMS, 0.0)
        self._candidates = None
        self._op = None
        self._factor = None
        self._factor_key = None
        self._version = 0
        self._stored0 = None
        self._last_stored = None

    @staticmethod
    def _poisson(value, n):
        """Poisson ratios, one per particle, each in (-1, 0.5]."""
        v = as_real("poisson", value)
        bad = ~((v > -1.0) & (v <= 0.5))
        if np.any(bad):
            raise ValueError(f"poisson must be in (-1, 0.5], got {float(v[bad].ravel()[0])!r}")
        return broadcast("poisson", v, n)

    # -- exchange plumbing -----------------------------------------------------------------
    def _get(self, name):
        if name == "radius":
            return self.radius()
        if name == "contact_pairs":
            return self.contact_pairs
        if name == "fluid_volume_version":
            return np.array([self.network_version], dtype=np.int64)
        return getattr(self, name)

    def _check_pores(self, arr):
        n = self.pore_temperature.size
        if arr.shape[0] != n:
            raise ValueError(f"field 'pore_heat_source' must have one value per pore held "
                             f"({n}), got {arr.shape[0]}")

    def _check_network(self, arr):
        if self.fluid is None and arr.size and int(arr[0]) != 0:
            raise ValueError(f"network_version {int(arr[0])}: a flow network needs a fluid "
                             "(ThermalParticipant(..., fluid=Fluid(...)))")
        if arr.size and int(arr[0]) < 0:
            raise ValueError(f"network_version must be >= 0, got {int(arr[0])}")

    @property
    def contact_pairs(self):
        """Contact pairs written through the exchange, int64 (k, 2)."""
        return np.column_stack([self._pair_i, self._pair_j]).astype(np.int64)

    def _set(self, name, arr):
        setattr(self, name, arr.copy())      # the exchange may hand over the caller's array
        self._op = None

    def _set_contacts(self, name, arr):
        if self.contacts != "exchange":
            raise ValueError(f"field {name!r} is used only with contacts='exchange'; this "
                             "participant detects its contacts from the positions "
                             "(contacts='detect')")
        k = arr.shape[0]
        if name == "contact_pairs":
            pi, pj = np.empty(k, np.int32), np.empty(k, np.int32)     # half the traffic
            status = kernels.split_pairs(arr, self.n_particles, pi, pj)
            if status:
                raise ValueError("contact_pairs must be integer particle indices in "
                                 f"0..{self.n_particles - 1}")
            self._pair_i, self._pair_j = pi, pj
        else:
            out = np.empty(k)
            if not kernels.copy_finite(arr, out):
                raise ValueError(f"field {name!r} has a non-finite value")
            if name == "contact_overlap":
                self.contact_overlap = out
            else:
                if k and out.min() < 0.0:
                    raise ValueError(f"field {name!r} is a force magnitude and must be >= 0 N, "
                                     f"got {float(out.min())!r}")
                self.contact_normal_force = out
        self._contact_version += 1
        self._contacts_written.add(name)

    # -- geometry ----------------------------------------------------------------------------
    def _check_inside(self, x):
        """ValueError naming the first sphere whose centre ``x[i]`` lies outside the box."""
        outside = np.any((x < self.lo) | (x > self.hi), axis=1)
        if np.any(outside):
            bad = int(np.flatnonzero(outside)[0])
            raise ValueError(f"sphere {bad} with centre {x[bad].tolist()} m is outside the box "
                             f"lo={self.lo.tolist()}, hi={self.hi.tolist()} m "
                             f"({int(outside.sum())} of {x.shape[0]} spheres outside)")

    def radius(self):
        r""":math:`r = r_0\,(1 + \alpha (T - T_0))` [m] (``radius0`` itself without expansion)."""
        if not self._expanding:
            return self.radius0
        return self.radius0 * (1.0 + self.expansion
                               * (self.temperature - self.reference_temperature))

    def _detect_contacts(self, r):
        """Touching pairs and overlaps from positions (candidate list with a skin)."""
        pairs, overlap, self._candidates = detect_contacts(self.position, r, self.gap_conduction,
                                                           self._candidates)
        return pairs, overlap

    def touching_faces(self, r=None):
        """Mask (n, 6) of the particles whose sphere reaches each box face."""
        r = self.radius() if r is None else r
        return touching_faces(self.position, r, self.lo, self.hi)

    # -- flow network ------------------------------------------------------------------------
    def set_flow(self, network, pressure=None, inflow=None):
        r"""Use ``network`` (a :class:`~flow.network.PoreNetwork`) and its pore
        ``pressure`` [Pa] (None: still fluid) on its own, without a flow participant.

        Writes the flow fields of the exchange (see the module docstring) from the
        network, as a flow participant publishes them: the throat fluxes from
        ``network.conductance``, the inflow ``inflow`` [m³/s] (default
        :math:`(\mathsf L p)_f` on the pores touching a box face); a network other
        than that of the last call gets the next ``network_version``. A new network
        takes the pore temperatures of the nearest old pores (power centres); the heat
        this creates or removes is booked in ``remap`` at the next step.
        """
        if self.fluid is None:
            raise ValueError("a flow network needs a fluid (ThermalParticipant(fluid=Fluid(...)))")
        if pressure is not None:
            pressure = np.array(as_real("pressure", pressure, "Pa"), dtype=np.float64)
            if pressure.shape != (network.n_pores,) or not np.all(np.isfinite(pressure)):
                raise ValueError(f"pressure must be finite with shape ({network.n_pores},) "
                                 f"(one per pore), got shape {pressure.shape}")
        if inflow is None:
            inflow = pore_inflow(network, pressure)
        else:
            inflow = np.array(as_real("inflow", inflow, "m^3/s"), dtype=np.float64)
            if inflow.shape != (network.n_pores,) or not np.all(np.isfinite(inflow)):
                raise ValueError(f"inflow must be finite with shape ({network.n_pores},) "
                                 f"(one per pore), got shape {inflow.shape}")
        version = int(self.exchange.array("network_version")[0])
        if network is not self._standalone:
            version = max(version, self.network_version) + 1
        values = {"pore_pressure": np.zeros(network.n_pores) if pressure is None else pressure,
                  "pore_inflow": inflow, "throat_flux": throat_flux(network, pressure)}
        if network is not self._standalone or version != self.network_version:
            pf = pore_fields(network, version)
            values.update({GEOMETRY_FIELDS[k]: v for k, v in pf.as_tree().items()})
            values["pore_boundary"] = pf.boundary.astype(np.int64)
        values["network_version"] = version
        for name, v in values.items():
            self.exchange.set(name, v)
        self._standalone = network
        self._sync()
        self.pressure = pressure             # None: no pressure given (still fluid)

    def _sync(self):
        """Read the flow fields written since the last call (see the module docstring):
        a new ``network_version`` installs its network, new pressures, inflows or
        fluxes update the advection and the particle--fluid exchange."""
        ex = self.exchange
        key = tuple(ex.version(name) for name in FLOW_FIELDS)
        if key == self._synced:
            return
        version = int(ex.array("network_version")[0])
        if version == 0:                     # nothing written yet
            self._synced = key
            return
        new = version != self.network_version
        if new:
            geometry = {k: ex.array(name) for k, name in GEOMETRY_FIELDS.items()
                        if k not in ("version", "porosity")}
            pf = PoreFields.from_arrays(version, float(ex.array("network_porosity")[0]),
                                        **geometry)
        else:
            pf = self.pores
        p, e, q = (ex.array(name) for name in ("pore_pressure", "pore_inflow", "throat_flux"))
        for name, a, n in (("pore_pressure", p, pf.n_pores), ("pore_inflow", e, pf.n_pores),
                           ("throat_flux", q, pf.n_throats)):
            if a.shape[0] != n:
                raise ValueError(f"field {name!r} has {a.shape[0]} items but network version "
                                 f"{version} has {n}: write the fields of one network together")
        if new:
            self._install(pf)
        elif self.pressure is not None and np.array_equal(p, self.pressure) \
                and np.array_equal(q, self._net["flux"]) \
                and np.array_equal(e, self._net["inflow"]):
            self._synced = key
            return
        self._set_solution(p.copy(), q.copy(), e.copy())
        self._synced = key

    def _install(self, pf):
        """Hold the network ``pf`` (:class:`PoreFields`): pore temperatures from the
        nearest old pore centres, pore sources and the cumulative volume reset."""
        if self.pores is None:
            tf = np.full(pf.n_pores, self.initial_pore_temperature)
        else:
            tf = self.pore_temperature[cKDTree(self.pores.centre).query(pf.centre)[1]]
        self._net = network_links(pf, self.fluid, self.n_particles, self.pore_conduction)
        self.pores = pf
        self.network_version = pf.version
        self.pore_temperature = tf
        self.pore_heat_source = np.zeros(pf.n_pores)
        self.fluid_volume_source = np.zeros(pf.n_pores)
        self.fluid_volume_added = np.zeros(pf.n_pores)
        self._op = None

    def _set_solution(self, pressure, flux, inflow, nusselt=None):
        """Pore ``pressure`` [Pa], throat ``flux`` and ``inflow`` [m³/s] of the network
        held; the Nusselt numbers follow from them (or are given, from a saved state)."""
        self.pressure = pressure
        self._net["flux"], self._net["inflow"] = flux, inflow
        if nusselt is None:
            nusselt = nusselt_numbers(self.nusselt, self.reynolds(flux, inflow),
                                      self.fluid.prandtl, self.pores.porosity)
        self._net["nusselt"] = nusselt
        self._net.pop("gp", None)
        self._op = None

    def throat_flux(self):
        """Flux through each throat from ``throats[:, 0]`` to ``throats[:, 1]`` [m³/s]
        (of the network held; empty without)."""
        self._sync()
        return np.zeros(0) if self._net is None else self._net["flux"].copy()

    def pore_inflow(self):
        r"""Net fluid inflow from outside the network into each pore [m³/s] (the
        ``pore_inflow`` field held; empty without network).

        From a flow participant: its external inflow; from :meth:`set_flow`:
        :math:`(\mathsf L p)_f` on the pores touching a box face, 0 inside (where,
        for a steady solve, it vanishes to solver precision)."""
        self._sync()
        return np.zeros(0) if self._net is None else self._net["inflow"].copy()

    def pore_heat_capacity(self):
        """Heat capacity :math:`\rho_f c_f V_f` [J/K] of each pore held (empty without)."""
        self._sync()
        return np.zeros(0) if self._net is None else self._net["capacity"].copy()

    def reynolds(self, flux=None, inflow=None):
        r"""Particle Reynolds number of each pore.

        :math:`\mathrm{Re} = \rho_f u_s d / \mu` with the mean diameter
        :math:`d` of the pore's spheres and the superficial velocity estimate
        :math:`u_s = Q_f / V_f^{2/3}`, :math:`Q_f = \tfrac12(\sum_t |q_t| + |e_f|)`
        the throughput of the pore and :math:`V_f` its total (cell) volume;
        ``uniform_reynolds`` overrides it (:func:`thermal.pores.pore_reynolds`).
        ``flux``, ``inflow`` [m³/s]: default those held.
        """
        net = self.pores
        if self.uniform_reynolds is not None:
            return np.full(net.n_pores, self.uniform_reynolds)
        flux = self._net["flux"] if flux is None else flux
        inflow = self._net["inflow"] if inflow is None else inflow
        return pore_reynolds(net, self._net, self.fluid, flux, inflow, self.radius,
                             cache_diameter=not self._expanding)

    # -- probes ------------------------------------------------------------------------------
    def contact_conductances(self):
        """The solid contacts of the current state and their conductances.

        Returns
        -------
        pairs : ndarray of int64, shape (k, 2)
            The particles of each conducting pair (touching, or within the gap reach
            of ``gap_conduction``), as the contact loops see them.
        conductance : ndarray, shape (k,)
            Their conductances [W/K] (the contact model, or gap conduction).
        """
        r = self.radius()
        pi, pj, overlap = self._contact_links(r)
        g = self._contact_conductances(pi, pj, overlap, r)
        keep = (overlap > 0.0) | (g > 0.0)
        pairs = np.column_stack([pi[keep], pj[keep]]).astype(np.int64)
        return pairs, g[keep]

    def node_at(self, point):
        """The node holding the point ``point`` (3,) [m]: ``("particle", i)`` for the
        sphere that contains it (the one whose centre is nearest relative to its
        radius, if several overlap there), else ``("pore", j)`` for the pore whose
        tetrahedron of four sphere centres contains it, else (a pore on a face, whose
        cell has a wall vertex) the pore of the nearest centre.

        Raises
        ------
        ValueError
            A point that is not finite or lies outside the box, or in no sphere
            while no pore network is held.
        """
        p = np.array(as_real("point", point, "m"), dtype=np.float64).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"point must be 3 finite coordinates [m], got {p.tolist()}")
        if np.any(p < self.lo) or np.any(p > self.hi):
            raise ValueError(f"point {p.tolist()} m is outside the box lo={self.lo.tolist()}, "
                             f"hi={self.hi.tolist()} m")
        r = self.radius()
        rel = ((self.position - p) ** 2).sum(axis=1) / (r * r)
        i = int(np.argmin(rel))
        if rel[i] <= 1.0:
            return "particle", i
        self._sync()
        if self.pores is None or self.pores.n_pores == 0:
            raise ValueError(f"point {p.tolist()} m lies in no sphere and no pore network "
                             "is held (the void has no temperature without a fluid network)")
        return "pore", self._pore_at(p)

    def _pore_at(self, p):
        """Index of the pore whose tetrahedron holds ``p`` (see :meth:`node_at`)."""
        pf = self.pores
        corners = self.__dict__.get("_corners")
        if corners is None or corners[0] is not pf:
            sphere, pore = pf.link_pairs[:, 0], pf.link_pairs[:, 1]
            order = np.argsort(pore, kind="stable")
            count = np.bincount(pore, minlength=pf.n_pores)
            start = np.concatenate([[0], np.cumsum(count)[:-1]])
            four = np.flatnonzero(count == 4)
            idx = sphere[order][start[four][:, None] + np.arange(4)]
            corners = (pf, four, idx, cKDTree(pf.centre))
            self._corners = corners
        _, four, idx, tree = corners
        if four.size:
            v = self.position[idx]                                   # (m, 4, 3)
            m = np.transpose(v[:, 1:] - v[:, :1], (0, 2, 1))        # (m, 3, 3)
            ok = np.abs(np.linalg.det(m)) > 0.0
            lam = np.full((four.size, 3), -1.0)
            lam[ok] = np.linalg.solve(m[ok], (p - v[ok, 0])[..., None])[..., 0]
            inside = (lam >= -1e-12).all(axis=1) & (lam.sum(axis=1) <= 1.0 + 1e-12)
            if inside.any():
                return int(four[np.flatnonzero(inside)[0]])
        return int(tree.query(p)[1])

    def temperature_at(self, point):
        """Temperature [K] at the point ``point`` (3,) [m]: of the particle containing it,
        else of the pore containing it (:meth:`node_at` says which; errors as there)."""
        kind, i = self.node_at(point)
        if kind == "particle":
            return float(self.temperature[i])
        return float(self.pore_temperature[i])

    # -- boundary conditions -----------------------------------------------------------------
    def set_face_temperature(self, face, temperature, *, nearest=False):
        """Impose ``temperature`` [K] on the particles touching ``face`` and its boundary pores.

        A face that no sphere touches and no boundary pore lies on is refused at the
        next :meth:`step` (ValueError naming the face and the gap of the nearest
        sphere), unless ``nearest``: then, while no sphere touches the face, the
        temperature goes to its nearest layer of spheres, those whose gap to the face
        is within the smallest radius of the smallest gap (YADE's ThermalEngine holds
        the spheres of the Delaunay cells on the wall: the same first layer).
        """
        f = face_index(face)
        self.face_temperature[f] = positive_scalar(f"temperature on {FACES[f]}", temperature, "K")
        self.face_flux[f] = None
        self.face_nearest[f] = self._nearest(nearest)
        self._op = None

    def set_face_flux(self, face, flux, *, nearest=False):
        """Impose a heat flux density ``flux`` [W/m²] *into* the box through ``face``.

        The total :math:`q A_{face}` goes to the particles touching the face
        (share :math:`1 - n`, split by :math:`r^2`) and, with a network, to
        its boundary pores (share :math:`n`, the network porosity, split by
        wall area). A face with neither is refused at the next :meth:`step`, unless
        ``nearest`` (the nearest layer of spheres receives it, as in
        :meth:`set_face_temperature`).
        """
        f = face_index(face)
        flux = real_scalar(f"heat flux on {FACES[f]}", flux, "W/m^2")
        self.face_flux[f], self.face_temperature[f] = flux, None
        self.face_nearest[f] = self._nearest(nearest)
        self._op = None

    @staticmethod
    def _nearest(nearest):
        if not isinstance(nearest, (bool, np.bool_)):
            raise TypeError(f"nearest must be True or False, got {nearest!r}")
        return bool(nearest)

    def set_adiabatic(self, face):
        """No heat through ``face`` (the default; advection through open faces remains;
        a fluid temperature of :meth:`set_fluid_face_temperature` stays)."""
        f = face_index(face)
        self.face_flux[f] = self.face_temperature[f] = None
        self.face_nearest[f] = False
        self._op = None

    def set_fluid_face_temperature(self, face, temperature):
        """Hold the fluid of the boundary pores of ``face`` at ``temperature`` [K] (None:
        release them), not the particles (YADE's ``bndCondIsTemperature`` of the flow).

        It overrides :meth:`set_face_temperature` on those pores. Checked at the next
        :meth:`step`: a pore network must be held and have pores on that face
        (ValueError naming the face otherwise).
        """
        f = face_index(face)
        self.fluid_face_temperature[f] = None if temperature is None else positive_scalar(
            f"fluid temperature on {FACES[f]}", temperature, "K")
        self._op = None

    def set_inlet_temperature(self, face, temperature):
        """Temperature [K] of the fluid entering through ``face`` (default: the
        reference temperature)."""
        f = face_index(face)
        self.inlet_temperature[f] = positive_scalar(f"inlet temperature on {FACES[f]}",
                                                     temperature, "K")
        self._op = None

    def fix_particles(self, ids, temperature):
        """Hold the temperature [K] of particles ``ids`` (overrides faces).

        ``ids``: integer indices in ``0..n_particles-1``; ``temperature``: one
        value or one per id, > 0 K.
        """
        raw = np.atleast_1d(np.asarray(ids))
        if raw.dtype.kind not in "iu" and raw.size:
            raise TypeError(f"particle ids must be integers, got {raw.ravel()[0]!r} "
                            f"({raw.dtype})")
        ids = raw.astype(np.int64).ravel()
        if ids.size and (ids.min() < 0 or ids.max() >= self.n_particles):
            bad = int(ids[(ids < 0) | (ids >= self.n_particles)][0])
            raise ValueError(f"particle ids must be in 0..{self.n_particles - 1}, got {bad}")
        vals = check_positive("fixed temperature", temperature, "K")
        if vals.shape not in ((), (1,), ids.shape):
            raise ValueError(f"fixed temperature must be one value or one per id "
                             f"({ids.size}), got shape {vals.shape}")
        vals = np.broadcast_to(vals, ids.shape)
        for i, v in zip(ids.tolist(), vals.tolist()):
            self.fixed_particles[i] = v
        self._op = None

    def release_particles(self):
        """Drop every :meth:`fix_particles` condition."""
        self.fixed_particles = {}
        self._op = None

    # -- assembly ----------------------------------------------------------------------------
    def _assemble(self):
        """The static part of the operator (:func:`thermal.operator.assemble`); the
        contacts are added at each step (:meth:`_contact_links`, :meth:`_rates`)."""
        r = self.radius()
        touch = face_layers(self.position, r, self.lo, self.hi, self.touching_faces(r),
                            self.face_nearest)
        self._op = assemble(
            r=r, capacity_particles=self.capacity_particles, heat_source=self.heat_source,
            reference_temperature=self.reference_temperature, touch=touch,
            lo=self.lo, hi=self.hi, network=self.pores, nd=self._net, fluid=self.fluid,
            expanding=self._expanding, conductivity=self.conductivity,
            pore_heat_source=self.pore_heat_source, face_temperature=self.face_temperature,
            face_flux=self.face_flux, inlet_temperature=self.inlet_temperature,
            fixed_particles=self.fixed_particles, scheme=self.scheme,
            stiff_pores=self.stiff_pores, fluid_face_temperature=self.fluid_face_temperature,
            gaps=partial(face_gaps, self.position, r, self.lo, self.hi))
        self._version += 1
        return self._op

    def _static_operator(self, op):
        """:func:`thermal.operator.static_operator` of ``op``."""
        return static_operator(op, self._rho_c(), self._net, self.n_particles, self.scheme,
                               self.stiff_pores)

    def _pattern(self, op):
        """:func:`thermal.operator.pattern` of ``op`` (kept in the network data)."""
        return pattern(op, self._net)

    def _stiff_set(self, op, diag):
        """:func:`thermal.stiff.stiff_set` with this participant's options."""
        return stiff_set(op, diag, self.n_particles, self.scheme, self.stiff_pores)

    _stiff_solve = staticmethod(stiff_solve)

    def _rho_c(self):
        return 0.0 if self.fluid is None else self.fluid.density * self.fluid.heat_capacity

    def _contact_links(self, r=None):
        """Contact pairs (two integer arrays) and overlaps [m]: those written through the
        exchange, or detected from the positions (once per assembly)."""
        r = self.radius() if r is None else r
        if self.contacts == "exchange":
            pi, pj, overlap = self._pair_i, self._pair_j, self.contact_overlap
            if overlap.shape[0] != pi.shape[0]:
                raise ValueError(f"contact_pairs has {pi.shape[0]} rows but contact_overlap "
                                 f"{overlap.shape[0]}")
        else:
            key = self._version
            if self._detected is None or self._detected[0] != key:
                pairs, overlap = self._detect_contacts(r)
                self._detected = (key, np.ascontiguousarray(pairs[:, 0], dtype=np.int64),
                                  np.ascontiguousarray(pairs[:, 1], dtype=np.int64),
                                  np.ascontiguousarray(overlap, dtype=np.float64))
            pi, pj, overlap = self._detected[1:]
        return pi, pj, overlap

    _detected = None

    def _contact_conductances(self, pi, pj, overlap, r):
        force = None
        if self._force_radius:
            force = self.contact_normal_force
            if force.shape[0] != pi.shape[0]:
                raise ValueError(f"contact_pairs has {pi.shape[0]} rows but "
                                 f"contact_normal_force {force.shape[0]}: write the contact "
                                 "fields of one state together")
        return contact_conductances(pi, pj, overlap, r, self.conductivity, self.contact_model,
                                    self.contact_radius_model, self.gap_conduction,
                                    None if self.fluid is None else self.fluid.conductivity,
                                    force, self.young, self.poisson)

    def _all_links(self, op):
        """Contact links (with conductances) followed by the network links."""
        r = self.radius()
        pi, pj, overlap = self._contact_links(r)
        return [(pi, pj, self._contact_conductances(pi, pj, overlap, r))] + op["links"]

    def _rates(self, op):
        """Node temperatures (imposed values on fixed nodes), heat rates [W], diagonal
        [W/K], totals (heat from fixed nodes through the network links only, imposed
        sources, advected in, advected out [W]; the contacts' share from fixed nodes is
        minus the rates of the fixed nodes, see :func:`kernels.explicit_finish`) and
        stored heat [J] of the current state, computed once per state (``stable_dt`` then
        ``step`` reuse them); the arrays are work arrays of the operator, overwritten by
        the next call."""
        key = (self._version, self._contact_version, self.step_count,
               id(self.temperature), id(self.pore_temperature))
        if self._rates_cache is not None and self._rates_cache[0] == key:
            return self._rates_cache[1]
        out = self._compute_rates(op, self.temperature, self.pore_temperature)
        self._rates_cache = (key, out)
        return out

    def _compute_rates(self, op, particle_t, pore_t):
        r = self.radius()
        pi, pj, overlap = self._contact_links(r)
        given = self._no_g if self.gap_conduction is None and not self._force_radius else \
            self._contact_conductances(pi, pj, overlap, r)
        names = (self.contact_model, self.contact_radius_model)
        if self._force_radius:     # conductances given: the loop evaluates no model, so it
            names = ("sphere_prism", "intersection")     # is the compiled default one
        return rates(op, particle_t, pore_t, pi, pj, overlap, given, r, self.conductivity,
                     *names)

    _rates_cache = None
    _contact_version = 0
    _no_g = np.zeros(0)
    _no_links = np.zeros(0, np.int64)

    def stable_dt(self) -> float:
        r"""Largest explicit step :math:`\min_{free} C_i/D_i` [s] of the current operator."""
        self._sync()
        op = self._op if self._op is not None else self._assemble()
        _, _, diag, _, _ = self._rates(op)
        return float(kernels.stable_step(op["capacity"], diag, op["skip"]))

    def max_dt(self) -> float:
        """``safety * stable_dt()`` (explicit) or ``math.inf`` (implicit)."""
        if self.scheme == "implicit":
            return math.inf
        return self.safety * self.stable_dt()

    @staticmethod
    def _with_fixed_values(op, temp):
        return np.where(op["fixed"], op["value"], temp)

    def _with_fixed(self, op):
        return self._with_fixed_values(
            op, np.concatenate([self.temperature, self.pore_temperature]))

    # -- stepping ----------------------------------------------------------------------------
    def step(self, dt):
        """Advance the temperatures by ``dt`` [s].

        Preconditions: ``dt > 0``; explicit: ``dt <= stable_dt()`` (else
        ``ValueError`` naming both). Imposed temperatures take their values at
        the start of the step.
        """
        dt = real_scalar("dt", dt, "s")
        if not dt > 0.0:
            raise ValueError(f"dt must be finite and > 0 s, got {dt!r}")
        if self.contacts == "exchange":
            if self._force_radius and "contact_normal_force" not in self._contacts_written:
                raise ValueError(f"contact_radius={self.contact_radius_model!r} takes the "
                                 "contact radius from the normal force, but "
                                 "contact_normal_force was not written into the exchange: "
                                 "route the DEM's contact_normal_force into this participant "
                                 "(thermal.routes_with_dem(..., normal_force=True))")
            missing = {"contact_pairs", "contact_overlap"} - self._contacts_written
            if missing:
                raise ValueError(f"contacts='exchange' but {' and '.join(sorted(missing))} "
                                 "not written into the exchange yet: couple the DEM's "
                                 "contact_pairs and contact_overlap into this participant "
                                 "(an empty array when nothing touches), or use "
                                 "contacts='detect'")
        self._sync()
        op = self._op if self._op is not None else self._assemble()
        n = self.n_particles
        temp, rate, diag, totals, before = self._rates(op)
        if self._stored0 is None:
            self._stored0 = before
        elif self._last_stored is not None:
            self._energy["remap"] += before - self._last_stored
        new_p = np.empty(n)
        new_f = np.empty(op["n_nodes"] - n)
        if self.scheme == "explicit":
            if op["stiff"].any():
                rate, totals = self._stiff_solve(op, temp, rate, totals, dt)
            limit, after, from_fixed = kernels.explicit_finish(
                temp, rate, diag, op["capacity"], op["inv_capacity"], op["fixed"], op["stiff"],
                dt, new_p, new_f)
            if dt > limit * (1.0 + 1e-12):
                raise ValueError(f"dt = {dt:.6g} s exceeds the explicit stability limit "
                                 f"{limit:.6g} s; use a smaller dt or scheme='implicit'")
        else:
            new = self._implicit(op, temp, dt)
            new_p[:], new_f[:] = new[:n], new[n:]
            _, rate, _, totals, after = self._compute_rates(op, new_p, new_f)
            from_fixed = -kernels.fixed_rate_sum(rate, op["fixed"])
            self._rates_cache = None
        totals = totals.copy()
        totals[0] += from_fixed
        for key, v in zip(("boundary_in", "source_in", "advected_in", "advected_out"), totals):
            self._energy[key] += dt * float(v)
        self._last_stored = float(after)
        old_p, old_f = self.temperature, self.pore_temperature
        self.temperature = new_p
        self.pore_temperature = new_f
        if self.pores is not None and self.fluid is not None:
            nd = self._net
            vs = np.empty(self.pores.n_pores)
            links = (nd["link_particle"], nd["link_pore"], nd["link_area"]) if self._expanding \
                else (self._no_links, self._no_links, self._no_g)     # no radius change
            kernels.volume_source(new_f, old_f, self.pores.void_volume, self.fluid.expansion,
                                  new_p, old_p, self.radius0, self.expansion, *links, dt, vs)
            self.fluid_volume_source = vs
            self.fluid_volume_added = self.fluid_volume_added + vs * dt
        if self._expanding or (self.contacts == "detect" and
                                               self.gap_conduction is not None):
            self._op = None     # radii (hence conductances) follow the temperatures
        self.time += dt
        self.step_count += 1

    def _implicit(self, op, temp, dt):
        """Backward Euler step (:mod:`thermal.implicit`); the factorisation is kept
        while ``dt``, the operator and the contacts are unchanged."""
        key = (dt, self._version, self._contact_version)
        rho_c = self._rho_c()
        if key != self._factor_key:
            self._a_uu, self._a_uk = implicit_matrices(op, self._all_links(op), rho_c, dt)
            self._factor, self._direct = factorize(self._a_uu, self.direct_limit)
            self._factor_key = key
        return implicit_solve(op, temp, dt, rho_c, self._a_uu, self._a_uk, self._factor,
                              self._direct)

    #: largest number of free nodes solved by sparse LU in the implicit scheme (above:
    #: BiCGSTAB with a Jacobi preconditioner, relative residual 1e-12)
    direct_limit = 50_000

    _iterative = staticmethod(iterative)

    # -- results -----------------------------------------------------------------------------
    def energy(self) -> dict:
        """Energy bookkeeping [J] (see the module docstring) and ``balance_error``
        (stored change minus the sum of the boundary terms)."""
        self._sync()
        op = self._op if self._op is not None else self._assemble()
        stored = float(kernels.stored_heat(self._with_fixed(op), op["capacity"], op["fixed"]))
        return energy_balance(self._energy, stored, self._stored0, self._last_stored)

    def energy_scalars(self, prefix=None) -> dict:
        """Callables for :meth:`coupling.CouplingManager.record` (``scalars=``): the
        :meth:`energy` terms [J] and the mean particle and pore temperatures [K],
        named ``<prefix>.<term>`` (prefix default: the participant name)."""
        prefix = self.name if prefix is None else str(prefix)
        return energy_scalars(self, prefix)

    def save_state(self) -> dict:
        """The state as a state tree (:mod:`coupling.io.checkpoint`): temperatures,
        sources, contacts, positions, energy, counters, the flow fields written into the
        exchange, the network held (its arrays, pressure, fluxes, inflow and Nusselt
        numbers) and the cumulative ``fluid_volume_added``."""
        net = None
        if self.pores is not None:
            nd = self._net
            net = dict(fields=self.pores.as_tree(), flux=nd["flux"].copy(),
                       inflow=nd["inflow"].copy(), nusselt=nd["nusselt"].copy(),
                       pressure=None if self.pressure is None else self.pressure.copy())
        return dict(temperature=self.temperature.copy(), pore=self.pore_temperature.copy(),
                    heat_source=self.heat_source.copy(),
                    pore_heat_source=self.pore_heat_source.copy(),
                    position=self.position.copy(), pairs=self.contact_pairs.copy(),
                    overlap=self.contact_overlap.copy(),
                    normal_force=self.contact_normal_force.copy(),
                    energy={k: float(v) for k, v in self._energy.items()},
                    stored0=None if self._stored0 is None else float(self._stored0),
                    last_stored=None if self._last_stored is None else float(self._last_stored),
                    time=float(self.time), step_count=int(self.step_count),
                    exchange=self.exchange.snapshot(), network_version=int(self.network_version),
                    network=net, fvs=self.fluid_volume_source.copy(),
                    volume_added=self.fluid_volume_added.copy(),
                    contacts_written=sorted(self._contacts_written))

    def load_state(self, s: dict) -> None:
        """Restore :meth:`save_state` (also as read back by
        :func:`coupling.io.checkpoint.read_checkpoint`); the run continues bit for bit."""
        self.exchange.restore(s["exchange"])
        net = s["network"]
        if net is None:
            self.pores, self._net, self.pressure = None, None, None
        else:
            f = dict(net["fields"])
            pf = PoreFields.from_arrays(f.pop("version"), f.pop("porosity"), **f)
            self._net = network_links(pf, self.fluid, self.n_particles, self.pore_conduction)
            self.pores = pf
            pressure = None if net["pressure"] is None else np.array(net["pressure"], np.float64)
            self._set_solution(pressure, np.array(net["flux"], np.float64),
                               np.array(net["inflow"], np.float64),
                               np.array(net["nusselt"], np.float64))
        self.network_version = int(s["network_version"])
        self.temperature = np.array(s["temperature"], np.float64)
        self.pore_temperature = np.array(s["pore"], np.float64)
        self.heat_source = np.array(s["heat_source"], np.float64)
        self.pore_heat_source = np.array(s["pore_heat_source"], np.float64)
        self.position = np.array(s["position"], np.float64)
        pairs = np.asarray(s["pairs"]).reshape(-1, 2)
        self._pair_i = np.ascontiguousarray(pairs[:, 0], dtype=np.int32)
        self._pair_j = np.ascontiguousarray(pairs[:, 1], dtype=np.int32)
        self.contact_overlap = np.array(s["overlap"], np.float64)
        self.contact_normal_force = np.array(s.get("normal_force", ()), np.float64)
        self.fluid_volume_source = np.array(s["fvs"], np.float64)
        self.fluid_volume_added = np.array(s["volume_added"], np.float64)
        self._contacts_written = set(s["contacts_written"])
        self._energy = dict(s["energy"])
        self._stored0 = s["stored0"]
        self._last_stored = s["last_stored"]
        self.time, self.step_count = float(s["time"]), int(s["step_count"])
        self._synced = None          # compare the restored fields with the network held
        self._contact_version += 1
        self._rates_cache = None
        self._op = None

    def write_vtk(self, folder):
        """Write particles (and pores) with their temperatures as ``.vtu`` point clouds,
        appended to the ``.pvd`` series ``thermal_particles.pvd`` (and ``thermal_pores.pvd``)
        in ``folder`` (:class:`coupling.io.pvd.PVDSeries`: resumed, entries at or after
        :attr:`time` dropped first, so a restored run continues its series).

        Returns the list of ``.vtu`` files written (atomic:
        :func:`coupling.io.atomic.atomic_write`).
        """
        import meshio

        from coupling.io.pvd import PVDSeries, write_vtu
        folder = os.fspath(folder)
        os.makedirs(folder, exist_ok=True)
        key = os.path.abspath(folder)
        cache = self.__dict__.setdefault("_vtk_series", {})
        series = cache.setdefault(key, {})
        out = []

        def write(stem, points, data):
            if stem not in series:
                series[stem] = PVDSeries(os.path.join(folder, f"{stem}.pvd"))
            pvd = series[stem]
            pvd.rewind(self.time)
            name = pvd.frame_name(stem)
            path = os.path.join(folder, name)
            cells = [("vertex", np.arange(points.shape[0]).reshape(-1, 1))]
            write_vtu(path, meshio.Mesh(points, cells, point_data=data))
            pvd.add(self.time, name)
            out.append(path)

        write("thermal_particles", self.position,
              {"temperature": self.temperature, "radius": self.radius(),
               "heat_source": self.heat_source})
        if self.pores is not None:
            c = self.pores.centre
            write("thermal_pores", c,
                  {"temperature": self.pore_temperature,
                   "fluid_volume_source": self.fluid_volume_source})
        return out
