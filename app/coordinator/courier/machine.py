"""The Courier Service Manager's state machines (thesis §9.2.2, Fig. 9.7; the story of Figs. 9.2, 9.3).

Two machines, not one, because a visit and a robot live different lives: a visit may never need a robot
(the visitor goes alone, the receiver declines or never answers), and a robot serves many visits one after
the other and has a life of its own between them (battery, link, docking). With more than one robot the
dispatcher (:func:`assign_robot`) links a waiting visit to a robot; from then on the robot machine drives the
visit with ``visit`` actions (escorting, arrived, cancelled, failed, requeue).

Robot service (Fig. 9.7)::

    docked -assign-> going_to_ready -reached-> ready -start-> escorting -reached-> arrived -dwell-> returning
      ^                                          |  \\ start time-out / home ---------------------> returning
      |                                          escorting -pause-> paused -resume-> escorting
      |                                                      paused -home / time-out-> returning
      +-- docked <-docked- docking <-reached (pre-dock pose)- returning  (assign: -> going_to_ready)
    moving (going_to_ready, escorting, returning) -no_path / recovering-> recovery
    recovery -nav_ok-> back; -no_path (still, after no_path_grace_s)-> paused (+ help to the receiver; on the
      way to the reception: the visit is requeued, returning); -stuck / time-out-> blocked (+ alert, help)
    any -link bad-> unavailable (robot stops) -link ok-> back;  docked -battery low-> unavailable
    unavailable(battery) -battery >= threshold + hysteresis-> docked;  blocked -reset (operator)-> returning
    unavailable(link) with a visit -time-out-> the visit fails, home once the link is back

Visit::

    registered -> awaiting_receiver -accept [alone]-> accepted (the visitor walks: ends)
                                    -accept [escort]-> waiting_for_robot -start-> escorting -arrived-> arrived
                                    -decline-> declined;  -time-out-> no_answer
    waiting_for_robot -time-out (no robot assigned)-> failed;  open -cancel-> cancelled;  -fail-> failed

Pure (CONVENTIONS 1, 8): no I/O, no clock (``now`` is an argument, Unix seconds), no globals. Each
transition is a row of :data:`ROBOT_TRANSITIONS` / :data:`VISIT_TRANSITIONS` (source, event, guard, target,
actions); time-outs are the rows whose event is ``timeout``, their lengths in :class:`Timeouts` (configurable,
``CLOUDNAV_COURIER_*``). Poses are in the office map's frame (x right, y up, metres; theta CCW from +x).

>>> cfg = CourierConfig()
>>> poses = Poses(ready=(0.5, 7.3, 0.0), dock=(-1.1, 7.3, 0.0), pre_dock=(-0.3, 7.3, 0.0))
>>> svc = RobotService("robot-1", RobotState.DOCKED, since_unix_s=0.0)
>>> assign = Ev("assign", {"visit_id": "v1", "office": (7.4, 7.3, 0.0)})
>>> svc, acts = step(svc, assign, Context(cfg, poses), 1.0)
>>> svc.state, [(a.kind, a.params["pose"]) for a in acts]
(<RobotState.GOING_TO_READY: 'going_to_ready'>, [('goto', (0.5, 7.3, 0.0))])
>>> try:                                                  # degenerate: Start before the robot is ready
...     step(svc, Ev("start"), Context(cfg, poses), 2.0)
... except ActionRefused as e:
...     print(e)
'start' is not possible while the robot is going_to_ready (possible now: 'home')
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

__all__ = [
    "COMMANDS",
    "ROBOT_TRANSITIONS",
    "TIMEOUT",
    "VISIT_TERMINAL",
    "VISIT_TRANSITIONS",
    "Action",
    "ActionRefused",
    "Candidate",
    "Context",
    "CourierConfig",
    "Ev",
    "Observation",
    "Pose",
    "Poses",
    "RobotService",
    "RobotState",
    "Timeouts",
    "Transition",
    "Visit",
    "VisitState",
    "VisitTransition",
    "assign_robot",
    "availability",
    "derive_events",
    "destination",
    "step",
    "step_visit",
]

Pose = tuple[float, float, float]

#: the event name of every time-out row
TIMEOUT = "timeout"


class RobotState(enum.StrEnum):
    """Where a robot's Courier service is (Fig. 9.7; values are the strings stored and sent)."""

    DOCKED = "docked"
    GOING_TO_READY = "going_to_ready"
    READY = "ready"
    ESCORTING = "escorting"
    PAUSED = "paused"
    ARRIVED = "arrived"
    RETURNING = "returning"
    DOCKING = "docking"
    RECOVERY = "recovery"
    BLOCKED = "blocked"
    UNAVAILABLE = "unavailable"


class VisitState(enum.StrEnum):
    """Where a visit is (values are the strings stored and sent)."""

    REGISTERED = "registered"
    AWAITING_RECEIVER = "awaiting_receiver"
    ACCEPTED = "accepted"
    DECLINED = "declined"
    NO_ANSWER = "no_answer"
    WAITING_FOR_ROBOT = "waiting_for_robot"
    ESCORTING = "escorting"
    ARRIVED = "arrived"
    CANCELLED = "cancelled"
    FAILED = "failed"


#: visit states that never change again
VISIT_TERMINAL: frozenset[VisitState] = frozenset({
    VisitState.ACCEPTED, VisitState.DECLINED, VisitState.NO_ANSWER, VisitState.ARRIVED,
    VisitState.CANCELLED, VisitState.FAILED})

#: the robot-tablet / operator commands (events a person sends; the rest come from the robot and the clock)
COMMANDS: frozenset[str] = frozenset({"start", "pause", "resume", "home", "reset"})


@dataclass(frozen=True)
class Timeouts:
    """How long each waiting state may last (s)."""

    receiver_answer_s: float = 120.0  # awaiting_receiver -> no_answer
    start_s: float = 60.0  # ready without Start -> returning (scenario 1 of §9.2.3)
    paused_s: float = 60.0  # paused -> returning (scenario 2)
    recovery_s: float = 60.0  # recovery that does not end -> blocked
    #: a no-path in recovery is waited out this long (the navigator retries every loop: people standing in
    #: a doorway move on) before the robot pauses and the receiver is alerted
    no_path_grace_s: float = 20.0
    blocked_alert_s: float = 120.0  # blocked or off the link: the visit fails, the alert repeats this often
    docking_s: float = 90.0  # docking that does not end -> blocked
    arrived_dwell_s: float = 5.0  # arrived -> returning (or the next visit)
    robot_wait_s: float = 300.0  # waiting_for_robot -> failed


@dataclass(frozen=True)
class CourierConfig:
    """The rules' numbers: time-outs, battery threshold and hysteresis (%), link round-trip limit (ms)."""

    timeouts: Timeouts = Timeouts()
    battery_min_pct: float = 20.0
    battery_hysteresis_pct: float = 10.0
    max_rtt_ms: float = 400.0  # §9.2.2: above this the service is unavailable and the robot stops
    planner: str = "courier"  # the navigator's Courier RRT* (9.1)


@dataclass(frozen=True)
class Poses:
    """The office poses the robot machine needs: reception ready pose, dock pose and the pre-dock pose
    (where the navigator brings the robot before the on-board docking backs it in)."""

    ready: Pose
    dock: Pose
    pre_dock: Pose


@dataclass(frozen=True)
class Context:
    """What a step may read besides the service: the rules and the poses."""

    config: CourierConfig
    poses: Poses


@dataclass(frozen=True)
class Ev:
    """An event: ``name`` and its data (``assign``: visit_id, office; ``telemetry``: battery_pct, link_ok,
    link_reason)."""

    name: str
    data: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Action:
    """Something the manager must do: ``goto`` (pose, planner, purpose), ``stop``, ``dock`` (pose),
    ``notify`` (to: receiver | tablet | kiosk | operator, message), ``alert`` (to, message: a warning),
    ``help`` (to: receiver, message, reason: ``no_path | blocked | link``: the visitor with the robot needs
    the receiver to come), ``visit`` (visit_id, event: escorting | arrived | cancelled | failed | requeue,
    reason)."""

    kind: str
    params: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class RobotService:
    """One robot's Courier service as the manager keeps it (persisted by the store).

    ``since_unix_s`` is when the state was entered (time-outs count from it, so they survive a restart);
    ``resume`` is the state to go back to after recovery / link loss / pause; ``goal`` the pose last sent
    and ``goal_unix_s`` when; ``office`` the current visit's office pose; ``reason`` why unavailable or
    blocked (``battery``, ``link``, ...)."""

    robot_id: str
    state: RobotState
    since_unix_s: float
    visit_id: str | None = None
    office: Pose | None = None
    resume: RobotState | None = None
    reason: str | None = None
    goal: Pose | None = None
    goal_unix_s: float | None = None
    battery_pct: float | None = None
    link_ok: bool = True


class ActionRefused(Exception):
    """A command the current state does not take (409; ``state`` names it, ``allowed`` those it takes)."""

    def __init__(self, command: str, state: RobotState, allowed: Sequence[str]) -> None:
        self.command, self.state, self.allowed = command, state, tuple(allowed)
        ok = ", ".join(repr(a) for a in allowed) or "none"
        super().__init__(f"{command!r} is not possible while the robot is {state.value} (possible now: {ok})")


# ----------------------------------------------------------------------------------------------- guards
Guard = Callable[[RobotService, Ev, Context], bool]


def _always(_s: RobotService, _e: Ev, _c: Context) -> bool:
    return True


def _battery_low(s: RobotService, e: Ev, c: Context) -> bool:
    b = e.data.get("battery_pct", s.battery_pct)
    return b is not None and float(b) < c.config.battery_min_pct


def _battery_back(s: RobotService, e: Ev, c: Context) -> bool:
    b = e.data.get("battery_pct", s.battery_pct)
    return (s.reason == "battery" and b is not None and bool(e.data.get("link_ok", True))
            and float(b) >= c.config.battery_min_pct + c.config.battery_hysteresis_pct)


def _link_bad(_s: RobotService, e: Ev, _c: Context) -> bool:
    return not bool(e.data.get("link_ok", True))


def _link_back(s: RobotService, e: Ev, _c: Context) -> bool:
    return s.reason == "link" and bool(e.data.get("link_ok", True))


def _has_visit(s: RobotService, _e: Ev, _c: Context) -> bool:
    return s.visit_id is not None


def _resume_escort(s: RobotService, _e: Ev, _c: Context) -> bool:
    return s.resume in (RobotState.ESCORTING, None) and s.visit_id is not None


def _resume_ready(s: RobotService, _e: Ev, _c: Context) -> bool:
    return s.resume is RobotState.GOING_TO_READY


def _resume_returning(s: RobotService, _e: Ev, _c: Context) -> bool:
    return s.resume is RobotState.RETURNING


GUARDS: Mapping[str, Guard] = MappingProxyType({
    "always": _always, "battery_low": _battery_low, "battery_back": _battery_back, "link_bad": _link_bad,
    "link_back": _link_back, "has_visit": _has_visit, "resume_escort": _resume_escort,
    "resume_ready": _resume_ready, "resume_returning": _resume_returning,
})


@dataclass(frozen=True)
class Transition:
    """A row of the robot table: in ``source`` on ``event`` when ``guard`` holds, go to ``target`` (None:
    the state to resume, :attr:`RobotService.resume`) doing ``actions`` (names of :data:`_EFFECTS`)."""

    source: RobotState
    event: str
    target: RobotState | None
    guard: str = "always"
    actions: tuple[str, ...] = ()


R = RobotState
_MOVING = (R.GOING_TO_READY, R.ESCORTING, R.RETURNING)
_LINKED = tuple(s for s in R if s is not R.UNAVAILABLE)

#: The robot service's transitions, first matching row wins (link rows first: they override the rest).
ROBOT_TRANSITIONS: tuple[Transition, ...] = (
    # link rule (§9.2.2): any state but unavailable -> unavailable, the robot stops; back when it recovers
    *(Transition(s, "telemetry", R.UNAVAILABLE, "link_bad", ("remember", "stop", "why_link", "alert_link"))
      for s in _LINKED),
    Transition(R.UNAVAILABLE, "telemetry", None, "link_back", ("regoal", "clear_reason")),
    # off the link so long that the visitor cannot wait: the visit fails, the robot goes home once back
    Transition(R.UNAVAILABLE, TIMEOUT, R.UNAVAILABLE, "has_visit", ("lost_visit",)),
    # battery rule: a docked robot below the threshold stays docked, unavailable; back above the hysteresis
    Transition(R.DOCKED, "telemetry", R.UNAVAILABLE, "battery_low", ("why_battery",)),
    Transition(R.UNAVAILABLE, "telemetry", R.DOCKED, "battery_back", ("clear_reason",)),
    # a robot not yet escorting anyone and low on battery gives the visit back and goes to dock
    Transition(R.GOING_TO_READY, "telemetry", R.RETURNING, "battery_low", ("requeue_visit", "goto_dock")),
    Transition(R.READY, "telemetry", R.RETURNING, "battery_low", ("requeue_visit", "goto_dock")),
    # service
    Transition(R.DOCKED, "assign", R.GOING_TO_READY, "always", ("take_visit", "goto_ready")),
    Transition(R.ARRIVED, "assign", R.GOING_TO_READY, "always", ("take_visit", "goto_ready")),
    Transition(R.RETURNING, "assign", R.GOING_TO_READY, "always", ("take_visit", "goto_ready")),
    Transition(R.GOING_TO_READY, "reached", R.READY, "always", ("notify_ready",)),
    Transition(R.GOING_TO_READY, "home", R.RETURNING, "always", ("cancel_visit", "goto_dock")),
    Transition(R.READY, "start", R.ESCORTING, "has_visit", ("visit_escorting", "goto_office")),
    Transition(R.READY, "home", R.RETURNING, "always", ("cancel_visit", "goto_dock")),
    Transition(R.READY, TIMEOUT, R.RETURNING, "always", ("cancel_visit_start", "goto_dock")),
    Transition(R.ESCORTING, "reached", R.ARRIVED, "always", ("visit_arrived",)),
    Transition(R.ESCORTING, "pause", R.PAUSED, "always", ("remember", "stop")),
    Transition(R.ESCORTING, "home", R.RETURNING, "always", ("cancel_visit", "goto_dock")),
    Transition(R.PAUSED, "resume", None, "always", ("regoal",)),
    Transition(R.PAUSED, "home", R.RETURNING, "always", ("cancel_visit", "goto_dock")),
    Transition(R.PAUSED, TIMEOUT, R.RETURNING, "always", ("cancel_visit_paused", "goto_dock")),
    Transition(R.ARRIVED, TIMEOUT, R.RETURNING, "always", ("goto_dock",)),
    Transition(R.ARRIVED, "home", R.RETURNING, "always", ("goto_dock",)),
    Transition(R.RETURNING, "reached", R.DOCKING, "always", ("dock",)),
    Transition(R.DOCKING, "docked", R.DOCKED, "always", ()),
    Transition(R.DOCKING, TIMEOUT, R.BLOCKED, "always", ("stop", "why_docking", "alert_blocked")),
    # navigation trouble (§9.2.2): recovery behaviours, then pause + alert (no path) or blocked
    # no goal is sent again: the navigator keeps the goal and retries every loop (a new goal would restart
    # its planner, which under people coming and going kept the robot at the reception in `cloudnav up`)
    *(Transition(s, "no_path", R.RECOVERY, "always", ("remember",)) for s in _MOVING),
    *(Transition(s, "recovering", R.RECOVERY, "always", ("remember",)) for s in _MOVING),
    *(Transition(s, "stuck", R.BLOCKED, "always", ("stop", "why_stuck", "alert_blocked")) for s in _MOVING),
    Transition(R.RECOVERY, "nav_ok", None, "always", ()),
    Transition(R.RECOVERY, "reached", R.ARRIVED, "resume_escort", ("visit_arrived",)),
    Transition(R.RECOVERY, "reached", R.READY, "resume_ready", ("notify_ready",)),
    Transition(R.RECOVERY, "reached", R.DOCKING, "resume_returning", ("dock",)),
    # no path to the reception: no visitor is with the robot (nobody to pause for, no office to speak of):
    # the visit goes back to the dispatcher (another robot, or this one from the dock) and the robot goes home
    Transition(R.RECOVERY, "no_path", R.RETURNING, "resume_ready",
               ("requeue_visit", "alert_no_path_ready", "goto_dock")),
    Transition(R.RECOVERY, "no_path", R.PAUSED, "always", ("stop", "alert_no_path")),
    Transition(R.RECOVERY, "stuck", R.BLOCKED, "always", ("stop", "why_stuck", "alert_blocked")),
    Transition(R.RECOVERY, TIMEOUT, R.BLOCKED, "always", ("stop", "why_recovery", "alert_blocked")),
    Transition(R.RECOVERY, "pause", R.PAUSED, "always", ("stop",)),
    Transition(R.RECOVERY, "home", R.RETURNING, "always", ("cancel_visit", "goto_dock")),
    # blocked: the service needs a restart (an operator's reset); the visit fails after the alert time-out
    Transition(R.BLOCKED, TIMEOUT, R.BLOCKED, "always", ("fail_visit", "alert_blocked")),
    Transition(R.BLOCKED, "reset", R.RETURNING, "always", ("fail_visit", "clear_reason", "goto_dock")),
)

#: states with a time-out, and which :class:`Timeouts` field gives its length
STATE_TIMEOUTS: Mapping[RobotState, str] = MappingProxyType({
    R.READY: "start_s", R.PAUSED: "paused_s", R.RECOVERY: "recovery_s", R.BLOCKED: "blocked_alert_s",
    R.DOCKING: "docking_s", R.ARRIVED: "arrived_dwell_s", R.UNAVAILABLE: "blocked_alert_s",
})

#: events a state takes only once it has lasted the given :class:`Timeouts` field (before: ignored)
EVENT_GRACE: Mapping[tuple[RobotState, str], str] = MappingProxyType({
    (R.RECOVERY, "no_path"): "no_path_grace_s",
})

#: states a robot may be given a visit in (idle: docked, just arrived, on its way back)
ASSIGNABLE: frozenset[RobotState] = frozenset({R.DOCKED, R.ARRIVED, R.RETURNING})


# ----------------------------------------------------------------------------------------------- effects
def _goto(pose: Pose, purpose: str, c: Context) -> Action:
    return Action("goto", {"pose": pose, "planner": c.config.planner, "purpose": purpose})


def _visit(s: RobotService, event: str, reason: str = "") -> list[Action]:
    if s.visit_id is None:
        return []
    return [Action("visit", {"visit_id": s.visit_id, "event": event, "reason": reason})]


def _help(message: str, reason: str) -> Action:
    """The visitor with the robot needs the receiver: ``reason`` is ``no_path``, ``blocked`` or ``link``."""
    return Action("help", {"to": "receiver", "message": message, "reason": reason})


def _effect(name: str, old: RobotService, new: RobotService, e: Ev, c: Context
            ) -> tuple[RobotService, list[Action]]:
    """Apply one named effect: the changed service and the actions it asks for."""
    p = c.poses
    if name == "remember":
        resume = old.resume if old.state in (R.RECOVERY, R.PAUSED, R.UNAVAILABLE) else old.state
        return replace(new, resume=resume), []
    if name == "stop":
        return new, [Action("stop")]
    if name == "why_link":
        return replace(new, reason="link"), []
    if name == "why_battery":
        return replace(new, reason="battery"), []
    if name == "why_stuck":
        return replace(new, reason="stuck"), []
    if name == "why_recovery":
        return replace(new, reason="recovery_timeout"), []
    if name == "why_docking":
        return replace(new, reason="docking_timeout"), []
    if name == "clear_reason":
        return replace(new, reason=None), []
    if name == "alert_link":
        why = e.data.get("link_reason") or "link lost or too slow"
        return new, [Action("alert", {"to": "operator", "message": f"{old.robot_id} stopped: {why}"}),
                     *([Action("notify", {"to": "tablet", "message": "connection problem: please wait"})]
                       if old.visit_id else [])]
    if name == "alert_blocked":
        return new, [Action("alert", {"to": "operator", "message": f"{old.robot_id} is blocked "
                                      f"({new.reason or 'stuck'}): it needs a reset"}),
                     *([_help("the robot is blocked: please come to meet your visitor", "blocked")]
                       if old.visit_id else [])]
    if name == "alert_no_path":
        return new, [_help("the robot cannot reach your office (no path): please come to meet your visitor",
                           "no_path")] if old.visit_id else []
    if name == "alert_no_path_ready":
        return new, [Action("alert", {"to": "operator", "message": f"{old.robot_id} cannot reach the "
                                      "reception (no path): its visit goes back to the queue, it returns to "
                                      "its dock"})]
    if name == "take_visit":
        return replace(new, visit_id=str(e.data["visit_id"]), office=_pose(e.data["office"]), resume=None), []
    if name == "goto_ready":
        return _sent(new, p.ready, "ready", c)
    if name == "goto_office":
        assert new.office is not None
        return _sent(new, new.office, "office", c)
    if name == "goto_dock":
        s, acts = _sent(replace(new, visit_id=None, office=None, resume=None), p.pre_dock, "dock", c)
        return s, acts
    if name == "regoal":  # back to a state after a pause or a link loss: send its goal again
        target = new.state
        if target in _MOVING and new.goal is not None:
            return _sent(new, new.goal, target.value, c)
        if target is R.DOCKING:
            return new, [Action("dock", {"pose": p.dock})]
        return new, []
    if name == "dock":
        return new, [Action("dock", {"pose": p.dock})]
    if name == "notify_ready":
        return new, [Action("notify", {"to": "tablet", "message": "press Start to go"}),
                     Action("notify", {"to": "kiosk", "message": "the robot is ready: press Start on its "
                                       "tablet"})]
    if name == "requeue_visit":
        return replace(new, visit_id=None, office=None), _visit(old, "requeue", "robot battery low")
    if name == "cancel_visit":
        return replace(new, visit_id=None, office=None), _visit(old, "cancelled", f"{e.name} on the tablet")
    if name == "cancel_visit_start":
        return replace(new, visit_id=None, office=None), _visit(old, "cancelled", "Start was not pressed")
    if name == "cancel_visit_paused":
        return replace(new, visit_id=None, office=None), _visit(old, "cancelled", "paused too long")
    if name == "lost_visit":
        home = old.resume not in (None, R.DOCKED, R.DOCKING, R.RETURNING, R.UNAVAILABLE, R.BLOCKED)
        back = replace(new, visit_id=None, office=None)
        if home:
            back = replace(back, resume=R.RETURNING, goal=p.pre_dock)
        return back, [*_visit(old, "failed", "the robot lost its link to the cloud"),
                      _help("the robot lost its connection: please come to meet your visitor", "link"),
                      Action("alert", {"to": "operator", "message": f"{old.robot_id} has been off the link "
                                       "too long: its visit failed"})]
    if name == "fail_visit":
        return replace(new, visit_id=None, office=None), _visit(old, "failed", "the robot is blocked")
    if name == "visit_escorting":
        return new, _visit(old, "escorting")
    if name == "visit_arrived":
        return new, [*_visit(old, "arrived"),
                     Action("notify", {"to": "receiver", "message": "your visitor has arrived"})]
    raise KeyError(f"unknown effect {name!r}")


def _sent(s: RobotService, pose: Pose, purpose: str, c: Context) -> tuple[RobotService, list[Action]]:
    return s, [_goto(pose, purpose, c)]


def _pose(v: Any) -> Pose:
    return float(v[0]), float(v[1]), float(v[2]) if len(v) > 2 else 0.0


def _goal_of(acts: Sequence[Action]) -> Pose | None:
    for a in acts:
        if a.kind == "goto":
            return _pose(a.params["pose"])
    return None


# ------------------------------------------------------------------------------------------------ step
def step(s: RobotService, e: Ev, ctx: Context, now: float) -> tuple[RobotService, list[Action]]:
    """One event on one robot's service: the service after it and the actions to execute, in order.

    Telemetry (``Ev("telemetry", {"battery_pct", "link_ok"})``) is taken every tick: the battery and link
    are recorded and their rules applied; an event no row takes is ignored (same service, no action);
    ``timeout`` is applied only once the state's time-out (counted from ``since_unix_s``) has passed; a
    command (:data:`COMMANDS`) no row takes raises :class:`ActionRefused`.

    >>> cfg = Context(CourierConfig(), Poses((0, 0, 0), (1, 0, 0), (1.8, 0, 0)))
    >>> s = RobotService("r", RobotState.READY, since_unix_s=0.0, visit_id="v", office=(5, 5, 0))
    >>> step(s, Ev(TIMEOUT), cfg, 10.0)[0].state          # 10 s < start_s: nothing yet
    <RobotState.READY: 'ready'>
    >>> step(s, Ev(TIMEOUT), cfg, 61.0)[0].state          # Start never pressed: back to the dock
    <RobotState.RETURNING: 'returning'>
    """
    if e.name == "telemetry":
        s = replace(s, battery_pct=_num(e.data.get("battery_pct"), s.battery_pct),
                    link_ok=bool(e.data.get("link_ok", True)))
    if e.name == TIMEOUT:
        key = STATE_TIMEOUTS.get(s.state)
        if key is None or now - s.since_unix_s < float(getattr(ctx.config.timeouts, key)):
            return s, []
    grace = EVENT_GRACE.get((s.state, e.name))
    if grace is not None and now - s.since_unix_s < float(getattr(ctx.config.timeouts, grace)):
        return s, []
    for t in ROBOT_TRANSITIONS:
        if t.source is s.state and t.event == e.name and GUARDS[t.guard](s, e, ctx):
            target = t.target if t.target is not None else (s.resume or R.DOCKED)
            new = replace(s, state=target, since_unix_s=now)
            if t.target is None:
                new = replace(new, resume=None)
            acts: list[Action] = []
            for name in t.actions:
                new, more = _effect(name, s, new, e, ctx)
                acts.extend(more)
            goal = _goal_of(acts)
            if goal is not None:
                new = replace(new, goal=goal, goal_unix_s=now)
            elif target in (R.DOCKED, R.DOCKING, R.READY, R.ARRIVED):
                new = replace(new, goal=None, goal_unix_s=None)
            return new, acts
    if e.name in COMMANDS:
        raise ActionRefused(e.name, s.state, allowed_commands(s, ctx))
    return s, []


def allowed_commands(s: RobotService, ctx: Context) -> list[str]:
    """The commands :func:`step` takes in ``s`` now (for the tablet's buttons and the 409's text)."""
    return sorted({t.event for t in ROBOT_TRANSITIONS
                   if t.source is s.state and t.event in COMMANDS and GUARDS[t.guard](s, Ev(t.event), ctx)})


def _num(v: Any, default: float | None) -> float | None:
    try:
        return default if v is None else float(v)
    except (TypeError, ValueError):
        return default


# ------------------------------------------------------------------------------------------- observations
@dataclass(frozen=True)
class Observation:
    """What the fleet and the navigation view say about a robot at one tick.

    ``nav_goal`` / ``nav_status`` / ``nav_t_unix_s`` are the navigator's latest path (its goal pose, status
    ``active | reached | no_path | cancelled`` and time); ``control_state`` the on-board planner's state
    (``following | recovering | blocked | ...``); ``mode`` the agent's velocity source (``docking`` while it
    docks); ``link_rtt_ms`` the connection diagnostic's round trip (None: not measured yet)."""

    present: bool
    battery_pct: float | None
    link_state: str
    link_rtt_ms: float | None
    pose: Pose | None = None
    nav_goal: tuple[float, float] | None = None
    nav_status: str | None = None
    nav_t_unix_s: float | None = None
    control_state: str | None = None
    mode: str | None = None


def link_verdict(o: Observation, max_rtt_ms: float) -> tuple[bool, str | None]:
    """Is the link good enough for the Courier service (§9.2.2), and if not why.

    >>> link_verdict(Observation(True, 80.0, "connected", 120.0), 400.0)
    (True, None)
    >>> link_verdict(Observation(True, 80.0, "degraded", 520.0), 400.0)
    (False, 'link round trip 520 ms > 400 ms')
    """
    if not o.present or o.link_state == "disconnected":
        return False, "link down"
    if o.link_rtt_ms is not None and o.link_rtt_ms > max_rtt_ms:
        return False, f"link round trip {o.link_rtt_ms:.0f} ms > {max_rtt_ms:.0f} ms"
    return True, None


GOAL_MATCH_M = 0.05
DOCKED_WITHIN_M = 0.3


def derive_events(s: RobotService, o: Observation, ctx: Context) -> list[Ev]:
    """The events one observation means for ``s``: always ``telemetry`` first, then what the navigator and
    the on-board planner report about the goal last sent (a path counts only if it is for that goal and not
    older than it), then ``docked`` and ``timeout`` (``step`` checks the time)."""
    ok, why = link_verdict(o, ctx.config.max_rtt_ms)
    out = [Ev("telemetry", {"battery_pct": o.battery_pct, "link_ok": ok, "link_reason": why})]
    if not ok:
        return out
    for_goal = (s.goal is not None and o.nav_goal is not None
                and math.hypot(o.nav_goal[0] - s.goal[0], o.nav_goal[1] - s.goal[1]) <= GOAL_MATCH_M
                and (s.goal_unix_s is None or o.nav_t_unix_s is None or o.nav_t_unix_s >= s.goal_unix_s))
    if s.state in (*_MOVING, R.RECOVERY):
        if o.control_state == "blocked":
            out.append(Ev("stuck"))
        elif for_goal and o.nav_status == "reached":
            out.append(Ev("reached"))
        elif for_goal and o.nav_status == "no_path":
            out.append(Ev("no_path"))
        elif o.control_state == "recovering":
            out.append(Ev("recovering"))
        elif (s.state is R.RECOVERY and for_goal and o.nav_status == "active"
              and o.control_state == "following"):
            out.append(Ev("nav_ok"))
    if s.state is R.DOCKING and o.pose is not None and o.mode != "docking":
        d = ctx.poses.dock
        if math.hypot(o.pose[0] - d[0], o.pose[1] - d[1]) <= DOCKED_WITHIN_M:
            out.append(Ev("docked"))
    out.append(Ev(TIMEOUT))
    return out


# ------------------------------------------------------------------------------------------- destination
#: where a robot in each moving state is going (paused, recovery and unavailable: where it resumes to)
_DESTINATIONS: Mapping[RobotState, str] = MappingProxyType({
    R.GOING_TO_READY: "reception", R.READY: "reception", R.ESCORTING: "office", R.ARRIVED: "office",
    R.RETURNING: "dock", R.DOCKING: "dock",
})


def destination(s: RobotService) -> str | None:
    """Where the robot is going or stands for its service: ``reception``, ``office``, ``dock``; None when
    docked or blocked (a paused, recovering or unavailable robot: where it resumes to).

    >>> destination(RobotService("r", RobotState.PAUSED, 0.0, resume=RobotState.ESCORTING))
    'office'
    >>> destination(RobotService("r", RobotState.DOCKED, 0.0)) is None
    True
    """
    if s.state in (R.PAUSED, R.RECOVERY, R.UNAVAILABLE):
        return _DESTINATIONS.get(s.resume) if s.resume is not None else None
    return _DESTINATIONS.get(s.state)


# ------------------------------------------------------------------------------------------- availability
@dataclass(frozen=True)
class Candidate:
    """A robot the dispatcher may choose: its service and where it is (None: unknown)."""

    service: RobotService
    pose: Pose | None


def availability(s: RobotService, ctx: Context) -> tuple[bool, str | None]:
    """May ``s`` take a new visit now, and if not why (``battery``, ``link``, ``busy``, ``blocked``).

    >>> c = Context(CourierConfig(), Poses((0, 0, 0), (1, 0, 0), (1.8, 0, 0)))
    >>> availability(RobotService("r", RobotState.DOCKED, 0.0, battery_pct=15.0), c)
    (False, 'battery')
    """
    if not s.link_ok or s.reason == "link":
        return False, "link"
    if s.state is R.BLOCKED:
        return False, "blocked"
    if (s.battery_pct is not None and s.battery_pct < ctx.config.battery_min_pct) or s.reason == "battery":
        return False, "battery"
    if s.state not in ASSIGNABLE:
        return False, "busy"
    return True, None


def assign_robot(candidates: Sequence[Candidate], ctx: Context) -> tuple[str | None, dict[str, str]]:
    """The nearest available robot to the ready pose, by straight-line distance (a path length would need a
    plan per robot from the navigator for each visit; in one office floor the two rank robots alike), ties
    by id; and the reason of every robot not available. A robot of unknown position comes last.

    >>> c = Context(CourierConfig(), Poses((0, 0, 0), (1, 0, 0), (1.8, 0, 0)))
    >>> a = Candidate(RobotService("a", RobotState.DOCKED, 0.0, battery_pct=90.0), (5.0, 0.0, 0.0))
    >>> b = Candidate(RobotService("b", RobotState.DOCKED, 0.0, battery_pct=90.0), (2.0, 0.0, 0.0))
    >>> assign_robot([a, b], c)
    ('b', {})
    >>> assign_robot([], c)   # degenerate: no robot
    (None, {})
    """
    best: tuple[float, str] | None = None
    why: dict[str, str] = {}
    rx, ry, _ = ctx.poses.ready
    for cand in candidates:
        ok, reason = availability(cand.service, ctx)
        if not ok:
            why[cand.service.robot_id] = reason or "unavailable"
            continue
        d = math.inf if cand.pose is None else math.hypot(cand.pose[0] - rx, cand.pose[1] - ry)
        key = (d, cand.service.robot_id)
        if best is None or key < best:
            best = key
    return (best[1] if best is not None else None), why


# ------------------------------------------------------------------------------------------------ visits
@dataclass(frozen=True)
class Visit:
    """A visitor's request (persisted by the store)."""

    visit_id: str
    visitor_name: str
    receiver_id: str
    alone: bool
    state: VisitState
    since_unix_s: float
    created_unix_s: float
    robot_id: str | None = None
    reason: str | None = None


@dataclass(frozen=True)
class VisitTransition:
    """A row of the visit table (``guard``: ``always``, ``alone``, ``escort`` or ``unassigned``)."""

    source: VisitState
    event: str
    target: VisitState
    guard: str = "always"
    actions: tuple[str, ...] = ()


V = VisitState
_OPEN_VISIT = tuple(s for s in V if s not in VISIT_TERMINAL)

VISIT_TRANSITIONS: tuple[VisitTransition, ...] = (
    VisitTransition(V.REGISTERED, "registered", V.AWAITING_RECEIVER, "always", ("notify_receiver",)),
    VisitTransition(V.AWAITING_RECEIVER, "accept", V.ACCEPTED, "alone", ("tell_kiosk_alone",)),
    VisitTransition(V.AWAITING_RECEIVER, "accept", V.WAITING_FOR_ROBOT, "escort", ("tell_kiosk_wait",)),
    VisitTransition(V.AWAITING_RECEIVER, "decline", V.DECLINED, "always", ("tell_kiosk_declined",)),
    VisitTransition(V.AWAITING_RECEIVER, TIMEOUT, V.NO_ANSWER, "always", ("tell_kiosk_no_answer",)),
    VisitTransition(V.WAITING_FOR_ROBOT, "assigned", V.WAITING_FOR_ROBOT, "always", ()),
    VisitTransition(V.WAITING_FOR_ROBOT, "requeue", V.WAITING_FOR_ROBOT, "always", ()),
    VisitTransition(V.WAITING_FOR_ROBOT, "escorting", V.ESCORTING, "always", ()),
    VisitTransition(V.WAITING_FOR_ROBOT, TIMEOUT, V.FAILED, "unassigned", ("tell_kiosk_no_robot",)),
    VisitTransition(V.ESCORTING, "arrived", V.ARRIVED, "always", ()),
    VisitTransition(V.ESCORTING, "failed", V.FAILED, "always", ()),
    VisitTransition(V.WAITING_FOR_ROBOT, "failed", V.FAILED, "always", ()),
    *(VisitTransition(s, "cancelled", V.CANCELLED, "always", ()) for s in _OPEN_VISIT),
)

VISIT_TIMEOUTS: Mapping[VisitState, str] = MappingProxyType({
    V.AWAITING_RECEIVER: "receiver_answer_s", V.WAITING_FOR_ROBOT: "robot_wait_s",
})

_VISIT_MESSAGES = {
    "notify_receiver": ("receiver", "{name} is at the reception for you: accept or decline"),
    "tell_kiosk_alone": ("kiosk", "{name}, you are expected: please go to the office"),
    "tell_kiosk_wait": ("kiosk", "{name}, you are expected: a robot will take you there"),
    "tell_kiosk_declined": ("kiosk", "{name}, the person is not available"),
    "tell_kiosk_no_answer": ("kiosk", "{name}, the person is not available (no answer)"),
    "tell_kiosk_no_robot": ("kiosk", "{name}, no robot could take you: please ask at the reception"),
}


class VisitRefused(Exception):
    """An event the visit's state does not take (409; ``state`` names it)."""

    def __init__(self, event: str, state: VisitState) -> None:
        self.event, self.state = event, state
        super().__init__(f"{event!r} is not possible while the visit is {state.value}")


def step_visit(v: Visit, e: Ev, cfg: CourierConfig, now: float) -> tuple[Visit, list[Action]]:
    """One event on a visit: the visit after it and its ``notify`` actions. ``timeout`` applies only after
    the state's time-out; an event no row takes raises :class:`VisitRefused` (except ``timeout``).

    >>> v = Visit("v", "Ada", "p1", False, VisitState.AWAITING_RECEIVER, 0.0, 0.0)
    >>> step_visit(v, Ev("accept"), CourierConfig(), 5.0)[0].state
    <VisitState.WAITING_FOR_ROBOT: 'waiting_for_robot'>
    """
    if e.name == TIMEOUT:
        key = VISIT_TIMEOUTS.get(v.state)
        if key is None or now - v.since_unix_s < float(getattr(cfg.timeouts, key)):
            return v, []
    for t in VISIT_TRANSITIONS:
        if t.source is not v.state or t.event != e.name:
            continue
        if ((t.guard == "alone" and not v.alone) or (t.guard == "escort" and v.alone)
                or (t.guard == "unassigned" and v.robot_id is not None)):
            continue
        new = replace(v, state=t.target, since_unix_s=now if t.target is not v.state else v.since_unix_s)
        if e.name == "assigned":
            new = replace(new, robot_id=str(e.data["robot_id"]))
        elif e.name == "requeue":
            new = replace(new, robot_id=None, since_unix_s=now)
        if t.target in VISIT_TERMINAL and e.data.get("reason"):
            new = replace(new, reason=str(e.data["reason"]))
        elif t.target is V.NO_ANSWER:
            new = replace(new, reason="the receiver did not answer in time")
        elif t.target is V.FAILED and e.name == TIMEOUT:
            new = replace(new, reason="no robot became available in time")
        acts = [Action("notify", {"to": _VISIT_MESSAGES[a][0], "message": _VISIT_MESSAGES[a][1].format(
            name=v.visitor_name)}) for a in t.actions]
        return new, acts
    if e.name == TIMEOUT:
        return v, []
    raise VisitRefused(e.name, v.state)
