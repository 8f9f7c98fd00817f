"""The Courier Service Manager against in-memory fleet, navigation and Redis (the real store): one replica
ticks each robot (the lease), a restarted manager resumes where the store says and counts time-outs from
the stored times, the link rule reads the fleet's round trip, an operator-held robot gets no goal."""

from __future__ import annotations

import time
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import pytest

from app.coordinator.courier.service import CourierManager
from app.settings import CourierSettings, Settings
from app.store import Store

DOCK, READY = (-1.1, 7.3, 0.0), (0.5, 7.3, 0.0)


class FakeRedis:
    """SET NX PX and the two lease scripts (compare-and-expire, compare-and-delete), in memory."""

    def __init__(self) -> None:
        self.keys: dict[str, str] = {}

    def set(self, name: str, value: str, nx: bool = False, px: int = 0) -> bool:
        if nx and name in self.keys:
            return False
        self.keys[name] = value
        return True

    def eval(self, script: str, numkeys: int, key: str, owner: str, *args: Any) -> int:
        if self.keys.get(key) != owner:
            return 0
        if "del" in script:
            del self.keys[key]
        return 1


@dataclass
class View:
    agent_id: str
    telemetry: dict
    present: bool = True
    link_state: str = "connected"
    link_rtt_ms: float | None = 30.0


class FakeFleet:
    def __init__(self) -> None:
        self.views_by_id: dict[str, View] = {}
        self.held: dict[str, Any] = {}
        self.events: list = []
        self.commands: list = []
        self.state = SimpleNamespace(view=lambda kind, rid: self.views_by_id.get(rid),
                                     views=lambda kind: list(self.views_by_id.values()))
        self.holds = SimpleNamespace(get=lambda kind, rid: self.held.get(rid))

    def add(self, rid: str, pose=DOCK, battery: float = 90.0) -> View:
        v = View(rid, {"map_id": "g4s_office", "x_m": pose[0], "y_m": pose[1], "theta_rad": pose[2],
                       "battery_pct": battery, "mode": "idle"})
        self.views_by_id[rid] = v
        return v

    def command(self, kind, rid, name, params, timeout_s):
        self.commands.append((rid, name, params))
        return SimpleNamespace(result=SimpleNamespace(value="accepted"))

    def record_event(self, event) -> None:
        self.events.append(event)


class FakeNav:
    def __init__(self) -> None:
        self.goals: list = []
        self.stops: list = []
        self.paths: dict[str, dict] = {}

    def goal(self, rid, pose, planner):
        self.goals.append((rid, pose, planner))

    def stop(self, rid):
        self.stops.append(rid)

    def latest(self, rid, topic):
        return self.paths.get(rid) if topic == "path" else None


@pytest.fixture
def parts(tmp_path):
    settings = Settings(data_dir=tmp_path, courier=CourierSettings(start_s=20.0))
    store = Store(f"sqlite:///{tmp_path / 's.sqlite3'}")
    store.create_schema()
    return SimpleNamespace(settings=settings, store=store, fleet=FakeFleet(), nav=FakeNav(),
                           redis=FakeRedis())


def _manager(p, owner: str) -> CourierManager:
    return CourierManager(p.settings, p.store, p.fleet, p.nav, p.redis, owner=owner)


def _wait_idle(m: CourierManager) -> None:
    deadline = time.monotonic() + 5
    while m._loop.running and time.monotonic() < deadline:
        time.sleep(0.01)


def test_exactly_one_replica_ticks_each_robot_service_and_the_dispatcher(parts):
    parts.fleet.add("r1")
    parts.fleet.add("r2", pose=(3.45, 3.95, 1.570796))
    a, b = _manager(parts, "replica-a"), _manager(parts, "replica-b")
    try:
        assert a.tick_all() == 3  # robot:r1, robot:r2, dispatch
        assert b.tick_all() == 0
        _wait_idle(a)
        assert {r.robot_id: r.state for r in a.store.list_robots()} == {"r1": "docked", "r2": "docked"}
        del parts.redis.keys[a.leases.PREFIX + "robot:r2"]  # replica a stopped renewing r2
        assert b.tick_all() == 1
    finally:
        a.stop()
        b.stop()
    other = Settings(data_dir=parts.settings.data_dir / "elsewhere")  # another deployment on the same Redis
    c = CourierManager(other, parts.store, parts.fleet, parts.nav, parts.redis, owner="replica-c")
    assert c.leases.PREFIX != a.leases.PREFIX and c.leases.hold("robot:r1")
    c.stop()


def test_a_restarted_manager_resumes_and_counts_timeouts_from_the_stored_state_time(parts):
    parts.fleet.add("r1")
    m = _manager(parts, "a")
    m.tick_robot("r1")
    v = m.create_visit("Ada", "bruno-ferri", False, "kiosk")
    m.answer(v.visit_id, True, "receiver")
    m.dispatch()
    parts.nav.paths["r1"] = {"goal": {"x_m": READY[0], "y_m": READY[1]}, "status": "reached",
                             "t_unix_s": time.time() + 1}
    m.tick_robot("r1")
    ready = m.store.get_robot("r1")
    assert ready is not None and ready.state == "ready"
    m.stop()

    again = _manager(parts, "b")  # the API restarted: nothing in memory
    again.tick_robot("r1", now=ready.since_unix_s + 19.0)
    assert again.store.get_robot("r1").state == "ready"
    again.tick_robot("r1", now=ready.since_unix_s + 20.5)
    assert again.store.get_robot("r1").state == "returning"
    assert again.get_visit(v.visit_id).state == "cancelled"
    assert again.get_visit(v.visit_id).reason == "Start was not pressed"
    again.stop()


def test_the_link_rule_reads_the_fleet_round_trip_and_stops_the_robot(parts):
    view = parts.fleet.add("r1")
    m = _manager(parts, "a")
    m.tick_robot("r1")
    view.link_rtt_ms = 520.0
    m.tick_robot("r1")
    rec = m.store.get_robot("r1")
    assert (rec.state, rec.data["reason"]) == ("unavailable", "link") and parts.nav.stops == ["r1"]
    pub = m.robot_public(rec)
    assert pub["available"] is False and pub["unavailable_reason"] == "link"
    view.link_rtt_ms = 80.0
    m.tick_robot("r1")
    assert m.store.get_robot("r1").state == "docked"
    assert any(e.name == "robot.unavailable" for e in parts.fleet.events)  # also on the fleet stream
    m.stop()


def test_an_operator_held_robot_is_given_no_visit_and_no_goal(parts):
    parts.fleet.add("r1")
    m = _manager(parts, "a")
    m.tick_robot("r1")
    parts.fleet.held["r1"] = SimpleNamespace(holder="op")
    pub = m.robot_public(m.store.get_robot("r1"))
    assert pub["unavailable_reason"] == "operator_hold"
    from app.coordinator.courier.exceptions import NoRobotAvailable

    with pytest.raises(NoRobotAvailable, match="operator_hold"):
        m.create_visit("Ada", "bruno-ferri", False, "kiosk")
    parts.fleet.held.clear()
    v = m.create_visit("Ada", "bruno-ferri", False, "kiosk")
    m.answer(v.visit_id, True, "receiver")
    parts.fleet.held["r1"] = SimpleNamespace(holder="op")
    m.dispatch()
    assert parts.nav.goals == [] and m.get_visit(v.visit_id).robot_id is None
    m.stop()


def test_a_robot_first_seen_away_from_its_dock_is_sent_to_it(parts):
    parts.fleet.add("r1", pose=(4.3, 4.6, 0.0))
    m = _manager(parts, "a")
    m.tick_robot("r1")
    assert m.store.get_robot("r1").state == "returning"
    # dock-2's pre-dock pose: the nearest
    assert parts.nav.goals == [("r1", (3.45, 4.75, 1.570796), "courier")]
    m.stop()


def test_cancelling_a_visit_sends_its_robot_home(parts):
    parts.fleet.add("r1")
    m = _manager(parts, "a")
    m.tick_robot("r1")
    v = m.create_visit("Ada", "bruno-ferri", False, "kiosk")
    m.answer(v.visit_id, True, "receiver")
    m.dispatch()
    assert m.store.get_robot("r1").state == "going_to_ready"
    assert m.cancel(v.visit_id, "kiosk").state == "cancelled"
    rec = m.store.get_robot("r1")
    assert rec.state == "returning" and rec.data["visit_id"] is None
    m.stop()


# ------------------------------------------------------------------------------- events for the apps
def _events(m: CourierManager, after: int = 0) -> list:
    return m.store.events(after, 1000)


def _escorting(parts, m: CourierManager, receiver: str = "bruno-ferri"):
    """A visit for ``receiver`` escorted by r1 (docked, ticked): the visit."""
    v = m.create_visit("Ada", receiver, False, "kiosk")
    m.answer(v.visit_id, True, "receiver")
    m.dispatch()
    parts.nav.paths["r1"] = {"goal": {"x_m": READY[0], "y_m": READY[1]}, "status": "reached",
                             "t_unix_s": time.time() + 1}
    m.tick_robot("r1")
    m.command("r1", "start", "tablet")
    return v


def test_the_robot_events_of_a_visit_name_its_receiver_and_where_the_robot_goes(parts):
    parts.fleet.add("r1")
    m = _manager(parts, "a")
    m.tick_robot("r1")
    first = _events(m)[-1]
    assert first.name == "robot.docked" and first.receiver_id is None  # no visit: no receiver
    seq = m.store.last_seq()
    v = _escorting(parts, m)
    robot = {e.name: e for e in _events(m, seq) if e.name.startswith("robot.")}
    assert list(robot) == ["robot.going_to_ready", "robot.ready", "robot.escorting"]
    for e in robot.values():
        assert (e.receiver_id, e.visit_id, e.audience) == ("bruno-ferri", v.visit_id, "all")
    assert robot["robot.going_to_ready"].data == {"state": "going_to_ready", "from": "docked",
                                                  "destination": "reception"}
    assert robot["robot.escorting"].data["destination"] == "office"
    m.stop()


def test_an_operator_hold_and_release_are_robot_availability_events(parts):
    parts.fleet.add("r1")
    m = _manager(parts, "a")
    m.tick_robot("r1")
    seq = m.store.last_seq()
    m.tick_robot("r1")
    assert _events(m, seq) == []  # nothing changed: no event
    parts.fleet.held["r1"] = SimpleNamespace(holder="op")
    m.tick_robot("r1")
    (e,) = _events(m, seq)
    assert e.name == "robot.availability" and e.robot_id == "r1" and e.severity == "warning"
    assert e.data == {"available": False, "reason": "operator_hold", "state": "docked", "was_available": True,
                      "was_reason": None}
    assert m.store.get_robot("r1").state == "docked"  # no state change of the service
    m.tick_robot("r1")
    assert len(_events(m, seq)) == 1  # still held: once
    parts.fleet.held.clear()
    m.tick_robot("r1")
    e = _events(m, seq)[-1]
    assert e.name == "robot.availability" and e.data["available"] is True and e.data["reason"] is None
    assert any(f.name == "robot.availability" for f in parts.fleet.events)  # also on the fleet stream
    m.stop()


def test_the_battery_rule_on_a_robot_that_keeps_its_state_is_a_robot_availability_event(parts):
    view = parts.fleet.add("r1", pose=(4.3, 4.6, 0.0))  # first seen away: returning (assignable)
    m = _manager(parts, "a")
    m.tick_robot("r1")
    assert m.robot_public(m.store.get_robot("r1"))["available"] is True
    seq = m.store.last_seq()
    view.telemetry["battery_pct"] = 15.0
    m.tick_robot("r1")
    (e,) = _events(m, seq)
    assert e.name == "robot.availability" and e.data["available"] is False and e.data["reason"] == "battery"
    assert e.data["state"] == "returning" and e.receiver_id is None
    m.stop()


def test_a_robot_state_change_has_no_availability_event_of_its_own(parts):
    """Docked -> going_to_ready makes the robot busy: ``robot.going_to_ready`` says it (with the robot)."""
    parts.fleet.add("r1")
    m = _manager(parts, "a")
    m.tick_robot("r1")
    seq = m.store.last_seq()
    v = m.create_visit("Ada", "bruno-ferri", False, "kiosk")
    m.answer(v.visit_id, True, "receiver")
    m.dispatch()
    names = [e.name for e in _events(m, seq)]
    assert "robot.going_to_ready" in names and "robot.availability" not in names
    assert m.store.get_robot("r1").data["unavailable_reason"] == "busy"
    m.stop()


def test_a_visitor_stuck_with_the_robot_is_a_visit_help_event_for_the_receiver(parts):
    """§9.2.3 scenario 3 (the office door closed): no path in recovery past the grace -> paused, and the
    receiver is asked to come: ``visit.help`` (no receiver-bound ``courier.alert`` any more)."""
    parts.fleet.add("r1")
    m = _manager(parts, "a")
    m.tick_robot("r1")
    v = _escorting(parts, m)
    office = m.directory.person("bruno-ferri").pose
    parts.nav.paths["r1"] = {"goal": {"x_m": office[0], "y_m": office[1]}, "status": "no_path",
                             "t_unix_s": time.time() + 1}
    seq = m.store.last_seq()
    m.tick_robot("r1")
    assert m.store.get_robot("r1").state == "recovery"
    m.tick_robot("r1", now=time.time() + m.config.timeouts.no_path_grace_s + 1)
    assert m.store.get_robot("r1").state == "paused"
    events = _events(m, seq)
    (help_,) = [e for e in events if e.name == "visit.help"]
    assert (help_.visit_id, help_.receiver_id, help_.robot_id, help_.audience, help_.severity) == (
        v.visit_id, "bruno-ferri", "r1", "receiver", "warning")
    assert help_.data == {"reason": "no_path", "robot_state": "paused"}
    assert "please come to meet your visitor" in help_.message
    assert not [e for e in events if e.name == "courier.alert" and e.audience == "receiver"]
    m.stop()
