"""The Coordination Manager on a real store, a real Redis (leases) and real planning jobs (run at once by the
queue below, as a worker would), with a vehicle played by the test: a mission goes requested -> planning ->
planned -> uploading -> active -> completed; every refusal names its field; failures say why; one lease
holder ticks a mission; an emergency raises the priority and tells the missions sharing the area."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from app.coordinator.exceptions import MissionRefused, MissionRequestInvalid, VehicleUnavailable
from app.coordinator.priorities import EMERGENCY_DECLARED_PRIORITY
from app.coordinator.requests import MissionCreate
from app.coordinator.service import CoordinationManager, Leases
from app.navigator.jobs import PLAN_TASK, REPAIR_TASK
from app.navigator.maps.repository import RiskMapRepository, StoredRiskMap
from app.navigator.runner import JobRunner
from app.navigator.uav.jobs import PlanWork, RepairWork
from app.riskmap.geometry import MapGeometry
from app.settings import MissionSettings, RedisSettings, Settings
from app.store import Store
from app.store.jobs import JobStore
from protocol import CommandAck, CommandResult

GEO = MapGeometry(rows=60, cols=80, cell_size_m=10.0, anchor_lat_deg=60.1699, anchor_lon_deg=24.9384)


def ll(row: float, col: float) -> dict[str, float]:
    lat, lon = GEO.cell_to_wgs84(row, col)
    return {"lat_deg": float(lat), "lon_deg": float(lon)}


@dataclass
class View:
    present: bool = True
    link_state: str = "connected"
    telemetry: dict[str, Any] | None = None


@dataclass
class FakeFleet:
    """The vehicle: answers commands as told, reports the telemetry the test sets."""

    views: dict[str, View] = field(default_factory=dict)
    commands: list[tuple[str, str, dict[str, Any]]] = field(default_factory=list)
    answer: dict[str, CommandAck | None] = field(default_factory=dict)
    events: list[Any] = field(default_factory=list)

    @property
    def state(self) -> FakeFleet:
        return self

    def view(self, kind: str, agent_id: str) -> View | None:
        return self.views.get(agent_id)

    def command(self, kind: str, agent_id: str, name: str, params: dict[str, Any], timeout_s: float
                ) -> CommandAck | None:
        self.commands.append((agent_id, name, params))
        if name in self.answer:
            return self.answer[name]
        return CommandAck(command_id="c", result=CommandResult.ACCEPTED, message="ok", t_unix_s=time.time())

    def record_event(self, event: Any) -> None:
        self.events.append(event)


class InlineQueue:
    """Runs plan and repair jobs at once in this process (the worker's job runner and work)."""

    def __init__(self, store: Store, settings: Settings) -> None:
        self.store, self.settings, self.sent = store, settings, []

    def check(self) -> None:
        pass

    def send_task(self, name: str, args: list[Any]) -> None:
        self.sent.append((name, args))
        runner = JobRunner(JobStore(self.store))
        work = {PLAN_TASK: PlanWork, REPAIR_TASK: RepairWork}[name].of(self.store, self.settings)
        runner.run(args[0], work)


@pytest.fixture
def world(tmp_path, redis_url):
    settings = Settings(data_dir=tmp_path, redis=RedisSettings(url=redis_url),
                        missions=MissionSettings(planner="riskastar", plan_deadline_s=10.0, lease_s=2.0))
    store = Store(settings.resolved_database_url())
    store.create_schema()
    rng = np.random.default_rng(3)
    risk = rng.uniform(1e-8, 3e-7, GEO.shape)
    risk[10:50, 40] = -1.0  # a wall the path goes around
    bands = {"no_fly": np.zeros(GEO.shape)}
    bands["no_fly"][0:8, 70:80] = 1.0
    risk[0:8, 70:80] = -1.0
    RiskMapRepository(tmp_path / "riskmaps").save(StoredRiskMap("svc-map", GEO, risk, bands,
                                                                {"elos_per_h": 1e-6}))
    fleet = FakeFleet()
    start = ll(30, 5)
    fleet.views["uav-1"] = View(telemetry={"lat_deg": start["lat_deg"], "lon_deg": start["lon_deg"],
                                           "alt_rel_m": 0.0, "armed": False, "landed": True})
    import redis

    client = redis.Redis.from_url(redis_url)
    queue = InlineQueue(store, settings)
    mgr = CoordinationManager(settings, store, fleet, queue, client, workers=2)
    yield mgr, fleet, queue
    mgr.stop()
    store.close()


def _req(**kw: Any) -> MissionCreate:
    b: dict[str, Any] = {"vehicle_id": "uav-1", "goal": ll(30, 75), "altitude_m": 40.0,
                         "mission_type": "delivery", "map_version": "svc-map"}
    b.update(kw)
    return MissionCreate.model_validate(b)


def test_a_mission_is_planned_uploaded_flown_and_completed(world):
    mgr, fleet, queue = world
    m = mgr.create(_req(), "op")
    assert m.state == "planning" and m.priority == mgr.cfg.priorities["delivery"]
    area = m.data["area"]
    assert area["geojson"]["type"] == "Polygon" and area["margin_m"] == mgr.cfg.area_margin_m
    mgr.tick(m.mission_id)  # submits the plan (run at once by the queue)
    assert queue.sent[0][0] == PLAN_TASK
    mgr.tick(m.mission_id)  # reads it: planned
    m = mgr.get(m.mission_id)
    assert m.state == "planned", m.reason
    path = m.data["plan"]["path"]
    items = m.data["items"]
    assert items[0]["command"] == 22 and items[-1]["command"] == 21  # take-off ... land
    assert abs(items[-1]["lat_deg"] - path[-1][0]) < 1e-9
    cells = [GEO.frame.wgs84_to_cell(lat, lon) for lat, lon in path]
    assert max(int(r) for r, c in cells if abs(c - 40) < 1) >= 50 or min(int(r) for r, c in cells) < 10
    mgr.tick(m.mission_id)  # uploads and starts
    m = mgr.get(m.mission_id)
    assert m.state == "active"
    names = [c[1] for c in fleet.commands]
    assert names == ["mission_upload", "mission_start"]
    assert fleet.commands[0][2]["items"] == items
    # the vehicle flies: airborne at the first waypoint, then lands at the goal
    tel = fleet.views["uav-1"].telemetry
    tel.update(armed=True, landed=False, alt_rel_m=40.0, lat_deg=path[0][0], lon_deg=path[0][1],
               t_unix_s=time.time(), mission_seq=2)
    mgr.tick(m.mission_id)
    m = mgr.get(m.mission_id)
    assert m.data["airborne"] and m.data["current_item"] == 2 and "deviation" in m.data
    tel.update(armed=False, landed=True, alt_rel_m=0.0, lat_deg=path[-1][0], lon_deg=path[-1][1],
               t_unix_s=time.time() + 1)
    mgr.tick(m.mission_id)
    m = mgr.get(m.mission_id)
    assert m.state == "completed"
    evs = [e.name for e in mgr.missions.events(m.mission_id)]
    assert evs[:2] == ["mission.requested", "mission.planning"]
    for a, b in [("mission.planned", "mission.uploading"), ("mission.uploading", "mission.active"),
                 ("mission.took_off", "mission.completed")]:
        assert evs.index(a) < evs.index(b)
    assert [e.seq for e in mgr.missions.events(m.mission_id)] == list(range(1, len(evs) + 1))
    assert len(mgr.missions.track(m.mission_id)) == 2
    # mission events are on the fleet's stream too
    assert any(e.name == "mission.completed" and e.data["mission_id"] == m.mission_id for e in fleet.events)


def test_refusals_name_their_field(world):
    mgr, fleet, _ = world
    cases = [
        (_req(mission_type="joyride"), MissionRequestInvalid, "mission_type", "unknown_mission_type"),
        (_req(planner="nope"), MissionRequestInvalid, "planner", "unknown_planner"),
        (_req(aircraft="zeppelin"), MissionRequestInvalid, "aircraft", "unknown_aircraft"),
        (_req(vehicle_id="uav-9"), VehicleUnavailable, "vehicle_id", "vehicle_unknown"),
        (_req(goal={"lat_deg": 61.0, "lon_deg": 25.0}), MissionRequestInvalid, "goal", "goal_outside_map"),
        (_req(map_version="nomap"), MissionRequestInvalid, "map_version", "unknown_map_version"),
        (_req(departure_unix_s=1000.0), MissionRequestInvalid, "departure_unix_s", "departure_in_past"),
    ]
    for req, exc, fld, code in cases:
        with pytest.raises(exc) as info:
            mgr.create(req, "op")
        assert (info.value.field, info.value.code) == (fld, code), (req, info.value)
    fleet.views["uav-1"].present = False
    with pytest.raises(VehicleUnavailable) as info:
        mgr.create(_req(), "op")
    assert info.value.code == "vehicle_offline"
    fleet.views["uav-1"].present = True
    m = mgr.create(_req(), "op")
    with pytest.raises(VehicleUnavailable) as info:
        mgr.create(_req(), "op")
    assert info.value.code == "vehicle_busy" and m.mission_id in info.value.reason
    mgr.abort(m.mission_id, "op")
    with pytest.raises(MissionRefused):
        mgr.abort(m.mission_id, "op")


def test_a_goal_in_a_no_fly_zone_fails_naming_the_layer(world):
    mgr, _, _ = world
    m = mgr.create(_req(goal=ll(3, 75)), "op")
    mgr.tick(m.mission_id)
    m = mgr.get(m.mission_id)
    assert m.state == "failed"
    assert "goal" in m.reason and "no-fly zone (layer no_fly)" in m.reason


def test_a_rejected_upload_fails_with_the_mavlink_result(world):
    mgr, fleet, _ = world
    fleet.answer["mission_upload"] = CommandAck(command_id="c", result=CommandResult.REJECTED,
                                                message="the autopilot refused the mission",
                                                t_unix_s=time.time(),
                                                data={"mavlink_result": "MAV_MISSION_NO_SPACE"})
    m = mgr.create(_req(), "op")
    for _ in range(3):
        mgr.tick(m.mission_id)
    m = mgr.get(m.mission_id)
    assert m.state == "failed" and "MAV_MISSION_NO_SPACE" in m.reason


def test_one_lease_holder_per_mission(world, redis_url):
    import redis

    client = redis.Redis.from_url(redis_url)
    a = Leases(client, "replica-a", 1.0)
    b = Leases(client, "replica-b", 1.0)
    mid = f"lease-test-{time.time_ns()}"
    assert a.hold(mid) and a.hold(mid)  # taken, renewed
    assert not b.hold(mid)
    a.release(mid)
    assert b.hold(mid) and not a.hold(mid)
    time.sleep(1.2)  # the holder stopped renewing: another takes over
    assert a.hold(mid)
    a.release(mid)


def test_emergency_raises_priority_and_tells_the_missions_sharing_the_area(world):
    mgr, fleet, _ = world
    start2 = ll(32, 6)
    fleet.views["uav-2"] = View(telemetry={"lat_deg": start2["lat_deg"], "lon_deg": start2["lon_deg"],
                                           "alt_rel_m": 0.0, "armed": False, "landed": True})
    low = mgr.create(_req(mission_type="recreational"), "op")
    high = mgr.create(_req(vehicle_id="uav-2", mission_type="inspection"), "op")
    mgr.emergency(low.mission_id, "op")
    low2, high2 = mgr.get(low.mission_id), mgr.get(high.mission_id)
    assert low2.emergency and low2.priority == EMERGENCY_DECLARED_PRIORITY
    notified = [e for e in mgr.missions.events(high.mission_id) if e.name == "mission.notified"]
    assert notified and notified[0].data["replan"] is True
    assert high2.data["replan_requested"]


def _plan(mgr: CoordinationManager, mission_id: str) -> Any:
    for _ in range(40):
        mgr.tick(mission_id)
        m = mgr.get(mission_id)
        if m.state != "planning":
            return m
    return mgr.get(mission_id)


def test_a_lower_priority_mission_keeps_its_separation_in_space_and_time(world):
    from app.coordinator.intent import timetables_conflict
    from app.coordinator.service import timetable_of

    mgr, fleet, _ = world
    start2 = ll(32, 6)  # 28 m from uav-1: the two cannot take off together
    fleet.views["uav-2"] = View(telemetry={"lat_deg": start2["lat_deg"], "lon_deg": start2["lon_deg"],
                                           "alt_rel_m": 0.0, "armed": False, "landed": True})
    high = mgr.create(_req(vehicle_id="uav-2", mission_type="public_safety", goal=ll(30, 75)), "op")
    high = _plan(mgr, high.mission_id)
    assert high.state == "planned", high.reason
    low = mgr.create(_req(mission_type="recreational", goal=ll(50, 75)), "op")
    low = _plan(mgr, low.mission_id)
    assert low.state == "planned", low.reason
    t_high, t_low = timetable_of(high.data), timetable_of(low.data)
    sep_m, sep_s = mgr.cfg.separation_m, mgr.cfg.separation_s
    assert not timetables_conflict(t_low, t_high, separation_m=sep_m, separation_s=sep_s)
    assert timetables_conflict(t_low.shifted(t_high.departure_unix_s - t_low.departure_unix_s), t_high,
                               separation_m=sep_m, separation_s=sep_s)  # taking off together would conflict
    assert t_low.departure_unix_s > t_high.departure_unix_s
    names = [e.name for e in mgr.missions.events(low.mission_id)]
    assert "mission.yielding" in names
    # the higher one is not bothered by the lower one
    assert "mission.yielding" not in [e.name for e in mgr.missions.events(high.mission_id)]


def test_a_new_higher_priority_mission_makes_a_planned_lower_one_plan_again(world):
    mgr, fleet, _ = world
    low = _plan(mgr, mgr.create(_req(mission_type="recreational",
                                     departure_unix_s=time.time() + 600), "op").mission_id)
    assert low.state == "planned"
    start2 = ll(32, 6)
    fleet.views["uav-2"] = View(telemetry={"lat_deg": start2["lat_deg"], "lon_deg": start2["lon_deg"],
                                           "alt_rel_m": 0.0, "armed": False, "landed": True})
    high = mgr.create(_req(vehicle_id="uav-2", mission_type="emergency"), "op")
    assert not mgr.get(low.mission_id).data.get("replan_requested")  # no trajectory yet: nothing to avoid
    high = _plan(mgr, high.mission_id)  # the trajectory appears: the lower one is told
    assert high.state == "planned" and high.priority > low.priority
    assert mgr.get(low.mission_id).data.get("replan_requested")
    mgr.tick(low.mission_id)
    assert mgr.get(low.mission_id).state == "planning"


def test_a_lower_mission_waits_for_the_higher_ones_to_be_planned(world):
    """Missions requested together: the lower one does not plan before the higher one has a trajectory."""
    mgr, fleet, _ = world
    start2 = ll(32, 6)
    fleet.views["uav-2"] = View(telemetry={"lat_deg": start2["lat_deg"], "lon_deg": start2["lon_deg"],
                                           "alt_rel_m": 0.0, "armed": False, "landed": True})
    high = mgr.create(_req(vehicle_id="uav-2", mission_type="public_safety"), "op")
    low = mgr.create(_req(mission_type="recreational"), "op")
    mgr.tick(low.mission_id)
    low_now = mgr.get(low.mission_id)
    assert "plan_id" not in low_now.data and low_now.data["waiting_for"] == high.mission_id
    assert [e.name for e in mgr.missions.events(low.mission_id)][-1] == "mission.waiting"
    _plan(mgr, high.mission_id)
    low_now = _plan(mgr, low.mission_id)
    assert low_now.state == "planned", low_now.reason
    assert low_now.data["timetable"]["departure_unix_s"] > mgr.get(high.mission_id).data["timetable"][
        "departure_unix_s"]
