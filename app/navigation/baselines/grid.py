"""Grid baselines of Tables 4.2-4.3 and the registration of every grid planner.

* **A*** on length: edge cost = Euclidean step (``EdgeWeights(alpha=0, beta=1)``), Euclidean heuristic.
* **RA*** ([74], Guglieri et al.): length plus the risk cost of each entered cell as an *additive* term,
  ``c(u, v) = dist(u, v) + w_risk * r_c(v)`` (``EdgeWeights(0, 1, w_risk)``), Euclidean heuristic
  (admissible: the risk term is >= 0).

Both report the same risk metrics as riskA* (computed on the real risk map).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from app.navigation.contract import ParamValue, PlanningProblem, PlanResult
from app.navigation.grid import EdgeWeights
from app.navigation.riskastar import RISKASTAR, GridPlanner, plan_grid

if TYPE_CHECKING:
    from app.navigation.registry import PlannerRegistry

__all__ = ["astar_length", "rastar", "register_planners"]


def astar_length(
    problem: PlanningProblem, *, post_optimisation: bool = False, deadline_s: float = math.inf
) -> PlanResult:
    """A* minimising length (risk ignored except forbidden cells).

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

    >>> p = PlanningProblem(np.zeros((3, 3)), 1.0, (0, 0), (2, 2))
    >>> rastar(p).ok
    True
    """
    return plan_grid(
        problem, weights=EdgeWeights(0.0, 1.0, w_risk), k=1.0, post_optimisation=post_optimisation,
        deadline_s=deadline_s, planner="rastar",
        params={"w_risk": w_risk, "post_optimisation": post_optimisation},
    )


def register_planners(registry: PlannerRegistry) -> None:
    """Register riskastar, astar and rastar (each with a ``post_optimisation`` flag)."""
    from app.navigation.registry import ParamSpec

    po = ParamSpec("post_optimisation", bool, True, doc="apply Alg. 2 line-of-sight shortcuts")

    def make_riskastar(p: dict[str, ParamValue], rng: np.random.Generator | None) -> GridPlanner:
        k = float(p["k"] or 0.0)
        return GridPlanner("riskastar", RISKASTAR, k, bool(p["post_optimisation"]), dict(p))

    def make_astar(p: dict[str, ParamValue], rng: np.random.Generator | None) -> GridPlanner:
        return GridPlanner("astar", EdgeWeights(0.0, 1.0, 0.0), 1.0, bool(p["post_optimisation"]), dict(p))

    def make_rastar(p: dict[str, ParamValue], rng: np.random.Generator | None) -> GridPlanner:
        w = EdgeWeights(0.0, 1.0, float(p["w_risk"] or 0.0))
        return GridPlanner("rastar", w, 1.0, bool(p["post_optimisation"]), dict(p))

    registry.register(
        "riskastar", make_riskastar,
        (ParamSpec("k", float, 0.75, 0.0, 10.0, doc="heuristic weight of (4.3)"), po),
        doc="riskA* (Alg. 1) on the trapezoidal risk cost (4.7)",
    )
    registry.register("astar", make_astar, (po,), doc="A* on length")
    registry.register(
        "rastar", make_rastar,
        (ParamSpec("w_risk", float, 1.0, 0.0, 1e6, doc="weight of the additive risk term"), po),
        doc="RA* [74]: length + additive risk term",
    )
