"""The Courier tables: visits, robot services and events round-trip; events get one gap-free sequence in
the order written, in the transaction of the change."""

from __future__ import annotations

from app.store import Store
from app.store.courier import CourierEvent, CourierRobotRecord, CourierStore, VisitRecord


def _store(tmp_path) -> CourierStore:
    s = Store(f"sqlite:///{tmp_path / 'c.sqlite3'}")
    s.create_schema()
    return CourierStore(s)


def test_visits_robots_and_events_round_trip_and_survive_a_reopen(tmp_path):
    cs = _store(tmp_path)
    _, ev = cs.create_visit(VisitRecord("v1", "Ada", "bruno-ferri", False, "awaiting_receiver", 10.0, 10.0),
                            [CourierEvent("visit.awaiting_receiver", "registered", visit_id="v1",
                                          receiver_id="bruno-ferri")])
    assert [e.seq for e in ev] == [1]
    new, ev = cs.update_visit("v1", lambda r: (VisitRecord(**{**r.__dict__, "state": "waiting_for_robot",
                                                              "since_unix_s": 20.0}),
                                               [CourierEvent("visit.waiting_for_robot", "accepted"),
                                                CourierEvent("courier.notify", "coming", audience="kiosk")]))
    assert new is not None and new.state == "waiting_for_robot" and [e.seq for e in ev] == [2, 3]
    assert cs.update_visit("v1", lambda r: None) == (new, [])
    assert cs.update_visit("nope", lambda r: None) == (None, [])
    first = CourierRobotRecord("robot-1", "docked", 5.0, "dock-1",
                               {"battery_pct": 80.0, "goal": [1.0, 2.0, 0.0]})
    rec, ev = cs.update_robot("robot-1", lambda old: (first, []) if old is None else None)
    assert rec is not None and rec.dock_id == "dock-1" and ev == []
    cs.add_events([CourierEvent("robot.docked", "docked", robot_id="robot-1")])

    again = CourierStore(Store(f"sqlite:///{tmp_path / 'c.sqlite3'}"))  # a restarted API
    v2 = again.get_visit("v1")
    assert v2 is not None and (v2.state, v2.since_unix_s) == ("waiting_for_robot", 20.0)
    r2 = again.get_robot("robot-1")
    assert r2 is not None and r2.state == "docked" and r2.since_unix_s == 5.0
    assert r2.data == {"battery_pct": 80.0, "goal": [1.0, 2.0, 0.0]}
    assert [e.seq for e in again.events()] == [1, 2, 3, 4] and again.last_seq() == 4
    assert [e.name for e in again.events(2)] == ["courier.notify", "robot.docked"]
    assert [e.seq for e in again.events(visit_id="v1")] == [1]
    assert [v.visit_id for v in again.list_visits(states=["waiting_for_robot"])] == ["v1"]
    assert again.list_visits(receiver_id="someone-else") == []
