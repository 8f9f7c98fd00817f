"""The Virgil service manager (thesis §9.3.2, application layer): interprets the guide device's commands,
sends the robot its goals (to the cloud's navigator: dynamic planner, §9.3.2) and its teleoperation, stop,
initial pose and camera commands (to the on-board agent, whose velocity manager stops it before
obstacles), keeps a guide session per robot in the store, and tells the apps (guide device, wide screen)
what changed.

Replicas: several API processes may serve the same store. The session is read back from the store whenever
its ``seq`` moved (another replica changed it), a change is written only over the session it was computed
from (else it is computed again from the stored one), and the message each change tells the apps is stored
with it (``virgil_events``), so the apps' channel of every replica can send it (``app.api.routes.virgil``).

I/O through what it is given: the fleet (presence, commands over the bus), the robot navigation view (paths
and scans of the robots, for goal reached and the obstacle panel), the session store. Listeners are called
with ``(robot_id, message)``; ``message["type"]`` is ``"event"`` (a session change, to every app) or
``"obstacles"`` (the obstacle panel, for the guide device, at most every ``obstacle_period_s``).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from app.coordinator.listeners import Listeners
from app.coordinator.virgil import session as sm
from app.coordinator.virgil.catalogue import Catalogue, MediaItem
from app.coordinator.virgil.exceptions import RobotOffline, VirgilError
from app.coordinator.virgil.obstacles import obstacle_panel
from app.coordinator.virgil.session import GuideSession, SessionEvent
from app.fleet.service import FleetService
from app.navigator.robots.view import RobotNavView
from app.store.virgil import SessionConflict, VirgilStore
from protocol import CommandResult, NavGoal, Pose, RobotServiceCommand, robot_key

__all__ = ["CommandRefused", "GoalNotFree", "SessionBusy", "VirgilService"]

Listener = Callable[[str, dict[str, Any]], None]
Transition = Callable[[GuideSession], tuple[GuideSession, list[SessionEvent]]]

#: the longest teleoperation step the guide device may ask (it repeats the command while a button is held)
MAX_TELEOP_S = 3.0


class CommandRefused(VirgilError):
    """The robot refused a command or did not answer in time (``timeout``: no answer)."""

    code = "robot_refused"

    def __init__(self, message: str, timeout: bool = False) -> None:
        super().__init__(message)
        self.timeout = timeout


class GoalNotFree(VirgilError):
    """A goal outside the map or not on a free cell (422)."""

    code = "goal_not_free"


class SessionBusy(VirgilError):
    """Other replicas kept changing the session while this change was being written (409)."""

    code = "session_busy"


class VirgilService:
    """Guide sessions of the robots of one museum map."""

    def __init__(self, catalogue: Catalogue, media_dir: Path, sessions: VirgilStore, fleet: FleetService,
                 nav: RobotNavView, classify: Callable[[float, float], str] | None = None,
                 robot_radius_m: float = 0.25, obstacle_period_s: float = 0.5,
                 command_timeout_s: float = 3.0) -> None:
        self.catalogue = catalogue
        self.media_dir = media_dir
        self.sessions = sessions
        self.fleet = fleet
        self.nav = nav
        self.classify = classify  # (x_m, y_m) -> "free" | "occupied" | "unknown" | "outside" (museum map)
        self.robot_radius_m = robot_radius_m
        self.obstacle_period_s = obstacle_period_s
        self.command_timeout_s = command_timeout_s
        self._lock = threading.RLock()
        self._cache: dict[str, GuideSession] = {}
        self._listeners: Listeners[[str, dict[str, Any]]] = Listeners("Virgil")
        self._obstacles: dict[str, dict[str, Any]] = {}
        self._obstacles_sent: dict[str, float] = {}
        nav.add_listener(self._on_nav)
        fleet.add_event_listener(self._on_fleet_event)

    def close(self) -> None:
        self.nav.remove_listener(self._on_nav)
        self.fleet.remove_event_listener(self._on_fleet_event)

    # ------------------------------------------------------------------ sessions
    def session(self, robot_id: str) -> GuideSession:
        """The robot's guide session (the stored one after a restart or another replica's change: its
        ``seq`` is read each time, the session when it moved; a new one if none)."""
        with self._lock:
            s = self._cache.get(robot_id)
            if s is None or self.sessions.seq(robot_id) > s.seq:
                data = self.sessions.get(robot_id)
                s = GuideSession.from_public(data) if data is not None else GuideSession(robot_id)
                self._cache[robot_id] = s
            return s

    def _apply(self, robot_id: str, transition: Transition, attempts: int = 5) -> GuideSession:
        """Apply ``transition`` to the stored session and store the result with its message (one per change,
        keyed by the new ``seq``), then tell the listeners. When another replica wrote first, the transition
        runs again on its session (:class:`SessionBusy` after ``attempts``)."""
        for _ in range(attempts):
            with self._lock:
                s = self.session(robot_id)
                ns, events = transition(s)
                if ns is s:
                    return s
                if len(events) > 1:  # pragma: no cover - every transition tells at most one event
                    raise ValueError("a session change tells at most one event")
                message = ({"type": "event", "name": events[0].name, "robot_id": robot_id, "seq": ns.seq,
                            "t_unix_s": ns.updated_unix_s, "data": events[0].data,
                            "session": self.public(ns)} if events else None)
                try:
                    self.sessions.put(robot_id, ns.seq, ns.public(), message, after_seq=s.seq)
                except SessionConflict:
                    self._cache.pop(robot_id, None)
                    continue
                self._cache[robot_id] = ns
            if message is not None:
                self._tell(robot_id, message)
            return ns
        raise SessionBusy(f"the session of robot '{robot_id}' kept changing under this command; try again")

    def public(self, s: GuideSession) -> dict[str, Any]:
        """A session as the apps see it (the screen's item with its address)."""
        d = s.public()
        d["screen"]["media"] = (self.media_public(self.catalogue.item(s.screen.media_id))
                                if s.screen.media_id is not None else None)
        return d

    def media_public(self, m: MediaItem) -> dict[str, Any]:
        out = asdict(m)
        out["href"] = m.url if m.url is not None else f"/api/v1/virgil/media/{m.media_id}"
        return out

    def obstacles(self, robot_id: str) -> dict[str, Any] | None:
        """The latest obstacle panel of the robot (None: no scan yet)."""
        with self._lock:
            panel = self._obstacles.get(robot_id)
        if panel is None:
            _, scan = self.nav.latest(robot_id, "scan")
            if scan is not None:
                panel = self._panel(robot_id, scan)
        return panel

    # ------------------------------------------------------------------ listeners
    def add_listener(self, f: Listener) -> None:
        self._listeners.add(f)

    def remove_listener(self, f: Listener) -> None:
        self._listeners.remove(f)

    def _tell(self, robot_id: str, message: dict[str, Any]) -> None:
        self._listeners.notify(robot_id, message)

    # ------------------------------------------------------------------ commands
    def _online(self, robot_id: str) -> None:
        v = self.fleet.state.view("robot", robot_id)
        if v is None or not v.present:
            raise RobotOffline(f"robot '{robot_id}' is offline: the command cannot reach it",
                               field="robot_id")

    def _command(self, robot_id: str, name: str, params: dict[str, Any]) -> None:
        ack = self.fleet.command("robot", robot_id, name, params, self.command_timeout_s)
        if ack is None:
            raise CommandRefused(f"robot '{robot_id}' did not acknowledge '{name}' within "
                                 f"{self.command_timeout_s:g} s", timeout=True)
        if ack.result is not CommandResult.ACCEPTED:
            raise CommandRefused(f"robot '{robot_id}' refused '{name}': {ack.message}")

    def _nav(self, goal: NavGoal) -> None:
        bus = self.fleet.bus
        if bus is None or not bus.is_open:
            raise RobotOffline("the cloud's Zenoh bus is not open: nothing can reach the robot")
        bus.publish(robot_key(goal.robot_id, "nav"), goal)

    def go_to(self, robot_id: str, x_m: float | None = None, y_m: float | None = None, theta_rad: float = 0.0,
              stop_id: str | None = None) -> GuideSession:
        """Send the robot to a point of the map or to a stop of the museum (the navigator plans)."""
        stop = self.catalogue.stop(stop_id) if stop_id is not None else None  # UnknownStop first: 404
        self._online(robot_id)
        if stop is None:
            if x_m is None or y_m is None:
                raise GoalNotFree("give stop_id, or x_m and y_m", field="x_m" if x_m is None else "y_m")
            if self.classify is not None:
                cls = self.classify(x_m, y_m)
                if cls != "free":
                    raise GoalNotFree(f"goal ({x_m:g}, {y_m:g}) m is on a cell that is {cls} in map "
                                      f"'{self.catalogue.map_id}'", field="x_m")
        now = time.time()

        def change(s: GuideSession) -> tuple[GuideSession, list[SessionEvent]]:
            return sm.go_to(s, x_m or 0.0, y_m or 0.0, theta_rad, now, stop)

        with self._lock:
            g = change(GuideSession(robot_id))[0].goal  # where the robot goes does not depend on the session
            assert g is not None
            self._nav(NavGoal(robot_id=robot_id, action="goal", planner="dynamic", issued_unix_s=now,
                              goal=Pose(x_m=g.x_m, y_m=g.y_m, theta_rad=g.theta_rad)))
            return self._apply(robot_id, change)

    def teleoperate(self, robot_id: str, v_mps: float, w_radps: float, duration_s: float) -> GuideSession:
        """Move by hand for ``duration_s`` (at most :data:`MAX_TELEOP_S`): the cloud's goal is cancelled and
        the on-board velocity manager drives, stopping before obstacles."""
        self._online(robot_id)
        now = time.time()
        with self._lock:
            s = self.session(robot_id)
            if s.goal is not None and s.goal.status is sm.GoalStatus.ACTIVE:
                self._nav(NavGoal(robot_id=robot_id, action="stop", issued_unix_s=now))
        self._command(robot_id, "velocity", {"v_mps": v_mps, "w_radps": w_radps,
                                             "duration_s": min(duration_s, MAX_TELEOP_S)})
        return self._apply(robot_id, lambda s: sm.teleoperate(s, v_mps, w_radps, duration_s, now))

    def stop(self, robot_id: str) -> GuideSession:
        """Stop at once: the agent first (its velocity manager goes idle), then the cloud's goal."""
        self._online(robot_id)
        self._command(robot_id, "stop", {})
        now = time.time()
        self._nav(NavGoal(robot_id=robot_id, action="stop", issued_unix_s=now))
        return self._apply(robot_id, lambda s: sm.stop(s, now))

    def set_initial_pose(self, robot_id: str, x_m: float, y_m: float, theta_rad: float) -> GuideSession:
        """Re-initialise the robot's localisation where the guide says it is."""
        self._online(robot_id)
        if self.classify is not None and self.classify(x_m, y_m) != "free":
            raise GoalNotFree(f"pose ({x_m:g}, {y_m:g}) m is not on a free cell of map "
                              f"'{self.catalogue.map_id}'", field="x_m")
        th = math.remainder(theta_rad, 2 * math.pi)
        with self._lock:
            s = self.session(robot_id)
            if s.goal is not None and s.goal.status is sm.GoalStatus.ACTIVE:
                self._nav(NavGoal(robot_id=robot_id, action="stop", issued_unix_s=time.time()))
        self._command(robot_id, RobotServiceCommand.SET_POSE.value, {"x_m": x_m, "y_m": y_m, "theta_rad": th})
        now = time.time()
        return self._apply(robot_id, lambda s: sm.set_initial_pose(s, x_m, y_m, th, now))

    def point_camera(self, robot_id: str, pan_rad: float, tilt_rad: float) -> GuideSession:
        """Pan/tilt the camera."""
        self._online(robot_id)
        self._command(robot_id, RobotServiceCommand.CAMERA.value, {"pan_rad": pan_rad, "tilt_rad": tilt_rad})
        now = time.time()
        return self._apply(robot_id, lambda s: sm.point_camera(s, pan_rad, tilt_rad, now))

    def show(self, robot_id: str, media_id: str | None) -> GuideSession:
        """Put a multimedia item on the wide screen (None: clear it). Needs no robot link."""
        item = self.catalogue.item(media_id) if media_id is not None else None
        now = time.time()
        return self._apply(robot_id, lambda s: sm.show(s, item, now))

    # ------------------------------------------------------------------ feedback
    def _goal_done(self, robot_id: str, x_m: float | None, y_m: float | None, tol_m: float = 0.05) -> None:
        now = time.time()

        def reached(s: GuideSession) -> tuple[GuideSession, list[SessionEvent]]:
            g = s.goal
            if g is None or g.status is not sm.GoalStatus.ACTIVE:
                return s, []
            if x_m is None or y_m is None or math.hypot(g.x_m - x_m, g.y_m - y_m) > tol_m:
                return s, []  # another goal (e.g. an operator's from the robots page, or the previous one)
            return sm.goal_reached(s, now)

        self._apply(robot_id, reached)

    def _on_nav(self, robot_id: str, topic: str) -> None:
        if topic == "path":
            _, path = self.nav.latest(robot_id, "path")
            if path is not None and path.get("status") == "reached":
                goal = path.get("goal") or {}
                self._goal_done(robot_id, goal.get("x_m"), goal.get("y_m"))
        elif topic == "scan":
            now = time.monotonic()
            with self._lock:
                if now - self._obstacles_sent.get(robot_id, -1e9) < self.obstacle_period_s:
                    return
                self._obstacles_sent[robot_id] = now
                _, scan = self.nav.latest(robot_id, "scan")
            if scan is not None:
                self._tell(robot_id, self._panel(robot_id, scan))

    def _panel(self, robot_id: str, scan: dict[str, Any]) -> dict[str, Any]:
        readings = obstacle_panel(scan["ranges_m"], scan["angle_min_rad"], scan["angle_increment_rad"],
                                  self.robot_radius_m)
        panel = {"type": "obstacles", "robot_id": robot_id, "t_unix_s": scan.get("t_unix_s"),
                 "too_close": any(r.too_close for r in readings),
                 "sectors": [asdict(r) for r in readings]}
        with self._lock:
            self._obstacles[robot_id] = panel
        return panel

    def _on_fleet_event(self, event: dict[str, Any]) -> None:
        if event.get("name") == "robot.goal_reached" and event.get("source_kind") == "robot":
            # the agent's own report that it reached the end of the path it followed, with where it stands
            rid, data = event.get("source_id"), event.get("data") or {}
            if isinstance(rid, str):
                self._goal_done(rid, data.get("x_m"), data.get("y_m"), tol_m=0.5)
