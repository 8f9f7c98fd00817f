"""Mission routes: request a drone mission (202), follow it (GET, or the WebSocket on the same path: snapshot,
then every event in order), abort it, declare an emergency, ask for a re-plan, and export its operational
intent (ASTM F3548 4D volumes).

Thin: the Coordination Manager (:class:`app.coordinator.service.CoordinationManager`, started in this router's
lifespan) checks, records and drives each mission; refusals are its typed errors, answered by the handlers
registered once (422 naming the field, 409 for a vehicle offline or busy or a finished mission, 404).
Mutating routes are audited. An operator's mission or abort holds the drone (:mod:`app.api.holds`): an
automatic client's new mission for it is refused (409 ``operator_hold``) until an operator releases it.
"""

from __future__ import annotations

import threading
import uuid
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from typing import Annotated, Any

from fastapi import (
    APIRouter,
    Depends,
    FastAPI,
    Query,
    Request,
    Response,
    WebSocket,
    WebSocketException,
    status,
)
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse

from app.api.audit import audited
from app.api.auth import Principal, Role
from app.api.deps import (
    WS_NOT_FOUND,
    Broker,
    Commander,
    FleetDep,
    Reader,
    SettingsDep,
    StoreDep,
    StreamReader,
    require,
)
from app.api.errors import error_responses
from app.api.holds import refuse_if_held, take_hold
from app.api.schemas import (
    MissionCreate,
    MissionEventPublic,
    MissionPublic,
    MissionSummaryPublic,
    PriorityPublic,
)
from app.api.streaming import Deltas, StreamSource, serve_stream
from app.coordinator.exceptions import MissionNotFound
from app.coordinator.intent import intent_document, volumes_of
from app.coordinator.machine import TERMINAL, MissionState
from app.coordinator.service import CoordinationManager, Leases, timetable_of
from app.navigator.sweeper import JobSweeper
from app.store.missions import MissionRecord

MISSION_ROLES = frozenset({Role.OPERATOR, Role.SERVICE})
MissionRequester = Annotated[Principal, Depends(require(MISSION_ROLES, "request missions"))]


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    """Start the Coordination Manager with the API (it resumes the monitoring of open missions)."""
    import redis

    settings = app.state.settings
    client = redis.Redis.from_url(settings.redis.url, socket_timeout=2.0, socket_connect_timeout=2.0)
    broker = Broker(app.state.celery, client)  # jobs recorded only if the queue takes them
    manager = CoordinationManager(settings, app.state.store, app.state.fleet, broker, client)
    app.state.missions = manager
    manager.start()
    # every open job of any kind is looked at, not only those a route or a mission reads (one replica)
    sweep_lease = JobSweepLease(client, f"sweeper-{uuid.uuid4().hex[:12]}", settings.riskmap.stale_after_s)
    sweeper = JobSweeper(app.state.store, broker, settings.riskmap.stale_after_s,
                         hold=lambda: sweep_lease.hold("all"))
    app.state.job_sweeper = sweeper
    sweeper.start()
    try:
        yield
    finally:
        sweeper.stop()
        sweep_lease.release("all")
        manager.stop()
        client.close()


class JobSweepLease(Leases):
    """The job sweeper's lease (one replica sweeps)."""

    PREFIX = "cloudnav:jobs:sweeper:lease:"


router = APIRouter(prefix="/api/v1", tags=["missions"], lifespan=_lifespan)


def _manager(request: Request) -> CoordinationManager:
    return request.app.state.missions  # type: ignore[no-any-return]


Manager = Annotated[CoordinationManager, Depends(_manager)]


def _links(mission_id: str) -> dict[str, str]:
    base = f"/api/v1/missions/{mission_id}"
    return {"self": base, "intent": f"{base}/intent", "report": f"{base}/report", "stream": base}


def _summary(m: MissionRecord) -> dict[str, Any]:
    return {"id": m.mission_id, "vehicle_id": m.vehicle_id, "state": m.state, "reason": m.reason,
            "mission_type": m.mission_type, "priority": m.priority, "emergency": m.emergency,
            "created_unix_s": m.created_unix_s, "updated_unix_s": m.updated_unix_s,
            "links": _links(m.mission_id)}


def mission_public(m: MissionRecord, track: list[tuple[float, float, float, float]]) -> dict[str, Any]:
    """The mission resource (REST and the stream's snapshot)."""
    d = m.data
    tt = None
    if d.get("timetable"):
        t = timetable_of(d)
        tt = {"departure_unix_s": t.departure_unix_s, "arrival_unix_s": t.arrival_unix_s,
              "length_m": t.length_m, "cruise_speed_mps": d["timetable"]["cruise_speed_mps"],
              "altitude_m": t.altitude_m}
    return {
        **_summary(m), "request": m.request, "operational_area": d.get("area"), "aircraft": d.get("aircraft"),
        "planner": d.get("planner"), "riskmap_job": d.get("riskmap_job"), "map_version": d.get("map_version"),
        "plan_id": d.get("plan_id"), "plan": d.get("plan"), "timetable": tt,
        "items": len(d["items"]) if d.get("items") else None, "current_item": d.get("current_item"),
        "deviation": d.get("deviation"), "off_schedule": d.get("off_schedule"),
        "last_replan": d.get("last_replan"), "track": [list(s) for s in track],
    }


@router.post("/missions", status_code=status.HTTP_202_ACCEPTED, response_model=MissionPublic,
             responses=error_responses(401, 403, 409, 422, 503),
             summary="Request a drone mission: operational area and priority assigned, risk map and plan "
                     "computed, mission uploaded and flown (follow it on GET or the WebSocket)")
def create_mission(body: MissionCreate, response: Response, store: StoreDep, fleet: FleetDep,
                   manager: Manager, who: MissionRequester) -> Any:
    def create() -> MissionRecord:
        refuse_if_held(fleet, who, "uav", body.vehicle_id)
        m = manager.create(body, who.name)
        take_hold(store, fleet, who, "uav", body.vehicle_id, "mission.create")
        return m

    m = audited(store, who, "mission.create", "uav", body.vehicle_id, body.model_dump(mode="json"), create,
                status_code=202)
    response.headers["Location"] = f"/api/v1/missions/{m.mission_id}"
    return mission_public(m, [])


@router.get("/missions", response_model=list[MissionSummaryPublic], responses=error_responses(401, 422),
            summary="Missions, newest first")
def list_missions(manager: Manager, _: Reader, limit: int = Query(default=50, ge=1, le=500),
                  active: bool = Query(default=False, description="only missions not yet ended")
                  ) -> list[dict[str, Any]]:
    return [_summary(m) for m in manager.list(limit, active_only=active)]


@router.get("/missions/priorities", response_model=list[PriorityPublic], responses=error_responses(401),
            summary="The priority of each mission type (configurable; higher wins)")
def list_priorities(manager: Manager, _: Reader) -> list[dict[str, Any]]:
    table = manager.cfg.priorities
    return [{"mission_type": k, "priority": v} for k, v in sorted(table.items(), key=lambda kv: -kv[1])]


@router.get("/missions/{mission_id}", response_model=MissionPublic, responses=error_responses(401, 404, 422),
            summary="One mission: state, reason, area, priority, plan, timetable, flown track, current item")
def get_mission(mission_id: str, manager: Manager, _: Reader) -> dict[str, Any]:
    m = manager.get(mission_id)
    return mission_public(m, manager.missions.track(m.mission_id))


@router.get("/missions/{mission_id}/events", response_model=list[MissionEventPublic],
            responses=error_responses(401, 404, 422), summary="The mission's events in order")
def mission_events(mission_id: str, manager: Manager, _: Reader,
                   after: int = Query(default=0, ge=0, le=2**63 - 1,  # the store's integers
                                     description="only events with seq > after")
                   ) -> list[dict[str, Any]]:
    m = manager.get(mission_id)
    return [e.public(m.mission_id) for e in manager.missions.events(m.mission_id, after)]


@router.get("/missions/{mission_id}/intent", response_model=dict[str, Any],
            responses=error_responses(401, 404, 422),
            summary="The mission's operational intent: ASTM F3548-21 4D volumes of its plan in force")
def mission_intent(mission_id: str, manager: Manager, _: Reader) -> dict[str, Any]:
    m = manager.get(mission_id)
    volumes = []
    if m.data.get("timetable"):
        volumes = volumes_of(timetable_of(m.data), separation_m=manager.cfg.separation_m,
                             separation_s=manager.cfg.separation_s)
    state = "deviating" if m.data.get("off_schedule") else ("emergency" if m.emergency else m.state)
    return intent_document(m.mission_id, priority=m.priority, state=state, volumes=volumes,
                           version=int(m.data.get("revision", 0)) + 1)


_HTML = {200: {"description": "An HTML page", "content": {"text/html": {"schema": {"type": "string"}}}}}


@router.get("/missions/{mission_id}/report", response_class=Response,
            responses={**_HTML, **error_responses(401, 404, 422)},
            summary="The mission's risk report (HTML): map, planned and flown paths, risk profile against "
                    "the ELOS, expected casualties, aircraft and assumptions (thesis §3.5)")
def mission_report(mission_id: str, manager: Manager, settings: SettingsDep, _: Reader) -> HTMLResponse:
    import dataclasses
    import json

    from app.coordinator.report import render_report, riskmap_data_url
    from app.navigator.maps.repository import RiskMapRepository
    from app.riskmap.aircraft import get_aircraft

    m = manager.get(mission_id)
    public = mission_public(m, manager.missions.track(m.mission_id))
    public["plans"] = [p for p in (m.data.get("plans") or []) if p]
    events = [e.public(m.mission_id) for e in manager.missions.events(m.mission_id)]
    aircraft = None
    if m.data.get("aircraft"):
        try:
            aircraft = dataclasses.asdict(get_aircraft(str(m.data["aircraft"])))
        except Exception:
            aircraft = {"id": m.data["aircraft"]}
    png_url, meta, elos = None, None, None
    version = m.data.get("map_version")
    repo = RiskMapRepository(settings.data_dir / "riskmaps")
    if version and repo.exists(str(version)):
        folder = repo.path(str(version))
        if (folder / "meta.json").exists():
            meta = json.loads((folder / "meta.json").read_text(encoding="utf-8"))
            elos = (meta.get("stats") or {}).get("elos_per_h") or meta.get("elos_per_h")
        if (folder / "preview.png").exists():
            rows, cols = repo.load(str(version)).total_per_h.shape
            png_url = riskmap_data_url((folder / "preview.png").read_bytes(), rows, cols)
    html = render_report(public, events, riskmap_png_url=png_url, aircraft=aircraft, elos_per_h=elos,
                         riskmap=meta)
    return HTMLResponse(html)


def _action(name: str, fn: Callable[[CoordinationManager, str, str], MissionRecord]) -> Callable[..., Any]:
    def route(mission_id: str, store: StoreDep, fleet: FleetDep, manager: Manager, who: Commander) -> Any:
        def act() -> MissionRecord:
            if name == "abort":  # the operator takes the drone: no automatic mission replaces the aborted one
                take_hold(store, fleet, who, "uav", manager.get(mission_id).vehicle_id, "mission.abort")
            return fn(manager, mission_id, who.name)

        m = audited(store, who, f"mission.{name}", "mission", mission_id, {}, act)
        return mission_public(m, manager.missions.track(m.mission_id))

    route.__name__ = f"mission_{name}"
    return route


router.post("/missions/{mission_id}/abort", response_model=MissionPublic,
            responses=error_responses(401, 403, 404, 409, 422),
            summary="Abort: a flying vehicle returns to launch; the mission ends aborted")(
    _action("abort", CoordinationManager.abort))
router.post("/missions/{mission_id}/emergency", response_model=MissionPublic,
            responses=error_responses(401, 403, 404, 409, 422),
            summary="Declare an emergency: highest priority; missions sharing the area give way")(
    _action("emergency", CoordinationManager.emergency))
router.post("/missions/{mission_id}/replan", response_model=MissionPublic,
            responses=error_responses(401, 403, 404, 409, 422),
            summary="Re-plan (in flight: from the vehicle's position) and upload the updated mission")(
    _action("replan", CoordinationManager.request_replan))


class MissionStream(StreamSource):
    """Snapshot of the mission, then one ``event`` message per mission event in ``seq`` order (none
    skipped), each with the mission's state after it; closes (1000) after the event that ends the mission.
    Woken by the Coordination Manager of this process; a 1 s poll covers a mission another replica
    monitors."""

    poll_s = 1.0

    def __init__(self, manager: CoordinationManager, mission: MissionRecord) -> None:
        self.manager, self.mission_id, self.seq = manager, mission.mission_id, 0
        self._wake: Callable[[], None] | None = None
        self._lock = threading.Lock()

    def _on_event(self, mission_id: str, _event: dict[str, Any]) -> None:
        if mission_id == self.mission_id and self._wake is not None:
            self._wake()

    def subscribe(self, wake: Callable[[], None]) -> None:
        self._wake = wake
        self.manager.add_listener(self._on_event)

    def unsubscribe(self) -> None:
        self.manager.remove_listener(self._on_event)

    async def snapshot(self) -> dict[str, Any]:
        m = await run_in_threadpool(self.manager.get, self.mission_id)
        track = await run_in_threadpool(self.manager.missions.track, self.mission_id)
        self.seq = m.seq
        self.finished = MissionState(m.state) in TERMINAL
        return {"type": "snapshot", "mission": mission_public(m, track)}

    async def deltas(self) -> Deltas:
        out = Deltas()
        events = await run_in_threadpool(self.manager.missions.events, self.mission_id, self.seq)
        if not events:
            return out
        m = await run_in_threadpool(self.manager.get, self.mission_id)
        for e in events:
            self.seq = e.seq
            out.messages.append({"type": "event", "event": e.public(self.mission_id), "state": m.state})
        self.finished = MissionState(m.state) in TERMINAL and self.seq >= m.seq
        return out


@router.websocket("/missions/{mission_id}")
async def mission_stream(websocket: WebSocket, mission_id: str, _: StreamReader) -> None:
    """Snapshot, then every event of the mission in order; closes when it ends. ``?token=`` authenticates
    (4401 / 4403 when refused; 4404 for an unknown mission)."""
    manager: CoordinationManager = websocket.app.state.missions
    try:
        m = await run_in_threadpool(manager.get, mission_id)
    except MissionNotFound:
        raise WebSocketException(WS_NOT_FOUND, f"no mission with id '{mission_id}'") from None
    await serve_stream(websocket, MissionStream(manager, m))


__all__ = ["mission_public", "router"]
