"""Dynamic trajectory planning among people (thesis Ch. 7) and the Courier global planner (§9.2.2). Pure."""

from app.navigation.crowd.baseline import ReplanEveryLoop
from app.navigation.crowd.courier import CourierParams, courier_cost, courier_plan
from app.navigation.crowd.informed import InformedResult, informed_rrtstar
from app.navigation.crowd.occupancy import SearchSpace, StaticMap
from app.navigation.crowd.planner import (
    DynamicPlanner,
    DynamicPlannerParams,
    LoopAction,
    LoopResult,
    check_path,
    invalid_ratio,
    repair_path,
)
from app.navigation.crowd.postprocess import interpolate, local_shortcut, postprocess, smooth_corners
from app.navigation.crowd.result import GroundPlanResult

__all__ = [
    "CourierParams", "DynamicPlanner", "DynamicPlannerParams", "GroundPlanResult", "InformedResult",
    "LoopAction", "LoopResult", "ReplanEveryLoop", "SearchSpace", "StaticMap", "check_path", "courier_cost",
    "courier_plan", "informed_rrtstar", "interpolate", "invalid_ratio", "local_shortcut", "postprocess",
    "repair_path", "smooth_corners",
]
