"""The Courier service metrics (issue 11) against hand-computed values: a store with known visits and
milestone events -> the computation (:func:`app.api.metrics.read_courier_metrics`), ``/metrics`` (counters,
histograms, robots' states) and ``GET /api/v1/courier/metrics`` (the dashboard's, with ``since_unix_s``).

The visits (t0 + seconds; ready = robot.ready, start = visit.escorting, arrived = visit.arrived)::

    v1 arrived    created 0     ready 30 (and again 90: the first counts)  start 40    arrived 100
    v2 arrived    created 1000  ready 20                                   start 50    arrived 140
    v3 failed     created 2000  "no robot became available in time"
    v4 no_answer  created 3000  "the receiver did not answer in time"
    v5 cancelled  created 4000  ready 10  start 100  "paused too long"
    v6 accepted   created 5000  (walked alone)
    v7 awaiting_receiver, created 6000 (open)

wait to ready 30, 20, 10 (mean 20); wait to Start 40, 50, 100 (mean 63.33); escort 60, 90 (mean 75).
"""

from __future__ import annotations

import re
import time

import pytest

from app.api.metrics import read_courier_metrics
from app.store import Store
from app.store.courier import CourierEvent, CourierRobotRecord, CourierStore, VisitRecord
from tests.app.api.conftest import bearer

VISITS = [  # id, state, created (s after t0), reason, {milestone: s after created}
    ("v1", "arrived", 0, None, {"robot.ready": 30, "visit.escorting": 40, "visit.arrived": 100}),
    ("v2", "arrived", 1000, None, {"robot.ready": 20, "visit.escorting": 50, "visit.arrived": 140}),
    ("v3", "failed", 2000, "no robot became available in time", {}),
    ("v4", "no_answer", 3000, "the receiver did not answer in time", {}),
    ("v5", "cancelled", 4000, "paused too long", {"robot.ready": 10, "visit.escorting": 100}),
    ("v6", "accepted", 5000, None, {}),
    ("v7", "awaiting_receiver", 6000, None, {}),
]


def _fill(cs: CourierStore, t0: float) -> None:
    now = time.time()
    for vid, state, created, reason, marks in VISITS:
        ended = t0 + created + max(marks.values(), default=5)
        since = now if state == "awaiting_receiver" else ended  # the open one is not timed out meanwhile
        cs.create_visit(VisitRecord(vid, "Visitor", "ada-lindqvist", False, state, since, t0 + created,
                                    reason=reason))
        cs.add_events([CourierEvent(name, "m", visit_id=vid, robot_id="robot-1", t_unix_s=t0 + created + dt)
                       for name, dt in marks.items()])
    cs.add_events([CourierEvent("robot.ready", "again", visit_id="v1", t_unix_s=t0 + 90)])  # a requeue
    cs.add_events([CourierEvent("robot.ready", "no visit", t_unix_s=t0 + 10)])  # not a visit's
    for rid, state in (("robot-1", "docked"), ("robot-2", "escorting")):
        cs.update_robot(rid, lambda _r, rid=rid, state=state: (CourierRobotRecord(rid, state, now), []))


def test_the_metrics_of_known_visits_are_the_hand_computed_ones(tmp_path):
    s = Store(f"sqlite:///{tmp_path / 'c.sqlite3'}")
    s.create_schema()
    cs = CourierStore(s)
    t0 = 1_000_000.0
    _fill(cs, t0)
    m = read_courier_metrics(cs)
    assert (m.visits, m.open) == (7, 1)
    assert dict(m.by_outcome) == {"arrived": 2, "failed": 1, "no_answer": 1, "cancelled": 1, "accepted": 1}
    assert dict(m.by_reason) == {"no_robot": 1, "no_answer": 1, "paused_too_long": 1}
    assert sorted(m.wait_ready_s) == [10.0, 20.0, 30.0]
    assert sorted(m.wait_start_s) == [40.0, 50.0, 100.0]
    assert sorted(m.escort_s) == [60.0, 90.0]
    assert dict(m.robots) == {"robot-1": "docked", "robot-2": "escorting"}
    p = m.public()
    assert p["wait_ready"] == {"count": 3, "mean_s": 20.0} and p["escort"] == {"count": 2, "mean_s": 75.0}
    assert p["wait_start"]["mean_s"] == pytest.approx(190 / 3)
    later = read_courier_metrics(cs, since_unix_s=t0 + 3500)  # v5, v6, v7 only
    assert (later.visits, later.wait_ready_s, later.escort_s, dict(later.by_reason)) == (
        3, (10.0,), (), {"paused_too_long": 1})


def _sample(text: str, name: str) -> float:
    m = re.search(rf"^{re.escape(name)} (\S+)$", text, re.M)
    assert m, f"{name} not in /metrics"
    return float(m.group(1))


def test_metrics_text_and_the_dashboards_route_show_them(client):
    cs = CourierStore(client.app.state.store)
    t0 = time.time() - 10_000.0
    _fill(cs, t0)
    r = client.get("/metrics", headers=bearer(client.viewer))
    assert r.status_code == 200
    text = r.text
    assert _sample(text, "cloudnav_courier_visits_total") == 7
    assert _sample(text, "cloudnav_courier_visits_open") == 1
    assert _sample(text, 'cloudnav_courier_visits_ended_total{outcome="arrived"}') == 2
    assert _sample(text, 'cloudnav_courier_failures_total{reason="no_robot"}') == 1
    assert _sample(text, 'cloudnav_courier_failures_total{reason="paused_too_long"}') == 1
    assert _sample(text, 'cloudnav_courier_failures_total{reason="robot_blocked"}') == 0
    assert _sample(text, 'cloudnav_courier_wait_ready_seconds_bucket{le="15.0"}') == 1
    assert _sample(text, 'cloudnav_courier_wait_ready_seconds_bucket{le="30.0"}') == 3
    assert _sample(text, "cloudnav_courier_wait_ready_seconds_count") == 3
    assert _sample(text, "cloudnav_courier_wait_ready_seconds_sum") == 60
    assert _sample(text, "cloudnav_courier_wait_start_seconds_sum") == 190
    assert _sample(text, 'cloudnav_courier_escort_seconds_bucket{le="60.0"}') == 1
    assert _sample(text, 'cloudnav_courier_escort_seconds_bucket{le="120.0"}') == 2
    assert _sample(text, "cloudnav_courier_escort_seconds_sum") == 150
    assert _sample(text, 'cloudnav_courier_robots{state="escorting"}') == 1
    assert _sample(text, 'cloudnav_courier_robots{state="blocked"}') == 0
    r = client.get("/api/v1/courier/metrics", params={"since_unix_s": t0 + 3500},
                   headers=bearer(client.viewer))
    assert r.status_code == 200, r.text
    body = r.json()
    assert (body["visits"], body["open"], body["failures"]) == (3, 1, {"paused_too_long": 1})
    assert body["wait_ready"] == {"count": 1, "mean_s": 10.0}
    assert body["escort"] == {"count": 0, "mean_s": None}
    assert {x["robot_id"]: x["state"] for x in body["robots"]}["robot-2"] == "escorting"
    assert client.get("/api/v1/courier/metrics", params={"since_unix_s": -1},
                      headers=bearer()).json()["error"]["field"] == "query.since_unix_s"
