"""Heat transport through a granular packing, dry or saturated.

Contract
--------
A heat network: particles and pores are nodes with a heat capacity [J/K];
contacts, particle--pore surfaces and throats are links with a thermal
conductance [W/K]; the PFV throat fluxes [m³/s] advect heat between pores.
The conduction operator is :func:`flow.network.laplacian` with thermal
conductances. Temperatures [K], radii after thermal expansion [m] and the
thermal volume source of the pore fluid (a rate [m³/s] and its cumulative
volume [m³]) are exposed through an ``exchange`` for the coupling manager; the pore
network, its pressure and fluxes arrive through it from a flow participant
(:func:`routes_with_flow`). ``thermal`` imports ``flow``'s geometry functions, never
``dem_core`` nor a flow participant.

Modules
-------
``conductance``  contact (by a model of ``models``), gap, particle--fluid (Nusselt
                 correlations of Wakao & Kaguei 1982, Ranz & Marshall 1952 and
                 Tavassoli et al. 2015, by name) and pore--pore conductances
``models``       contact conductance and contact radius models, registered by name
``kernels``      Numba heat-rate and update kernels
``fluid``        :class:`Fluid`, the pore fluid properties
``contacts``     contact detection, contact conductances, particles touching faces
``pores``        the pore network as arrays (``PoreFields``), particle--pore links,
                 throat fluxes, inflow, Reynolds numbers
``boundary``     face, fluid-face, inlet and fixed-particle conditions as node arrays
``operator``     static operator (CSR pattern, diagonals, constant rates) and heat rates
``stiff``        stiff pores of the explicit scheme (implicit--explicit splitting)
``implicit``     backward Euler (sparse LU or Jacobi-BiCGSTAB)
``energy``       energy bookkeeping
``participant``  :class:`ThermalParticipant` (exchange, stepping, state, VTK)
``routes``       coupling routes with a flow participant and a DEM (plain tuples)
"""

from .conductance import (contact_conductance, contact_radius, gap_conductance, nusselt,
                          particle_fluid_conductance, pore_conductance, ranz_marshall_nusselt,
                          tavassoli_nusselt, wakao_kaguei_nusselt, yade_hertz_contact_radius)
from .fluid import Fluid
from .participant import ThermalParticipant
from .pores import PoreFields, pore_particle_links
from .routes import routes_with_dem, routes_with_flow

__all__ = ["Fluid", "PoreFields", "ThermalParticipant", "contact_conductance", "contact_radius",
           "gap_conductance", "nusselt", "particle_fluid_conductance", "pore_conductance",
           "pore_particle_links", "ranz_marshall_nusselt", "routes_with_dem",
           "routes_with_flow", "tavassoli_nusselt", "wakao_kaguei_nusselt",
           "yade_hertz_contact_radius"]
