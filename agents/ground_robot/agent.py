"""The on-board ground-robot agent: velocity manager, goal following and safety on board; cloud over Zenoh.

The control loop runs on board whatever the link does (thesis §6.2.2): it reads the base, asks the
active velocity source for a command (teleoperation with a dead-man time, a goal or a patrol followed
by the waypoint follower), lets the velocity manager stop the base while the link is degraded or lost,
and sends the result to the driver. Telemetry carries the commanded velocity and the stop reason.

With sensors (a driver that also offers ``latest_scan()`` and ``people_seen()``, e.g.
``sim.world_driver.WorldDriver``) and a :class:`~agents.ground_robot.follower.PathNavigator`, the agent
follows the newest global path the cloud sends on ``robot_key(id, "path")`` with the local planner
(PF-MPEPC by default, its target the path pose at a lookahead, §9.2.2), runs the recovery sequence when
the planner is blocked, stops when the nearest scan return ahead is closer than the safety distance (and,
driving in reverse, the nearest obstacle behind: scan returns, and the static map in the laser's blind
sector, see :mod:`agents.ground_robot.velocity_manager`), docks to a dock pose on ``dock``, and publishes
its state (``RobotControl``) and a decimated scan (``RobotScan``) at ~5 Hz.

With a camera (:class:`~agents.ground_robot.camera.Camera`) it streams JPEG frames on
``camera_key(id)`` at ``camera_rate_hz`` (:class:`~agents.ground_robot.camera.CameraStreamer`); ``camera``
points it (``RobotServiceCommand.CAMERA``) and ``set_pose`` re-initialises the localisation of a driver that
offers ``set_pose_estimate(x_m, y_m, theta_rad)`` (the guide's *initial pose*, §9.3.1).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import zenoh

from agents.common import AgentLink, AgentLinkConfig
from agents.ground_robot.camera import Camera, CameraStreamer
from agents.ground_robot.docking import DockingController, DockingParams, DockPhase
from agents.ground_robot.driver import BaseDriver
from agents.ground_robot.follower import NavState, NavStep, PathNavigator
from agents.ground_robot.lights import LightsInput, lights_for
from agents.ground_robot.recovery import Recovery, RecoveryAction, RecoveryParams
from agents.ground_robot.velocity_manager import (
    StopReason,
    VelocityDecision,
    VelocityManagerConfig,
    VelocitySource,
    arbitrate,
    limit_blind_reverse,
    nearest_map_obstacle_behind_m,
    nearest_obstacle_ahead_m,
    nearest_obstacle_behind_m,
    rear_blind_half_angle_rad,
)
from agents.ground_robot.waypoints import FollowerLimits, follow
from protocol import (
    CommandAck,
    CommandRequest,
    CommandResult,
    LinkState,
    RobotCommand,
    RobotServiceCommand,
    RobotTelemetry,
    decode,
    robot_key,
)
from protocol.messages import Payload
from protocol.robot import Pose, RobotControl, RobotPath, RobotScan, TrackedPerson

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


DOCK_COMMAND = RobotCommand.DOCK.value  # params x_m, y_m, theta_rad (optional)


class Sensors(Protocol):
    """What the agent reads besides the base: the latest scan and the people seen (map frame)."""

    def latest_scan(self) -> Any:
        """An object with ``t_s``, ``pose`` (x_m, y_m, theta_rad) and ``scan`` (ranges_m, angles_rad,
        range_max_m, ``points_world()``)."""

    def people_seen(self, range_m: float = 5.5) -> Any:
        """An object with ``xy_m`` (P, 2) and ``vel_mps`` (P, 2)."""


class RobotLink(AgentLink):
    """The agent link plus the robot navigation topics: the path subscription and generic publishing."""

    def __init__(self, config: AgentLinkConfig, on_path: Callable[[bytes], None], **kwargs: Any) -> None:
        super().__init__(config, **kwargs)
        self._on_path = on_path

    def _open_session(self) -> bool:
        if not super()._open_session():
            return False
        with self._lock:
            session = self._session
            if session is None:
                return False
            try:
                self._declared.append(session.declare_subscriber(
                    robot_key(self.config.agent_id, "path"), self._path_sample))
            except Exception as exc:  # the keeper retries with a new session
                log.warning("cannot subscribe to the path topic: %s", exc)
        return True

    def _path_sample(self, sample: zenoh.Sample) -> None:
        self._on_path(bytes(sample.payload.to_bytes()))

    def publish(self, key: str, message: Payload) -> None:
        """Publish a payload on ``key`` (dropped while there is no session)."""
        self._put(key, message)

    def put_bytes(self, key: str, payload: bytes, attachment: bytes) -> None:
        """Publish raw bytes with an attachment (camera frames; dropped while there is no session)."""
        session = self._session
        if session is None:
            return
        try:
            session.put(key, payload, attachment=attachment)
        except Exception as exc:  # a session closing under us: the keeper reopens it
            log.debug("put on %s failed: %s", key, exc)


class RobotAgent:
    """One robot's agent.

    ``sensors`` (optional) gives scans and people; ``navigator`` (optional, needs ``sensors``) follows the
    cloud's paths; ``dock_pose`` is where ``dock`` goes without parameters. ``static_obstacles_xy_m``
    (optional, ``(N, 2)``, map frame) are the occupied cell centres of the robot's static map: with them,
    reverse motion is stopped before what the laser's blind sector behind cannot see (from the localised
    pose); without them, a robot whose laser has a blind sector behind reverses under teleoperation at most
    ``velocity_config.blind_reverse_max_mps`` and ``blind_reverse_max_m`` per reverse run.
    """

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
        sensors: Sensors | None = None,
        navigator: PathNavigator | None = None,
        navigation_rate_hz: float = 5.0,
        state_rate_hz: float = 5.0,
        scan_decimation: int = 4,
        dock_pose: tuple[float, float, float] | None = None,
        docking: DockingParams = DockingParams(),
        recovery: RecoveryParams = RecoveryParams(),
        robot_radius_m: float = 0.25,
        people_range_m: float = 5.5,
        camera: Camera | None = None,
        camera_rate_hz: float = 4.0,
        static_obstacles_xy_m: Any = None,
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
        self.sensors = sensors
        self.navigator = navigator
        self.nav_every = max(1, round(control_rate_hz / navigation_rate_hz))
        self.state_every = max(1, round(control_rate_hz / state_rate_hz))
        self.scan_decimation = max(1, int(scan_decimation))
        self.dock_pose = dock_pose
        self.docking = DockingController(docking)
        self.recovery = Recovery(recovery)
        self.robot_radius_m = robot_radius_m
        self.static_obstacles_xy_m = (None if static_obstacles_xy_m is None
                                      else np.asarray(static_obstacles_xy_m, dtype=float).reshape(-1, 2))
        self._reverse_from: tuple[float, float] | None = None  # where the blind reverse run began
        self.people_range_m = people_range_m
        self._following_path = False
        self._path_seq: tuple[str, int] | None = None
        self._nav_step: NavStep | None = None
        self._nav_cmd = (0.0, 0.0)
        self._lights: list[str] = []
        self._tick = 0
        self.link = RobotLink(
            link_config, on_path=self.handle_path_bytes, on_command=self.handle_command,
            on_link_change=self._on_link_change, clock=clock,
        )
        self.camera = (CameraStreamer(robot_id, camera, self.link.put_bytes, camera_rate_hz)
                       if camera is not None else None)

    # ------------------------------------------------------------------- paths
    def handle_path_bytes(self, data: bytes) -> None:
        """A RobotPath from the cloud: validated at the edge; invalid or foreign messages are dropped."""
        try:
            msg = decode(data, RobotPath)
        except Exception as exc:
            log.warning("invalid RobotPath dropped: %s", exc)
            return
        self.handle_path(msg)

    def handle_path(self, msg: RobotPath) -> None:
        """Follow ``msg`` (newest first: an older seq of the same path id is ignored)."""
        if msg.robot_id != self.robot_id or self.navigator is None:
            return
        with self._lock:
            last = self._path_seq
            if last is not None and last[0] == msg.path_id and msg.seq < last[1]:
                return
            self._path_seq = (msg.path_id, msg.seq)
            if msg.status != "active" or not msg.waypoints_xy_m:
                if self._following_path and msg.status in ("cancelled", "no_path"):
                    self.navigator.clear_path()
                    self._following_path = False
                    if self._source is VelocitySource.LOCAL_PLANNER:
                        self._source = VelocitySource.IDLE
                return
            new_path = self.navigator.path_id != msg.path_id
            wps = np.asarray(msg.waypoints_xy_m, dtype=float)
            # a path that does not end at the goal is the valid part of one (no complete path this loop)
            final = math.hypot(wps[-1, 0] - msg.goal.x_m, wps[-1, 1] - msg.goal.y_m) <= 0.3
            self.navigator.set_path(wps, msg.path_id, msg.goal.theta_rad, final=final)
            if new_path:
                self.recovery.reset()
            self._following_path = True
            self._waypoints = []
            self._source = VelocitySource.LOCAL_PLANNER

    # ---------------------------------------------------------------- commands
    def handle_command(self, request: CommandRequest) -> CommandAck:
        """Apply a cloud command to the on-board state."""

        def ack(result: CommandResult, message: str = "") -> CommandAck:
            return CommandAck(
                command_id=request.command_id, result=result, message=message, t_unix_s=time.time()
            )

        if request.name == DOCK_COMMAND:
            return self._dock_command(request, ack)
        if request.name in {c.value for c in RobotServiceCommand}:
            return self._service_command(RobotServiceCommand(request.name), request.params, ack)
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
                    self._drop_path()
            elif name is RobotCommand.VELOCITY:
                v, w = _number(p, "v_mps", -0.4, 0.4), _number(p, "w_radps", -0.5, 0.5)
                duration = _number(p, "duration_s", 0.0, MAX_TELEOP_S, default=1.0)
                with self._lock:
                    self._source = VelocitySource.TELEOP
                    self._teleop = (v, w, self._clock() + duration)
            elif name is RobotCommand.GOTO:
                goal = (_number(p, "x_m", -1e4, 1e4), _number(p, "y_m", -1e4, 1e4))
                with self._lock:
                    self._drop_path()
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
                    self._drop_path()
                    self._source = VelocitySource.LOCAL_PLANNER
                    self._waypoints, self._loop_waypoints = wps, True
        except ValueError as exc:
            return ack(CommandResult.INVALID, str(exc))
        return ack(CommandResult.ACCEPTED, f"{name.value} accepted")

    def _drop_path(self) -> None:
        if self.navigator is not None:
            self.navigator.clear_path()
        self._following_path = False
        self.recovery.reset()

    def _dock_command(self, request: CommandRequest, ack: Callable[..., CommandAck]) -> CommandAck:
        p = request.params
        try:
            if "x_m" in p or "y_m" in p:
                pose = (_number(p, "x_m", -1e4, 1e4), _number(p, "y_m", -1e4, 1e4),
                        _number(p, "theta_rad", -2 * math.pi, 2 * math.pi, default=0.0))
            elif self.dock_pose is not None:
                pose = self.dock_pose
            else:
                raise ValueError("no dock pose configured: give params x_m, y_m, theta_rad")
        except ValueError as exc:
            return ack(CommandResult.INVALID, str(exc))
        with self._lock:
            self._drop_path()
            self._waypoints = []
            self.dock_pose = pose
            self.docking.start(pose)
            self._source = VelocitySource.DOCKING
        return ack(CommandResult.ACCEPTED, "dock accepted")

    def _service_command(self, name: RobotServiceCommand, p: dict[str, Any],
                         ack: Callable[..., CommandAck]) -> CommandAck:
        try:
            if name is RobotServiceCommand.CAMERA:
                if self.camera is None:
                    return ack(CommandResult.UNSUPPORTED, "this robot has no camera")
                pan, tilt = self.camera.point(_number(p, "pan_rad", -math.pi, math.pi, default=0.0),
                                              _number(p, "tilt_rad", -math.pi / 2, math.pi / 2, default=0.0))
                return ack(CommandResult.ACCEPTED, f"camera pan {pan:.3f} rad, tilt {tilt:.3f} rad")
            set_pose = getattr(self.driver, "set_pose_estimate", None)
            if set_pose is None:
                return ack(CommandResult.UNSUPPORTED, "this robot's driver cannot set the pose estimate")
            x, y = _number(p, "x_m", -1e4, 1e4), _number(p, "y_m", -1e4, 1e4)
            th = _number(p, "theta_rad", -2 * math.pi, 2 * math.pi, default=0.0)
        except ValueError as exc:
            return ack(CommandResult.INVALID, str(exc))
        with self._lock:  # a new pose: the old path and goal no longer fit it
            self._source = VelocitySource.IDLE
            self._waypoints = []
            self._drop_path()
        self.driver.command_velocity(0.0, 0.0)
        set_pose(x, y, th)
        self.link.event("robot.pose_set", f"pose estimate set to ({x:.2f}, {y:.2f}, {th:.2f})",
                        x_m=x, y_m=y, theta_rad=th)
        return ack(CommandResult.ACCEPTED, "set_pose accepted")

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
        pose = (reading.x_m, reading.y_m, reading.theta_rad)
        scan = self.sensors.latest_scan() if self.sensors is not None else None
        nav_tick = self._tick % self.nav_every == 0
        prev_v = self._decision.v_mps
        with self._lock:
            source = self._source
            v = w = 0.0
            if source is VelocitySource.TELEOP:
                tv, tw, until = self._teleop
                if now < until:
                    v, w = tv, tw
                else:
                    source = self._source = VelocitySource.IDLE
            elif source is VelocitySource.DOCKING:
                v, w = self.docking.step(pose)
                if self.docking.phase is DockPhase.DOCKED:
                    source = self._source = VelocitySource.IDLE
                    self.link.event("robot.docked", "docked", x_m=pose[0], y_m=pose[1])
            elif source is VelocitySource.LOCAL_PLANNER and self._following_path:
                v, w = self._navigate(pose, reading, scan, now, nav_tick)
                if self.navigator is not None and self.navigator.reached:
                    self._following_path = False
                    source = self._source = VelocitySource.IDLE
                    self.link.event("robot.goal_reached", "goal reached", x_m=pose[0], y_m=pose[1])
                elif self.recovery.blocked:
                    source = VelocitySource.IDLE
            elif source is VelocitySource.LOCAL_PLANNER and self._waypoints:
                gx, gy = self._waypoints[0]
                if self.navigator is not None and self.sensors is not None:
                    # goto / patrol with sensors: the local planner drives the segment to the waypoint
                    key = f"waypoint:{gx:.3f},{gy:.3f}"
                    if self.navigator.path_id != key:
                        self.navigator.set_path(np.array([[reading.x_m, reading.y_m], [gx, gy]]), key)
                        self.recovery.reset()
                    v, w = self._navigate(pose, reading, scan, now, nav_tick)
                    arrived = self.navigator.reached
                else:
                    v, w, arrived = follow(reading.x_m, reading.y_m, reading.theta_rad, gx, gy, self.follower)
                if arrived:
                    done = self._waypoints.pop(0)
                    if self._loop_waypoints:
                        self._waypoints.append(done)
                    elif not self._waypoints:
                        source = self._source = VelocitySource.IDLE
                    if self.navigator is not None:
                        self.navigator.clear_path()
            elif source is VelocitySource.LOCAL_PLANNER:
                source = self._source = VelocitySource.IDLE
        nearest = behind = None
        limited = False
        if scan is not None:
            nearest = nearest_obstacle_ahead_m(scan.scan.ranges_m, scan.scan.angles_rad, self.robot_radius_m)
            behind = nearest_obstacle_behind_m(scan.scan.ranges_m, scan.scan.angles_rad, self.robot_radius_m)
            blind = rear_blind_half_angle_rad(scan.scan.angles_rad)
            if blind > 0.05 and self.static_obstacles_xy_m is not None:  # the blind sector: the static map
                m = nearest_map_obstacle_behind_m(self.static_obstacles_xy_m, pose, self.robot_radius_m,
                                                  blind)
                behind = m if behind is None else (behind if m is None else min(behind, m))
            elif blind > 0.05 and source is VelocitySource.TELEOP and v < 0.0:  # blind behind, no map
                if self._reverse_from is None:
                    self._reverse_from = (pose[0], pose[1])
                run_m = math.hypot(pose[0] - self._reverse_from[0], pose[1] - self._reverse_from[1])
                v_lim = limit_blind_reverse(v, run_m, self.velocity_config)
                limited = v_lim == 0.0
                v = v_lim
        if not (source is VelocitySource.TELEOP and v < 0.0) and not limited:
            self._reverse_from = None  # a forward, turn-only or stop command ends the reverse run
        decision = arbitrate(source, v, w, self.link.state, nearest, self.velocity_config, behind)
        if limited and decision.stop_reason is None:
            decision = VelocityDecision(0.0, decision.w_radps, source, StopReason.REVERSE_LIMIT)
        self.driver.command_velocity(decision.v_mps, decision.w_radps)
        self._decision = decision
        if nav_tick:
            path = self.navigator.path_xy_m if (self.navigator is not None and self._following_path) else None
            self._lights = lights_for(LightsInput(
                v_mps=reading.v_mps, cmd_v_mps=decision.v_mps, cmd_w_radps=decision.w_radps,
                prev_cmd_v_mps=prev_v, pose=pose, path_xy_m=np.zeros((0, 2)) if path is None else path,
                blocked=self.recovery.blocked))
        self._tick += 1
        return decision

    def _navigate(self, pose: tuple[float, float, float], reading: Any, scan: Any, now: float,
                  nav_tick: bool) -> tuple[float, float]:
        """Path following at the navigation rate, held in between; recovery when blocked."""
        nav = self.navigator
        assert nav is not None
        if not nav_tick:
            return self._nav_cmd
        ppl_xy = ppl_v = None
        if scan is not None:
            nav.observe(scan.scan.points_world(), pose[:2])
        if self.sensors is not None:
            ppl = self.sensors.people_seen(self.people_range_m)
            ppl_xy, ppl_v = ppl.xy_m, ppl.vel_mps
        step = nav.step(pose, (reading.v_mps, reading.w_radps), ppl_xy, ppl_v)
        self._nav_step = step
        before = self.recovery.active
        act = self.recovery.update(step.state is NavState.BLOCKED, now, pose)
        if act is RecoveryAction.CLEAR_OUTSIDE:
            nav.clear_obstacles(pose[:2], self.recovery.params.keep_radius_m)
        elif act is RecoveryAction.CLEAR_ALL:
            nav.clear_obstacles()
        if self.recovery.active is not None and self.recovery.active is not before:
            self.link.event("robot.recovery", f"recovery: {self.recovery.active.value}", severity="warning",
                            behaviour=self.recovery.active.value)
        if self.recovery.blocked and before is not None:
            self.link.event("robot.blocked", "blocked after the recovery behaviours", severity="critical")
        v, w = step.command
        if self.recovery.rotating:
            v, w = 0.0, self.recovery.rotate_command_radps
        self._nav_cmd = (v, w)
        return v, w

    # --------------------------------------------------------------- reports
    def control_state(self) -> RobotControl:
        """What the local planner is doing (RobotControl)."""
        d = self._decision
        step = self._nav_step
        if d.source is VelocitySource.TELEOP:
            planner, state = "teleop", "following"
        elif d.source is VelocitySource.DOCKING:
            planner, state = "docking", "following"
        elif self._following_path and self.navigator is not None:
            planner = self.navigator.params.planner.value
            state = "blocked" if self.recovery.blocked else (
                "recovering" if self.recovery.active is not None else
                (step.state.value if step is not None else "following"))
        elif self._waypoints and d.source is VelocitySource.LOCAL_PLANNER:
            planner = (self.navigator.params.planner.value
                       if self.navigator is not None and self.sensors is not None else "follower")
            state = "blocked" if self.recovery.blocked else "following"
        else:
            planner = "idle"
            state = "goal_reached" if (self.navigator is not None and self.navigator.reached) else "idle"
        if d.stop_reason is not None and d.stop_reason.value != "idle" and state == "following":
            state = "stopped"
        lg = step.local_goal if (step is not None and self._following_path) else None
        pred: list[tuple[float, float]] = []
        if step is not None and self._following_path:
            pred = [(float(x), float(y)) for x, y in step.predicted_xy_m[:400]]
        return RobotControl(
            robot_id=self.robot_id, t_unix_s=time.time(), planner=planner, state=state,
            path_id=self.navigator.path_id if (self.navigator is not None and self._following_path) else None,
            local_goal=Pose(x_m=lg[0], y_m=lg[1], theta_rad=lg[2]) if lg is not None else None,
            predicted_xy_m=pred,
            recovery=self.recovery.active.value if self.recovery.active is not None else (
                "blocked" if self.recovery.blocked else None),
            lights=list(self._lights),
        )

    def scan_message(self) -> RobotScan | None:
        """The latest scan, decimated (1 in ``scan_decimation`` beams), with the people seen."""
        if self.sensors is None:
            return None
        s = self.sensors.latest_scan()
        sc = s.scan
        k = self.scan_decimation
        r = np.asarray(sc.ranges_m, dtype=float)[::k][:2048]
        a = np.asarray(sc.angles_rad, dtype=float)[::k]
        inc = float(a[1] - a[0]) if a.size > 1 else 1e-3
        ppl = self.sensors.people_seen(self.people_range_m)
        people = [TrackedPerson(x_m=float(p[0]), y_m=float(p[1]), vx_mps=float(q[0]), vy_mps=float(q[1]))
                  for p, q in zip(ppl.xy_m[:256], ppl.vel_mps[:256], strict=True)]
        pose = s.pose
        return RobotScan(
            robot_id=self.robot_id, t_unix_s=time.time(), map_id=self.map_id,
            pose=Pose(x_m=pose.x_m, y_m=pose.y_m, theta_rad=pose.theta_rad),
            angle_min_rad=float(a[0]) if a.size else 0.0, angle_increment_rad=max(inc, 1e-9),
            range_max_m=float(sc.range_max_m),
            ranges_m=[float(x) if math.isfinite(x) else None for x in r], people=people,
        )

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

    def _publish_state(self) -> None:
        if self.sensors is None and self.navigator is None:
            return
        self.link.publish(robot_key(self.robot_id, "control"), self.control_state())
        msg = self.scan_message()
        if msg is not None:
            self.link.publish(robot_key(self.robot_id, "scan"), msg)

    def warm_up(self) -> None:
        """Compile the local planner (numba, 3-6 s) before the loop starts, on a dummy problem."""
        if self.navigator is None:
            return
        probe = PathNavigator(self.navigator.params, np.random.default_rng(0))
        probe.set_path(np.array([[0.0, 0.0], [2.0, 0.0]]))
        probe.step((0.0, 0.0, 0.0), (0.0, 0.0), np.array([[1.0, 1.0]]), np.zeros((1, 2)))

    def run(self, stop: threading.Event) -> None:
        """Run the control loop and publish telemetry until ``stop`` is set; leaves the base stopped."""
        self.link.start()
        if self.camera is not None:
            self.camera.start()
        try:
            tick = 0
            next_t = self._clock()
            while not stop.is_set():
                try:
                    self.control_step()
                    if tick % self.telemetry_every == 0:
                        self.link.publish_telemetry(self.telemetry())
                    if tick % self.state_every == 0:
                        self._publish_state()
                except Exception:  # keep controlling: a failed cycle stops the base, the next one retries
                    log.exception("control cycle failed")
                    self.driver.command_velocity(0.0, 0.0)
                tick += 1
                next_t += self.control_period_s
                stop.wait(max(0.0, next_t - self._clock()))
        finally:
            if self.camera is not None:
                self.camera.stop()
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
