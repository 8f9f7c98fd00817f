"""The Courier Service Manager (thesis §6.2.1, §9.2.2): it takes visits from the reception kiosk, asks the
receiver, assigns a robot, and drives each robot's service through the state machine of Fig. 9.7
(:mod:`app.coordinator.courier.machine`) against what the fleet and the navigator report.

State lives in the store (:class:`~app.store.courier.CourierStore`), not in this process: every robot's
tick runs under a lease in Redis (``cloudnav:courier:lease:robot:<id>``, the Coordination Manager's
:class:`~app.coordinator.service.Leases`), and the dispatcher (visit time-outs and robot assignment) under
``cloudnav:courier:lease:dispatch``, so with several API replicas exactly one ticks each; an API restart
reloads every service where it was, and time-outs count from the stored state times.

Each tick (``courier.tick_hz``, 2 Hz) observes the robot (fleet telemetry: pose, battery, link state and
round trip; the navigator's latest path for the goal last sent; the on-board planner's state), turns the
observation into events (:func:`~app.coordinator.courier.machine.derive_events`), steps the machine,
stores the result with its events in one transaction and then executes the actions: goals through the
robot-navigation port (the API's publisher of ``NavGoal``, planner ``courier``: the navigator's Courier
RRT* (9.1)), stop, dock (a goal to the pre-dock pose, then the agent's ``dock`` command: the on-board
docking of :mod:`agents.ground_robot.docking`), visit changes, and ``notify`` / ``alert`` events for the apps
(also on the fleet event stream). A robot held by an operator (:mod:`app.fleet.holds`) is given
no goal and no visit.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import math
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import asdict, replace
from typing import Any, Protocol

from app.coordinator.courier.directory import Directory, Dock, dock_for, load_directory
from app.coordinator.courier.exceptions import (
    CourierActionRefused,
    NoRobotAvailable,
    RobotNotFound,
    VisitInvalid,
    VisitNotFound,
)
from app.coordinator.courier.machine import (
    VISIT_TERMINAL,
    Action,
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
    allowed_commands,
    assign_robot,
    availability,
    derive_events,
    destination,
    step,
    step_visit,
)
from app.coordinator.listeners import Listeners, LoopThread
from app.coordinator.service import Leases
from app.settings import Settings
from app.store import Store
from app.store.courier import CourierEvent, CourierRobotRecord, CourierStore, VisitRecord
from protocol import Event, Severity

__all__ = ["CourierLeases", "CourierListener", "CourierManager", "RobotNavPort", "config_of"]

log = logging.getLogger(__name__)

R, V = RobotState, VisitState
CourierListener = Callable[[dict[str, Any]], None]
#: a robot first seen this close to its dock is docked; farther, it is sent to it
AT_DOCK_M = 0.5


class RobotNavPort(Protocol):
    """How the manager moves a robot: the API's robot-navigation publisher (``app.api.routes.robot_nav``)."""

    def goal(self, robot_id: str, pose: tuple[float, float, float], planner: str) -> None: ...
    def stop(self, robot_id: str) -> None: ...
    def latest(self, robot_id: str, topic: str) -> dict[str, Any] | None: ...


class FleetPort(Protocol):
    state: Any  # FleetState: .view(kind, id), .views(kind)
    holds: Any  # Holds: .get(kind, id) -> HoldRecord | None

    def command(self, kind: str, agent_id: str, name: str, params: dict[str, Any], timeout_s: float
                ) -> Any: ...

    def record_event(self, event: Event) -> None: ...


class CourierLeases(Leases):
    """The Coordination Manager's leases under the Courier's own key prefix, with the deployment in it: the
    keys name robots and the dispatcher, not unique ids, and deployments (the test systems) may share a
    Redis. A deployment is its store: every replica of one uses the same database."""

    PREFIX = "cloudnav:courier:lease:"

    def __init__(self, redis: Any, owner: str, ttl_s: float, deployment: str = "") -> None:
        super().__init__(redis, owner, ttl_s)
        if deployment:
            self.PREFIX = f"cloudnav:courier:{deployment}:lease:"


def config_of(settings: Settings) -> CourierConfig:
    """The machine's rules from ``settings.courier``."""
    c = settings.courier
    return CourierConfig(
        timeouts=Timeouts(receiver_answer_s=c.answer_s, start_s=c.start_s, paused_s=c.paused_s,
                          recovery_s=c.recovery_s, no_path_grace_s=c.no_path_grace_s,
                          blocked_alert_s=c.blocked_alert_s, docking_s=c.docking_s,
                          arrived_dwell_s=c.arrived_dwell_s, robot_wait_s=c.robot_wait_s),
        battery_min_pct=c.battery_min_pct, battery_hysteresis_pct=c.battery_hysteresis_pct,
        max_rtt_ms=c.max_rtt_ms, planner=c.planner)


# ------------------------------------------------------------------------------------- record <-> machine
def _pose3(v: Any) -> tuple[float, float, float] | None:
    return None if v is None else (float(v[0]), float(v[1]), float(v[2]))


def service_of(rec: CourierRobotRecord) -> RobotService:
    d = rec.data
    return RobotService(
        rec.robot_id, RobotState(rec.state), rec.since_unix_s, visit_id=d.get("visit_id"),
        office=_pose3(d.get("office")), resume=RobotState(d["resume"]) if d.get("resume") else None,
        reason=d.get("reason"), goal=_pose3(d.get("goal")), goal_unix_s=d.get("goal_unix_s"),
        battery_pct=d.get("battery_pct"), link_ok=bool(d.get("link_ok", True)))


def record_of(s: RobotService, dock_id: str, **extra: Any) -> CourierRobotRecord:
    d = {k: v for k, v in asdict(s).items() if k not in ("robot_id", "state", "since_unix_s")}
    d = {k: (v.value if isinstance(v, RobotState) else (list(v) if isinstance(v, tuple) else v))
         for k, v in d.items()}
    return CourierRobotRecord(s.robot_id, s.state.value, s.since_unix_s, dock_id, {**d, **extra})


def visit_of(r: VisitRecord) -> Visit:
    return Visit(r.visit_id, r.visitor_name, r.receiver_id, r.alone, VisitState(r.state), r.since_unix_s,
                 r.created_unix_s, r.robot_id, r.reason)


def _visit_rec(v: Visit, old: VisitRecord) -> VisitRecord:
    return replace(old, state=v.state.value, since_unix_s=v.since_unix_s, robot_id=v.robot_id,
                   reason=v.reason)


_MESSAGES = {
    R.DOCKED: "docked", R.GOING_TO_READY: "going to the reception", R.READY: "ready at the reception",
    R.ESCORTING: "escorting the visitor", R.PAUSED: "paused", R.ARRIVED: "arrived at the office",
    R.RETURNING: "returning to the dock", R.DOCKING: "docking", R.RECOVERY: "recovering its navigation",
    R.BLOCKED: "blocked", R.UNAVAILABLE: "unavailable",
}


class CourierManager:
    """Visits and robot services: requests, state machines, the 2 Hz loop. Thread-safe; one per API
    process."""

    def __init__(self, settings: Settings, store: Store, fleet: FleetPort, nav: RobotNavPort, redis: Any,
                 *, directory: Directory | None = None, owner: str | None = None, workers: int = 4) -> None:
        self.settings = settings
        self.cfg = settings.courier
        self.config = config_of(settings)
        self.directory = directory or load_directory(self.cfg.resolved_directory(),
                                                     settings.robots.resolved_maps_dir())
        self.store = CourierStore(store)
        self.fleet = fleet
        self.nav = nav
        deployment = hashlib.sha256(settings.resolved_database_url().encode()).hexdigest()[:12]
        self.leases = CourierLeases(redis, owner or f"courier-{uuid.uuid4().hex[:12]}", self.cfg.lease_s,
                                    deployment)
        self._loop = LoopThread("courier-manager", 1.0 / self.cfg.tick_hz, self.tick_all, workers=workers,
                                thread_name_prefix="courier-tick")
        # read-modify-write of a visit or robot service, one at a time in this process: SQLite (pysqlite)
        # starts its transaction at the first write, so a tablet's Start and a tick could otherwise both
        # read the same state and the later write win (PostgreSQL: the store's row lock does this)
        self._writes = threading.RLock()
        self._listeners: Listeners[[dict[str, Any]]] = Listeners("courier")
        self.stats: dict[str, float] = {"ticks": 0, "max_tick_s": 0.0}

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        self._loop.start()

    def stop(self) -> None:
        self._loop.stop()

    def add_listener(self, fn: CourierListener) -> None:
        self._listeners.add(fn)

    def remove_listener(self, fn: CourierListener) -> None:
        self._listeners.remove(fn)

    # ------------------------------------------------------------------ the directory and robots
    def courier_robot_ids(self) -> list[str]:
        """Robots of the service: those on the directory's map (by telemetry) and those with a stored
        service."""
        ids = {r.robot_id for r in self.store.list_robots()}
        for v in self.fleet.state.views("robot"):
            if ((v.telemetry or {}).get("map_id") or "") == self.directory.map_id:
                ids.add(v.agent_id)
        return sorted(ids)

    def _dock(self, rec: CourierRobotRecord | None, robot_id: str, pose: tuple[float, float, float] | None
              ) -> Dock:
        if rec is not None and rec.dock_id:
            d = self.directory.dock(rec.dock_id)
            if d is not None:
                return d
        taken = {r.dock_id: r.robot_id for r in self.store.list_robots() if r.dock_id}
        return dock_for(self.directory, robot_id, pose, taken)

    def context(self, dock: Dock) -> Context:
        return Context(self.config, Poses(self.directory.ready, dock.pose, dock.pre_dock))

    def observe(self, robot_id: str) -> Observation:
        v = self.fleet.state.view("robot", robot_id)
        if v is None:
            return Observation(False, None, "disconnected", None)
        t = v.telemetry or {}
        pose = (float(t["x_m"]), float(t["y_m"]), float(t.get("theta_rad", 0.0))) if "x_m" in t else None
        path = self.nav.latest(robot_id, "path") or {}
        control = self.nav.latest(robot_id, "control") or {}
        g = path.get("goal") or None
        return Observation(
            present=bool(v.present), battery_pct=t.get("battery_pct"), link_state=str(v.link_state),
            link_rtt_ms=v.link_rtt_ms, pose=pose,
            nav_goal=(float(g["x_m"]), float(g["y_m"])) if g else None, nav_status=path.get("status"),
            nav_t_unix_s=path.get("t_unix_s"), control_state=control.get("state"), mode=t.get("mode"))

    def _held(self, robot_id: str) -> Any:
        try:
            return self.fleet.holds.get("robot", robot_id)
        except Exception:
            return None

    @staticmethod
    def _available(s: RobotService, ctx: Context, held: bool) -> tuple[bool, str | None]:
        """May the robot take a new visit, and if not why: the machine's rule, then the operator hold."""
        ok, why = availability(s, ctx)
        if ok and held:
            return False, "operator_hold"
        return ok, why

    # ------------------------------------------------------------------ reads
    def get_visit(self, visit_id: str) -> VisitRecord:
        v = self.store.get_visit(visit_id) if len(visit_id) <= 32 else None
        if v is None:
            raise VisitNotFound(f"no visit with id '{visit_id}'", field="visit_id")
        return v

    def list_visits(self, limit: int = 100, *, open_only: bool = False, receiver_id: str | None = None
                    ) -> list[VisitRecord]:
        states = [s.value for s in V if s not in VISIT_TERMINAL] if open_only else None
        return self.store.list_visits(limit, states=states, receiver_id=receiver_id)

    def get_robot(self, robot_id: str) -> CourierRobotRecord:
        rec = self.store.get_robot(robot_id)
        if rec is None:
            if robot_id in self.courier_robot_ids():
                self.tick_robot(robot_id)  # first sight: make its service now
                rec = self.store.get_robot(robot_id)
            if rec is None:
                raise RobotNotFound(f"no Courier robot '{robot_id}' (robots on map '{self.directory.map_id}':"
                                    f" {', '.join(self.courier_robot_ids()) or 'none'})", field="robot_id")
        return rec

    def robot_public(self, rec: CourierRobotRecord) -> dict[str, Any]:
        """A robot's service for the apps: state, battery, availability with its reason, its buttons."""
        s = service_of(rec)
        dock = self._dock(rec, rec.robot_id, None)
        ctx = self.context(dock)
        ok, why = self._available(s, ctx, self._held(rec.robot_id) is not None)
        view = self.fleet.state.view("robot", rec.robot_id)
        t = (view.telemetry if view is not None else None) or {}
        control = self.nav.latest(rec.robot_id, "control") or {}
        return {
            "robot_id": rec.robot_id, "state": s.state.value, "since_unix_s": s.since_unix_s,
            "visit_id": s.visit_id, "reason": s.reason, "resume": s.resume.value if s.resume else None,
            "battery_pct": s.battery_pct, "link_ok": s.link_ok, "available": ok, "unavailable_reason": why,
            "dock_id": dock.dock_id, "commands": allowed_commands(s, ctx),
            "pose": {"x_m": t["x_m"], "y_m": t["y_m"], "theta_rad": t.get("theta_rad", 0.0)} if "x_m" in t
            else None,
            "goal": None if s.goal is None else {"x_m": s.goal[0], "y_m": s.goal[1], "theta_rad": s.goal[2]},
            "lights": list(control.get("lights") or []), "recovery": control.get("recovery"),
            "updated_unix_s": rec.updated_unix_s,
        }

    def robots_public(self) -> list[dict[str, Any]]:
        out = []
        for rid in self.courier_robot_ids():
            rec = self.store.get_robot(rid)
            if rec is None:
                self.tick_robot(rid)
                rec = self.store.get_robot(rid)
            if rec is not None:
                out.append(self.robot_public(rec))
        return out

    # ------------------------------------------------------------------ visits (kiosk, receiver)
    def create_visit(self, visitor_name: str, receiver_id: str, alone: bool, actor: str) -> VisitRecord:
        """Register a visit and notify the receiver. Raises :class:`VisitInvalid` (422: empty name, unknown
        receiver) or, for an escort when no robot could take it, :class:`NoRobotAvailable` (503)."""
        name = " ".join(visitor_name.split())
        if not name:
            raise VisitInvalid("the visitor's name is empty", field="visitor_name", code="empty_name")
        person = self.directory.person(receiver_id)
        if person is None:
            raise VisitInvalid(f"no one with id '{receiver_id[:64]}' in the directory (GET "
                               "/api/v1/courier/directory lists them)", field="receiver_id",
                               code="unknown_receiver")
        if not alone:
            self._check_robots()
        now = time.time()
        vid = uuid.uuid4().hex
        v = Visit(vid, name, person.person_id, alone, V.REGISTERED, now, now)
        v2, acts = step_visit(v, Ev("registered"), self.config, now)
        events = [self._visit_event(v2, f"visit of {name} for {person.name} registered at the kiosk ({actor})"
                                    + ("; the visitor goes alone" if alone else "; escort asked"))]
        events += self._notify_events(acts, v2)
        rec = VisitRecord(vid, name, person.person_id, alone, v2.state.value, v2.since_unix_s, now)
        rec, written = self.store.create_visit(rec, events)
        self._announce(written)
        return rec

    def _check_robots(self) -> None:
        robots = self.robots_public()
        if not robots:
            raise NoRobotAvailable(f"no Courier robot on map '{self.directory.map_id}' is connected",
                                   field=None, code="no_robot_available")
        if not any(r["available"] for r in robots):
            why = sorted({str(r["unavailable_reason"]) for r in robots})
            detail = ", ".join(f"{r['robot_id']}: {r['unavailable_reason']}" for r in robots)
            raise NoRobotAvailable(f"no robot available ({detail})", field=None,
                                   code="no_robot_available", reasons=why)

    def answer(self, visit_id: str, accept: bool, actor: str) -> VisitRecord:
        """The receiver accepts or declines (409 when the visit no longer waits for an answer)."""
        return self.visit_event(visit_id, Ev("accept" if accept else "decline"), actor)

    def cancel(self, visit_id: str, actor: str) -> VisitRecord:
        rec = self.get_visit(visit_id)
        robot = self.store.get_robot(rec.robot_id) if rec.robot_id is not None else None
        if robot is not None and robot.data.get("visit_id") == visit_id:
            try:  # the robot coming for or escorting the visitor goes home, cancelling the visit
                self.command(robot.robot_id, "home", actor)
                return self.get_visit(visit_id)
            except CourierActionRefused:
                pass  # blocked or off the link: the visit is cancelled alone
        return self.visit_event(visit_id, Ev("cancelled", {"reason": f"cancelled by {actor}"}), actor)

    def visit_event(self, visit_id: str, e: Ev, actor: str = "", *, now: float | None = None) -> VisitRecord:
        self.get_visit(visit_id)
        refused: list[VisitRefused] = []

        def change(old: VisitRecord) -> tuple[VisitRecord, list[CourierEvent]] | None:
            v = visit_of(old)
            try:
                new, acts = step_visit(v, e, self.config, time.time() if now is None else now)
            except VisitRefused as exc:
                refused.append(exc)
                return None
            if new == v:
                return None
            why = f": {new.reason}" if new.reason and new.state in VISIT_TERMINAL else ""
            msg = f"visit {new.state.value}{why}" + (f" ({actor})" if actor else "")
            return _visit_rec(new, old), [self._visit_event(new, msg), *self._notify_events(acts, new)]

        with self._writes:
            rec, written = self.store.update_visit(visit_id, change)
        if refused:
            raise CourierActionRefused(str(refused[0]), field="visit_id", state=refused[0].state.value)
        self._announce(written)
        assert rec is not None
        return rec

    # ------------------------------------------------------------------ robot commands (tablet, operator)
    def command(self, robot_id: str, name: str, actor: str) -> CourierRobotRecord:
        """``start | pause | resume | home | reset`` on a robot's service (409 naming the state when the
        state does not take it)."""
        self.get_robot(robot_id)
        return self._robot_event(robot_id, Ev(name), actor)

    def _robot_event(self, robot_id: str, e: Ev, actor: str = "") -> CourierRobotRecord:
        refused: list[ActionRefused] = []
        acts_out: list[Action] = []
        held = self._held(robot_id) is not None

        def change(old: CourierRobotRecord | None) -> tuple[CourierRobotRecord, list[CourierEvent]] | None:
            assert old is not None
            s = service_of(old)
            ctx = self.context(self._dock(old, robot_id, None))
            try:
                new, acts = step(s, e, ctx, time.time())
            except ActionRefused as exc:
                refused.append(exc)
                return None
            acts_out.extend(acts)
            events = self._robot_change(old, s, new, acts, cause=f"{e.name} ({actor})" if actor else e.name)
            return self._with_availability(old, s, new, ctx, held, old.dock_id, events)

        with self._writes:
            rec, written = self.store.update_robot(robot_id, change)
        if refused:
            exc = refused[0]
            raise CourierActionRefused(str(exc), field=None, state=exc.state.value, allowed=list(exc.allowed))
        self._announce(written)
        assert rec is not None
        self._execute(robot_id, acts_out, rec)
        return self.store.get_robot(robot_id) or rec

    def _robot_change(self, old: CourierRobotRecord, s: RobotService, new: RobotService,
                      acts: Sequence[Action], cause: str = "") -> list[CourierEvent]:
        """The events of one transition ``s -> new``: ``robot.<state>`` (with the receiver of the visit it
        serves, whose channel gets it), then its ``courier.notify`` / ``courier.alert`` and ``visit.help``."""
        events: list[CourierEvent] = []
        vid = new.visit_id or s.visit_id
        receiver = None
        if vid is not None:
            v = self.store.get_visit(vid)
            receiver = v.receiver_id if v is not None else None
        if new.state is not s.state or new.since_unix_s != s.since_unix_s:
            why = f" ({new.reason})" if new.state in (R.UNAVAILABLE, R.BLOCKED) and new.reason else ""
            sev = "critical" if new.state is R.BLOCKED else ("warning" if new.state in (
                R.UNAVAILABLE, R.RECOVERY, R.PAUSED) else "info")
            after = f" after {cause}" if cause and cause not in ("telemetry", "timeout") else ""
            events.append(CourierEvent(f"robot.{new.state.value}",
                                       f"{s.robot_id}: {_MESSAGES[new.state]}{why}{after}", sev,
                                       robot_id=s.robot_id, visit_id=vid, receiver_id=receiver,
                                       data={"state": new.state.value, "from": s.state.value,
                                             "destination": destination(new)}))
        for a in acts:
            if a.kind in ("notify", "alert"):
                events.append(CourierEvent(f"courier.{a.kind}", str(a.params["message"]),
                                           "warning" if a.kind == "alert" else "info", robot_id=s.robot_id,
                                           visit_id=vid, receiver_id=receiver, audience=str(a.params["to"])))
            elif a.kind == "help":
                events.append(CourierEvent("visit.help", str(a.params["message"]), "warning",
                                           robot_id=s.robot_id, visit_id=vid, receiver_id=receiver,
                                           audience="receiver",
                                           data={"reason": str(a.params["reason"]),
                                                 "robot_state": new.state.value}))
        return events

    def _with_availability(self, old: CourierRobotRecord | None, s0: RobotService, s: RobotService,
                           ctx: Context, held: bool, dock_id: str, events: list[CourierEvent]
                           ) -> tuple[CourierRobotRecord, list[CourierEvent]]:
        """The record of ``s`` with its availability (``available``, ``unavailable_reason`` in its data), and
        ``events`` plus a ``robot.availability`` when the availability changed while the state did not (an
        operator's hold or release, the battery or link rule on a busy robot): a state change has its own
        ``robot.<state>`` event, with the robot as it is after it."""
        ok, why = self._available(s, ctx, held)
        rec = record_of(s, dock_id, available=ok, unavailable_reason=why)
        if old is None or "available" not in old.data:
            return rec, events  # first sight, or a record from before availability was stored: no event
        before = (bool(old.data["available"]), old.data.get("unavailable_reason"))
        moved = s.state is not s0.state or s.since_unix_s != s0.since_unix_s
        if before == (ok, why) or moved:
            return rec, events
        vid = s.visit_id or s0.visit_id
        v = self.store.get_visit(vid) if vid is not None else None
        msg = "available again" if ok else f"unavailable ({why})"
        return rec, [*events, CourierEvent(
            "robot.availability", f"{s.robot_id}: {msg}", "info" if ok else "warning", robot_id=s.robot_id,
            visit_id=vid, receiver_id=v.receiver_id if v is not None else None,
            data={"available": ok, "reason": why, "state": s.state.value, "was_available": before[0],
                  "was_reason": before[1]})]

    # ------------------------------------------------------------------ the loop
    def tick_all(self) -> int:
        """Start a tick of every robot service whose lease this process holds, and the dispatcher's."""
        started = 0
        try:
            ids = self.courier_robot_ids()
        except Exception as exc:
            log.warning("courier robots not read: %s", exc)
            return 0
        for key in [f"robot:{rid}" for rid in ids] + ["dispatch"]:
            if self._loop.busy(key) or not self.leases.hold(key):
                continue
            if self._loop.submit(key, functools.partial(self._run, key)):
                started += 1
        return started

    def _run(self, key: str) -> None:
        t0 = time.monotonic()
        try:
            if key == "dispatch":
                self.dispatch()
            else:
                self.tick_robot(key.split(":", 1)[1])
        except Exception:
            log.exception("courier tick %s failed", key)
        finally:
            self.stats["ticks"] += 1
            self.stats["max_tick_s"] = max(self.stats["max_tick_s"], time.monotonic() - t0)

    def tick_robot(self, robot_id: str, now: float | None = None) -> None:
        """One step of one robot's service (the caller holds its lease)."""
        obs = self.observe(robot_id)
        held = self._held(robot_id) is not None
        acts_out: list[Action] = []

        def change(old: CourierRobotRecord | None) -> tuple[CourierRobotRecord, list[CourierEvent]] | None:
            t = time.time() if now is None else now
            if old is None:
                return self._first_sight(robot_id, obs, t, acts_out, held)
            s0 = service_of(old)
            ctx = self.context(self._dock(old, robot_id, obs.pose))
            s = s0
            acts: list[Action] = []
            events: list[CourierEvent] = []
            for e in derive_events(s0, obs, ctx):
                s1, more = step(s, e, ctx, t)
                if more or s1.state is not s.state or s1.since_unix_s != s.since_unix_s:
                    events += self._robot_change(old, s, s1, more, cause=e.name)  # one per transition
                s = s1
                acts.extend(more)
            rec, events = self._with_availability(old, s0, s, ctx, held, old.dock_id, events)
            if (replace(s, battery_pct=None) == replace(s0, battery_pct=None)
                    and abs((s.battery_pct or 0.0) - (s0.battery_pct or 0.0)) < 1.0
                    and rec.data["available"] == old.data.get("available")
                    and rec.data["unavailable_reason"] == old.data.get("unavailable_reason")):
                return None  # nothing but a battery change under 1 %: no write
            acts_out.extend(acts)
            return rec, events

        with self._writes:
            rec, written = self.store.update_robot(robot_id, change)
        self._announce(written)
        if rec is not None and acts_out:
            self._execute(robot_id, acts_out, rec)

    def _first_sight(self, robot_id: str, obs: Observation, now: float, acts_out: list[Action], held: bool
                     ) -> tuple[CourierRobotRecord, list[CourierEvent]]:
        dock = self._dock(None, robot_id, obs.pose)
        at_dock = obs.pose is not None and math.hypot(obs.pose[0] - dock.pose[0],
                                                      obs.pose[1] - dock.pose[1]) <= AT_DOCK_M
        if at_dock:
            s = RobotService(robot_id, R.DOCKED, now, battery_pct=obs.battery_pct)
        else:
            s = RobotService(robot_id, R.RETURNING, now, battery_pct=obs.battery_pct, goal=dock.pre_dock,
                             goal_unix_s=now)
            acts_out.append(Action("goto", {"pose": dock.pre_dock, "planner": self.config.planner,
                                            "purpose": "dock"}))
        ev = CourierEvent(f"robot.{s.state.value}", f"{robot_id} joins the Courier service: "
                          f"{_MESSAGES[s.state]} ({dock.dock_id})", robot_id=robot_id,
                          data={"state": s.state.value, "dock_id": dock.dock_id,
                                "destination": destination(s)})
        return self._with_availability(None, s, s, self.context(dock), held, dock.dock_id, [ev])

    # ------------------------------------------------------------------ dispatch: visit time-outs, assignment
    def dispatch(self, now: float | None = None) -> None:
        """Visit time-outs, then each visit waiting for a robot gets the nearest available one."""
        for v in self.list_visits(1000, open_only=True):
            self.visit_event(v.visit_id, Ev("timeout"), now=now)
        waiting = [v for v in self.list_visits(1000, open_only=True)
                   if VisitState(v.state) is V.WAITING_FOR_ROBOT and v.robot_id is None]
        for v in sorted(waiting, key=lambda r: r.created_unix_s):
            cands = []
            for rec in self.store.list_robots():
                if self._held(rec.robot_id) is not None:
                    continue
                obs = self.observe(rec.robot_id)
                cands.append(Candidate(service_of(rec), obs.pose))
            rid, _why = assign_robot(cands, self.context(self.directory.docks[0]))
            if rid is None:
                return
            person = self.directory.person(v.receiver_id)
            if person is None:
                self.visit_event(v.visit_id, Ev("failed", {"reason": "the receiver left the directory"}))
                continue
            try:
                self._robot_event(rid, Ev("assign", {"visit_id": v.visit_id, "office": person.pose}))
            except CourierActionRefused:
                continue
            self.visit_event(v.visit_id, Ev("assigned", {"robot_id": rid}))

    # ------------------------------------------------------------------ actions
    def _execute(self, robot_id: str, acts: Sequence[Action], rec: CourierRobotRecord) -> None:
        for a in acts:
            try:
                if a.kind == "goto":
                    if self._held(robot_id) is not None:
                        self._announce(self.store.add_events([CourierEvent(
                            "courier.goal_withheld", f"{robot_id} is held by an operator: no Courier goal "
                            "is sent until it is released", "warning", robot_id=robot_id,
                            audience="operator")]))
                        continue
                    self.nav.goal(robot_id, _pose3(a.params["pose"]) or (0.0, 0.0, 0.0),
                                  str(a.params.get("planner", self.config.planner)))
                elif a.kind == "stop":
                    self.nav.stop(robot_id)
                elif a.kind == "dock":
                    x, y, th = _pose3(a.params["pose"]) or (0.0, 0.0, 0.0)
                    ack = self.fleet.command("robot", robot_id, "dock", {"x_m": x, "y_m": y, "theta_rad": th},
                                             self.settings.fleet.command_timeout_s)
                    result = getattr(getattr(ack, "result", None), "value", None)
                    if result != "accepted":
                        self._announce(self.store.add_events([CourierEvent(
                            "courier.dock_refused", f"{robot_id} did not accept the dock command "
                            f"({result or 'no answer'})", "warning", robot_id=robot_id,
                            audience="operator")]))
                elif a.kind == "visit":
                    vid = str(a.params["visit_id"])
                    reason = a.params.get("reason") or ""
                    self.visit_event(vid, Ev(str(a.params["event"]), {"reason": reason}))
            except Exception as exc:  # one failed action does not stop the others
                log.warning("courier action %s for %s failed: %s", a.kind, robot_id, exc)
                self._announce(self.store.add_events([CourierEvent(
                    "courier.action_failed", f"{robot_id}: {a.kind} failed: {exc}", "warning",
                    robot_id=robot_id, audience="operator")]))

    # ------------------------------------------------------------------ events
    def _visit_event(self, v: Visit, message: str) -> CourierEvent:
        return CourierEvent(f"visit.{v.state.value}", message,
                            "warning" if v.state in (V.FAILED, V.NO_ANSWER) else "info", robot_id=v.robot_id,
                            visit_id=v.visit_id, receiver_id=v.receiver_id,
                            data={"state": v.state.value, "reason": v.reason})

    def _notify_events(self, acts: Sequence[Action], v: Visit) -> list[CourierEvent]:
        return [CourierEvent(f"courier.{a.kind}", str(a.params["message"]), robot_id=v.robot_id,
                             visit_id=v.visit_id, receiver_id=v.receiver_id, audience=str(a.params["to"]))
                for a in acts if a.kind in ("notify", "alert")]

    def _announce(self, events: Sequence[CourierEvent]) -> None:
        for e in events:
            self._listeners.notify(e.public())
            try:
                sev = {"warning": Severity.WARNING, "critical": Severity.CRITICAL}.get(e.severity,
                                                                                       Severity.INFO)
                self.fleet.record_event(Event(source_kind="cloud", source_id=e.robot_id or "courier",
                                              t_unix_s=e.t_unix_s or time.time(), name=e.name, severity=sev,
                                              message=f"courier: {e.message}",
                                              data={"visit_id": e.visit_id, "audience": e.audience,
                                                    "seq": e.seq}))
            except Exception:
                log.exception("courier event not recorded on the fleet stream")
