"""Ground-robot navigation payloads (thesis Ch. 6-9): scans and controller state up, paths down.

Keys (``{id}`` the robot id)::

    cloudnav/v1/robot/{id}/scan       agent -> cloud   RobotScan      (decimated lidar, people seen, 5 Hz)
    cloudnav/v1/robot/{id}/control    agent -> cloud   RobotControl   (local planner state, ~5 Hz)
    cloudnav/v1/robot/{id}/path       cloud -> agent   RobotPath      (global path, re-sent on every change)
    cloudnav/v1/robot/{id}/nav        cloud -> cloud   NavGoal        (API -> navigator: a goal or a stop)

Poses are in the robot's map frame: x east/right, y north/up, metres; theta counter-clockwise from +x.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from protocol.keys import PREFIX, check_agent_id
from protocol.messages import Payload

Point = tuple[float, float]


def robot_key(robot_id: str, topic: Literal["scan", "control", "path", "nav"]) -> str:
    """Key of a robot navigation topic, e.g. ``cloudnav/v1/robot/r1/scan``."""
    return f"{PREFIX}/robot/{check_agent_id(robot_id)}/{topic}"


def robot_pattern(topic: Literal["scan", "control", "path", "nav"]) -> str:
    """Key expression matching that topic for every robot."""
    return f"{PREFIX}/robot/*/{topic}"


class Pose(Payload):
    """A pose in the map frame (not sent alone; ``type`` tags it inside other payloads)."""

    type: Literal["pose"] = "pose"
    x_m: float
    y_m: float
    theta_rad: float


class TrackedPerson(Payload):
    """A person the robot perceives, in the map frame."""

    type: Literal["person"] = "person"
    x_m: float
    y_m: float
    vx_mps: float = 0.0
    vy_mps: float = 0.0


class RobotScan(Payload):
    """A decimated 2-D lidar scan (REP 117: ``None`` for no return within range) and the people seen."""

    type: Literal["robot.scan"] = "robot.scan"
    robot_id: str
    t_unix_s: float
    map_id: str = ""
    pose: Pose
    angle_min_rad: float
    angle_increment_rad: float = Field(gt=0)
    range_max_m: float = Field(gt=0)
    ranges_m: list[float | None] = Field(max_length=2048)
    people: list[TrackedPerson] = Field(default_factory=list, max_length=256)


class RobotControl(Payload):
    """What the on-board local planner is doing: for the dashboard and the navigator."""

    type: Literal["robot.control"] = "robot.control"
    robot_id: str
    t_unix_s: float
    planner: str  # "pfmpepc" | "vfh" | "follower" | "docking" | "teleop" | "idle"
    state: str  # "following" | "goal_reached" | "blocked" | "recovering" | "stopped" | "idle"
    path_id: str | None = None
    local_goal: Pose | None = None
    predicted_xy_m: list[Point] = Field(default_factory=list, max_length=400)
    recovery: str | None = None  # current recovery behaviour (§9.2.2), if any
    lights: list[str] = Field(default_factory=list)  # "turn_left", "turn_right", "brake", "hazard", "rotate"


class RobotPath(Payload):
    """The global path the cloud wants the robot to follow (interpolated every 0.10 m)."""

    type: Literal["robot.path"] = "robot.path"
    robot_id: str
    path_id: str
    seq: int = Field(ge=0)  # increases with every update of the same path_id
    t_unix_s: float
    goal: Pose
    waypoints_xy_m: list[Point] = Field(max_length=20000)
    status: Literal["active", "reached", "no_path", "cancelled"] = "active"
    planner: str = ""
    invalid_ratio: float | None = None  # chi (7.4) at the last loop
    replanned: bool = False


class NavGoal(Payload):
    """API -> navigator: drive a robot to a goal, or stop it."""

    type: Literal["nav.goal"] = "nav.goal"
    robot_id: str
    action: Literal["goal", "stop"]
    goal: Pose | None = None
    planner: Literal["dynamic", "courier", "from_scratch"] = "dynamic"
    issued_unix_s: float
