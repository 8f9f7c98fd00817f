"""The on-board ground-robot agent: velocity manager, goal following and safety on board; cloud over Zenoh.

The control loop runs on board whatever the link does (thesis §6.2.2): it reads the base, asks the
active velocity source for a command (teleoperation with a dead-man time, a goal or a patrol followed
by the waypoint follower), lets the velocity manager stop the base while the link is degraded or lost,
and sends the result to the driver. Telemetry carries the commanded velocity and the stop reason.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from agents.common import AgentLink, AgentLinkConfig
from agents.ground_robot.driver import BaseDriver
from agents.ground_robot.velocity_manager import (
    VelocityDecision,
    VelocityManagerConfig,
    VelocitySource,
    arbitrate,
)
from agents.ground_robot.waypoints import FollowerLimits, follow
from protocol import CommandAck, CommandRequest, CommandResult, LinkState, RobotCommand, RobotTelemetry

log = logging.getLogger(__name__)

EARTH_RADIUS_M = 6_378_137.0
MAX_TELEOP_S = 30.0


@dataclass(frozen=True)
class MapAnchor:
    """Where the robot's map origin lies on Earth (for the fleet map); flat-Earth over a building."""

    lat_deg: float
    lon_deg: float

    def to_wgs84(self, x_m: float, y_m: float) -> tuple[float, float]:
        """Map-frame metres (x east, y north) to (lat, lon) degrees."""
        lat = self.lat_deg + math.degrees(y_m / EARTH_RADIUS_M)
        lon = self.lon_deg + math.degrees(x_m / (EARTH_RADIUS_M * math.cos(math.radians(self.lat_deg))))
        return lat, lon


class RobotAgent:
    """One robot's agent."""

    def __init__(
        self,
        robot_id: str,
        driver: BaseDriver,
        link_config: AgentLinkConfig,
        map_id: str = "",
        anchor: MapAnchor | None = None,
        control_rate_hz: float = 20.0,
        telemetry_rate_hz: float = 10.0,
        velocity_config: VelocityManagerConfig = VelocityManagerConfig(),
        follower: FollowerLimits = FollowerLimits(),
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.robot_id = robot_id
        self.driver = driver
        self.map_id = map_id
        self.anchor = anchor
        self.control_period_s = 1.0 / control_rate_hz
        self.telemetry_every = max(1, round(control_rate_hz / telemetry_rate_hz))
        self.velocity_config = velocity_config
        self.follower = follower
        self._clock = clock
        self._lock = threading.Lock()
        self._source = VelocitySource.IDLE
        self._teleop: tuple[float, float, float] = (0.0, 0.0, 0.0)  # v, w, until (monotonic)
        self._waypoints: list[tuple[float, float]] = []
        self._loop_waypoints = False
        self._decision = VelocityDecision(0.0, 0.0, VelocitySource.IDLE, None)
        self.link = AgentLink(
            link_config, on_command=self.handle_command, on_link_change=self._on_link_change, clock=clock
        )

    # ---------------------------------------------------------------- commands
    def handle_command(self, request: CommandRequest) -> CommandAck:
        """Apply a cloud command to the on-board state."""

        def ack(result: CommandResult, message: str = "") -> CommandAck:
            return CommandAck(
                command_id=request.command_id, result=result, message=message, t_unix_s=time.time()
            )

        try:
            name = RobotCommand(request.name)
        except ValueError:
            return ack(
                CommandResult.UNSUPPORTED,
                f"unknown command {request.name!r}; known: {[c.value for c in RobotCommand]}",
            )
        p = request.params
        try:
            if name is RobotCommand.STOP:
                with self._lock:
                    self._source = VelocitySource.IDLE
                    self._waypoints = []
            elif name is RobotCommand.VELOCITY:
                v, w = _number(p, "v_mps", -0.4, 0.4), _number(p, "w_radps", -0.5, 0.5)
                duration = _number(p, "duration_s", 0.0, MAX_TELEOP_S, default=1.0)
                with self._lock:
                    self._source = VelocitySource.TELEOP
                    self._teleop = (v, w, self._clock() + duration)
            elif name is RobotCommand.GOTO:
                goal = (_number(p, "x_m", -1e4, 1e4), _number(p, "y_m", -1e4, 1e4))
                with self._lock:
                    self._source = VelocitySource.LOCAL_PLANNER
                    self._waypoints, self._loop_waypoints = [goal], False
            elif name is RobotCommand.PATROL:
                pts = p.get("waypoints")
                if not isinstance(pts, list) or not pts or len(pts) > 1000:
                    raise ValueError("params.waypoints must be a non-empty list of [x_m, y_m] (at most 1000)")
                wps = []
                for i, pt in enumerate(pts):
                    if not (isinstance(pt, list | tuple) and len(pt) == 2 and all(_is_num(c) for c in pt)):
                        raise ValueError(f"params.waypoints[{i}] must be [x_m, y_m]")
                    wps.append((float(pt[0]), float(pt[1])))
                with self._lock:
                    self._source = VelocitySource.LOCAL_PLANNER
                    self._waypoints, self._loop_waypoints = wps, True
        except ValueError as exc:
            return ack(CommandResult.INVALID, str(exc))
        return ack(CommandResult.ACCEPTED, f"{name.value} accepted")

    def _on_link_change(self, old: LinkState, new: LinkState) -> None:
        severity = (
            "info" if new == LinkState.CONNECTED else ("warning" if new == LinkState.DEGRADED else "critical")
        )
        self.link.event(f"link.{new.value}", f"cloud link {old.value} -> {new.value}", severity=severity)

    # ------------------------------------------------------------------ control
    def control_step(self) -> VelocityDecision:
        """One control cycle: choose the source command, apply the velocity manager, drive the base."""
        reading = self.driver.read()
        now = self._clock()
        with self._lock:
            source = self._source
            v = w = 0.0
            if source is VelocitySource.TELEOP:
                tv, tw, until = self._teleop
                if now < until:
                    v, w = tv, tw
                else:
                    source = self._source = VelocitySource.IDLE
            elif source is VelocitySource.LOCAL_PLANNER and self._waypoints:
                gx, gy = self._waypoints[0]
                v, w, arrived = follow(reading.x_m, reading.y_m, reading.theta_rad, gx, gy, self.follower)
                if arrived:
                    done = self._waypoints.pop(0)
                    if self._loop_waypoints:
                        self._waypoints.append(done)
                    elif not self._waypoints:
                        source = self._source = VelocitySource.IDLE
            elif source is VelocitySource.LOCAL_PLANNER:
                source = self._source = VelocitySource.IDLE
        decision = arbitrate(source, v, w, self.link.state, None, self.velocity_config)
        self.driver.command_velocity(decision.v_mps, decision.w_radps)
        self._decision = decision
        return decision

    def telemetry(self) -> RobotTelemetry:
        """The current telemetry message."""
        r = self.driver.read()
        d = self._decision
        lat = lon = None
        if self.anchor is not None:
            lat, lon = self.anchor.to_wgs84(r.x_m, r.y_m)
        return RobotTelemetry(
            robot_id=self.robot_id,
            t_unix_s=time.time(),
            map_id=self.map_id,
            x_m=r.x_m,
            y_m=r.y_m,
            theta_rad=r.theta_rad,
            v_mps=r.v_mps,
            w_radps=r.w_radps,
            cmd_v_mps=d.v_mps,
            cmd_w_radps=d.w_radps,
            mode=d.source.value,
            stop_reason=d.stop_reason.value if d.stop_reason is not None else None,
            battery_pct=r.battery_pct,
            lat_deg=lat,
            lon_deg=lon,
            link=self.link.report(),
        )

    def run(self, stop: threading.Event) -> None:
        """Run the control loop and publish telemetry until ``stop`` is set; leaves the base stopped."""
        self.link.start()
        try:
            tick = 0
            next_t = self._clock()
            while not stop.is_set():
                try:
                    self.control_step()
                    if tick % self.telemetry_every == 0:
                        self.link.publish_telemetry(self.telemetry())
                except Exception:  # keep controlling: a failed cycle stops the base, the next one retries
                    log.exception("control cycle failed")
                    self.driver.command_velocity(0.0, 0.0)
                tick += 1
                next_t += self.control_period_s
                stop.wait(max(0.0, next_t - self._clock()))
        finally:
            self.driver.command_velocity(0.0, 0.0)
            self.link.stop()


def _is_num(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(float(x))


def _number(
    params: dict[str, object], name: str, lo: float, hi: float, default: float | None = None
) -> float:
    value = params.get(name, default)
    if value is None:
        raise ValueError(f"params.{name} is required")
    if not _is_num(value) or not lo <= float(value) <= hi:  # type: ignore[arg-type]
        raise ValueError(f"params.{name} must be a number in [{lo}, {hi}], got {value!r}")
    return float(value)  # type: ignore[arg-type]
