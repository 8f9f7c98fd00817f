"""Fleet: agents, links, events, commands.

A command body is a union discriminated on ``name`` (the values of :class:`protocol.UavCommand` and
:class:`protocol.RobotCommand`, tested): each command has its own ``params`` (``takeoff`` needs ``altitude_m``
in (0, 500]), so the OpenAPI document tells a client what each one takes. Limits that depend
on the vehicle (a robot's top speed) are the agent's to judge: it answers ``invalid`` (422).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, model_validator

from app.api.schemas.common import CreateModel, PublicModel
from protocol import CommandResult

MAX_TAKEOFF_ALTITUDE_M = 500.0
MAX_COMMAND_TIMEOUT_S = 60.0
MAX_PATROL_WAYPOINTS = 1000

Finite = Annotated[float, Field(allow_inf_nan=False)]


# ------------------------------------------------------------------------------------------ agents
class AgentLinkPublic(PublicModel):
    """The cloud's judgement of an agent's link (thesis §2.2.2) and what the agent last said of it."""

    state: str = Field(description="connected, degraded or disconnected")
    rtt_ms: float | None = Field(description="last measured round trip")
    since_unix_s: float
    agent_view: dict[str, Any] | None = Field(description="the agent's own view of the link")


class HoldPublic(PublicModel):
    """An operator hold: automatic clients' goals and missions for the agent are refused until released."""

    holder: str = Field(description="the name of the operator token that holds it")
    token_id: str
    command: str = Field(description="the operator command that set (or last renewed) the hold")
    since_unix_s: float
    updated_unix_s: float


class AgentPublic(PublicModel):
    """A drone or robot of the registry with its latest telemetry."""

    kind: Literal["uav", "robot"]
    id: str
    first_seen_unix_s: float
    last_seen_unix_s: float
    present: bool = Field(description="its liveliness token is on the bus")
    link: AgentLinkPublic
    telemetry: dict[str, Any] | None = Field(description="the last UavTelemetry / RobotTelemetry payload")
    hold: HoldPublic | None = Field(default=None, description="the operator hold, if one is set")


class ReleasedPublic(PublicModel):
    """The answer to a release: the hold that was removed (null: there was none)."""

    kind: Literal["uav", "robot"]
    id: str
    released: HoldPublic | None


class RetiredPublic(PublicModel):
    """A retired agent: removed from the registry; its certificate revoked if it had an active one."""

    kind: Literal["uav", "robot"]
    id: str
    revoked: bool = Field(description="an active enrolment of the agent was revoked (it is cut off the bus)")
    cut_off_s: float | None = Field(description="seconds from the revocation to the router without the agent")


class LinkPublic(PublicModel):
    """The connection diagnostic of one agent."""

    kind: Literal["uav", "robot"]
    id: str
    state: str
    rtt_ms: float | None
    since_unix_s: float
    present: bool
    agent_view: dict[str, Any] | None


class EventPublic(PublicModel):
    """An event or alert (link change, contingency, command outcome, navigation)."""

    event_id: str
    source_kind: Literal["uav", "robot", "cloud"]
    source_id: str
    t_unix_s: float
    name: str = Field(description="dotted, e.g. link.degraded")
    severity: str
    message: str
    data: dict[str, Any]


class FleetSnapshotPublic(PublicModel):
    """Every agent now; the WebSocket on the same path sends this (with recent events), then deltas."""

    type: Literal["snapshot"] = "snapshot"
    t_unix_s: float
    agents: list[AgentPublic]


# ------------------------------------------------------------------------------------------ commands
class NoParams(CreateModel):
    """This command takes no parameters."""


class _Command(CreateModel):
    timeout_s: float | None = Field(
        default=None, gt=0, le=MAX_COMMAND_TIMEOUT_S,
        description="wait for the ack [s]; default `CLOUDNAV_COMMAND_TIMEOUT_S` (5 s); then 504")


class TakeoffParams(CreateModel):
    altitude_m: float = Field(gt=0, le=MAX_TAKEOFF_ALTITUDE_M, allow_inf_nan=False,
                              description="climb to this height above home [m]")


class UavTakeoff(_Command):
    name: Literal["takeoff"]
    params: TakeoffParams


class UavSimpleCommand(_Command):
    """``arm``, ``disarm``, ``land``, ``hold``, ``return``: no parameters."""

    name: Literal["arm", "disarm", "land", "hold", "return"]
    params: NoParams = Field(default_factory=NoParams)


UavCommandCreate = Annotated[UavTakeoff | UavSimpleCommand, Field(discriminator="name")]


class VelocityParams(CreateModel):
    v_mps: Finite = Field(description="forward speed [m/s] (the agent bounds it)")
    w_radps: Finite = Field(description="turn rate, CCW [rad/s] (the agent bounds it)")
    duration_s: Finite = Field(default=1.0, ge=0, description="dead-man time: stop after this [s]")


class GotoParams(CreateModel):
    x_m: Finite = Field(description="goal x, map frame [m]")
    y_m: Finite = Field(description="goal y, map frame [m]")


class PatrolParams(CreateModel):
    waypoints: list[tuple[Finite, Finite]] = Field(
        min_length=1, max_length=MAX_PATROL_WAYPOINTS,
        description="[[x_m, y_m], ...] in the map frame, looped",
    )


class DockParams(CreateModel):
    """The dock pose; all omitted: the pose the agent was given."""

    x_m: Finite | None = None
    y_m: Finite | None = None
    theta_rad: Finite = 0.0

    @model_validator(mode="after")
    def _both_or_neither(self) -> DockParams:
        if (self.x_m is None) != (self.y_m is None):
            raise ValueError("give both x_m and y_m, or neither")
        return self


class RobotStop(_Command):
    name: Literal["stop"]
    params: NoParams = Field(default_factory=NoParams)


class RobotVelocity(_Command):
    """Teleoperation with a dead-man time."""

    name: Literal["velocity"]
    params: VelocityParams


class RobotGoto(_Command):
    """Drive to a point with the on-board local planner (no cloud path: see POST .../goal)."""

    name: Literal["goto"]
    params: GotoParams


class RobotPatrol(_Command):
    name: Literal["patrol"]
    params: PatrolParams


class RobotDock(_Command):
    name: Literal["dock"]
    params: DockParams = Field(default_factory=DockParams)


RobotCommandCreate = Annotated[
    RobotStop | RobotVelocity | RobotGoto | RobotPatrol | RobotDock, Field(discriminator="name")
]


class CommandPublic(PublicModel):
    """The agent's acknowledgement of an accepted command."""

    command_id: str
    result: CommandResult
    message: str
    t_unix_s: float
