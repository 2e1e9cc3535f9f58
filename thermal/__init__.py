"""Heat conduction through a granular packing (not implemented yet; see issue 5).

Contract
--------
A heat network: particles (or pores) are nodes with a heat capacity
[J/K], contacts are edges with a thermal conductance [W/K]. The conduction
operator is the same graph Laplacian as in ``flow`` with other conductances;
temperatures [K] and heat rates [W] are exposed through an ``exchange`` for the
coupling manager.
"""
