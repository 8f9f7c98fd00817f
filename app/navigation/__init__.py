"""Risk-aware path planning (Ch. 4): the grid frame, the planning contract, riskA*, post-optimisation,
Borderland, Dubins smoothing, grid baselines and the planner registry. Pure: no I/O, no globals."""

from app.navigation.baselines.grid import astar_length, rastar
from app.navigation.borderland import (
    BorderlandOutcome,
    GridPathState,
    RepairReport,
    borderland_repair,
    initial_state,
)
from app.navigation.contract import (
    Planner,
    PlanningProblem,
    PlanResult,
    RiskNormalisation,
    RiskProfile,
    check_endpoints,
    failure_result,
    polyline_pieces,
    risk_cost_grid,
    success_result,
)
from app.navigation.dubins import DubinsPath, DubinsSmoothing, dubins_shortest, smooth_path
from app.navigation.exceptions import (
    GoalBlocked,
    InvalidParameter,
    NavigationError,
    NoPathFound,
    OutsideMap,
    PlannerTimedOut,
    PlanStatus,
    StartBlocked,
    UnknownPlanner,
)
from app.navigation.frame import FORBIDDEN, GridFrame
from app.navigation.grid import (
    EdgeWeights,
    grid_search,
    path_cost,
    path_is_valid,
    polyline_cost,
    segment_cost,
)
from app.navigation.postopt import post_optimise
from app.navigation.registry import ParamSpec, PlannerRegistry, default_registry
from app.navigation.riskastar import riskastar

__all__ = [
    "FORBIDDEN",
    "BorderlandOutcome",
    "DubinsPath",
    "DubinsSmoothing",
    "EdgeWeights",
    "GoalBlocked",
    "GridFrame",
    "GridPathState",
    "InvalidParameter",
    "NavigationError",
    "NoPathFound",
    "OutsideMap",
    "ParamSpec",
    "PlanResult",
    "PlanStatus",
    "Planner",
    "PlannerRegistry",
    "PlannerTimedOut",
    "PlanningProblem",
    "RepairReport",
    "RiskNormalisation",
    "RiskProfile",
    "StartBlocked",
    "UnknownPlanner",
    "astar_length",
    "borderland_repair",
    "check_endpoints",
    "default_registry",
    "dubins_shortest",
    "failure_result",
    "grid_search",
    "initial_state",
    "path_cost",
    "path_is_valid",
    "polyline_cost",
    "polyline_pieces",
    "post_optimise",
    "rastar",
    "risk_cost_grid",
    "riskastar",
    "segment_cost",
    "smooth_path",
    "success_result",
]
