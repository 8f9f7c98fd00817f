"""The Coordination Manager (thesis §2.2.1, SPEC §4): it takes mission requests, assigns each an operational
area and a priority, drives each mission through its state machine with the mission's Navigation Manager
(:mod:`app.navigator.uav.missions`), uploads and starts it through the vehicle's agent, and monitors every
active mission at a fixed rate against its timetable.

State lives in the store (:class:`~app.store.missions.MissionStore`) and Redis, not in this process: each
tick of a mission runs under a lease in Redis (``cloudnav:mission:lease:<id>``, ``SET NX PX`` renewed by its
holder), so with several API replicas exactly one monitors a mission, and when the holder stops another
takes over after ``missions.lease_s``. An API restart resumes monitoring of active missions the same way.

A tick never waits for a job: it submits risk-map, plan and repair jobs to the workers and reads their state
at the next tick. Commands to a vehicle (upload, start, return) wait for the agent's acknowledgement, with the
time-outs of the settings, in the tick's own thread.
"""

from __future__ import annotations

import collections
import functools
import logging
import math
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any, Protocol

import numpy as np

from app.coordinator.areas import OperationalArea, local_frame, operational_area, wgs84_to_xy
from app.coordinator.exceptions import (
    MissionNotFound,
    MissionRefused,
    MissionRequestInvalid,
    VehicleUnavailable,
)
from app.coordinator.intent import timetables_conflict
from app.coordinator.listeners import Listeners, LoopThread
from app.coordinator.machine import TERMINAL, MissionState, check_transition
from app.coordinator.priorities import EMERGENCY_DECLARED_PRIORITY, UnknownMissionType, priority_of
from app.coordinator.requests import MissionCreate
from app.coordinator.timetable import Timetable, Tolerances, off_schedule
from app.navigation import PlannerRegistry, default_registry
from app.navigator.jobs import JobQueue
from app.navigator.maps.exceptions import InvalidJobRequest
from app.navigator.uav import missions as nav
from app.navigator.uav.exceptions import PlanRequestInvalid
from app.navigator.uav.requests import LatLon, PlanCreate
from app.settings import Settings
from app.store import Store
from app.store.missions import MissionEvent, MissionRecord, MissionStore
from protocol import CommandAck, CommandResult, Event, Severity

__all__ = ["CoordinationManager", "FleetPort", "Leases", "MissionListener", "timetable_of"]

log = logging.getLogger(__name__)

S = MissionState
#: the vehicle may be unreachable this long before its mission is failed as "link lost"
LOST_FAIL_S = 120.0
#: a landing this close to the goal completes the mission (farther: failed, landed elsewhere)
GOAL_TOLERANCE_M = 30.0
#: a vehicle off its plan is back on it only within this share of the tolerances (no flapping)
BACK_FRACTION = 0.7
#: the missions sharing an area are told of a vehicle off its plan at most this often (s)
NOTIFY_MIN_INTERVAL_S = 30.0
#: a lower-priority departure is pushed back in steps of this while it would conflict (s)
YIELD_STEP_S = 10.0
#: non-terminal states in which the vehicle may be airborne under the mission
_FLYING = (S.UPLOADING, S.ACTIVE)

MissionListener = Callable[[str, dict[str, Any]], None]


class FleetPort(Protocol):
    """What the Coordination Manager needs of the fleet (:class:`app.fleet.service.FleetService`)."""

    state: Any  # FleetState: .view(kind, id) -> AgentView | None

    def command(self, kind: str, agent_id: str, name: str, params: dict[str, Any], timeout_s: float
                ) -> CommandAck | None: ...

    def record_event(self, event: Event) -> None: ...


class _Redis(Protocol):
    def set(self, name: str, value: str, nx: bool = ..., px: int = ...) -> Any: ...
    def eval(self, script: str, numkeys: int, *keys_and_args: Any) -> Any: ...


_RENEW = """
if redis.call('get', KEYS[1]) == ARGV[1] then
  return redis.call('pexpire', KEYS[1], ARGV[2])
end
return 0
"""
_RELEASE = """
if redis.call('get', KEYS[1]) == ARGV[1] then
  return redis.call('del', KEYS[1])
end
return 0
"""


class Leases:
    """One holder per mission across processes: a Redis key per mission, set if absent, renewed only by its
    holder (compare-and-expire in one script), released by its holder."""

    PREFIX = "cloudnav:mission:lease:"

    def __init__(self, redis: _Redis, owner: str, ttl_s: float) -> None:
        self.redis = redis
        self.owner = owner
        self.ttl_ms = max(1, int(ttl_s * 1000))

    def hold(self, mission_id: str) -> bool:
        """Take or renew the lease of ``mission_id``; False if another process holds it (or Redis is away)."""
        key = self.PREFIX + mission_id
        try:
            if self.redis.set(key, self.owner, nx=True, px=self.ttl_ms):
                return True
            return bool(self.redis.eval(_RENEW, 1, key, self.owner, self.ttl_ms))
        except Exception as exc:  # no Redis: nobody can prove they hold it, so nobody ticks
            log.warning("mission lease of %s not taken: %s", mission_id, exc)
            return False

    def release(self, mission_id: str) -> None:
        try:
            self.redis.eval(_RELEASE, 1, self.PREFIX + mission_id, self.owner)
        except Exception:
            pass


def _ev(name: str, message: str, severity: str = "info", **data: Any) -> MissionEvent:
    return MissionEvent(name, message, severity, data)


def _to(m: MissionRecord, new: MissionState, reason: str | None = None, **data: Any
        ) -> tuple[MissionRecord, MissionEvent]:
    """The record moved to ``new`` (checked by the state machine) and its ``mission.<state>`` event."""
    check_transition(MissionState(m.state), new)
    msg = {S.PLANNING: "planning", S.PLANNED: "planned", S.UPLOADING: "uploading the mission to the vehicle",
           S.ACTIVE: "flying", S.COMPLETED: "completed: landed at the goal",
           S.ABORTED: "aborted", S.FAILED: "failed"}.get(new, new.value)
    if reason:
        msg = f"{msg}: {reason}"
    sev = "critical" if new is S.FAILED else ("warning" if new is S.ABORTED else "info")
    rec = replace(m, state=new.value, reason=reason if new in (S.FAILED, S.ABORTED) else m.reason)
    return rec.with_data(**data), _ev(f"mission.{new.value}", msg, sev, state=new.value)


def _latlon(p: Sequence[float]) -> tuple[float, float]:
    return float(p[0]), float(p[1])


class CoordinationManager:
    """Missions: requests, state machine, monitoring. Thread-safe; one per API process."""

    def __init__(self, settings: Settings, store: Store, fleet: FleetPort, queue: JobQueue, redis: _Redis,
                 *, registry: PlannerRegistry | None = None, owner: str | None = None,
                 workers: int = 8) -> None:
        self.settings = settings
        self.cfg = settings.missions
        self.store = store
        self.missions = MissionStore(store)
        self.fleet = fleet
        self.queue = queue
        self.registry = registry or default_registry()
        self.leases = Leases(redis, owner or f"coordinator-{uuid.uuid4().hex[:12]}", self.cfg.lease_s)
        self.tolerances = Tolerances(along_track_m=self.cfg.along_track_m,
                                     cross_track_m=self.cfg.cross_track_m)
        self.back_tolerances = Tolerances(along_track_m=BACK_FRACTION * self.cfg.along_track_m,
                                          cross_track_m=BACK_FRACTION * self.cfg.cross_track_m)
        self._loop = LoopThread("mission-monitor", 1.0 / self.cfg.monitor_hz, self.tick_all, workers=workers,
                                thread_name_prefix="mission-tick", on_late=self._late)
        self._listeners: Listeners[[str, dict[str, Any]]] = Listeners("mission")
        #: monitoring figures: ticks run, the longest tick, how late the last loop started (s)
        self.stats: dict[str, float] = {"ticks": 0, "max_tick_s": 0.0, "loop_late_s": 0.0, "missions": 0}

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        self._loop.start()

    def stop(self) -> None:
        self._loop.stop()

    def add_listener(self, listener: MissionListener) -> None:
        self._listeners.add(listener)

    def remove_listener(self, listener: MissionListener) -> None:
        self._listeners.remove(listener)

    # ------------------------------------------------------------------ reads
    def get(self, mission_id: str) -> MissionRecord:
        m = self.missions.get(mission_id) if len(mission_id) <= 32 else None
        if m is None:
            raise MissionNotFound(f"no mission with id '{mission_id}'", field="mission_id")
        return m

    def list(self, limit: int = 100, *, active_only: bool = False) -> list[MissionRecord]:
        states = [s.value for s in S if s not in TERMINAL] if active_only else None
        return self.missions.list(limit, states=states)

    # ------------------------------------------------------------------ requests
    def create(self, req: MissionCreate, owner: str) -> MissionRecord:
        """Check a request, assign its operational area and priority, submit the risk map of its area and
        record the mission (state ``planning``). Raises :class:`MissionRequestInvalid` (422, naming the field)
        or :class:`VehicleUnavailable` (409)."""
        try:
            priority = priority_of(req.mission_type, self.cfg.priorities)
        except UnknownMissionType as exc:
            raise MissionRequestInvalid(
                f"unknown mission type {req.mission_type!r}; known: {', '.join(sorted(exc.known))}",
                field="mission_type", code="unknown_mission_type") from None
        planner = req.planner or self.cfg.planner
        if planner not in self.registry.names():
            raise MissionRequestInvalid(f"unknown planner {planner!r}; registered: "
                                        f"{', '.join(self.registry.names())}", field="planner",
                                        code="unknown_planner")
        aircraft = req.aircraft or self.cfg.aircraft
        self._check_aircraft(aircraft, "aircraft" if req.aircraft else "missions.aircraft")
        if req.departure_unix_s is not None and req.departure_unix_s < time.time() - 60:
            raise MissionRequestInvalid("departure is in the past", field="departure_unix_s",
                                        code="departure_in_past")
        start = self._start_of(req)
        goal = (req.goal.lat_deg, req.goal.lon_deg)
        area = operational_area(start, goal, self.cfg.area_margin_m)
        mission_id = uuid.uuid4().hex
        data: dict[str, Any] = {
            "start": list(start), "goal": list(goal), "planner": planner, "aircraft": aircraft,
            "area": _area_public(area), "revision": 0,
            "cruise_speed_mps": req.cruise_speed_mps or self.cfg.cruise_speed_mps,
        }
        if req.map_version is not None:
            self._check_map(req.map_version, start, goal)
            data["map_version"] = req.map_version
        else:
            body = nav.riskmap_body(area.bbox_lonlat, aircraft=aircraft, altitude_m=req.altitude_m,
                                    settings=self.settings, label=f"mission {mission_id[:8]} area")
            try:
                data["riskmap_job"] = nav.submit_riskmap(self.store, self.settings, self.queue, body)
            except InvalidJobRequest as exc:
                raise MissionRequestInvalid(
                    f"the risk map of the operational area cannot be built: {exc.reason} "
                    f"(risk-map field {exc.field})", field="goal", code="area_not_mappable") from None
        now = time.time()
        rec = MissionRecord(mission_id, req.vehicle_id, S.REQUESTED.value, req.mission_type, priority,
                            req.model_dump(mode="json"), now, now, owner=owner, data=data)
        rec2, planning = _to(rec, S.PLANNING)
        requested = _ev("mission.requested",
                        f"{req.mission_type} mission for {req.vehicle_id} requested by {owner}: priority "
                        f"{priority}, operational area {area.area_m2 / 1e6:.2f} km²",
                        priority=priority, vehicle_id=req.vehicle_id)
        rec2 = self.missions.create(rec2, [requested, planning])
        for e in self.missions.events(mission_id):
            self._announce(rec2, e)
        return rec2

    def abort(self, mission_id: str, actor: str) -> MissionRecord:
        """Abort: a vehicle flying the mission is sent home (return to launch); the mission ends
        ``aborted``."""
        m = self.get(mission_id)
        if MissionState(m.state) in TERMINAL:
            raise MissionRefused(f"mission '{mission_id}' is already {m.state}", field="mission_id")
        note = ""
        if MissionState(m.state) in _FLYING:
            ack = self._command(m.vehicle_id, "return", {}, self.settings.fleet.command_timeout_s)
            accepted = ack is not None and ack.result is CommandResult.ACCEPTED
            note = ("; the vehicle returns to launch" if accepted
                    else f"; the vehicle did not accept return to launch ({_ack_text(ack)})")
        return self._change(mission_id, lambda r: _to(r, S.ABORTED, f"aborted by {actor}{note}")
                            if MissionState(r.state) not in TERMINAL else None, refuse_terminal=True)

    def emergency(self, mission_id: str, actor: str) -> MissionRecord:
        """The vehicle declares an emergency: its mission gets the highest priority (§2.2.1), and the missions
        sharing its area are told to give way."""
        m = self.get(mission_id)
        if MissionState(m.state) in TERMINAL:
            raise MissionRefused(f"mission '{mission_id}' is already {m.state}", field="mission_id")

        def raise_priority(r: MissionRecord) -> tuple[MissionRecord, list[MissionEvent]] | None:
            if MissionState(r.state) in TERMINAL:
                return None
            old = r.priority
            new = replace(r, emergency=True, priority=EMERGENCY_DECLARED_PRIORITY)
            return new, [_ev("mission.emergency", f"emergency declared by {actor}: priority {old} -> "
                             f"{EMERGENCY_DECLARED_PRIORITY}", "critical",
                             priority=EMERGENCY_DECLARED_PRIORITY, previous_priority=old)]

        # its own plan stays: it was already clear of everyone it then gave way to (re-planning it to leave at
        # once would put it next to lower ones already flying there, which now avoid it only from afar)
        rec = self._change(mission_id, raise_priority, refuse_terminal=True)
        self._notify_sharing(rec, f"{rec.vehicle_id} declared an emergency")
        return rec

    def request_replan(self, mission_id: str, actor: str) -> MissionRecord:
        """Re-plan the mission (before take-off: plan anew; in flight: from the vehicle's position)."""
        m = self.get(mission_id)
        if MissionState(m.state) in TERMINAL:
            raise MissionRefused(f"mission '{mission_id}' is already {m.state}", field="mission_id")
        asked = _ev("mission.replan_requested", f"re-plan asked by {actor}")
        return self._change(mission_id,
                            lambda r: (r.with_data(replan_requested=f"asked by {actor}"), [asked]))

    # ------------------------------------------------------------------ checks
    def _check_aircraft(self, aircraft_id: str, field: str) -> None:
        from app.riskmap.aircraft import get_aircraft
        from app.riskmap.exceptions import UnknownAircraft

        try:
            get_aircraft(aircraft_id)
        except UnknownAircraft as exc:
            raise MissionRequestInvalid(str(exc), field=field, code="unknown_aircraft") from None

    def _vehicle(self, vehicle_id: str) -> Any:
        return self.fleet.state.view("uav", vehicle_id)

    def _start_of(self, req: MissionCreate) -> tuple[float, float]:
        view = self._vehicle(req.vehicle_id)
        if view is None:
            raise VehicleUnavailable(f"no UAS agent '{req.vehicle_id}' has ever connected",
                                     field="vehicle_id", code="vehicle_unknown")
        if not view.present or view.link_state == "disconnected":
            raise VehicleUnavailable(f"vehicle '{req.vehicle_id}' is offline (link {view.link_state})",
                                     field="vehicle_id", code="vehicle_offline")
        open_states = [s.value for s in S if s not in TERMINAL]
        busy = self.missions.list(1, states=open_states, vehicle_id=req.vehicle_id)
        if busy:
            raise VehicleUnavailable(f"vehicle '{req.vehicle_id}' is busy with mission "
                                     f"'{busy[0].mission_id}' ({busy[0].state})", field="vehicle_id",
                                     code="vehicle_busy")
        t = view.telemetry or {}
        if t.get("armed") and not t.get("landed", True):
            raise VehicleUnavailable(f"vehicle '{req.vehicle_id}' is flying: land it first",
                                     field="vehicle_id", code="vehicle_busy")
        if req.start is not None:
            return req.start.lat_deg, req.start.lon_deg
        if t.get("lat_deg") is None or t.get("lon_deg") is None:
            raise VehicleUnavailable(f"vehicle '{req.vehicle_id}' has not reported a position yet",
                                     field="vehicle_id", code="vehicle_offline")
        return float(t["lat_deg"]), float(t["lon_deg"])

    def _check_map(self, version: str, start: tuple[float, float], goal: tuple[float, float]) -> None:
        from app.navigator.uav.maps import open_map_repository
        from app.navigator.uav.service import load_map, locate

        stored = self._load_map(version, open_map_repository, load_map)
        for which, (lat, lon) in (("start", start), ("goal", goal)):
            try:
                locate(stored.geometry, LatLon(lat_deg=lat, lon_deg=lon), which)
            except PlanRequestInvalid as exc:
                raise MissionRequestInvalid(exc.message, field="start" if which == "start" else "goal",
                                            code=exc.cause) from None

    def _load_map(self, version: str, open_repo: Any, load: Any) -> Any:
        try:
            return load(open_repo(self.settings.data_dir), version)
        except PlanRequestInvalid as exc:
            raise MissionRequestInvalid(exc.message, field="map_version", code=exc.cause) from None

    # ------------------------------------------------------------------ changes and events
    def _change(self, mission_id: str, fn: Callable[[MissionRecord], Any], *, refuse_terminal: bool = False
                ) -> MissionRecord:
        def wrapped(r: MissionRecord) -> tuple[MissionRecord, list[MissionEvent]] | None:
            out = fn(r)
            if out is None:
                return None
            rec, evs = out
            return rec, [evs] if isinstance(evs, MissionEvent) else list(evs)

        rec, events = self.missions.update(mission_id, wrapped)
        if rec is None:
            raise MissionNotFound(f"no mission with id '{mission_id}'", field="mission_id")
        if refuse_terminal and not events and MissionState(rec.state) in TERMINAL:
            raise MissionRefused(f"mission '{mission_id}' is already {rec.state}", field="mission_id")
        for e in events:
            self._announce(rec, e)
        return rec

    def _announce(self, m: MissionRecord, e: MissionEvent) -> None:
        self._listeners.notify(m.mission_id, e.public(m.mission_id))
        try:  # mission events also go on the fleet's event stream, from the vehicle's point of view
            sev = {"warning": Severity.WARNING, "critical": Severity.CRITICAL}.get(e.severity, Severity.INFO)
            self.fleet.record_event(Event(source_kind="cloud", source_id=m.vehicle_id, t_unix_s=e.t_unix_s,
                                          name=e.name, severity=sev, message=f"mission {m.mission_id[:8]}: "
                                          f"{e.message}", data={"mission_id": m.mission_id, **e.data}))
        except Exception:
            log.exception("mission event not recorded on the fleet stream")

    def _notify_sharing(self, m: MissionRecord, cause: str) -> None:
        """Tell every other open mission whose operational area overlaps ``m``'s, and ask the lower-priority
        ones to re-plan (§2.2.1: the Coordination Manager notifies the vehicles sharing the area)."""
        area = _area_of(m)
        if area is None:
            return
        for other in self.list(1000, active_only=True):
            if other.mission_id == m.mission_id:
                continue
            oa = _area_of(other)
            if oa is None or not area.overlaps(oa):
                continue
            lower = other.priority < m.priority

            def note(r: MissionRecord, lower: bool = lower) -> tuple[MissionRecord, list[MissionEvent]]:
                rec = r.with_data(replan_requested=cause) if lower else r
                return rec, [_ev("mission.notified", f"{cause} in a shared area (mission {m.mission_id[:8]}, "
                                 f"priority {m.priority})" + ("; re-planning to give way" if lower else ""),
                                 "warning", by_mission=m.mission_id, replan=lower)]

            self._change(other.mission_id, note)

    def _command(self, vehicle_id: str, name: str, params: dict[str, Any], timeout_s: float
                 ) -> CommandAck | None:
        try:
            return self.fleet.command("uav", vehicle_id, name, params, timeout_s)
        except Exception as exc:
            log.warning("command %s to %s failed: %s", name, vehicle_id, exc)
            return None

    # ------------------------------------------------------------------ the monitoring loop
    def _late(self, late_s: float) -> None:
        self.stats["loop_late_s"] = late_s

    def tick_all(self) -> int:
        """Start a tick of every open mission whose lease this process holds (those still running their last
        tick are skipped); how many were started."""
        try:
            open_missions = self.list(10_000, active_only=True)
        except Exception as exc:
            log.warning("missions not read: %s", exc)
            return 0
        self.stats["missions"] = len(open_missions)
        started = 0
        for m in open_missions:
            if self._loop.busy(m.mission_id) or not self.leases.hold(m.mission_id):
                continue
            if self._loop.submit(m.mission_id, functools.partial(self._run_tick, m.mission_id)):
                started += 1
        return started

    def _run_tick(self, mission_id: str) -> None:
        t0 = time.monotonic()
        try:
            self.tick(mission_id)
        except Exception:
            log.exception("mission %s tick failed", mission_id)
        finally:
            dt = time.monotonic() - t0
            self.stats["ticks"] += 1
            self.stats["max_tick_s"] = max(self.stats["max_tick_s"], dt)
            m = self.missions.get(mission_id)
            if m is not None and MissionState(m.state) in TERMINAL:
                self.leases.release(mission_id)

    def tick(self, mission_id: str) -> None:
        """One step of one mission (the caller holds its lease)."""
        m = self.missions.get(mission_id)
        if m is None:
            return
        state = MissionState(m.state)
        if state is S.PLANNING:
            self._tick_planning(m)
        elif state is S.PLANNED:
            self._tick_planned(m)
        elif state is S.UPLOADING:
            self._tick_uploading(m)
        elif state is S.ACTIVE:
            self._tick_active(m)

    # ------------------------------------------------------------------ planning
    def _fail(self, m: MissionRecord, reason: str) -> None:
        self._change(m.mission_id, lambda r: _to(r, S.FAILED, reason)
                     if MissionState(r.state) not in TERMINAL else None)

    def _tick_planning(self, m: MissionRecord) -> None:
        d = m.data
        if "map_version" not in d:
            job = nav.riskmap_job(self.store, d["riskmap_job"])
            if job is None:
                return self._fail(m, "the risk map of the operational area was lost")
            if job.state == "failed":
                err = job.error or {}
                return self._fail(m, f"the risk map of the operational area could not be built: "
                                     f"{err.get('reason') or err.get('message') or 'unknown error'}")
            if job.state != "succeeded":
                nav.revive_riskmap_if_stale(self.store, self.queue, job.job_id,
                                            self.settings.riskmap.stale_after_s)
                return None
            self._change(m.mission_id, lambda r: (r.with_data(map_version=job.job_id), [
                _ev("mission.riskmap_ready", f"risk map {job.job_id[:12]} of the operational area ready",
                    map_version=job.job_id)]))
            return None
        if "plan_id" not in d:
            pending = self._higher(m, planned_only=False, unplanned_only=True)
            if pending:  # plan after the missions that outrank it: their trajectories are what it avoids
                if d.get("waiting_for") != pending[0].mission_id:
                    o = pending[0]
                    self._change(m.mission_id, lambda r: (r.with_data(waiting_for=o.mission_id), [
                        _ev("mission.waiting", f"waits for mission {o.mission_id[:8]} ({o.vehicle_id}, "
                            f"priority {o.priority}) to be planned first", by_mission=o.mission_id)]))
                return None
            return self._submit_plan(m)
        job = nav.plan_job(self.store, self.settings, d["plan_id"])
        if job is None:
            return self._fail(m, "the plan job was lost")
        if not job.done:
            nav.revive_plan_if_stale(self.store, self.queue, d["plan_id"],
                                     self.settings.riskmap.stale_after_s)
            return None
        res = job.result or {}
        if job.state == "failed" or not res.get("ok"):
            err = job.error or {}
            if d.get("avoided") and res.get("status") in ("no_path", "goal_blocked", "start_blocked"):
                # the higher-priority traffic closes the way now: give way, plan again later
                later = float(d.get("departure_unix_s") or time.time()) + 3 * YIELD_STEP_S
                self._change(m.mission_id, lambda r: (r.with_data(plan_id=None, not_before_unix_s=later), [
                    _ev("mission.yielding", f"higher-priority traffic closes the way: planning again for a "
                        f"departure at {_hms(later)}", departure_unix_s=later)]))
                return None
            return self._fail(m, _plan_failure_text(res, err))
        path, kind = nav.flight_path(res)
        if len(path) < 2:
            return self._fail(m, "the planner returned no path")
        self._set_plan(m, path, kind, res, revision=int(d.get("revision", 0)))
        return None

    # ------------------------------------------------------------------ deconfliction (§2.2)
    def _higher(self, m: MissionRecord, *, planned_only: bool = True, unplanned_only: bool = False
                ) -> list[MissionRecord]:
        """Open missions that outrank ``m`` (priority, then the earlier request) in an area overlapping
        its own: with a timetable (default), or (``unplanned_only``) those still without one."""
        area = _area_of(m)
        out = []
        for o in self.list(1000, active_only=True):
            has_tt = bool(o.data.get("timetable"))
            if o.mission_id == m.mission_id or area is None:
                continue
            if (planned_only and not has_tt) or (unplanned_only and has_tt):
                continue
            if (o.priority, -o.created_unix_s) <= (m.priority, -m.created_unix_s):
                continue
            oa = _area_of(o)
            if oa is not None and area.overlaps(oa):
                out.append(o)
        return out

    def _avoid(self, higher: list[MissionRecord], window: tuple[float, float]) -> list[dict[str, Any]]:
        """The parts of the higher-priority trajectories flown during ``window`` (± the time separation),
        each to be kept ``missions.separation_m`` away from (the plan's ``avoid``)."""
        sep_s, out = self.cfg.separation_s, []
        for o in higher:
            tt = timetable_of(o.data)
            t0, t1 = window[0] - sep_s, window[1] + sep_s
            if t1 < tt.departure_unix_s or t0 > tt.arrival_unix_s:
                continue
            part = tt.between(tt.progress_at(t0), tt.progress_at(t1))
            out.append({"path": [[float(a), float(b)] for a, b in part], "radius_m": self.cfg.separation_m,
                        "label": f"mission {o.mission_id[:8]} of {o.vehicle_id} (priority {o.priority})"})
        return out

    def _estimate_s(self, m: MissionRecord) -> float:
        """A generous flight time before the plan exists: climb, 1.5 x the straight line, descent."""
        alt = float(m.request.get("altitude_m", 50.0))
        dist = _distance_m(_latlon(m.data["start"]), _latlon(m.data["goal"]))
        return alt / 3.0 + 1.5 * dist / float(m.data["cruise_speed_mps"]) + alt / 1.5 + 30.0

    def _departure(self, m: MissionRecord, higher: list[MissionRecord]) -> tuple[float, list[dict[str, Any]]]:
        """The earliest departure (not before the requested one) at which the start and the goal are clear
        of the higher-priority trajectories, and what the plan must avoid then."""
        dep = max(float(m.request.get("departure_unix_s") or 0.0), time.time(),
                  float(m.data.get("not_before_unix_s") or 0.0))
        last = max([timetable_of(o.data).arrival_unix_s for o in higher], default=dep) + self.cfg.separation_s
        ends = [_latlon(m.data["start"]), _latlon(m.data["goal"])]
        while True:
            avoid = self._avoid(higher, (dep, dep + self._estimate_s(m)))
            if dep > last or not any(_near(p, a["path"], a["radius_m"]) for a in avoid for p in ends):
                return dep, avoid
            dep += YIELD_STEP_S

    def _submit_plan(self, m: MissionRecord) -> None:
        from app.navigator.uav.maps import open_map_repository
        from app.navigator.uav.service import load_map, resolve_plan

        d = m.data
        higher = self._higher(m)
        dep, avoid = self._departure(m, higher)
        req = PlanCreate(
            map_version=d["map_version"], start=LatLon(lat_deg=d["start"][0], lon_deg=d["start"][1]),
            goal=LatLon(lat_deg=d["goal"][0], lon_deg=d["goal"][1]), planner=d["planner"],
            altitude_m=float(m.request.get("altitude_m", 50.0)),
            cruise_speed_mps=float(d["cruise_speed_mps"]),
            turn_radius_m=self.cfg.turn_radius_m, deadline_s=self.cfg.plan_deadline_s,
            name=f"mission {m.mission_id[:8]}", avoid=avoid,
        )
        try:
            resolve_plan(req, open_map_repository(self.settings.data_dir), self.registry, seed=0)
        except PlanRequestInvalid as exc:
            stored = self._load_map(d["map_version"], open_map_repository, load_map)
            return self._fail(m, _endpoint_text(exc, stored, req.altitude_m))
        plan_id = nav.submit_plan(self.store, self.queue, req, owner=m.owner)
        events = [_ev("mission.plan_submitted", f"offline plan with {req.planner} submitted"
                      + (f", avoiding {len(avoid)} higher-priority trajectories" if avoid else ""),
                      plan_id=plan_id, avoid=[a["label"] for a in avoid])]
        if dep > time.time() + 1.0 and higher:
            who = ", ".join(f"mission {o.mission_id[:8]} ({o.vehicle_id}, priority {o.priority})"
                            for o in higher)
            events.append(_ev("mission.yielding", f"departure at {_hms(dep)} to give way to {who}",
                              departure_unix_s=dep))
        self._change(m.mission_id, lambda r: (r.with_data(plan_id=plan_id, departure_unix_s=dep,
                                                          avoided=len(avoid)), events))
        return None

    def _set_plan(self, m: MissionRecord, path: list[tuple[float, float]], kind: str, res: dict[str, Any],
                  *, revision: int) -> None:
        alt = float(m.request.get("altitude_m", 50.0))
        speed = float(m.data["cruise_speed_mps"])
        items = nav.mission_for_path(path, altitude_m=alt, cruise_speed_mps=speed)
        metrics = res.get("metrics") or {}
        plan = {"revision": revision, "path": [list(p) for p in path], "path_kind": kind,
                "map_version": res.get("map_version"), "planner": res.get("planner"), "metrics": metrics,
                "risk_profile": res.get("risk_profile")}
        dep = float(m.data.get("departure_unix_s") or m.request.get("departure_unix_s") or time.time())
        tt = {"path": [list(p) for p in path], "altitude_m": alt, "cruise_speed_mps": speed,
              "departure_unix_s": dep}
        tt["departure_unix_s"] = self._conflict_free_departure(m, tt)

        def planned(r: MissionRecord) -> tuple[MissionRecord, list[MissionEvent]] | None:
            if MissionState(r.state) is not S.PLANNING:
                return None
            rec, _ = _to(r, S.PLANNED, plan=plan, items=items, timetable=tt)
            return rec, [_ev("mission.planned", f"planned: {_km(metrics.get('length_m'))}, mean risk "
                             f"{_sci(metrics.get('mean_risk_per_h'))} /h, {len(items)} mission items",
                             state=S.PLANNED.value, metrics=metrics)]

        rec = self._change(m.mission_id, planned)
        if rec.state == S.PLANNED.value:  # a new trajectory in the area: the lower missions plan again
            self._notify_sharing(rec, f"{rec.vehicle_id} planned its trajectory (priority {rec.priority})")

    def _conflict_free_departure(self, m: MissionRecord, tt: dict[str, Any]) -> float:
        """The planned path's departure, pushed back until its timetable keeps the separation from every
        higher-priority one (space and time); the path avoided what those fly during its estimated window,
        so waiting only settles what the estimate missed."""
        higher = [timetable_of(o.data) for o in self._higher(m)]
        dep = float(tt["departure_unix_s"])
        last = max([h.arrival_unix_s for h in higher], default=dep) + self.cfg.separation_s
        while dep <= last:
            mine = timetable_of({"timetable": {**tt, "departure_unix_s": dep}})
            if not any(timetables_conflict(mine, h, separation_m=max(self.cfg.separation_m, 1e-3),
                                           separation_s=self.cfg.separation_s) for h in higher):
                break
            dep += YIELD_STEP_S
        return dep

    # ------------------------------------------------------------------ upload and start
    def _tick_planned(self, m: MissionRecord) -> None:
        if m.data.get("replan_requested"):
            why = str(m.data["replan_requested"])
            self._change(m.mission_id, lambda r: _to(r.with_data(plan_id=None, replan_requested=None,
                                                                 departure_unix_s=None),
                                                     S.PLANNING, why) if r.state == S.PLANNED.value else None)
            return None
        dep = m.data.get("timetable", {}).get("departure_unix_s", 0.0)
        if dep > time.time() + 1.0:
            return None  # waits for its departure time
        view = self._vehicle(m.vehicle_id)
        if view is None or not view.present:
            return None  # not yet: reported by the lost-vehicle rule once flying; here it simply waits
        self._change(m.mission_id, lambda r: _to(r, S.UPLOADING) if r.state == S.PLANNED.value else None)
        return self._tick_uploading(self.get(m.mission_id))

    def _tick_uploading(self, m: MissionRecord) -> None:
        items = m.data.get("items") or []
        n = len(items)
        ack = self._command(m.vehicle_id, "mission_upload", {"items": items, "verify": True},
                            min(120.0, self.cfg.upload_timeout_s + 0.1 * n))
        if ack is None or ack.result is not CommandResult.ACCEPTED:
            return self._fail(m, _upload_failure_text(ack))
        ack = self._command(m.vehicle_id, "mission_start", {"first_item": 0},
                            self.settings.fleet.command_timeout_s)
        if ack is None or ack.result is not CommandResult.ACCEPTED:
            return self._fail(m, f"the vehicle did not start the mission: {_ack_text(ack)}")
        now = time.time()

        def active(r: MissionRecord) -> tuple[MissionRecord, list[MissionEvent]] | None:
            if r.state != S.UPLOADING.value:
                return None
            tt = {**r.data["timetable"], "departure_unix_s": now}
            rec, e = _to(r, S.ACTIVE, timetable=tt, started_unix_s=now, current_item=0)
            return rec, [_ev("mission.uploaded", f"{n} items uploaded and verified", count=n), e]

        self._change(m.mission_id, active)
        return None

    # ------------------------------------------------------------------ monitoring in flight
    def _tick_active(self, m: MissionRecord) -> None:
        view = self._vehicle(m.vehicle_id)
        now = time.time()
        d = m.data
        if view is None or not view.present or view.link_state == "disconnected":
            lost_since = float(d.get("lost_since_unix_s") or now)
            if "lost_since_unix_s" not in d:
                self._change(m.mission_id, lambda r: (r.with_data(lost_since_unix_s=now), [
                    _ev("mission.vehicle_lost", f"{m.vehicle_id} is unreachable: its agent runs its "
                        "contingency; the operator is alerted", "critical")]))
            elif now - lost_since > LOST_FAIL_S:
                self._fail(m, f"link lost: {m.vehicle_id} unreachable for {now - lost_since:.0f} s")
            return None
        if "lost_since_unix_s" in d:
            self._change(m.mission_id, lambda r: (r.with_data(lost_since_unix_s=None), [
                _ev("mission.vehicle_back", f"{m.vehicle_id} is reachable again: monitoring resumed")]))
        t = view.telemetry or {}
        lat, lon = t.get("lat_deg"), t.get("lon_deg")
        if lat is None or lon is None:
            return None
        alt = float(t.get("alt_rel_m") or 0.0)
        sample = (float(t.get("t_unix_s") or now), float(lat), float(lon), alt)
        self.missions.add_track(m.mission_id, [sample])
        airborne = bool(t.get("armed")) and not bool(t.get("landed", True))
        changes: dict[str, Any] = {}
        events: list[MissionEvent] = []
        if airborne and not d.get("airborne"):
            changes["airborne"] = True
            events.append(_ev("mission.took_off", f"{m.vehicle_id} took off"))
        seq = t.get("mission_seq")
        if isinstance(seq, int) and seq != d.get("current_item"):
            changes["current_item"] = seq
        tt = timetable_of(d)
        dev = tt.deviation(now, float(lat), float(lon)) if airborne else None
        if dev is not None:
            changes["deviation"] = {"along_track_m": dev.along_track_m, "cross_track_m": dev.cross_track_m,
                                    "progress_m": dev.progress_m, "t_unix_s": now}
            why = off_schedule(dev, self.tolerances)
            back = off_schedule(dev, self.back_tolerances) is None  # hysteresis: back well inside
            if why and not d.get("off_schedule"):
                changes["off_schedule"] = why
                events.append(_ev("mission.off_schedule", f"{m.vehicle_id} {why}", "warning",
                                  along_track_m=dev.along_track_m, cross_track_m=dev.cross_track_m))
            elif back and d.get("off_schedule"):
                events.append(_ev("mission.on_schedule", f"{m.vehicle_id} is back on its plan and timetable"))
                changes["off_schedule"] = None
        landed = bool(d.get("airborne")) and not airborne and bool(t.get("landed", False))
        if changes or events:
            self._change(m.mission_id, lambda r: (r.with_data(**changes), events))
        if (any(e.name == "mission.off_schedule" for e in events)
                and now - float(d.get("notified_unix_s") or 0.0) >= NOTIFY_MIN_INTERVAL_S):
            self._change(m.mission_id, lambda r: (r.with_data(notified_unix_s=now), []))
            self._notify_sharing(self.get(m.mission_id), f"{m.vehicle_id} left its plan or timetable")
        if landed:
            off_m = _distance_m((float(lat), float(lon)), _latlon(d["goal"]))
            if off_m <= GOAL_TOLERANCE_M:
                self._change(m.mission_id,
                             lambda r: _to(r, S.COMPLETED) if r.state == S.ACTIVE.value else None)
            else:
                by = t.get("contingency")
                self._fail(m, f"{m.vehicle_id} landed {off_m:.0f} m from the goal"
                           + (f" by its on-board contingency '{by}' (cloud lost)" if by else ""))
            return None
        if airborne:
            self._replan_in_flight(self.get(m.mission_id), (float(lat), float(lon)))
        return None

    def _replan_in_flight(self, m: MissionRecord, position: tuple[float, float]) -> None:
        """Online re-planning (§2.2.2, Ch. 5): when the area's risk map has a new version (or a re-plan was
        asked), repair the plan from the vehicle's position on it; once the repair is ready, upload the
        updated mission and continue from its first waypoint without landing."""
        d = m.data
        rp = d.get("replan")
        if rp is None:
            current = d.get("map_version")
            newer = nav.newer_versions(self.store, current) if current else []
            target = newer[0] if newer else (current if d.get("replan_requested") else None)
            if target is None or "plan_id" not in d:
                return
            now = time.time()
            avoid = [a for a in self._avoid(self._higher(m), (now, now + self._estimate_s(m)))
                     if not _near(position, a["path"], a["radius_m"])]  # what we are in already, we leave
            try:
                repair_id = nav.submit_repair(self.store, self.queue, d["plan_id"], map_version=target,
                                              position=position, deadline_s=self.cfg.plan_deadline_s,
                                              avoid=avoid)
            except (LookupError, PlanRequestInvalid) as exc:
                failed = _ev("mission.replan_failed", f"cannot re-plan in flight: {exc}", "warning")
                self._change(m.mission_id, lambda r: (r.with_data(replan_requested=None), [failed]))
                return
            why = "risk map updated" if newer else str(d.get("replan_requested"))
            t0 = time.time()
            self._change(m.mission_id, lambda r: (r.with_data(
                replan={"repair_id": repair_id, "map_version": target, "t0_unix_s": t0, "why": why},
                replan_requested=None), [_ev("mission.replanning", f"re-planning in flight ({why}) from "
                                              f"{position[0]:.5f}, {position[1]:.5f}", repair_id=repair_id,
                                              map_version=target)]))
            return
        job = nav.repair_job(self.store, self.settings, d["plan_id"], rp["repair_id"])
        if job is None or not job.done:
            return
        res = (job.result or {}).get("repaired") or {}
        if job.state == "failed" or not res.get("ok"):
            err = job.error or {}
            msg = err.get("message") or res.get("message") or "no path"
            self._change(m.mission_id, lambda r: (r.with_data(replan=None, map_version=rp["map_version"]), [
                _ev("mission.replan_failed", f"in-flight re-plan failed ({msg}): flying on the old path",
                    "warning")]))
            return
        path, kind = nav.flight_path(res)
        path[0] = position
        alt = float(m.request.get("altitude_m", 50.0))
        speed = float(d["cruise_speed_mps"])
        items, first = nav.updated_mission_for(path, altitude_m=alt, cruise_speed_mps=speed)
        t_ready = time.time()
        ack = self._command(m.vehicle_id, "mission_upload", {"items": items, "verify": True},
                            min(120.0, self.cfg.upload_timeout_s + 0.1 * len(items)))
        ok = ack is not None and ack.result is CommandResult.ACCEPTED
        steps = (("mission_set_current", {"seq": first}), ("mission_start", {"first_item": first}))
        for name, params in steps:
            if not ok:
                break
            ack = self._command(m.vehicle_id, name, params, self.settings.fleet.command_timeout_s)
            ok = ack is not None and ack.result is CommandResult.ACCEPTED
        if not ok:
            self._change(m.mission_id, lambda r: (r.with_data(replan=None), [
                _ev("mission.replan_failed",
                    f"the updated mission was not taken: {_upload_failure_text(ack)}", "critical")]))
            return
        now = time.time()
        metrics = res.get("metrics") or {}
        revision = int(d.get("revision", 0)) + 1
        solve_s = metrics.get("solve_time_s")
        plan = {"revision": revision, "path": [list(p) for p in path], "path_kind": kind,
                "map_version": rp["map_version"], "planner": res.get("planner"), "metrics": metrics,
                "risk_profile": res.get("risk_profile")}
        history = [*(d.get("plans") or []), d.get("plan")]
        tt = {"path": [list(p) for p in path], "altitude_m": alt, "cruise_speed_mps": speed,
              "departure_unix_s": now}
        timing = {"repair_solve_s": solve_s, "detected_to_ready_s": t_ready - float(rp["t0_unix_s"]),
                  "detected_to_uploaded_s": now - float(rp["t0_unix_s"]), "upload_s": now - t_ready}
        self._change(m.mission_id, lambda r: (r.with_data(
            plan=plan, plans=history[-10:], items=items, timetable=tt, map_version=rp["map_version"],
            revision=revision, replan=None, current_item=first, off_schedule=None, last_replan=timing), [
            _ev("mission.updated", f"updated mission uploaded in flight (revision {revision}, {rp['why']}): "
                f"{_km(metrics.get('length_m'))} to go, mean risk {_sci(metrics.get('mean_risk_per_h'))} /h; "
                f"re-planned in {_s(solve_s)}, uploaded {timing['detected_to_uploaded_s']:.2f} s after the "
                "change was seen", revision=revision, timing=timing, metrics=metrics)]))


# ---------------------------------------------------------------------------------------- helpers
_TIMETABLES = threading.local()
#: timetables kept per thread (each builds its own local frame: pyproj transformers are not thread-safe)
TIMETABLE_CACHE = 2048


def timetable_of(d: dict[str, Any]) -> Timetable:
    """The :class:`Timetable` of a mission's ``data`` (its plan in force and departure), kept per thread:
    building one (its local frame's projection) costs ~10 ms, and an active mission's is the same at every
    tick until it is re-planned."""
    tt = d["timetable"]
    key = (tuple(_latlon(p) for p in tt["path"]), float(tt["altitude_m"]), float(tt["cruise_speed_mps"]),
           float(tt["departure_unix_s"]))
    cache: collections.OrderedDict[Any, Timetable] | None = getattr(_TIMETABLES, "cache", None)
    if cache is None:
        cache = _TIMETABLES.cache = collections.OrderedDict()
    hit = cache.get(key)
    if hit is not None:
        cache.move_to_end(key)
        return hit
    out = Timetable.from_path(list(key[0]), altitude_m=key[1], cruise_speed_mps=key[2],
                              departure_unix_s=key[3])
    cache[key] = out
    if len(cache) > TIMETABLE_CACHE:
        cache.popitem(last=False)
    return out


def _distance_m(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Great-circle distance (haversine, mean Earth radius), metres."""
    la1, lo1, la2, lo2 = map(math.radians, (a[0], a[1], b[0], b[1]))
    h = math.sin((la2 - la1) / 2) ** 2 + math.cos(la1) * math.cos(la2) * math.sin((lo2 - lo1) / 2) ** 2
    return 2 * 6_371_008.8 * math.asin(math.sqrt(min(1.0, h)))


def _near(p: tuple[float, float], path: Sequence[Sequence[float]], radius_m: float) -> bool:
    """Whether ``p`` (lat, lon) lies within ``radius_m`` of the polyline ``path`` (local metric plane)."""
    from shapely.geometry import LineString, Point

    frame = local_frame(*p)
    xy = wgs84_to_xy(frame, [list(q) for q in path])
    geom = Point(xy[0]) if len(xy) == 1 else LineString(xy)
    return bool(geom.distance(Point(0.0, 0.0)) <= radius_m)


def _hms(t_unix_s: float) -> str:
    return time.strftime("%H:%M:%S", time.gmtime(t_unix_s)) + " UTC"


def _area_public(area: OperationalArea) -> dict[str, Any]:
    return {"geojson": area.geojson(), "bbox": list(area.bbox_lonlat), "margin_m": area.margin_m,
            "area_m2": area.area_m2}


def _area_of(m: MissionRecord) -> OperationalArea | None:
    a = m.data.get("area")
    if not a:
        return None
    ring = a["geojson"]["coordinates"][0]
    return OperationalArea(tuple((float(lat), float(lon)) for lon, lat in ring), float(a["margin_m"]))


def _ack_text(ack: CommandAck | None) -> str:
    if ack is None:
        return "no answer from the vehicle (link lost?)"
    return f"{ack.result.value}: {ack.message}" if ack.message else ack.result.value


def _upload_failure_text(ack: CommandAck | None) -> str:
    if ack is None:
        return "the vehicle did not answer the upload (link lost?)"
    if ack.result is CommandResult.REJECTED:
        res = (getattr(ack, "data", None) or {}).get("mavlink_result")
        return f"the autopilot rejected the mission ({res or 'no MAVLink result'}): {ack.message}"
    return f"mission upload {_ack_text(ack)}"


def _plan_failure_text(res: dict[str, Any], err: dict[str, Any]) -> str:
    status = res.get("status") or err.get("cause")
    msg = res.get("message") or err.get("message") or ""
    if status in ("no_path",):
        return "no path inside the operational area" + (f" ({msg})" if msg else "")
    return f"planning failed ({status}): {msg}" if msg else f"planning failed ({status})"


def _endpoint_text(exc: PlanRequestInvalid, stored: Any, altitude_m: float) -> str:
    """Why a start or goal is refused, naming the layer that forbids it (no-fly zone, obstacle, risk)."""
    cell = getattr(exc, "cell", None)
    which = getattr(exc, "which", exc.field)
    if cell is None:
        return exc.message
    bands = getattr(stored, "bands", {}) or {}
    r, c = cell
    reasons = []
    nf = bands.get("no_fly")
    if nf is not None and float(np.asarray(nf)[r, c]) > 0:
        reasons.append("a no-fly zone (layer no_fly)")
    ob = bands.get("obstacle_height_m")
    if ob is not None and float(np.asarray(ob)[r, c]) >= altitude_m:
        reasons.append(f"an obstacle {float(np.asarray(ob)[r, c]):.0f} m high at a {altitude_m:.0f} m flight "
                       "(layer obstacle_height_m)")
    if not reasons:
        risk = float(np.asarray(stored.total_per_h)[r, c])
        reasons.append(f"its risk {risk:.3g} /h is not below the ELOS (the population and sheltering layers)"
                       if risk >= 0 else "a forbidden cell")
    return f"the {which} lies in {' and '.join(reasons)} (cell {r}, {c} of map {stored.version_id[:12]})"


def _km(v: Any) -> str:
    return f"{float(v) / 1000:.2f} km" if isinstance(v, int | float) and math.isfinite(v) else "? km"


def _sci(v: Any) -> str:
    return f"{float(v):.3g}" if isinstance(v, int | float) and math.isfinite(v) else "?"


def _s(v: Any) -> str:
    return f"{float(v):.3f} s" if isinstance(v, int | float) and math.isfinite(v) else "? s"
