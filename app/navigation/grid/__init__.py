"""The 8-connected grid graph of Ch. 4: edge costs, corner rule, compiled best-first search, line costs.

Everything works in *cell units* (one cell side = 1); multiply by ``cell_size_m`` for metres.

Graph
-----
Nodes are cells with ``r_c < 1``; a cell with ``r_c >= 1`` is forbidden. Each node links to its 8
neighbours; a diagonal move needs both orthogonal neighbours passable (no corner cutting).

Generic edge cost (one kernel serves riskA*, A* and RA*)::

    c(u, v) = alpha * (r_c(u) + r_c(v)) / 2 * dist(u, v) + beta * dist(u, v) + gamma * r_c(v)

riskA* is ``alpha=1, beta=0, gamma=0`` (trapezoidal cost (4.7)); A* on length ``alpha=0, beta=1``; RA*
adds the risk of the entered cell as a separate term ``gamma > 0`` ([74]).

Heuristic, for ``n != goal`` (``D`` = Euclidean distance to the goal, ``dist_min = 1``)::

    h(n) = alpha * ((r_c(n) + r_c(goal)) / 2 + (D - 1) * r_c_min) + beta * D      # (4.9)

It is consistent (checked edge by edge), so with ``k <= 1`` the search returns an optimal path without
re-opening closed nodes. ``f = g + k * h`` (4.3); ties in ``f`` go to the lower ``r_c`` (Alg. 1, l. 6-7).

Modules: :mod:`.search` (the compiled search), :mod:`.costs` (path and line costs, validity),
:mod:`.reference` (the plain oracles: pure-Python search, scipy graph), :mod:`.movingai` (benchmark
formats).
"""

from app.navigation.grid.costs import path_cost, path_is_valid, polyline_cost, segment_cost
from app.navigation.grid.movingai import parse_movingai_map, parse_movingai_scen
from app.navigation.grid.reference import build_csgraph, reference_search
from app.navigation.grid.search import SQRT2, EdgeWeights, SearchOutcome, grid_search

__all__ = [
    "SQRT2",
    "EdgeWeights",
    "SearchOutcome",
    "build_csgraph",
    "grid_search",
    "parse_movingai_map",
    "parse_movingai_scen",
    "path_cost",
    "path_is_valid",
    "polyline_cost",
    "reference_search",
    "segment_cost",
]
