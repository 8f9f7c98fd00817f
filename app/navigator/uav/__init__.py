"""Risk-aware planning as a service: request validation against a stored risk map,
WGS84 <-> cells, the run of a registered planner, the kept repair state (Borderland's GridPathState or the
riskRRT^X tree) under ``data_dir/plans/<id>``, repairs, public JSON, and QGroundControl ``.plan`` files.

Adapters: ``app/api/routes/plans.py`` (REST), ``workers/planning_tasks.py`` (Celery),
``cloudnav/plan_cli.py`` (CLI).
"""

from app.navigator.uav.exceptions import (
    EndpointOutsideMap,
    ForbiddenEndpoint,
    NotRepairable,
    ParameterOutOfRange,
    PlanningServiceError,
    PlanRequestInvalid,
    QgcPlanError,
    StateMissing,
    UnknownMapVersion,
    UnknownPlannerName,
)
from app.navigator.uav.files import PlanFiles, check_id
from app.navigator.uav.maps import StoredRiskMap, open_map_repository, read_local_map
from app.navigator.uav.qgc import MissionItem, export_plan, import_plan, import_wpl
from app.navigator.uav.requests import LatLon, PlanCreate, RepairCreate
from app.navigator.uav.service import (
    PlanOutcome,
    RepairOutcome,
    RepairState,
    ResolvedPlan,
    execute_plan,
    execute_repair,
    locate,
    plan_seed,
    resolve_plan,
    result_public,
)

__all__ = [
    "EndpointOutsideMap",
    "ForbiddenEndpoint",
    "LatLon",
    "MissionItem",
    "NotRepairable",
    "ParameterOutOfRange",
    "PlanCreate",
    "PlanFiles",
    "PlanOutcome",
    "PlanRequestInvalid",
    "PlanningServiceError",
    "QgcPlanError",
    "RepairCreate",
    "RepairOutcome",
    "RepairState",
    "ResolvedPlan",
    "StateMissing",
    "StoredRiskMap",
    "UnknownMapVersion",
    "UnknownPlannerName",
    "check_id",
    "execute_plan",
    "execute_repair",
    "export_plan",
    "import_plan",
    "import_wpl",
    "locate",
    "open_map_repository",
    "plan_seed",
    "read_local_map",
    "resolve_plan",
    "result_public",
]
