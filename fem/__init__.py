"""Multiscale FEM x DEM with scikit-fem (not implemented yet; see issue 6).

Contract
--------
A scikit-fem finite-element problem whose constitutive response at every Gauss
point comes from a DEM representative volume element (RVE). An RVE provides
``solve(strain_increment, dt) -> (stress, tangent)`` and
``save_state()`` / ``load_state()``, and pickles so that the RVEs of one load
step can be solved in parallel with Dask. Stresses [Pa] reach the weak form as
arrays at the Gauss points. scikit-fem stores points as ``(dim, n)``; this
package transposes to multigrain's ``(n, 3)`` at its boundary.
"""
