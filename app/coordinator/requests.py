"""Public request schema of a drone mission (pydantic: type and range checks give 422 naming the field).

Checks that need the priority table, the planner registry, the aircraft catalogue or the fleet are in
:meth:`app.coordinator.service.CoordinationManager.create`.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from app.navigator.uav.requests import MAX_ALTITUDE_M, LatLon

__all__ = ["MissionCreate"]


class MissionCreate(BaseModel):
    """A mission request (SPEC §4): which vehicle, where to, how high, why (the mission type sets the
    priority), and optionally from where, when and with which aircraft model."""

    model_config = ConfigDict(extra="forbid")

    vehicle_id: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$",
                            description="a connected UAS agent's id")
    goal: LatLon = Field(description="where to land")
    altitude_m: float = Field(default=50.0, gt=0.0, le=MAX_ALTITUDE_M,
                              description="flight altitude above the take-off point, metres")
    mission_type: str = Field(default="delivery", min_length=1, max_length=32,
                              description="sets the priority: emergency, public_safety, medical, inspection, "
                                          "delivery, survey, recreational (GET /api/v1/missions/priorities)")
    start: LatLon | None = Field(default=None, description="take-off point; default: the vehicle's position")
    departure_unix_s: float | None = Field(default=None, ge=0,
                                           description="desired take-off time; default: as soon as planned")
    aircraft: str | None = Field(default=None, min_length=1, max_length=40,
                                 description="aircraft model of the risk map (Table 3.2 id); default: the "
                                             "configured one")
    planner: str | None = Field(default=None, min_length=1, max_length=40,
                                description="offline planner; default riskrrtx (riskastar + "
                                            "post-optimisation selectable)")
    map_version: str | None = Field(default=None, min_length=1, max_length=80, pattern=r"^[0-9A-Za-z_.-]+$",
                                    description="plan on this stored risk map instead of building one for "
                                                "the operational area")
    cruise_speed_mps: float | None = Field(default=None, gt=0.0, le=40.0, description="ground speed, m/s")
    name: str = Field(default="", max_length=120)
