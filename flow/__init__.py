"""Pore-scale Stokes flow through a granular packing (not implemented yet; see issue 4).

Contract
--------
A finite-volume solver on a regular Delaunay triangulation of the particle
centres: each tetrahedron is a pore, each facet a throat with a hydraulic
conductance from its geometry. Mass balance in every pore gives a graph
Laplacian system for the pore pressures [Pa]; the resulting fluid forces [N] on
the particles are exposed through an ``exchange`` for the coupling manager. The
package receives positions and radii as arrays, never DEM objects.
"""
