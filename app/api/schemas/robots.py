"""Robot navigation: goals, the navigation state, robot maps."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from app.api.schemas.common import CreateModel, PublicModel
from app.api.schemas.fleet import EventPublic


class GoalCreate(CreateModel):
    """A pose goal in the robot's map frame (x right/east, y up/north, metres; theta CCW from +x)."""

    x_m: float = Field(allow_inf_nan=False, description="goal x, map frame [m]")
    y_m: float = Field(allow_inf_nan=False, description="goal y, map frame [m]")
    theta_rad: float = Field(default=0.0, allow_inf_nan=False, description="goal heading [rad]")
    planner: Literal["dynamic", "courier", "from_scratch"] = Field(
        default="dynamic",
        description="dynamic (Ch. 7, Alg. 9), courier (RRT* on (9.1), then kept by the dynamic loop), "
        "from_scratch (Informed-RRT* every loop: the baseline)",
    )


class NavGoalPublic(PublicModel):
    """A goal or stop as published to the navigator."""

    robot_id: str
    action: Literal["goal", "stop"]
    goal: dict[str, float] | None = Field(description="x_m, y_m, theta_rad (theta wrapped to (-pi, pi])")
    planner: str
    issued_unix_s: float
    map_id: str | None = Field(description="the map the goal was checked on, if the robot names one")


class NavSnapshotPublic(PublicModel):
    """Everything known of a robot's navigation (null for what has not arrived); the WebSocket on the same
    path sends this, then ``delta`` messages of one topic each and ``event`` messages."""

    type: Literal["snapshot"] = "snapshot"
    t_unix_s: float
    robot_id: str
    scan: dict[str, Any] | None
    control: dict[str, Any] | None
    path: dict[str, Any] | None
    goal: dict[str, Any] | None
    events: list[EventPublic]


class MapOriginPublic(PublicModel):
    x_m: float
    y_m: float
    theta_rad: float


class RobotMapPublic(PublicModel):
    """A robot map's metadata (map_server format: resolution, origin of the bottom-left pixel corner)."""

    map_id: str
    resolution_m: float
    origin: MapOriginPublic
    width_px: int
    height_px: int
    width_m: float
    height_m: float
    corners_xy_m: list[tuple[float, float]]
    free_fraction: float
