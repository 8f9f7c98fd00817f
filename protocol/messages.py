"""Versioned payloads exchanged over Zenoh (JSON-encoded pydantic models).

Every payload carries ``v`` (the schema version) and ``type`` (its kind); receivers validate once, at
the edge, with :func:`decode`. Times are Unix seconds (``*_unix_s``) unless named ``*_mono_s``
(the sender's monotonic clock, meaningful only to the sender). Geodetic positions are WGS84; robot
poses are in the robot's map frame (x east/right, y north/up, theta counter-clockwise from x).
"""

from __future__ import annotations

import enum
import uuid
from typing import Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field

from protocol.link import LinkState

SCHEMA_VERSION: Literal[1] = 1

M = TypeVar("M", bound="Payload")


class Payload(BaseModel):
    """Base of every payload: frozen, unknown fields rejected, schema version checked."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    v: Literal[1] = SCHEMA_VERSION


def encode(message: Payload) -> bytes:
    """Serialise a payload to UTF-8 JSON bytes.

    >>> encode(Ping(seq=1, sent_mono_s=2.5, sender="cloud"))[:20]
    b'{"v":1,"type":"ping"'
    """
    return message.model_dump_json().encode()


def decode(data: bytes | str, model: type[M]) -> M:
    """Validate JSON ``data`` into ``model``; raises ``pydantic.ValidationError`` naming the field."""
    return model.model_validate_json(data)


class LinkReport(BaseModel):
    """What one end of a link currently believes about it."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    state: LinkState
    rtt_ms: float | None = Field(default=None, ge=0.0)
    since_unix_s: float | None = None


class Ping(Payload):
    """Connection-diagnostic probe; the peer answers with a :class:`Pong` echoing ``seq``."""

    type: Literal["ping"] = "ping"
    seq: int = Field(ge=0)
    sent_mono_s: float
    sender: str


class Pong(Payload):
    """Answer to a :class:`Ping`: echoes its ``seq`` and ``sent_mono_s``."""

    type: Literal["pong"] = "pong"
    seq: int = Field(ge=0)
    sent_mono_s: float
    responder: str
    # the responder's own view of the link, so each end also learns what the other sees
    responder_link: LinkReport | None = None


class UavTelemetry(Payload):
    """State of a drone, published by its UAS agent (about 10 Hz)."""

    type: Literal["uav.telemetry"] = "uav.telemetry"
    vehicle_id: str
    t_unix_s: float
    lat_deg: float = Field(ge=-90.0, le=90.0)
    lon_deg: float = Field(ge=-180.0, le=180.0)
    alt_rel_m: float
    alt_amsl_m: float
    vn_mps: float
    ve_mps: float
    vd_mps: float
    heading_deg: float
    armed: bool
    mode: str
    landed: bool
    battery_pct: float
    battery_v: float
    autopilot: str = "generic"
    autopilot_link_ok: bool = True
    link: LinkReport
    contingency: str | None = None  # the contingency being run, if any ("hold", "return", "land")
    # the autopilot's mission progress (MISSION_CURRENT): current item, item count, state
    # ("NOT_STARTED", "ACTIVE", "PAUSED", "COMPLETE", "NO_MISSION"); None when not reported
    mission_seq: int | None = Field(default=None, ge=0)
    mission_count: int | None = Field(default=None, ge=0)
    mission_state: str | None = None


class RobotTelemetry(Payload):
    """State of a ground robot, published by its agent (about 10 Hz)."""

    type: Literal["robot.telemetry"] = "robot.telemetry"
    robot_id: str
    t_unix_s: float
    map_id: str = ""
    x_m: float
    y_m: float
    theta_rad: float
    v_mps: float
    w_radps: float
    cmd_v_mps: float
    cmd_w_radps: float
    mode: str
    stop_reason: str | None = None
    battery_pct: float
    # the robot's position in WGS84 when its map is georeferenced (for the fleet map)
    lat_deg: float | None = None
    lon_deg: float | None = None
    link: LinkReport


class Severity(enum.StrEnum):
    """How much an event matters to an operator."""

    INFO = "info"
    WARNING = "warning"
    CRITICAL = "critical"


class Event(Payload):
    """Something that happened on board: a link change, a contingency, a command outcome."""

    type: Literal["event"] = "event"
    event_id: str = Field(default_factory=lambda: uuid.uuid4().hex)
    source_kind: Literal["uav", "robot", "cloud"]
    source_id: str
    t_unix_s: float
    name: str  # dotted, e.g. "link.degraded", "contingency.started"
    severity: Severity = Severity.INFO
    message: str = ""
    data: dict[str, Any] = Field(default_factory=dict)


class UavCommand(enum.StrEnum):
    """Commands a UAS agent accepts."""

    ARM = "arm"
    DISARM = "disarm"
    TAKEOFF = "takeoff"  # params: altitude_m
    LAND = "land"
    HOLD = "hold"
    RETURN = "return"
    # params: items (list of MissionItemSpec, 1..MAX_MISSION_ITEMS), verify (bool, default true:
    # download after the upload and compare item by item)
    MISSION_UPLOAD = "mission_upload"
    MISSION_DOWNLOAD = "mission_download"  # ack data: items (list of MissionItemSpec)
    MISSION_CLEAR = "mission_clear"
    MISSION_SET_CURRENT = "mission_set_current"  # params: seq (0-based item index)
    MISSION_START = "mission_start"  # params: first_item (default 0); arms first when disarmed


class RobotCommand(enum.StrEnum):
    """Commands a ground-robot agent accepts."""

    STOP = "stop"
    VELOCITY = "velocity"  # params: v_mps, w_radps, duration_s (teleoperation, with a dead-man time)
    GOTO = "goto"  # params: x_m, y_m (a pose goal in the map frame)
    PATROL = "patrol"  # params: waypoints [[x_m, y_m], ...]
    DOCK = "dock"  # params: x_m, y_m, theta_rad (the dock pose; optional when the agent was given one)


class RobotServiceCommand(enum.StrEnum):
    """Commands a ground-robot agent accepts for the service applications (Virgil's guide device, §9.3.1);
    sent by their routes, not by the generic ``POST /robots/{id}/commands``."""

    SET_POSE = "set_pose"  # params: x_m, y_m, theta_rad (re-initialise the localisation: the initial pose)
    CAMERA = "camera"  # params: pan_rad, tilt_rad (point the pan/tilt camera)


class CommandRequest(Payload):
    """A command sent by the cloud as the payload of a Zenoh query to the agent's ``cmd`` key."""

    type: Literal["command"] = "command"
    command_id: str = Field(default_factory=lambda: uuid.uuid4().hex)
    name: str
    params: dict[str, Any] = Field(default_factory=dict)
    issued_unix_s: float
    timeout_s: float = Field(default=5.0, gt=0.0, le=120.0)


class CommandResult(enum.StrEnum):
    """Outcome of a command, as in MAVLink's MAV_RESULT where it applies."""

    ACCEPTED = "accepted"
    REJECTED = "rejected"  # the vehicle said no (e.g. takeoff while disarmed)
    UNSUPPORTED = "unsupported"
    INVALID = "invalid"  # malformed parameters
    FAILED = "failed"  # accepted but failed while executing
    TIMEOUT = "timeout"  # the vehicle did not answer in time


class CommandAck(Payload):
    """The agent's reply to a :class:`CommandRequest`."""

    type: Literal["command.ack"] = "command.ack"
    command_id: str
    result: CommandResult
    message: str = ""
    t_unix_s: float
    # command-specific results, e.g. {"count": 4} after an upload, {"items": [...]} after a download,
    # {"mavlink_result": "MAV_MISSION_NO_SPACE"} when the autopilot rejected a mission
    data: dict[str, Any] = Field(default_factory=dict)


MAX_MISSION_ITEMS = 2000  # the most items one MISSION_UPLOAD may carry


class MissionItemSpec(BaseModel):
    """One mission item as the cloud sends it (MAVLink MISSION_ITEM_INT without seq / target ids).

    ``frame`` is the MAV_FRAME (6 = MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: ``alt_m`` above home;
    5 / 0 = AMSL; 2 = MAV_FRAME_MISSION for items without a position). ``lat_deg``/``lon_deg`` are
    WGS84 and travel as degrees × 1e7 integers. ``param4`` is usually the yaw in degrees; ``None``
    sends NaN ("keep the current yaw").

    >>> MissionItemSpec(command=16, lat_deg=45.06, lon_deg=7.66, alt_m=20.0).frame
    6
    """

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)
    command: int = Field(ge=0, le=65535)  # MAV_CMD id, e.g. 16 NAV_WAYPOINT, 22 NAV_TAKEOFF, 21 NAV_LAND
    frame: int = Field(default=6, ge=0, le=255)
    lat_deg: float = Field(ge=-90.0, le=90.0)
    lon_deg: float = Field(ge=-180.0, le=180.0)
    alt_m: float
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float | None = None
    autocontinue: bool = True
