"""Pore-scale Stokes flow through a granular packing (issue 4; static core done).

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
``conductance``    throat conductance of Chareyre et al. (2012), clamping
``network``        graph Laplacian; :class:`PoreNetwork` of a frozen packing
``solver``         steady pressure solve with a reused factorisation
``permeability``   one-call Darcy permeability of a packing in a box

Not yet: transient/compressible flow, fluid forces on particles, coupling
exchange, re-triangulation, injection, VTK output (issue 4).
"""

from .network import PoreNetwork, laplacian
from .permeability import permeability
from .solver import StokesSolver
from .triangulation import FACES, Triangulation, regular_triangulation

__all__ = ["FACES", "PoreNetwork", "StokesSolver", "Triangulation", "laplacian", "permeability",
           "regular_triangulation"]
