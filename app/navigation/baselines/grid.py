"""Grid baselines of Tables 4.2-4.3 (registered as ``astar`` and ``rastar``).

* **A*** on length: edge cost = Euclidean step (``EdgeWeights(alpha=0, beta=1)``), Euclidean heuristic.
* **RA*** ([74], Guglieri et al.): length plus the risk cost of each entered cell as an *additive* term,
  ``c(u, v) = dist(u, v) + w_risk * r_c(v)`` (``EdgeWeights(0, 1, w_risk)``), Euclidean heuristic
  (admissible: the risk term is >= 0).

Both report the same risk metrics as riskA* (computed on the real risk map).
"""

from __future__ import annotations

import math

from app.navigation.contract import PlanningProblem, PlanResult
from app.navigation.grid import EdgeWeights
from app.navigation.riskastar import plan_grid

__all__ = ["astar_length", "rastar"]


def astar_length(
    problem: PlanningProblem, *, post_optimisation: bool = False, deadline_s: float = math.inf
) -> PlanResult:
    """A* minimising length (risk ignored except forbidden cells).

    >>> import numpy as np
    >>> p = PlanningProblem(np.zeros((3, 3)), 1.0, (0, 0), (2, 2))
    >>> round(astar_length(p).length_m, 6)
    2.828427
    """
    return plan_grid(
        problem, weights=EdgeWeights(0.0, 1.0, 0.0), k=1.0, post_optimisation=post_optimisation,
        deadline_s=deadline_s, planner="astar", params={"post_optimisation": post_optimisation},
    )


def rastar(
    problem: PlanningProblem, *, w_risk: float = 1.0, post_optimisation: bool = False,
    deadline_s: float = math.inf,
) -> PlanResult:
    """RA*: length plus ``w_risk`` times the r_c of each entered cell ([74]).

    >>> import numpy as np
    >>> p = PlanningProblem(np.zeros((3, 3)), 1.0, (0, 0), (2, 2))
    >>> rastar(p).ok
    True
    """
    return plan_grid(
        problem, weights=EdgeWeights(0.0, 1.0, w_risk), k=1.0, post_optimisation=post_optimisation,
        deadline_s=deadline_s, planner="rastar",
        params={"w_risk": w_risk, "post_optimisation": post_optimisation},
    )

