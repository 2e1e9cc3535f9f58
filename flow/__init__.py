"""Pore-scale Stokes flow through a granular packing.

Contract
--------
A finite-volume solver on a regular Delaunay triangulation of the particle
centres: each tetrahedron is a pore, each facet a throat with a hydraulic
conductance from its geometry. Mass balance in every pore gives a graph
Laplacian system for the pore pressures [Pa]; the resulting fluid forces [N] on
the particles are exposed through an ``exchange`` for the coupling manager. The
package receives positions and radii as arrays, never DEM objects.

Modules
-------
``triangulation``  regular triangulation of spheres with wall spheres (Qhull)
``geometry``       pore volumes, solid angles, throat areas, power centres
``conductance``    throat conductance of Chareyre et al. (2012), wall-throat treatments,
                   homogeneous model, clamping (around the mean or YADE's globalK)
``network``        graph Laplacian; :class:`PoreNetwork` of a frozen packing
``ordering``       fill-reducing orderings (geometric nested dissection, METIS), factor fill
``solver``         steady pressure solve with a reused factorisation
``permeability``   one-call Darcy permeability of a packing in a box; ``YADE_FLOWENGINE``
``validity``       range of packings the model applies to (porosity, percolation,
                   wide throats); :class:`PackingWarning`
``transient``      compressible pore pressure (backward Euler), pore volume rates
``injection``      invasion of a dry packing with exact volume bookkeeping
``probes``         pressure at a point, cell barycentres, slab and plane mean pressures
``forces``         fluid forces on the spheres (pressure + throat shear)
``terzaghi``       Terzaghi's 1D consolidation, the reference of oedometer runs
``engine``         :class:`FlowParticipant` for the coupling manager
``unsaturated``    static two-phase forces on the spheres; :class:`UnsaturatedFlowParticipant`
``vtk``            the pore network as VTK for ParaView
``two_phase``      quasi-static drainage and imbibition (MSP entry pressures, trapping)
"""

from .engine import FlowParticipant
from .forces import fluid_forces
from .injection import Injection
from .network import PoreNetwork, laplacian
from .permeability import permeability
from . import terzaghi
from .solver import StokesSolver
from .transient import TransientSolver, VolumeRate, pore_volume_rate
from .triangulation import FACES, Triangulation, regular_triangulation
from .two_phase import CapillaryCurve, TwoPhaseState, drainage_curve
from .unsaturated import UnsaturatedFlowParticipant, capillary_forces
from .validity import PackingWarning

__all__ = ["CapillaryCurve", "FACES", "FlowParticipant", "Injection", "PackingWarning", "PoreNetwork", "StokesSolver",
           "TransientSolver", "Triangulation", "TwoPhaseState", "UnsaturatedFlowParticipant", "VolumeRate",
           "capillary_forces", "drainage_curve", "fluid_forces", "laplacian",
           "permeability", "pore_volume_rate", "regular_triangulation"]
