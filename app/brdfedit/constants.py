"""Numbers shared by the core's modules, each defined once.

This module imports nothing from the package, so every module (``space``, ``hull``,
``functionals``, ``solver`` …) can import it without an import cycle.
"""

from __future__ import annotations

__all__ = [
    "HULL_TOL",
    "LOCAL_NUDGE",
    "N_COMPONENTS",
    "RANGE_SEARCH_FTOL",
    "RANGE_SEARCH_NEAR",
    "VERTEX_NUDGE",
]

#: Number of components of the control space (DESIGN §4): each material is the (L, a, b)
#: of 5 principal components, and a functional's input is their L / 100 (so 5 inputs).
N_COMPONENTS: int = 5

#: Tolerance on hull membership (units of x = L/100): a point with ``A·x ≤ b + HULL_TOL``
#: on every facet counts as inside (the solver's and the gamut's rule).
HULL_TOL: float = 1e-9

#: A search that starts at a hull vertex starts this fraction of the way towards the
#: hull's centre instead: SLSQP is slow at a vertex, where many facets are active.
VERTEX_NUDGE: float = 0.05
#: The smaller nudge (same reason) of the searches over a material's edit hull
#: (:mod:`brdfedit.gamut`: reachable ranges, gamut mapping) and of the analytic editor's
#: ranges: 2 %, the value they were tuned with. Both go through ``Hull.nudge``.
LOCAL_NUDGE: float = 0.02

#: A search for an attribute's extreme over a hull (``Hull.minimize``'s ``near``) starts
#: with the facets within this distance (units of x) of its start in the working set.
RANGE_SEARCH_NEAR: float = 0.005
#: SLSQP's ``ftol`` in those searches: the extremes set the normalisation, so tight.
RANGE_SEARCH_FTOL: float = 1e-10
