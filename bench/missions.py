"""Drone missions end to end (issue "Drone missions end to end"): how long a mission takes from its request to
the mission uploaded on the vehicle, how fast it is re-planned in flight, and how many active missions one
process monitors at ``missions.monitor_hz``.

1. **request -> uploaded** on the real system (API + Celery worker + Redis + Zenoh router as processes, UAS
   agents on MAVLink simulators: ``tests.integration.conftest.System``): repeated ~2 km missions on a stored
   synthetic risk map (``map_version``), and once with the risk map of the operational area built by its job
   (the default ``missions.map_sources``, Helsinki OSM: the thesis' Ch. 5 take-off and landing sites). Times
   are the mission's own event times (``GET /missions/{id}/events``) minus the client's request time, split
   into risk map / plan / upload. Baseline, side by side in the same run: the same planning request sent to
   ``POST /api/v1/plans`` (the plan job alone), so the ratio is the mission overhead (monitor ticks, checks,
   upload and start over the bus).
2. **online re-planning in flight** (Ch. 5): a population update (``PUT /riskmaps/{id}/population``) while the
   drone flies; the mission's ``last_replan`` (``repair_solve_s``, ``detected_to_uploaded_s``) against the
   thesis' 0.614 s, and the PUT -> ``mission.updated`` time (which includes building the new map version).
3. **monitoring capacity**: an in-process ``CoordinationManager`` on a real store (SQLite, and PostgreSQL at
   127.0.0.1:5432 if it answers, in a database of its own) and the real Redis, N fake vehicles reporting
   telemetry on their timetables at 1 Hz from a reporter thread; missions created with ``create()`` on a
   stored map and driven to ``active`` by ``tick()`` (plan jobs run inline, as in
   tests/app/coordinator/test_service.py). The manager's own loop then runs for a while per N: ticks/s
   against N x monitor_hz, ``stats["loop_late_s"]``, ``stats["max_tick_s"]``, p95 tick. Baseline side by side:
   the same N with a no-op ``tick`` (the loop, the mission listing, the Redis leases and the thread pool
   alone). Capacity = the largest N with ticks/s >= 0.95 N monitor_hz.

Run from the repository root (Redis must answer at --redis; nothing is written outside a temp folder)::

    .venv/bin/python bench/missions.py --quick     # ~3 min: 5 missions, 1 re-plan, N = 10, 50, 200
    .venv/bin/python bench/missions.py             # ~10 min: 10 missions, 3 re-plans, N = 10 ... 800
    .venv/bin/python bench/missions.py --only capacity --n 10,50
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
import threading
import time
import uuid
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.coordinator.requests import MissionCreate  # noqa: E402
from app.coordinator.service import CoordinationManager, timetable_of  # noqa: E402
from app.navigator.jobs import PLAN_TASK, REPAIR_TASK  # noqa: E402
from app.navigator.maps.repository import RiskMapRepository, StoredRiskMap  # noqa: E402
from app.navigator.runner import JobRunner  # noqa: E402
from app.navigator.uav.jobs import PlanWork, RepairWork  # noqa: E402
from app.riskmap.geometry import MapGeometry  # noqa: E402
from app.settings import MissionSettings, RedisSettings, Settings, StoreSettings  # noqa: E402
from app.store import Store  # noqa: E402
from app.store.jobs import JobStore  # noqa: E402
from app.store.missions import MissionEvent  # noqa: E402
from protocol import CommandAck, CommandResult  # noqa: E402

THESIS_REPAIR_S = 0.614
CH5_HOME = (60.17119, 24.93574)  # Ch. 5 take-off and landing sites (EVO risk at 50 m below the ELOS)
CH5_GOAL = {"lat_deg": 60.17837, "lon_deg": 24.95195}


def pct(xs: list[float], q: float) -> float:
    return float(np.percentile(xs, q)) if xs else float("nan")


def wait_for(pred: Any, timeout_s: float, what: str, interval_s: float = 0.05) -> Any:
    deadline = time.monotonic() + timeout_s
    last: Exception | None = None
    while time.monotonic() < deadline:
        try:
            v = pred()
            if v:
                return v
        except RuntimeError:
            raise
        except Exception as exc:  # the service may be busy
            last = exc
        time.sleep(interval_s)
    raise TimeoutError(f"timed out after {timeout_s} s waiting for {what}" + (f" ({last})" if last else ""))


# ============================================================== 1 + 2: the real system
#: the stored synthetic map of part 1: 10 m cells, 1.4 km x 2.6 km, a wall to go around
SYN = MapGeometry(rows=140, cols=260, cell_size_m=10.0, anchor_lat_deg=60.1800, anchor_lon_deg=24.9000)
SYN_ROWS = (50, 70, 90)  # the drones' home rows; home col 20, goal col 220 (2.0 km east)


def syn_ll(row: float, col: float) -> tuple[float, float]:
    lat, lon = SYN.cell_to_wgs84(row, col)
    return float(lat), float(lon)


def save_synthetic_map(data_dir: Path) -> str:
    rng = np.random.default_rng(5)
    risk = rng.uniform(1e-8, 3e-7, SYN.shape)
    risk[30:110, 120] = -1.0  # a wall across the straight line
    RiskMapRepository(data_dir / "riskmaps").save(StoredRiskMap("bench-missions-map", SYN, risk, {},
                                                                {"elos_per_h": 1e-6}))
    return "bench-missions-map"


class RealSystem:
    def __init__(self, tmp: Path, redis_url: str) -> None:
        from tests.integration.conftest import System

        self.s = System(tmp / "system", redis_url)
        self.http = self.s.http

    def mission(self, mid: str) -> dict[str, Any]:
        r = self.http.get(f"/api/v1/missions/{mid}")
        r.raise_for_status()
        out: dict[str, Any] = r.json()
        return out

    def events(self, mid: str) -> dict[str, float]:
        """name -> t_unix_s of its first occurrence."""
        out: dict[str, float] = {}
        for e in self.http.get(f"/api/v1/missions/{mid}/events").json():
            out.setdefault(e["name"], e["t_unix_s"])
        return out

    def wait_state(self, mid: str, states: set[str], timeout_s: float) -> dict[str, Any]:
        def reached() -> dict[str, Any] | None:
            m = self.mission(mid)
            if m["state"] in ("failed", "aborted") and m["state"] not in states:
                raise RuntimeError(f"mission {mid[:8]} {m['state']}: {m['reason']}")
            return m if m["state"] in states else None

        m: dict[str, Any] = wait_for(reached, timeout_s, f"mission {mid[:8]} in {states}", 0.05)
        return m

    def wait_on_ground(self, vid: str, timeout_s: float) -> None:
        def ok() -> bool:
            t = (self.s.agent("uav", vid) or {}).get("telemetry") or {}
            return bool(t) and not t.get("armed") and bool(t.get("landed", False))

        wait_for(ok, timeout_s, f"{vid} landed and disarmed", 0.2)

    def abort(self, mid: str) -> None:
        self.http.post(f"/api/v1/missions/{mid}/abort")


def mission_once(rs: RealSystem, body: dict[str, Any], timeout_s: float) -> dict[str, Any]:
    """POST a mission, wait for ``mission.uploaded``; the split from its event times."""
    t_req = time.time()
    r = rs.http.post("/api/v1/missions", json=body)
    if r.status_code != 202:
        raise RuntimeError(f"mission refused: {r.status_code} {r.text}")
    mid = r.json()["id"]
    m = rs.wait_state(mid, {"active", "completed"}, timeout_s)
    ev = rs.events(mid)
    t_up = ev["mission.uploaded"]
    t_map = ev.get("mission.riskmap_ready", ev["mission.requested"])
    plan = rs.http.get(f"/api/v1/plans/{m['plan_id']}").json()  # the mission's own plan job
    rm_job = None
    if m.get("riskmap_job"):
        j = rs.http.get(f"/api/v1/riskmaps/{m['riskmap_job']}").json()
        rm_job = j["updated_unix_s"] - j["created_unix_s"]
    return {"id": mid, "total": t_up - t_req, "riskmap": t_map - t_req, "plan": ev["mission.planned"] - t_map,
            "upload": t_up - ev["mission.planned"], "mission": m, "riskmap_job": rm_job,
            "plan_job": plan["updated_unix_s"] - plan["created_unix_s"],
            "length_m": (m["plan"]["metrics"] or {}).get("length_m")}


def plan_once(rs: RealSystem, body: dict[str, Any], timeout_s: float) -> dict[str, float]:
    """The baseline: the same planning request sent to POST /plans, until the job has succeeded."""
    t_req = time.time()
    r = rs.http.post("/api/v1/plans", json=body)
    if r.status_code != 202:
        raise RuntimeError(f"plan refused: {r.status_code} {r.text}")
    pid = r.json()["id"]

    def done() -> dict[str, Any] | None:
        p = rs.http.get(f"/api/v1/plans/{pid}").json()
        if p["status"] == "failed":
            raise RuntimeError(f"plan failed: {p['error']}")
        return p if p["status"] == "succeeded" else None

    p = wait_for(done, timeout_s, f"plan {pid[:8]}", 0.05)
    t_seen = time.time()
    return {"total": t_seen - t_req, "job": p["updated_unix_s"] - p["created_unix_s"]}


def bench_real(tmp: Path, redis_url: str, n_missions: int, n_replans: int, speedup: float,
               planner: str) -> dict[str, Any]:
    from tests.integration.test_missions import crowd_census

    rs = RealSystem(tmp, redis_url)
    s = rs.s
    out: dict[str, Any] = {"stored": [], "plans": [], "built": None, "replans": []}
    syn_ids = [f"uav-b{i}" for i in range(len(SYN_ROWS))]
    ch5_ids = ["uav-c0", "uav-c1"]
    try:
        for vid in syn_ids + ch5_ids:
            s.identity("uav", vid)  # enrolled before the router opens
        data_dir = Path(s.env["CLOUDNAV_DATA_DIR"])
        version = save_synthetic_map(data_dir)
        t0 = time.monotonic()
        s.start_api()
        s.start_worker()
        for i, (vid, row) in enumerate(zip(syn_ids, SYN_ROWS, strict=True)):
            s.start_uav(vid, 11 + i, speedup=speedup, home=syn_ll(row, 20))
        for vid in syn_ids:
            s.wait_connected("uav", vid, 60)
        print(f"  system up in {time.monotonic() - t0:.1f} s (API, worker, {len(syn_ids)} drones)",
              flush=True)
        # ---- (a) stored map, repeated; the plan baseline interleaved
        for k in range(n_missions + 1):  # the first of each is a warm-up, not counted
            i = k % len(syn_ids)
            vid, row = syn_ids[i], SYN_ROWS[i]
            lat0, lon0 = syn_ll(row, 20)
            lat1, lon1 = syn_ll(row, 220)
            goal = {"lat_deg": lat1, "lon_deg": lon1}
            rs.wait_on_ground(vid, 120)
            m = mission_once(rs, {"vehicle_id": vid, "goal": goal, "altitude_m": 30.0,
                                  "mission_type": "inspection", "map_version": version, "planner": planner},
                             120)
            rs.abort(m["id"])
            mm = m["mission"]
            p = plan_once(rs, {"map_version": version, "start": {"lat_deg": lat0, "lon_deg": lon0},
                               "goal": goal, "planner": planner, "altitude_m": 30.0,
                               "cruise_speed_mps": mm["timetable"]["cruise_speed_mps"],
                               "turn_radius_m": 20.0, "deadline_s": 20.0, "seed": 0}, 120)
            tag = "warm-up" if k == 0 else f"{k}/{n_missions}"
            print(f"  stored map {tag}: mission request->uploaded {m['total']:.2f} s "
                  f"(plan {m['plan']:.2f} [its job {m['plan_job']:.2f}], upload {m['upload']:.2f}), "
                  f"path {m['length_m']:.0f} m; "
                  f"plan job alone {p['total']:.2f} s", flush=True)
            if k:
                out["stored"].append(m)
                out["plans"].append(p)
        for vid in syn_ids:
            s.procs[f"agent-{vid}"].stop()
            s.procs[f"sim-{vid}"].stop()
        # ---- (b) the risk map of the area built by its job (Helsinki OSM), then re-plans in flight
        for i, vid in enumerate(ch5_ids):
            s.start_uav(vid, 21 + i, speedup=speedup, home=CH5_HOME)
        for vid in ch5_ids:
            s.wait_connected("uav", vid, 60)
        body = {"vehicle_id": ch5_ids[0], "goal": CH5_GOAL, "altitude_m": 50.0, "mission_type": "delivery",
                "aircraft": "evo", "planner": "riskrrtx"}
        m = mission_once(rs, body, 300)
        out["built"] = m
        print(f"  built map: mission request->uploaded {m['total']:.2f} s (risk map {m['riskmap']:.2f} "
              f"[its job {m['riskmap_job']:.2f}], plan {m['plan']:.2f} [its job {m['plan_job']:.2f}], "
              f"upload {m['upload']:.2f}), path {m['length_m']:.0f} m", flush=True)
        mid, map_version = m["id"], m["mission"]["map_version"]
        home = {"lat_deg": CH5_HOME[0], "lon_deg": CH5_HOME[1]}
        p = plan_once(rs, {"map_version": map_version, "start": home,
                           "goal": CH5_GOAL, "planner": "riskrrtx", "altitude_m": 50.0,
                           "cruise_speed_mps": m["mission"]["timetable"]["cruise_speed_mps"],
                           "turn_radius_m": 20.0, "deadline_s": 20.0}, 120)
        out["built_plan"] = p
        for k in range(n_replans):
            vid = ch5_ids[k % 2]
            if k:  # a new mission on the newest map version (no newer one yet)
                rs.wait_on_ground(vid, 180)
                m = mission_once(rs, {**body, "vehicle_id": vid, "map_version": map_version}, 180)
                mid = m["id"]
            active = m["mission"]
            wait_for(lambda mid=mid: (rs.mission(mid).get("current_item") or 0) >= 3, 120,
                     "the drone past its first waypoints", 0.2)
            t_put = time.time()
            upd = rs.http.put(f"/api/v1/riskmaps/{map_version}/population",
                              json={"kind": "census",
                                    "geojson": crowd_census(active["operational_area"]["bbox"],
                                                            active["plan"]["path"])})
            if upd.status_code not in (200, 202):
                raise RuntimeError(f"population update refused: {upd.status_code} {upd.text}")
            new_version = upd.json()["id"]

            def updated(mid: str = mid) -> dict[str, Any] | None:
                mm = rs.mission(mid)
                if mm["state"] != "active":
                    raise RuntimeError(f"mission {mm['state']}: {mm['reason']}")
                return mm if (mm["plan"] or {}).get("revision", 0) >= 1 else None

            mm = wait_for(updated, 120, "the updated mission uploaded in flight", 0.05)
            ev = rs.events(mid)
            rp = {**mm["last_replan"], "put_to_updated_s": ev["mission.updated"] - t_put,
                  "put_to_replanning_s": ev["mission.replanning"] - t_put}
            out["replans"].append(rp)
            print(f"  re-plan {k + 1}/{n_replans}: repair {rp['repair_solve_s']:.3f} s, change seen -> "
                  f"uploaded {rp['detected_to_uploaded_s']:.2f} s, PUT -> updated "
                  f"{rp['put_to_updated_s']:.2f} s",
                  flush=True)
            rs.abort(mid)
            map_version = new_version
        return out
    except BaseException:
        for proc in s.procs.values():
            print(f"----- {proc.name} -----\n{proc.tail(15)}")
        raise
    finally:
        s.shutdown()


def print_real(r: dict[str, Any]) -> None:
    st, pl = r["stored"], r["plans"]
    tot = [m["total"] for m in st]
    base = [p["total"] for p in pl]
    print(f"\n== 1. request -> mission.uploaded on the real system ({len(st)} missions per row; "
          "p50 / p95 s) ==")
    print("| missions | path m | request->uploaded p50 | p95 | risk map p50 [its job] | plan p50 [its job] | "
          "upload p50 | plan job alone (POST /plans) p50 | p95 | ratio p50 mission/plan |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    if st:
        print(f"| stored synthetic map, 2.0 km straight | {pct([m['length_m'] for m in st], 50):.0f} | "
              f"{pct(tot, 50):.2f} | {pct(tot, 95):.2f} | - | {pct([m['plan'] for m in st], 50):.2f} "
              f"[{pct([m['plan_job'] for m in st], 50):.2f}] | "
              f"{pct([m['upload'] for m in st], 50):.2f} | {pct(base, 50):.2f} | {pct(base, 95):.2f} | "
              f"{pct(tot, 50) / pct(base, 50):.1f}x |")
    b = r.get("built")
    if b:
        bp = r["built_plan"]
        print(f"| area map built by its job (Helsinki OSM, Ch. 5 sites, 1 run) | {b['length_m']:.0f} | "
              f"{b['total']:.2f} | - | {b['riskmap']:.2f} [{b['riskmap_job']:.2f}] | {b['plan']:.2f} "
              f"[{b['plan_job']:.2f}] | {b['upload']:.2f} | "
              f"{bp['total']:.2f} | - | {b['total'] / bp['total']:.1f}x (without the risk map: "
              f"{(b['plan'] + b['upload']) / bp['total']:.1f}x) |")
    print("  request->uploaded: POST /missions (client clock) to the mission.uploaded event; risk map: to "
          "mission.riskmap_ready; plan: to mission.planned (submitted and read at 1 Hz monitor ticks; "
          "[its job]: the plan job's own created->updated); upload: mission.planned to mission.uploaded "
          "(the next tick, MAVLink upload with verify, mission start). Baseline: POST /plans with the same "
          "request, polled every 50 ms until succeeded.")
    rp = r["replans"]
    if rp:
        print(f"\n== 2. online re-planning in flight after a population update ({len(rp)} runs) ==")
        print("| run | repair_solve_s | detected_to_ready_s | detected_to_uploaded_s | PUT -> replanning s | "
              "PUT -> mission.updated s | repair / thesis 0.614 s |")
        print("|---|---|---|---|---|---|---|")
        for i, x in enumerate(rp):
            print(f"| {i + 1} | {x['repair_solve_s']:.3f} | {x['detected_to_ready_s']:.2f} | "
                  f"{x['detected_to_uploaded_s']:.2f} | {x['put_to_replanning_s']:.2f} | "
                  f"{x['put_to_updated_s']:.2f} | {x['repair_solve_s'] / THESIS_REPAIR_S:.2f} |")
        print("  repair_solve_s: riskRRT^X's online repair (the repair job's solve time); detected_to_*: "
              "from "
              "the tick that saw the new map version to the repair ready / the updated mission uploaded and "
              "started; PUT -> *: from the population update, which first builds the new map version (a "
              "risk-map job), to the mission.replanning / mission.updated events.")


# ============================================================== 3: monitoring capacity
#: part 3's vehicles: on a grid 1 km apart (no two operational areas overlap), each with a small stored map of
#: its own (16 x 24 cells of 50 m), so that creating the missions does not save the planner state of one big
#: map each time
CAP_LAT0, CAP_LON0 = 60.40, 24.50
CAP_PER_ROW = 30
CAP_CELL_M = 50.0


def cap_site(k: int) -> tuple[float, float]:
    """Vehicle ``k``'s home (lat, lon): 1 km apart on a grid of ``CAP_PER_ROW`` columns."""
    r, c = divmod(k, CAP_PER_ROW)
    return (CAP_LAT0 - r * 1000.0 / 111_195.0,
            CAP_LON0 + c * 1000.0 / (111_195.0 * math.cos(math.radians(CAP_LAT0))))


class View:
    __slots__ = ("link_state", "present", "telemetry")

    def __init__(self, telemetry: dict[str, Any]) -> None:
        self.present, self.link_state, self.telemetry = True, "connected", telemetry


class StubFleet:
    """The vehicles: every command acknowledged at once; views read by the manager."""

    def __init__(self) -> None:
        self.views: dict[str, View] = {}

    @property
    def state(self) -> StubFleet:
        return self

    def view(self, kind: str, agent_id: str) -> View | None:
        return self.views.get(agent_id)

    def command(self, kind: str, agent_id: str, name: str, params: dict[str, Any], timeout_s: float
                ) -> CommandAck:
        return CommandAck(command_id="c", result=CommandResult.ACCEPTED, message="ok", t_unix_s=time.time())

    def record_event(self, event: Any) -> None:
        pass


class InlineQueue:
    """Runs plan and repair jobs at once in this process (the worker's runner and work)."""

    def __init__(self, store: Store, settings: Settings) -> None:
        self.store, self.settings = store, settings

    def check(self) -> None:
        pass

    def send_task(self, name: str, args: list[Any]) -> None:
        kinds: dict[str, Any] = {PLAN_TASK: PlanWork, REPAIR_TASK: RepairWork}
        work = kinds[name].of(self.store, self.settings)
        JobRunner(JobStore(self.store)).run(args[0], work)


class Reporter(threading.Thread):
    """Each flying vehicle reports its telemetry once a second: where its timetable expects it, airborne."""

    def __init__(self, fleet: StubFleet) -> None:
        super().__init__(name="telemetry", daemon=True)
        self.fleet = fleet
        self.flying: dict[str, Any] = {}  # vehicle -> Timetable
        self.stop_ev = threading.Event()

    def report(self, vid: str, now: float) -> None:
        tt = self.flying[vid]
        lat, lon, _ = tt.expected_at(now)
        self.fleet.views[vid].telemetry = {"t_unix_s": now, "lat_deg": lat, "lon_deg": lon,
                                           "alt_rel_m": tt.altitude_m, "armed": True, "landed": False,
                                           "mission_seq": 1}

    def run(self) -> None:
        while not self.stop_ev.wait(1.0):
            now = time.time()
            for vid in list(self.flying):
                self.report(vid, now)


class CapacityWorld:
    def __init__(self, tmp: Path, redis_url: str, database_url: str | None, templates: int) -> None:
        tmp.mkdir(parents=True, exist_ok=True)
        self.templates = templates
        self.made: list[Any] = []
        self.settings = Settings(
            data_dir=tmp, redis=RedisSettings(url=redis_url), store=StoreSettings(database_url=database_url),
            missions=MissionSettings(planner="riskastar", plan_deadline_s=10.0, area_margin_m=200.0))
        self.store = Store(self.settings.resolved_database_url())
        self.store.create_schema()
        self.repo = RiskMapRepository(tmp / "riskmaps")
        self.rng = np.random.default_rng(1)
        import redis

        self.redis = redis.Redis.from_url(redis_url)
        self.fleet = StubFleet()
        self.reporter = Reporter(self.fleet)
        self.reporter.start()
        self.queue = InlineQueue(self.store, self.settings)
        self.setup_mgr = CoordinationManager(self.settings, self.store, self.fleet, self.queue, self.redis,
                                             owner=f"bench-setup-{uuid.uuid4().hex[:8]}", workers=1)
        self.n = 0

    def add_missions(self, n_total: int) -> float:
        """Missions up to ``n_total``, each ``active``; the seconds it took. The first ``self.templates`` are
        requested with ``create()`` and driven to ``active`` by ``tick()`` (plan jobs run inline), each
        vehicle with its own site and map; the rest are copies of those records (new mission and vehicle ids,
        the template's plan, timetable and area), because creating each through ``create()`` costs O(N)
        (every request lists the open missions to notify those sharing its area) and would dominate the
        bench. A copy's monitoring tick does the same work as its template's."""
        t0 = time.monotonic()
        while self.n < n_total:
            k = self.n
            vid = f"cap-{uuid.uuid4().hex[:8]}-{k}"
            if k >= self.templates:
                t = self.made[k % self.templates]
                now = time.time()
                rec = replace(t, mission_id=uuid.uuid4().hex, vehicle_id=vid, created_unix_s=now,
                              updated_unix_s=now)
                copied = MissionEvent("mission.requested", f"bench copy of mission {t.mission_id[:8]}",
                                      "info", {})
                self.setup_mgr.missions.create(rec, [copied])
                self.fleet.views[vid] = View(dict(self.fleet.views[t.vehicle_id].telemetry or {}))
                self.reporter.flying[vid] = timetable_of(t.data)
                self.n += 1
                continue
            lat, lon = cap_site(k)
            geo = MapGeometry(rows=16, cols=24, cell_size_m=CAP_CELL_M, anchor_lat_deg=lat,
                              anchor_lon_deg=lon)
            self.repo.save(StoredRiskMap(f"cap-map-{k}", geo, self.rng.uniform(1e-8, 3e-7, geo.shape), {},
                                         {"elos_per_h": 1e-6}))
            lat0, lon0 = geo.cell_to_wgs84(8, 4)
            lat1, lon1 = geo.cell_to_wgs84(8, 12)  # 400 m east
            self.fleet.views[vid] = View({"lat_deg": float(lat0), "lon_deg": float(lon0), "alt_rel_m": 0.0,
                                          "armed": False, "landed": True, "t_unix_s": time.time()})
            req = MissionCreate.model_validate({
                "vehicle_id": vid, "goal": {"lat_deg": float(lat1), "lon_deg": float(lon1)},
                "altitude_m": 40.0,
                "mission_type": "inspection", "map_version": f"cap-map-{k}", "cruise_speed_mps": 0.5})
            m = self.setup_mgr.create(req, "bench")
            for _ in range(6):
                self.setup_mgr.tick(m.mission_id)
                m = self.setup_mgr.get(m.mission_id)
                if m.state not in ("planning", "planned", "uploading"):
                    break
            if m.state != "active":
                raise RuntimeError(f"capacity mission {k} is {m.state}: {m.reason}")
            self.reporter.flying[vid] = timetable_of(m.data)
            self.reporter.report(vid, time.time())
            self.setup_mgr.tick(m.mission_id)  # its first tick in flight (took off), not in the measured runs
            m = self.setup_mgr.get(m.mission_id)
            if not m.data.get("airborne"):
                raise RuntimeError(f"capacity mission {k} did not take off")
            self.made.append(m)
            self.n += 1
        return time.monotonic() - t0

    def run(self, seconds: float, noop: bool) -> dict[str, float]:
        """The manager's own monitoring loop for ``seconds``, as the API runs it (8 tick threads)."""
        mgr = CoordinationManager(self.settings, self.store, self.fleet, self.queue, self.redis,
                                  owner=f"bench-{uuid.uuid4().hex[:8]}")
        times: list[float] = []
        real_tick = mgr.tick

        def timed(mission_id: str) -> None:
            t0 = time.perf_counter()
            if not noop:
                real_tick(mission_id)
            times.append(time.perf_counter() - t0)

        mgr.tick = timed  # type: ignore[method-assign]
        late: list[float] = []
        mgr.start()
        time.sleep(2.0)  # warm-up: the leases are taken, the first cycles run
        t0, n0, k0 = time.monotonic(), mgr.stats["ticks"], len(times)
        mgr.stats["max_tick_s"] = 0.0
        end = t0 + seconds
        while time.monotonic() < end:
            time.sleep(0.25)
            late.append(mgr.stats["loop_late_s"])
        elapsed, ticks = time.monotonic() - t0, mgr.stats["ticks"] - n0
        sample = times[k0:]
        max_tick = mgr.stats["max_tick_s"]
        mgr.stop()
        for mid in [m.mission_id for m in mgr.list(10_000, active_only=True)]:
            mgr.leases.release(mid)
        return {"ticks_per_s": ticks / elapsed, "late_max_s": max(late, default=0.0),
                "late_p50_s": pct(late, 50), "max_tick_s": max_tick, "p95_tick_s": pct(sample, 95),
                "p50_tick_s": pct(sample, 50), "missions": mgr.stats["missions"]}

    def close(self) -> None:
        self.reporter.stop_ev.set()
        self.setup_mgr.stop()
        self.store.close()


def postgres_url() -> str | None:
    """A fresh database on the local PostgreSQL (trust auth), or None if it does not answer."""
    try:
        import psycopg

        name = f"bench_missions_{uuid.uuid4().hex[:8]}"
        with psycopg.connect("host=127.0.0.1 port=5432 user=postgres dbname=test", connect_timeout=3,
                             autocommit=True) as c:
            c.execute(f'CREATE DATABASE "{name}"')
        return f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}"
    except Exception as exc:
        print(f"  PostgreSQL not used: {exc}")
        return None


def drop_postgres(url: str) -> None:
    import psycopg

    name = url.rsplit("/", 1)[1]
    try:
        with psycopg.connect("host=127.0.0.1 port=5432 user=postgres dbname=test", connect_timeout=3,
                             autocommit=True) as c:
            c.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
    except Exception as exc:
        print(f"  (database {name} not dropped: {exc})")


def bench_capacity(tmp: Path, redis_url: str, ns: list[int], seconds: float, base_seconds: float,
                   stores: list[str], templates: int) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for kind in stores:
        url = None
        if kind == "postgresql":
            url = postgres_url()
            if url is None:
                continue
        world = CapacityWorld(tmp / f"cap-{kind}", redis_url, url, templates)
        try:
            hz = world.settings.missions.monitor_hz
            for n in ns:
                setup_s = world.add_missions(n)
                real = world.run(seconds, noop=False)
                noop = world.run(base_seconds, noop=True)
                row = {"store": kind, "n": n, "offered": n * hz, "setup_s": setup_s, "real": real,
                       "noop": noop, "ok": real["ticks_per_s"] >= 0.95 * n * hz}
                rows.append(row)
                print(f"  {kind} N={n}: {real['ticks_per_s']:.1f} ticks/s of {n * hz:.0f} (no-op tick "
                      f"{noop['ticks_per_s']:.1f}); p95 tick {1e3 * real['p95_tick_s']:.1f} ms; "
                      f"setup {setup_s:.1f} s", flush=True)
        finally:
            world.close()
            if url:
                drop_postgres(url)
    return rows


def print_capacity(rows: list[dict[str, Any]], seconds: float, base_seconds: float) -> None:
    print(f"\n== 3. monitoring capacity: one CoordinationManager loop at monitor_hz = 1 (8 tick threads), "
          f"{seconds:g} s per N; baseline the same loop with a no-op tick ({base_seconds:g} s) ==")
    print("| store | N | offered ticks/s | ticks/s | no-op ticks/s | ratio real/no-op | loop_late_s max | "
          "no-op loop_late_s max | max_tick_s | p50 tick ms | p95 tick ms | no-op p95 tick ms | "
          ">= 0.95 N hz |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        a, b = r["real"], r["noop"]
        print(f"| {r['store']} | {r['n']} | {r['offered']:.0f} | {a['ticks_per_s']:.1f} | "
              f"{b['ticks_per_s']:.1f} | "
              f"{a['ticks_per_s'] / max(b['ticks_per_s'], 1e-9):.2f} | {a['late_max_s']:.2f} | "
              f"{b['late_max_s']:.2f} | {a['max_tick_s']:.3f} | {1e3 * a['p50_tick_s']:.1f} | "
              f"{1e3 * a['p95_tick_s']:.1f} | {1e3 * b['p95_tick_s']:.3f} | {'yes' if r['ok'] else 'NO'} |")
    print("  ticks/s: mission ticks completed per second in the window (offered = N x monitor_hz); a mission "
          "whose last tick still runs is skipped by the loop, so falling behind shows in ticks/s, while "
          "loop_late_s (how late each loop cycle starts) stays small until listing the missions and taking "
          "their leases no longer fits the period. Tick times are wall times in the 8 tick threads (GIL and "
          "store contention included); the no-op baseline keeps the loop, the listing, the Redis leases, the "
          "pool and the after-tick read.")
    for kind in dict.fromkeys(r["store"] for r in rows):
        ok = [r["n"] for r in rows if r["store"] == kind and r["ok"]]
        bad = [r["n"] for r in rows if r["store"] == kind and not r["ok"]]
        first_bad = min(bad) if bad else None
        cap = max([n for n in ok if first_bad is None or n < first_bad], default=0)
        peak = max(r["real"]["ticks_per_s"] for r in rows if r["store"] == kind)
        print(f"  capacity ({kind}): {cap} active missions at 1 Hz"
              + (f" (falls behind at N = {first_bad})" if first_bad
                 else " (did not fall behind up to the largest N)")
              + f"; highest throughput at any N: {peak:.1f} ticks/s (the ceiling of missions monitored at "
              "1 Hz)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="~3 minutes instead of ~10")
    ap.add_argument("--only", choices=("real", "capacity"), default=None)
    ap.add_argument("--redis", default=os.environ.get("CLOUDNAV_REDIS_URL", "redis://127.0.0.1:6379/14"))
    ap.add_argument("--missions", type=int, default=None,
                    help="missions per stored-map row (default 10, 5 quick)")
    ap.add_argument("--replans", type=int, default=None, help="in-flight re-plans (default 3, 1 quick)")
    ap.add_argument("--planner", default="riskastar", help="planner of the stored-map missions")
    ap.add_argument("--speedup", type=float, default=2.0,
                    help="simulator time speed-up (at 5 a loaded machine may build the new map version "
                         "only after the flight to re-plan has landed)")
    ap.add_argument("--n", default=None, help="capacity: comma-separated N (default 10,50,100,200,400,800)")
    ap.add_argument("--seconds", type=float, default=None,
                    help="capacity: seconds per N (default 20, 6 quick)")
    ap.add_argument("--stores", default="sqlite,postgresql")
    ap.add_argument("--templates", type=int, default=None,
                    help="capacity: missions requested through create() (the rest are copies of them); "
                         "default 50, 20 quick")
    args = ap.parse_args()
    from cloudnav.services import redis_answers

    if not redis_answers(args.redis):
        ap.error(f"Redis does not answer at {args.redis}")
    n_missions = args.missions or (5 if args.quick else 10)
    n_replans = args.replans if args.replans is not None else (1 if args.quick else 3)
    ns = [int(x) for x in (args.n or ("10,50,200" if args.quick else "10,50,100,200,400,800")).split(",")]
    seconds = args.seconds or (6.0 if args.quick else 20.0)
    templates = args.templates or (20 if args.quick else 50)
    base_seconds = max(4.0, seconds / 2)
    tmp = Path(tempfile.mkdtemp(prefix="cloudnav-bench-missions-"))
    t0, load0 = time.monotonic(), os.getloadavg()[0]
    real: dict[str, Any] | None = None
    cap: list[dict[str, Any]] = []
    try:
        if args.only in (None, "real"):
            print(f"== real system: {n_missions} stored-map missions (+1 warm-up), 1 built map, {n_replans} "
                  f"re-plans; simulators x{args.speedup:g} ==", flush=True)
            real = bench_real(tmp, args.redis, n_missions, n_replans, args.speedup, args.planner)
        if args.only in (None, "capacity"):
            print(f"== monitoring capacity: N = {ns} ==", flush=True)
            cap = bench_capacity(tmp, args.redis, ns, seconds, base_seconds, args.stores.split(","),
                                 templates)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if real:
        print_real(real)
    if cap:
        print_capacity(cap, seconds, base_seconds)
    print(f"\ntotal {time.monotonic() - t0:.0f} s ({os.cpu_count()} CPUs; load average at the end "
          f"{os.getloadavg()[0]:.1f}, at the start {load0:.1f}: other processes share the machine)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
