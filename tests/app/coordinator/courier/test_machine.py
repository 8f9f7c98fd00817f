"""The Courier state machines (thesis Fig. 9.7, §9.2.3 scenarios): every row of the tables is taken, each
time-out fires only after its length, the battery hysteresis, the link rule, the assignment policy."""

from __future__ import annotations

import ast
from dataclasses import replace
from pathlib import Path

import pytest

from app.coordinator.courier.machine import (
    EVENT_GRACE,
    ROBOT_TRANSITIONS,
    STATE_TIMEOUTS,
    TIMEOUT,
    VISIT_TRANSITIONS,
    ActionRefused,
    Candidate,
    Context,
    CourierConfig,
    Ev,
    Observation,
    Poses,
    RobotService,
    RobotState,
    Timeouts,
    Visit,
    VisitRefused,
    VisitState,
    assign_robot,
    availability,
    derive_events,
    destination,
    link_verdict,
    step,
    step_visit,
)

R, V = RobotState, VisitState
READY, DOCK, PRE = (0.5, 7.3, 0.0), (-1.1, 7.3, 0.0), (-0.3, 7.3, 0.0)
OFFICE = (7.4, 7.3, 0.0)
CFG = CourierConfig(timeouts=Timeouts(receiver_answer_s=30, start_s=20, paused_s=15, recovery_s=25,
                                      blocked_alert_s=40, docking_s=35, arrived_dwell_s=3, robot_wait_s=50,
                                      no_path_grace_s=8))
GRACE = CFG.timeouts.no_path_grace_s
CTX = Context(CFG, Poses(READY, DOCK, PRE))


def svc(state: RobotState, **kw: object) -> RobotService:
    base = {"visit_id": "v1", "office": OFFICE, "battery_pct": 90.0}
    base.update(kw)
    return RobotService("robot-1", state, since_unix_s=100.0, **base)  # type: ignore[arg-type]


def kinds(acts: list) -> list[str]:
    return [a.kind for a in acts]


def tel(battery: float = 90.0, link_ok: bool = True) -> Ev:
    return Ev("telemetry", {"battery_pct": battery, "link_ok": link_ok, "link_reason": None if link_ok else
                            "link down"})


def test_the_machine_module_is_pure():
    tree = ast.parse(Path("app/coordinator/courier/machine.py").read_text())
    names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {(n.module or "").split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert names <= {"__future__", "enum", "math", "collections", "dataclasses", "types", "typing"}


# ------------------------------------------------------------------------------------- the main story
def test_main_story_dock_ready_escort_arrive_return_dock():
    s = RobotService("robot-1", R.DOCKED, since_unix_s=0.0, battery_pct=90.0)
    s, a = step(s, Ev("assign", {"visit_id": "v1", "office": OFFICE}), CTX, 1.0)
    assert s.state is R.GOING_TO_READY and a[0].params["pose"] == READY
    assert a[0].params["planner"] == "courier"
    assert s.goal == READY and s.goal_unix_s == 1.0 and s.visit_id == "v1"
    s, a = step(s, Ev("reached"), CTX, 10.0)
    assert s.state is R.READY and {x.params["to"] for x in a} == {"tablet", "kiosk"} and s.goal is None
    s, a = step(s, Ev("start"), CTX, 12.0)
    assert s.state is R.ESCORTING and kinds(a) == ["visit", "goto"] and a[1].params["pose"] == OFFICE
    assert a[0].params == {"visit_id": "v1", "event": "escorting", "reason": ""}
    s, a = step(s, Ev("reached"), CTX, 40.0)
    assert s.state is R.ARRIVED and a[0].params["event"] == "arrived" and a[1].params["to"] == "receiver"
    s, a = step(s, Ev(TIMEOUT), CTX, 43.5)
    assert s.state is R.RETURNING and a[0].params["pose"] == PRE and s.visit_id is None
    s, a = step(s, Ev("reached"), CTX, 60.0)
    assert s.state is R.DOCKING and a[0].kind == "dock" and a[0].params["pose"] == DOCK
    s, a = step(s, Ev("docked"), CTX, 70.0)
    assert s.state is R.DOCKED and a == []


# ------------------------------------------------------------------------------- every row is taken
def _setup_for(t) -> tuple[RobotService, Ev]:
    """A service in ``t.source`` and an event for which ``t`` is the first matching row."""
    kw: dict = {}
    if t.guard == "link_bad":
        return svc(t.source), tel(link_ok=False)
    if t.guard == "link_back":
        return svc(t.source, reason="link", resume=R.ESCORTING, goal=OFFICE), tel()
    if t.guard == "battery_low":
        return svc(t.source, visit_id=None if t.source is R.DOCKED else "v1"), tel(battery=10.0)
    if t.guard == "battery_back":
        return svc(t.source, reason="battery", visit_id=None), tel(battery=35.0)
    if t.guard == "resume_escort":
        kw["resume"] = R.ESCORTING
    if t.guard == "resume_ready":
        kw["resume"] = R.GOING_TO_READY
    if t.guard == "resume_returning":
        kw["resume"] = R.RETURNING
    if t.target is None:
        kw.setdefault("resume", R.ESCORTING)
        kw["goal"] = OFFICE
    s = svc(t.source, **kw)
    if t.event == "assign":
        return replace(s, visit_id=None), Ev("assign", {"visit_id": "v2", "office": OFFICE})
    return s, Ev(t.event)


@pytest.mark.parametrize("t", ROBOT_TRANSITIONS, ids=lambda t: f"{t.source.value}-{t.event}-{t.guard}")
def test_every_robot_row_is_taken(t):
    s, e = _setup_for(t)
    wait = STATE_TIMEOUTS[t.source] if t.event == TIMEOUT else EVENT_GRACE.get((t.source, t.event))
    now = 100.0 + (getattr(CFG.timeouts, wait) + 1 if wait else 1.0)
    new, _ = step(s, e, CTX, now)
    expected = t.target if t.target is not None else s.resume
    assert new.state is expected
    assert new.since_unix_s == now


@pytest.mark.parametrize("t", VISIT_TRANSITIONS, ids=lambda t: f"{t.source.value}-{t.event}-{t.guard}")
def test_every_visit_row_is_taken(t):
    v = Visit("v1", "Ada", "bruno-ferri", t.guard == "alone", t.source, 100.0, 100.0)
    data = {"robot_id": "robot-1"} if t.event == "assigned" else {}
    now = 100.0 + (1000.0 if t.event == TIMEOUT else 1.0)
    new, _ = step_visit(v, Ev(t.event, data), CFG, now)
    assert new.state is t.target


# ------------------------------------------------------------------------------------------ time-outs
@pytest.mark.parametrize(("state", "field", "target"), [
    (R.READY, "start_s", R.RETURNING),          # §9.2.3 scenario 1: Start never pressed
    (R.PAUSED, "paused_s", R.RETURNING),        # scenario 2: paused, never resumed
    (R.RECOVERY, "recovery_s", R.BLOCKED),
    (R.BLOCKED, "blocked_alert_s", R.BLOCKED),
    (R.DOCKING, "docking_s", R.BLOCKED),
    (R.ARRIVED, "arrived_dwell_s", R.RETURNING),
])
def test_each_robot_timeout_fires_only_after_its_length(state, field, target):
    s = svc(state, resume=R.ESCORTING)
    length = getattr(CFG.timeouts, field)
    assert step(s, Ev(TIMEOUT), CTX, 100.0 + length - 0.01) == (s, [])
    new, acts = step(s, Ev(TIMEOUT), CTX, 100.0 + length)
    assert new.state is target
    if state in (R.READY, R.PAUSED):
        assert acts[0].kind == "visit" and acts[0].params["event"] == "cancelled"
    if state is R.BLOCKED:
        assert "alert" in kinds(acts) and new.visit_id is None and new.since_unix_s == 100.0 + length


def test_timeouts_count_from_the_persisted_state_time():
    """A restarted manager reloads ``since_unix_s``: the time-out is not restarted by the reload."""
    s = svc(R.READY)  # entered at t = 100, persisted
    reloaded = RobotService(**{f: getattr(s, f) for f in s.__dataclass_fields__})
    assert step(reloaded, Ev(TIMEOUT), CTX, 120.0)[0].state is R.RETURNING


def test_receiver_answer_and_robot_wait_timeouts():
    v = Visit("v1", "Ada", "bruno-ferri", False, V.AWAITING_RECEIVER, 100.0, 100.0)
    assert step_visit(v, Ev(TIMEOUT), CFG, 129.0)[0].state is V.AWAITING_RECEIVER
    new, acts = step_visit(v, Ev(TIMEOUT), CFG, 130.0)
    assert new.state is V.NO_ANSWER and acts[0].params["to"] == "kiosk" and new.reason
    w = replace(v, state=V.WAITING_FOR_ROBOT)
    assert step_visit(w, Ev(TIMEOUT), CFG, 149.0)[0].state is V.WAITING_FOR_ROBOT
    assert step_visit(w, Ev(TIMEOUT), CFG, 150.0)[0].state is V.FAILED
    # a robot on its way: the visit does not fail while it comes
    assert step_visit(replace(w, robot_id="robot-1"), Ev(TIMEOUT), CFG, 500.0)[0].state is V.WAITING_FOR_ROBOT


def test_visit_accept_alone_ends_accepted_and_refusals_name_the_state():
    v = Visit("v1", "Ada", "bruno-ferri", True, V.AWAITING_RECEIVER, 0.0, 0.0)
    assert step_visit(v, Ev("accept"), CFG, 1.0)[0].state is V.ACCEPTED
    with pytest.raises(VisitRefused, match="declined"):
        step_visit(replace(v, state=V.DECLINED), Ev("accept"), CFG, 1.0)


# ---------------------------------------------------------------------------------- battery and link
def test_battery_threshold_and_hysteresis():
    s = svc(R.DOCKED, visit_id=None)
    s, _ = step(s, tel(battery=19.9), CTX, 101.0)
    assert (s.state, s.reason) == (R.UNAVAILABLE, "battery")
    assert availability(s, CTX) == (False, "battery")
    for b in (20.0, 25.0, 29.9):  # above the threshold but inside the hysteresis band: still unavailable
        s, _ = step(s, tel(battery=b), CTX, 102.0)
        assert s.state is R.UNAVAILABLE
    s, _ = step(s, tel(battery=30.0), CTX, 103.0)
    assert s.state is R.DOCKED and s.reason is None and availability(s, CTX) == (True, None)


def test_a_robot_going_to_the_reception_low_on_battery_gives_the_visit_back_and_docks():
    s, acts = step(svc(R.READY), tel(battery=12.0), CTX, 101.0)
    assert s.state is R.RETURNING and acts[0].params["event"] == "requeue" and acts[1].params["pose"] == PRE


def test_a_robot_escorting_low_on_battery_finishes_the_visit():
    s, acts = step(svc(R.ESCORTING, goal=OFFICE), tel(battery=12.0), CTX, 101.0)
    assert s.state is R.ESCORTING and acts == [] and s.battery_pct == 12.0
    assert availability(replace(s, state=R.ARRIVED), CTX) == (False, "battery")


def test_link_rule_stops_the_robot_and_resumes_where_it_was():
    s = svc(R.ESCORTING, goal=OFFICE, goal_unix_s=90.0)
    s, acts = step(s, tel(link_ok=False), CTX, 101.0)
    assert (s.state, s.reason, s.resume) == (R.UNAVAILABLE, "link", R.ESCORTING)
    assert kinds(acts)[:2] == ["stop", "alert"] and availability(s, CTX) == (False, "link")
    s, acts = step(s, tel(link_ok=False), CTX, 102.0)  # still down: nothing more
    assert s.state is R.UNAVAILABLE and acts == []
    s, acts = step(s, tel(), CTX, 110.0)
    assert s.state is R.ESCORTING and s.reason is None and acts[0].params["pose"] == OFFICE
    assert s.goal_unix_s == 110.0  # the old path's "reached" does not count for the resent goal


def test_link_verdict_uses_the_400_ms_limit_and_presence():
    assert link_verdict(Observation(True, 90, "connected", 399.0), 400.0) == (True, None)
    assert link_verdict(Observation(True, 90, "degraded", 500.0), 400.0)[0] is False
    assert link_verdict(Observation(False, 90, "connected", 10.0), 400.0) == (False, "link down")
    assert link_verdict(Observation(True, 90, "disconnected", None), 400.0) == (False, "link down")


def test_a_docked_robot_that_loses_its_link_comes_back_docked_not_moving():
    s, _ = step(svc(R.DOCKED, visit_id=None), tel(link_ok=False), CTX, 101.0)
    s, acts = step(s, tel(), CTX, 102.0)
    assert s.state is R.DOCKED and acts == []


# ------------------------------------------------------------------------------- navigation trouble
def test_no_path_goes_through_recovery_to_pause_and_alerts_the_receiver():
    """§9.2.3 scenario 3: a closed door, no alternative path."""
    s = svc(R.ESCORTING, goal=OFFICE)
    s, acts = step(s, Ev("no_path"), CTX, 101.0)
    assert s.state is R.RECOVERY and s.resume is R.ESCORTING and acts == []  # the navigator keeps retrying
    s, acts = step(s, Ev("no_path"), CTX, 101.0 + GRACE)
    assert s.state is R.PAUSED and acts[1].params["to"] == "receiver"
    assert (acts[1].kind, acts[1].params["reason"]) == ("help", "no_path")  # the receiver's visit.help
    s, acts = step(s, Ev("home"), CTX, 110.0 + GRACE)
    assert s.state is R.RETURNING and acts[0].params["event"] == "cancelled"


def test_a_no_path_in_recovery_is_waited_out_for_the_grace_and_a_path_back_resumes():
    """People standing in a doorway cut the path for a few seconds (seen in `cloudnav up` with simulated
    people: two escorts paused and were cancelled "paused too long"): within ``no_path_grace_s`` a no-path
    in recovery is ignored (the navigator retries every loop) and a valid path again resumes the escort."""
    s, _ = step(svc(R.ESCORTING, goal=OFFICE), Ev("no_path"), CTX, 101.0)
    assert s.state is R.RECOVERY
    for t in (101.5, 103.0, 101.0 + GRACE - 0.1):
        s2, acts = step(s, Ev("no_path"), CTX, t)
        assert s2 == s and acts == []
    s3, acts = step(s, Ev("nav_ok"), CTX, 101.0 + GRACE - 0.1)
    assert s3.state is R.ESCORTING and acts == []
    s4, _ = step(s, Ev("no_path"), CTX, 101.0 + GRACE)
    assert s4.state is R.PAUSED


def test_no_path_to_the_reception_gives_the_visit_back_and_goes_home_without_alerting_the_receiver():
    """Found by the two-robot scenario (tests/integration/test_courier_scenarios.py): the robot coming from
    dock-2 lost its path to the ready pose; it paused (nobody aboard to resume it), told the receiver "the
    robot cannot reach your office" and the visit was cancelled "paused too long". Now the visit is requeued
    for the dispatcher and the robot returns to its dock; only the operator is alerted."""
    s = svc(R.GOING_TO_READY, goal=READY)
    s, acts = step(s, Ev("no_path"), CTX, 101.0)
    assert s.state is R.RECOVERY and s.resume is R.GOING_TO_READY and kinds(acts) == []
    s, acts = step(s, Ev("no_path"), CTX, 101.0 + GRACE)
    assert s.state is R.RETURNING and s.visit_id is None and s.goal == PRE
    assert [(a.kind, a.params.get("event") or a.params.get("to")) for a in acts] == [
        ("visit", "requeue"), ("alert", "operator"), ("goto", None)]
    assert acts[2].params["pose"] == PRE
    v = Visit("v1", "Ada", "p1", False, VisitState.WAITING_FOR_ROBOT, 90.0, 90.0, robot_id="robot-1")
    v2, _ = step_visit(v, Ev("requeue", acts[0].params), CFG, 101.0 + GRACE)
    assert v2.state is V.WAITING_FOR_ROBOT and v2.robot_id is None  # the dispatcher assigns it again


def test_recovery_back_to_moving_and_stuck_is_blocked_until_reset():
    s, _ = step(svc(R.RETURNING, visit_id=None, goal=PRE), Ev("recovering"), CTX, 101.0)
    assert s.state is R.RECOVERY
    s2, acts = step(s, Ev("nav_ok"), CTX, 102.0)
    assert s2.state is R.RETURNING and acts == []
    s3, _ = step(s, Ev("reached"), CTX, 102.0)
    assert s3.state is R.DOCKING
    b, acts = step(s, Ev("stuck"), CTX, 103.0)
    assert b.state is R.BLOCKED and b.reason == "stuck" and "alert" in kinds(acts)
    with pytest.raises(ActionRefused, match="blocked") as err:
        step(b, Ev("home"), CTX, 104.0)
    assert err.value.allowed == ("reset",)
    r, acts = step(b, Ev("reset"), CTX, 105.0)
    assert r.state is R.RETURNING and r.reason is None and acts[-1].params["pose"] == PRE


def test_pause_resume_and_refused_commands():
    s = svc(R.ESCORTING, goal=OFFICE)
    p, acts = step(s, Ev("pause"), CTX, 101.0)
    assert p.state is R.PAUSED and kinds(acts) == ["stop"]
    r, acts = step(p, Ev("resume"), CTX, 105.0)
    assert r.state is R.ESCORTING and acts[0].params["pose"] == OFFICE
    with pytest.raises(ActionRefused, match="while the robot is docked"):
        step(svc(R.DOCKED), Ev("start"), CTX, 101.0)


# ------------------------------------------------------------------------------------- observations
def test_derive_events_counts_only_the_path_of_the_goal_last_sent():
    s = svc(R.ESCORTING, goal=OFFICE, goal_unix_s=200.0)
    old = Observation(True, 90, "connected", 20.0, nav_goal=READY[:2], nav_status="reached",
                      nav_t_unix_s=150.0)
    assert [e.name for e in derive_events(s, old, CTX)] == ["telemetry", TIMEOUT]
    stale = replace(old, nav_goal=OFFICE[:2], nav_t_unix_s=150.0)  # same pose, before the goal was sent
    assert [e.name for e in derive_events(s, stale, CTX)] == ["telemetry", TIMEOUT]
    fresh = replace(stale, nav_t_unix_s=210.0)
    assert [e.name for e in derive_events(s, fresh, CTX)] == ["telemetry", "reached", TIMEOUT]
    slow = replace(fresh, link_rtt_ms=500.0)
    evs = derive_events(s, slow, CTX)
    assert [e.name for e in evs] == ["telemetry"] and evs[0].data["link_ok"] is False


def test_derive_events_docked_when_the_agent_finished_docking_at_the_dock():
    s = svc(R.DOCKING, visit_id=None)
    o = Observation(True, 90, "connected", 20.0, pose=(-1.0, 7.3, 0.0), mode="docking")
    assert "docked" not in [e.name for e in derive_events(s, o, CTX)]
    assert "docked" in [e.name for e in derive_events(s, replace(o, mode="idle"), CTX)]


# -------------------------------------------------------------------------------------- assignment
def test_assignment_takes_the_nearest_available_robot_and_says_why_not_the_others():
    near = Candidate(RobotService("r-near", R.DOCKED, 0.0, battery_pct=15.0), (0.6, 7.3, 0.0))
    mid = Candidate(RobotService("r-mid", R.DOCKED, 0.0, battery_pct=80.0), (2.0, 7.3, 0.0))
    far = Candidate(RobotService("r-far", R.ARRIVED, 0.0, battery_pct=80.0), (9.0, 7.3, 0.0))
    busy = Candidate(RobotService("r-busy", R.ESCORTING, 0.0, battery_pct=80.0), (0.5, 7.3, 0.0))
    rid, why = assign_robot([far, near, mid, busy], CTX)
    assert rid == "r-mid" and why == {"r-near": "battery", "r-busy": "busy"}
    rid, _ = assign_robot([far, replace(mid, service=replace(mid.service, link_ok=False))], CTX)
    assert rid == "r-far"
    assert assign_robot([near, busy], CTX) == (None, {"r-near": "battery", "r-busy": "busy"})


def test_a_robot_off_the_link_too_long_fails_its_visit_and_goes_home_when_back():
    s, _ = step(svc(R.ESCORTING, goal=OFFICE), tel(link_ok=False), CTX, 101.0)
    assert step(s, Ev(TIMEOUT), CTX, 101.0 + 39.0) == (s, [])
    s, acts = step(s, Ev(TIMEOUT), CTX, 101.0 + 40.0)
    assert s.state is R.UNAVAILABLE and s.visit_id is None and s.resume is R.RETURNING
    assert acts[0].params == {"visit_id": "v1", "event": "failed", "reason": "the robot lost its link to the "
                              "cloud"} and {a.params["to"] for a in acts[1:]} == {"receiver", "operator"}
    assert step(s, Ev(TIMEOUT), CTX, 500.0) == (s, [])  # no visit any more: nothing repeats
    s, acts = step(s, tel(), CTX, 600.0)
    assert s.state is R.RETURNING and acts[0].params["pose"] == PRE


def test_the_receiver_is_asked_for_help_when_the_visitor_is_left_with_a_stuck_robot():
    """``help`` (the manager's ``visit.help``) for the receiver: blocked, off the link too long; none without
    a visit (nobody with the robot), and the operator's alerts stay ``alert``."""
    _, acts = step(svc(R.ESCORTING, goal=OFFICE), Ev("stuck"), CTX, 101.0)
    told = [(a.kind, a.params["to"], a.params.get("reason")) for a in acts if a.kind in ("alert", "help")]
    assert told == [("alert", "operator", None), ("help", "receiver", "blocked")]
    _, acts = step(svc(R.RETURNING, visit_id=None, goal=PRE), Ev("stuck"), CTX, 101.0)
    assert "help" not in kinds(acts)
    s, _ = step(svc(R.ESCORTING, goal=OFFICE), tel(link_ok=False), CTX, 101.0)
    _, acts = step(s, Ev(TIMEOUT), CTX, 101.0 + 40.0)
    assert [a.params["reason"] for a in acts if a.kind == "help"] == ["link"]


@pytest.mark.parametrize(("state", "resume", "where"), [
    (R.DOCKED, None, None), (R.GOING_TO_READY, None, "reception"), (R.READY, None, "reception"),
    (R.ESCORTING, None, "office"), (R.ARRIVED, None, "office"), (R.RETURNING, None, "dock"),
    (R.DOCKING, None, "dock"), (R.BLOCKED, None, None), (R.PAUSED, R.ESCORTING, "office"),
    (R.RECOVERY, R.GOING_TO_READY, "reception"), (R.UNAVAILABLE, R.RETURNING, "dock"),
    (R.UNAVAILABLE, None, None),
])
def test_where_the_robot_goes(state, resume, where):
    assert destination(svc(state, resume=resume)) == where
