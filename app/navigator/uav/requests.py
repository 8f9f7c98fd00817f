"""Public request schemas of the plan service (pydantic: type and range checks give 422 naming the field).

Checks that need the risk map or the planner registry (start/goal outside the map or forbidden, unknown
planner, planner parameters) are in :func:`app.navigator.uav.service.resolve_plan`.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["MAX_ALTITUDE_M", "Avoid", "LatLon", "PlanCreate", "RepairCreate"]

MAX_ALTITUDE_M = 500.0


class _In(BaseModel):
    model_config = ConfigDict(extra="forbid")


class LatLon(_In):
    """A WGS84 position."""

    lat_deg: float = Field(ge=-90.0, le=90.0, description="WGS84 latitude, degrees")
    lon_deg: float = Field(ge=-180.0, le=180.0, description="WGS84 longitude, degrees")


class Avoid(_In):
    """Space the plan keeps clear of: every cell within ``radius_m`` of the polyline ``path`` is forbidden
    (the Coordination Manager passes the parts of higher-priority trajectories flown while this one flies,
    thesis §2.2)."""

    path: list[tuple[float, float]] = Field(min_length=1, max_length=5000,
                                            description="[[lat_deg, lon_deg], ...] (one point: a disc)")
    radius_m: float = Field(gt=0.0, le=10_000.0, description="separation kept from the polyline, metres")
    label: str = Field(default="", max_length=120, description="whose trajectory it is (shown in errors)")


class PlanCreate(_In):
    """A planning request (§4.2): risk-map version, start and goal in WGS84, planner and its parameters."""

    map_version: str = Field(min_length=1, max_length=80, pattern=r"^[0-9A-Za-z_.-]+$",
                             description="version id of a stored risk map")
    start: LatLon
    goal: LatLon
    planner: str = Field(default="riskastar", min_length=1, max_length=40,
                         description="a registered planner: riskastar, astar, rastar, riskrrtx, ...")
    params: dict[str, Any] = Field(default_factory=dict,
                                   description="planner parameters (GET /api/v1/plans/planners)")
    altitude_m: float = Field(default=50.0, gt=0.0, le=MAX_ALTITUDE_M,
                              description="mission altitude above the take-off point, metres")
    cruise_speed_mps: float = Field(default=10.0, gt=0.0, le=100.0, description="ground speed, m/s")
    turn_radius_m: float | None = Field(default=None, gt=0.0, le=5000.0,
                                        description="minimum turn radius for Dubins smoothing (§4.3.3)")
    elos_per_h: float | None = Field(default=None, gt=0.0, le=1.0,
                                     description="ELOS, casualties per flight hour; default: the map's")
    deadline_s: float = Field(default=60.0, gt=0.0, le=600.0, description="planner time budget, s")
    seed: int | None = Field(default=None, ge=0, le=2**32 - 1,
                             description="seed of randomised planners; default derived from the plan id")
    name: str = Field(default="", max_length=120)
    avoid: list[Avoid] = Field(default_factory=list, max_length=100,
                               description="space to keep clear of (higher-priority trajectories)")


class RepairCreate(_In):
    """Re-plan on a new map version from the vehicle's current position, on the kept state."""

    map_version: str = Field(min_length=1, max_length=80, pattern=r"^[0-9A-Za-z_.-]+$")
    position: LatLon = Field(description="the vehicle's current position")
    compare_from_scratch: bool = Field(default=False,
                                       description="also plan from scratch on the new map, for comparison")
    deadline_s: float = Field(default=60.0, gt=0.0, le=600.0)
    avoid: list[Avoid] = Field(default_factory=list, max_length=100,
                               description="space to keep clear of (higher-priority trajectories)")
