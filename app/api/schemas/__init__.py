"""Public schemas of the REST API, one module per resource, in the families of the full-stack FastAPI
template: ``XCreate`` for a request body, ``XPublic`` for an answer, ``list[XPublic]`` (or an ``XsPublic``
object) for a list. The error body is :class:`app.api.errors.ErrorPublic`."""

from app.api.schemas.agents import EnrolmentCreate, EnrolmentPublic, IdentityPublic, RevokedPublic
from app.api.schemas.fleet import (
    AgentPublic,
    CommandPublic,
    EventPublic,
    FleetSnapshotPublic,
    HoldPublic,
    LinkPublic,
    ReleasedPublic,
    RetiredPublic,
    RobotCommandCreate,
    UavCommandCreate,
)
from app.api.schemas.missions import (
    MissionCreate,
    MissionEventPublic,
    MissionPublic,
    MissionSummaryPublic,
    PriorityPublic,
)
from app.api.schemas.plans import (
    PlanCreate,
    PlannerPublic,
    PlanPublic,
    PlanSummaryPublic,
    RepairCreate,
    RepairPublic,
)
from app.api.schemas.riskmaps import PopulationCreate, RiskMapCreate, RiskMapJobPublic, RiskMapsPublic
from app.api.schemas.robots import GoalCreate, NavGoalPublic, NavSnapshotPublic, RobotMapPublic
from app.api.schemas.system import (
    AuditEntryPublic,
    HealthPublic,
    TokenCreate,
    TokenCreatedPublic,
    TokenPublic,
)

__all__ = [
    "AgentPublic",
    "AuditEntryPublic",
    "CommandPublic",
    "EnrolmentCreate",
    "EnrolmentPublic",
    "EventPublic",
    "FleetSnapshotPublic",
    "GoalCreate",
    "HealthPublic",
    "HoldPublic",
    "IdentityPublic",
    "LinkPublic",
    "MissionCreate",
    "MissionEventPublic",
    "MissionPublic",
    "MissionSummaryPublic",
    "NavGoalPublic",
    "NavSnapshotPublic",
    "PlanCreate",
    "PlanPublic",
    "PlanSummaryPublic",
    "PlannerPublic",
    "PopulationCreate",
    "PriorityPublic",
    "ReleasedPublic",
    "RepairCreate",
    "RepairPublic",
    "RetiredPublic",
    "RevokedPublic",
    "RiskMapCreate",
    "RiskMapJobPublic",
    "RiskMapsPublic",
    "RobotCommandCreate",
    "RobotMapPublic",
    "TokenCreate",
    "TokenCreatedPublic",
    "TokenPublic",
    "UavCommandCreate",
]
