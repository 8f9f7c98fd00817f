"""A guide session per robot (thesis §9.3.1-9.3.2): what the guide asked of the robot and what the wide screen
shows. Pure: each command is a function of the session that returns the new session and the events to tell
the guide device and the wide screen. The navigation itself runs elsewhere (the cloud's dynamic planner, the
on-board velocity manager); the session records where the robot was sent and how that ended.

Motion modes (:class:`Mode`), an explicit state machine::

    idle -> autonomous (goal) -> idle (goal reached) | stopped (stop) | teleop (teleoperation)
    any  -> teleop (teleoperation) -> ...; any -> stopped (stop); any -> idle (initial pose)

Poses are in the robot map's frame (x east, y north, metres; theta CCW from +x, radians).
"""

from __future__ import annotations

import enum
import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from app.coordinator.virgil.catalogue import MediaItem, Stop

__all__ = [
    "Goal",
    "GuideSession",
    "Mode",
    "Screen",
    "SessionEvent",
    "go_to",
    "goal_reached",
    "point_camera",
    "set_initial_pose",
    "show",
    "stop",
    "teleoperate",
]


class Mode(enum.StrEnum):
    """Who moves the robot."""

    IDLE = "idle"
    AUTONOMOUS = "autonomous"
    TELEOP = "teleop"
    STOPPED = "stopped"


class GoalStatus(enum.StrEnum):
    ACTIVE = "active"
    REACHED = "reached"
    CANCELLED = "cancelled"


@dataclass(frozen=True)
class Goal:
    """Where the robot was sent: a point of the map, or a stop of the museum (``stop_id``)."""

    x_m: float
    y_m: float
    theta_rad: float
    stop_id: str | None
    status: GoalStatus
    sent_unix_s: float
    ended_unix_s: float | None = None


@dataclass(frozen=True)
class Screen:
    """What the wide screen shows besides the live video: one multimedia item, or nothing."""

    media_id: str | None = None
    title: str | None = None
    kind: str | None = None
    since_unix_s: float = 0.0


@dataclass(frozen=True)
class SessionEvent:
    """Something to tell the apps (``name`` e.g. ``screen.changed``, ``goal.reached``)."""

    name: str
    data: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class GuideSession:
    """The guide session of one robot; ``seq`` counts its changes."""

    robot_id: str
    mode: Mode = Mode.IDLE
    goal: Goal | None = None
    screen: Screen = Screen()
    pan_rad: float = 0.0
    tilt_rad: float = 0.0
    initial_pose: tuple[float, float, float] | None = None
    seq: int = 0
    updated_unix_s: float = 0.0

    def public(self) -> dict[str, Any]:
        """JSON form (also what the store keeps)."""
        d = asdict(self)
        d["mode"] = self.mode.value
        if self.goal is not None:
            d["goal"]["status"] = self.goal.status.value
        d["initial_pose"] = list(self.initial_pose) if self.initial_pose is not None else None
        return d

    @staticmethod
    def from_public(d: dict[str, Any]) -> GuideSession:
        """Inverse of :meth:`public`.

        >>> s = GuideSession("r1", pan_rad=0.5)
        >>> GuideSession.from_public(s.public()) == s
        True
        """
        g = d.get("goal")
        goal = Goal(**{**g, "status": GoalStatus(g["status"])}) if g else None
        ip = d.get("initial_pose")
        return GuideSession(robot_id=d["robot_id"], mode=Mode(d.get("mode", "idle")), goal=goal,
                            screen=Screen(**(d.get("screen") or {})), pan_rad=float(d.get("pan_rad", 0.0)),
                            tilt_rad=float(d.get("tilt_rad", 0.0)),
                            initial_pose=(float(ip[0]), float(ip[1]), float(ip[2])) if ip else None,
                            seq=int(d.get("seq", 0)), updated_unix_s=float(d.get("updated_unix_s", 0.0)))


def _next(s: GuideSession, now: float, **changes: Any) -> GuideSession:
    return replace(s, seq=s.seq + 1, updated_unix_s=now, **changes)


def _end_goal(s: GuideSession, status: GoalStatus, now: float) -> Goal | None:
    if s.goal is None or s.goal.status is not GoalStatus.ACTIVE:
        return s.goal
    return replace(s.goal, status=status, ended_unix_s=now)


def go_to(s: GuideSession, x_m: float, y_m: float, theta_rad: float, now: float,
          stop: Stop | None = None) -> tuple[GuideSession, list[SessionEvent]]:
    """Send the robot to a point (or to ``stop``'s pose): autonomous navigation.

    >>> s, ev = go_to(GuideSession("r1"), 1.0, 2.0, 0.0, now=10.0)
    >>> s.mode.value, s.goal.status.value, ev[0].name
    ('autonomous', 'active', 'goal.sent')
    """
    if stop is not None:
        x_m, y_m, theta_rad = stop.x_m, stop.y_m, stop.theta_rad
    theta = math.remainder(theta_rad, 2 * math.pi)
    goal = Goal(x_m, y_m, theta, stop.stop_id if stop is not None else None, GoalStatus.ACTIVE, now)
    ns = _next(s, now, mode=Mode.AUTONOMOUS, goal=goal)
    return ns, [SessionEvent("goal.sent", {"goal": ns.public()["goal"]})]


def goal_reached(s: GuideSession, now: float) -> tuple[GuideSession, list[SessionEvent]]:
    """The navigation reported the active goal reached (nothing happens without an active goal).

    >>> goal_reached(GuideSession("r1"), 1.0)[1]
    []
    """
    if s.goal is None or s.goal.status is not GoalStatus.ACTIVE:
        return s, []
    ns = _next(s, now, mode=Mode.IDLE if s.mode is Mode.AUTONOMOUS else s.mode,
               goal=_end_goal(s, GoalStatus.REACHED, now))
    return ns, [SessionEvent("goal.reached", {"goal": ns.public()["goal"]})]


def teleoperate(s: GuideSession, v_mps: float, w_radps: float, duration_s: float,
                now: float) -> tuple[GuideSession, list[SessionEvent]]:
    """Manual motion for ``duration_s``: cancels an active goal."""
    ns = _next(s, now, mode=Mode.TELEOP, goal=_end_goal(s, GoalStatus.CANCELLED, now))
    return ns, [SessionEvent("teleop", {"v_mps": v_mps, "w_radps": w_radps, "duration_s": duration_s})]


def stop(s: GuideSession, now: float) -> tuple[GuideSession, list[SessionEvent]]:
    """Stop at once: cancels an active goal and any teleoperation."""
    ns = _next(s, now, mode=Mode.STOPPED, goal=_end_goal(s, GoalStatus.CANCELLED, now))
    return ns, [SessionEvent("stopped", {"goal": ns.public()["goal"]})]


def set_initial_pose(s: GuideSession, x_m: float, y_m: float, theta_rad: float,
                     now: float) -> tuple[GuideSession, list[SessionEvent]]:
    """The guide says where the robot is (localisation recovery): the robot stops, the goal is cancelled."""
    pose = (x_m, y_m, math.remainder(theta_rad, 2 * math.pi))
    ns = _next(s, now, mode=Mode.IDLE, goal=_end_goal(s, GoalStatus.CANCELLED, now), initial_pose=pose)
    return ns, [SessionEvent("pose.set", {"x_m": pose[0], "y_m": pose[1], "theta_rad": pose[2]})]


def point_camera(s: GuideSession, pan_rad: float, tilt_rad: float,
                 now: float) -> tuple[GuideSession, list[SessionEvent]]:
    """Pan/tilt the robot's camera."""
    ns = _next(s, now, pan_rad=pan_rad, tilt_rad=tilt_rad)
    return ns, [SessionEvent("camera.pointed", {"pan_rad": pan_rad, "tilt_rad": tilt_rad})]


def show(s: GuideSession, item: MediaItem | None, now: float) -> tuple[GuideSession, list[SessionEvent]]:
    """Put a multimedia item on the wide screen (None: clear it, the live video alone).

    >>> from app.coordinator.virgil.catalogue import MediaItem
    >>> s, ev = show(GuideSession("r1"), MediaItem("a", "A", "text", file="a.txt"), now=3.0)
    >>> s.screen.media_id, ev[0].data["screen"]["title"]
    ('a', 'A')
    """
    screen = Screen() if item is None else Screen(item.media_id, item.title, item.kind, now)
    if item is None:
        screen = replace(screen, since_unix_s=now)
    ns = _next(s, now, screen=screen)
    return ns, [SessionEvent("screen.changed", {"screen": asdict(screen)})]
