"""Plans and repairs: the requests are the plan service's (:mod:`app.navigator.uav.requests`), the answers
are the job resources below."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field

from app.api.schemas.common import PublicModel
from app.navigator.uav.requests import PlanCreate, RepairCreate

__all__ = [
    "PlanCreate",
    "PlanLinks",
    "PlanPublic",
    "PlanSummaryPublic",
    "PlannerParamPublic",
    "PlannerPublic",
    "RepairCreate",
    "RepairLinks",
    "RepairPublic",
]

JobStatus = Annotated[str, Field(description="queued, running, succeeded or failed")]


class PlannerParamPublic(PublicModel):
    name: str
    type: str = Field(description="float, int, bool or str")
    default: Any
    min: float | None
    max: float | None
    choices: list[Any] | None
    doc: str


class PlannerPublic(PublicModel):
    """A registered planner and its parameters."""

    name: str
    randomised: bool
    doc: str
    repair: Literal["borderland", "online"] | None = Field(description="how its plans are repaired (or null)")
    params: list[PlannerParamPublic]


class PlanLinks(PublicModel):
    self: str
    mission_plan: str
    repair: str
    view: str


class RepairLinks(PublicModel):
    self: str
    mission_plan: str


class RepairPublic(PublicModel):
    """A repair job on a new map version; ``result`` once it succeeded (not in the plan's list of repairs)."""

    id: str
    plan_id: str
    status: JobStatus
    progress: float
    request: dict[str, Any]
    base_revision: str
    error: dict[str, Any] | None
    created_unix_s: float
    links: RepairLinks
    result: dict[str, Any] | None = None


class PlanPublic(PublicModel):
    """A planning job: status, progress, and the result (path, risk profile, statistics) when done."""

    id: str
    status: JobStatus
    progress: float
    name: str
    map_version: str
    planner: str
    created_unix_s: float
    updated_unix_s: float
    request: dict[str, Any]
    error: dict[str, Any] | None
    state_revision: str | None = Field(description="the kept repair state, if the planner keeps one")
    links: PlanLinks
    result: dict[str, Any] | None
    repairs: list[RepairPublic]


class PlanSummaryPublic(PublicModel):
    """A plan in the list."""

    id: str
    status: JobStatus
    name: str
    planner: str
    map_version: str
    created_unix_s: float
    summary: dict[str, Any] | None
    links: PlanLinks
