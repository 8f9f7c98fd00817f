"""Drone missions: the request is the Coordination Manager's (:mod:`app.coordinator.requests`), the answers
are the mission resource, its events and its ASTM F3548 operational intent."""

from __future__ import annotations

from typing import Any

from pydantic import Field

from app.api.schemas.common import PublicModel
from app.coordinator.requests import MissionCreate

__all__ = [
    "MissionCreate",
    "MissionEventPublic",
    "MissionLinks",
    "MissionPublic",
    "MissionSummaryPublic",
    "PriorityPublic",
]


class MissionLinks(PublicModel):
    self: str
    intent: str
    report: str
    stream: str


class MissionEventPublic(PublicModel):
    """Something that happened to a mission, in ``seq`` order."""

    mission_id: str
    seq: int = Field(description="1, 2, ... per mission, no gaps")
    t_unix_s: float
    name: str = Field(description="mission.<state>, mission.off_schedule, mission.updated, mission.notified")
    severity: str
    message: str
    data: dict[str, Any]


class MissionSummaryPublic(PublicModel):
    """A mission in a list."""

    id: str
    vehicle_id: str
    state: str = Field(description="requested, planning, planned, uploading, active, completed, aborted, "
                                   "failed")
    reason: str | None = Field(description="why it failed or was aborted, for people")
    mission_type: str
    priority: int = Field(description="higher wins; an emergency raises it to the top")
    emergency: bool
    created_unix_s: float
    updated_unix_s: float
    links: MissionLinks


class MissionPublic(MissionSummaryPublic):
    """One mission: its state, the Coordination Manager's assignments, the plan in force, its timetable and
    the flown track."""

    request: dict[str, Any]
    operational_area: dict[str, Any] | None = Field(
        description="geojson (Polygon, lon-lat), bbox [min_lon, min_lat, max_lon, max_lat], margin_m, "
                    "area_m2")
    aircraft: str | None
    planner: str | None
    riskmap_job: str | None = Field(description="the risk-map job of the operational area (when built)")
    map_version: str | None = Field(description="the risk-map version of the plan in force")
    plan_id: str | None
    plan: dict[str, Any] | None = Field(
        description="the plan in force: revision, path [[lat, lon], ...] (Dubins-smoothed), metrics, "
                    "risk_profile")
    timetable: dict[str, Any] | None = Field(
        description="departure_unix_s, arrival_unix_s, length_m, cruise_speed_mps, altitude_m")
    items: int | None = Field(description="mission items uploaded")
    current_item: int | None
    deviation: dict[str, Any] | None = Field(description="last along/cross-track deviation from the "
                                                         "timetable")
    off_schedule: str | None
    last_replan: dict[str, Any] | None = Field(description="timing of the last in-flight re-plan")
    track: list[list[float]] = Field(description="flown track [[t_unix_s, lat, lon, alt_rel_m], ...]")


class PriorityPublic(PublicModel):
    """The priority of a mission type (higher wins)."""

    mission_type: str
    priority: int
