"""Courier routes (thesis §9.2): the reception kiosk registers a visit (202), the receiver accepts or
declines it, the robot's tablet starts, pauses, resumes or sends home its robot; everyone reads the
directory, the visits and the robot services, and the apps follow the service on one WebSocket channel
(snapshot, then every event in order).

Thin: the Courier Service Manager (:class:`app.coordinator.courier.service.CourierManager`, started in this
router's lifespan) checks, records and drives visits and robots; refusals are its typed errors, answered by
the handlers registered once (422 naming the field, 404, 409 naming the state); "no robot available" is a 503
with the reasons (battery, link, busy, blocked, operator_hold). Mutating routes are audited.

Auth (``Authorization: Bearer``; ``?token=`` on the WebSocket): the apps run on devices, not people's
accounts. The kiosk uses a ``service`` token; so do the receivers' phones and the robot tablets. A
``service`` token named ``courier-receiver:<person id>`` may answer only that person's visits, one named
``courier-tablet:<robot id>`` may command only that robot (403 ``wrong_device`` otherwise); any other
``service`` token and operators may do everything, and only an operator may ``reset`` a blocked robot.
Viewers read.
"""

from __future__ import annotations

import logging
import threading
import time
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

from app.api.audit import audited
from app.api.auth import Principal, Role
from app.api.deps import WS_NOT_FOUND, Commander, Reader, StoreDep, StreamReader, require
from app.api.errors import ApiError, error_responses
from app.api.metrics import read_courier_metrics
from app.api.routes import robot_nav
from app.api.schemas.courier import (
    CourierDirectoryPublic,
    CourierEventPublic,
    CourierMetricsPublic,
    CourierRobotPublic,
    VisitCreate,
    VisitPublic,
)
from app.api.streaming import Deltas, StreamSource, serve_stream
from app.coordinator.courier.directory import DirectoryError
from app.coordinator.courier.exceptions import NoRobotAvailable, RobotNotFound
from app.coordinator.courier.machine import VisitState
from app.coordinator.courier.service import CourierManager
from app.store.courier import CourierEvent, VisitRecord
from protocol import NavGoal, Pose

log = logging.getLogger(__name__)

COURIER_ROLES = frozenset({Role.OPERATOR, Role.SERVICE})
CourierClient = Annotated[Principal, Depends(require(COURIER_ROLES, "use the Courier service"))]
RECEIVER_PREFIX = "courier-receiver:"
TABLET_PREFIX = "courier-tablet:"
APPS = ("kiosk", "receiver", "tablet")


class RobotNav:
    """The manager's robot-navigation port: goals and stops through the robot-navigation routes' publisher
    (:func:`app.api.routes.robot_nav._publish`), paths and controller state from their view."""

    def __init__(self, app: Any) -> None:
        self.app = app

    def goal(self, robot_id: str, pose: tuple[float, float, float], planner: str) -> None:
        goal = NavGoal(robot_id=robot_id, action="goal", planner=planner,  # type: ignore[arg-type]
                       issued_unix_s=time.time(), goal=Pose(x_m=pose[0], y_m=pose[1], theta_rad=pose[2]))
        robot_nav._publish(self.app.state.fleet, goal)

    def stop(self, robot_id: str) -> None:
        robot_nav._publish(self.app.state.fleet, NavGoal(robot_id=robot_id, action="stop",
                                                         issued_unix_s=time.time()))

    def latest(self, robot_id: str, topic: str) -> dict[str, Any] | None:
        return robot_nav.nav_view(self.app).latest(robot_id, topic)[1]


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    """Start the Courier Service Manager with the API (it reloads every service where it was). A directory
    that does not load leaves the service off: its routes answer 503 ``courier_unavailable`` with the
    reason."""
    import redis

    settings = app.state.settings
    client = redis.Redis.from_url(settings.redis.url, socket_timeout=2.0, socket_connect_timeout=2.0)
    app.state.courier, app.state.courier_error = None, None
    try:
        manager = CourierManager(settings, app.state.store, app.state.fleet, RobotNav(app), client)
    except DirectoryError as exc:
        log.error("the Courier service is off: %s", exc)
        app.state.courier_error = str(exc)
        try:
            yield
        finally:
            client.close()
        return
    app.state.courier = manager
    manager.start()
    try:
        yield
    finally:
        manager.stop()
        client.close()


router = APIRouter(prefix="/api/v1/courier", tags=["courier"], lifespan=_lifespan)


def _manager(request: Request) -> CourierManager:
    m = getattr(request.app.state, "courier", None)
    if m is None:
        raise ApiError(503, "courier_unavailable", "the Courier service is off: "
                       f"{getattr(request.app.state, 'courier_error', None) or 'not started'}")
    return m  # type: ignore[no-any-return]


Manager = Annotated[CourierManager, Depends(_manager)]


def _bound(who: Principal, prefix: str, target: str, what: str) -> None:
    """403 when a device token bound to another receiver / robot acts on this one."""
    if who.role is Role.SERVICE and who.name.startswith(prefix) and who.name[len(prefix):] != target:
        raise ApiError(403, "wrong_device", f"this {what} token ('{who.name}') is for "
                       f"'{who.name[len(prefix):]}', not '{target}'")


def _no_robot(exc: NoRobotAvailable) -> ApiError:
    return ApiError(503, exc.code, f"no robot available: {exc.reason}",
                    reason=f"{exc.reason}" + (f" (reasons: {', '.join(exc.reasons)})" if exc.reasons else ""))


def visit_public(m: CourierManager, v: VisitRecord) -> dict[str, Any]:
    """The visit resource (REST and the channel)."""
    person = m.directory.person(v.receiver_id)
    t = m.config.timeouts
    state = VisitState(v.state)
    deadline = None
    if state is VisitState.AWAITING_RECEIVER:
        deadline = v.since_unix_s + t.receiver_answer_s
    elif state is VisitState.WAITING_FOR_ROBOT and v.robot_id is None:
        deadline = v.since_unix_s + t.robot_wait_s
    return {"id": v.visit_id, "visitor_name": v.visitor_name, "receiver_id": v.receiver_id,
            "receiver_name": person.name if person else None, "office": person.office if person else None,
            "alone": v.alone, "state": v.state, "since_unix_s": v.since_unix_s,
            "created_unix_s": v.created_unix_s,
            "updated_unix_s": v.updated_unix_s, "robot_id": v.robot_id, "reason": v.reason,
            "deadline_unix_s": deadline}


# ------------------------------------------------------------------------------------------- directory
@router.get("/directory", response_model=CourierDirectoryPublic, responses=error_responses(401, 503),
            summary="The people a visitor may ask for, their offices, the reception and the docks")
def get_directory(manager: Manager, _: Reader) -> dict[str, Any]:
    return manager.directory.public()


# ------------------------------------------------------------------------------------------- visits
@router.post("/visits", status_code=status.HTTP_202_ACCEPTED, response_model=VisitPublic,
             responses=error_responses(401, 403, 422, 503),
             summary="The kiosk registers a visit: the receiver is notified (accept / decline); with an "
                     "escort, a robot comes to the reception once accepted (503 when no robot is available)")
def create_visit(body: VisitCreate, response: Response, store: StoreDep, manager: Manager,
                 who: CourierClient) -> Any:
    def act() -> VisitRecord:
        try:
            return manager.create_visit(body.visitor_name, body.receiver_id, body.alone, who.name)
        except NoRobotAvailable as exc:
            raise _no_robot(exc) from None

    v = audited(store, who, "courier.visit", "courier", body.receiver_id[:64],
                {"receiver_id": body.receiver_id, "alone": body.alone}, act, status_code=202)
    response.headers["Location"] = f"/api/v1/courier/visits/{v.visit_id}"
    return visit_public(manager, v)


@router.get("/visits", response_model=list[VisitPublic], responses=error_responses(401, 422, 503),
            summary="Visits, newest first")
def list_visits(manager: Manager, _: Reader, limit: int = Query(default=50, ge=1, le=500),
                open: bool = Query(default=False, description="only visits not yet ended"),
                receiver_id: str | None = Query(default=None, max_length=64, description="only this "
                                                "receiver's")) -> list[dict[str, Any]]:
    return [visit_public(manager, v) for v in manager.list_visits(limit, open_only=open,
                                                                   receiver_id=receiver_id)]


@router.get("/visits/{visit_id}", response_model=VisitPublic, responses=error_responses(401, 404, 422, 503),
            summary="One visit and where it is")
def get_visit(visit_id: str, manager: Manager, _: Reader) -> dict[str, Any]:
    return visit_public(manager, manager.get_visit(visit_id))


def _visit_action(name: str, fn: Callable[[CourierManager, str, str], VisitRecord]) -> Callable[..., Any]:
    def route(visit_id: str, store: StoreDep, manager: Manager, who: CourierClient) -> Any:
        def act() -> VisitRecord:
            v = manager.get_visit(visit_id)
            _bound(who, RECEIVER_PREFIX, v.receiver_id, "receiver")
            return fn(manager, visit_id, who.name)

        return visit_public(manager, audited(store, who, f"courier.{name}", "visit", visit_id[:64], {}, act))

    route.__name__ = f"visit_{name}"
    return route


for _name, _fn, _summary in (
    ("accept", lambda m, vid, who: m.answer(vid, True, who), "The receiver accepts: the visitor goes alone, "
     "or a robot comes to the reception"),
    ("decline", lambda m, vid, who: m.answer(vid, False, who), "The receiver declines: the kiosk tells the "
     "visitor the person is not available"),
    ("cancel", lambda m, vid, who: m.cancel(vid, who), "Cancel a visit (an escorting robot goes home)"),
):
    router.post(f"/visits/{{visit_id}}/{_name}", response_model=VisitPublic,
                responses=error_responses(401, 403, 404, 409, 422, 503), summary=_summary)(
        _visit_action(_name, _fn))


# ------------------------------------------------------------------------------------------- metrics
@router.get("/metrics", response_model=CourierMetricsPublic, responses=error_responses(401, 422, 503),
            summary="The service's metrics since a time: visits, waiting and escort times, failures by "
                    "reason, the robots' states (the dashboard's Services panel)")
def get_metrics(manager: Manager, _: Reader,
                since_unix_s: float = Query(default=0.0, ge=0, le=1e11)) -> dict[str, Any]:
    return {"since_unix_s": since_unix_s, **read_courier_metrics(manager.store, since_unix_s).public()}


# ------------------------------------------------------------------------------------------- robots
@router.get("/robots", response_model=list[CourierRobotPublic], responses=error_responses(401, 503),
            summary="Each Courier robot's service: state, battery, availability with the reason, its buttons")
def list_robots(manager: Manager, _: Reader) -> list[dict[str, Any]]:
    return manager.robots_public()


@router.get("/robots/{robot_id}", response_model=CourierRobotPublic,
            responses=error_responses(401, 404, 422, 503), summary="One robot's Courier service")
def get_robot(robot_id: str, manager: Manager, _: Reader) -> dict[str, Any]:
    return manager.robot_public(manager.get_robot(robot_id))


def _robot_action(name: str, operator_only: bool = False) -> Callable[..., Any]:
    def route(robot_id: str, store: StoreDep, manager: Manager, who: Principal) -> Any:
        def act() -> dict[str, Any]:
            _bound(who, TABLET_PREFIX, robot_id, "tablet")
            return manager.robot_public(manager.command(robot_id, name, who.name))

        return audited(store, who, f"courier.{name}", "robot", robot_id[:64], {}, act)

    route.__annotations__["who"] = Commander if operator_only else CourierClient
    route.__name__ = f"courier_robot_{name}"
    return route


for _name, _summary in (
    ("start", "The tablet's Start: a ready robot escorts its visitor to the office (409 in any other state)"),
    ("pause", "Pause the escort: the robot stops (back home after the pause time-out)"),
    ("resume", "Resume the escort after a pause"),
    ("home", "Send the robot home: the visit is cancelled, the robot returns to its dock"),
    ("reset", "Operators: restart a blocked robot's service (it returns to its dock)"),
):
    router.post(f"/robots/{{robot_id}}/{_name}", response_model=CourierRobotPublic,
                responses=error_responses(401, 403, 404, 409, 422, 503), summary=_summary)(
        _robot_action(_name, operator_only=_name == "reset"))


@router.get("/events", response_model=list[CourierEventPublic], responses=error_responses(401, 422, 503),
            summary="The service's events in order (one sequence for the whole service)")
def list_events(manager: Manager, _: Reader, after: int = Query(default=0, ge=0, le=2**63 - 1),
                limit: int = Query(default=200, ge=1, le=1000)) -> list[dict[str, Any]]:
    return [e.public() for e in manager.store.events(after, limit)]


# ------------------------------------------------------------------------------------------- the channel
class CourierChannel(StreamSource):
    """Snapshot (the visits and robots this app shows; the directory for the kiosk), then one ``event``
    message per service event for this app, in ``seq`` order, each with the visit and robot it concerns as
    they are after it. A receiver gets the events of its own visits: theirs, ``visit.help``, and the
    ``robot.*`` events (state, destination, availability) of the robot serving one of them. Woken by the
    manager of this process; a 1 s poll covers changes made by another replica. The tablet also gets
    ``{"type": "robot", "robot": ...}`` when its robot's light signals, battery (whole %), buttons or
    recovery behaviour change (polled every 0.5 s)."""

    poll_s = 1.0

    def __init__(self, manager: CourierManager, app: str, receiver_id: str | None, robot_id: str | None
                 ) -> None:
        self.manager, self.app, self.receiver_id, self.robot_id = manager, app, receiver_id, robot_id
        self.seq = 0
        self.poll_s = 0.5 if app == "tablet" else 1.0
        self._robot_key: tuple[Any, ...] | None = None
        self._wake: Callable[[], None] | None = None
        self._lock = threading.Lock()

    def _on_event(self, _event: dict[str, Any]) -> None:
        if self._wake is not None:
            self._wake()

    def subscribe(self, wake: Callable[[], None]) -> None:
        self._wake = wake
        self.manager.add_listener(self._on_event)

    def unsubscribe(self) -> None:
        self.manager.remove_listener(self._on_event)

    def _for_me(self, e: CourierEvent) -> bool:
        if e.audience == "operator":
            return False
        if self.app == "receiver":
            return e.receiver_id == self.receiver_id and e.audience in ("all", "receiver")
        if self.app == "tablet":
            return e.robot_id == self.robot_id and e.audience in ("all", "tablet")
        return (e.audience in ("all", "kiosk") and e.visit_id is not None) or e.name.startswith("robot.")

    def _snapshot(self) -> dict[str, Any]:
        m = self.manager
        self.seq = m.store.last_seq()
        visits = m.list_visits(100, open_only=True, receiver_id=self.receiver_id)
        robots = m.robots_public()
        if self.app == "tablet":
            robots = [r for r in robots if r["robot_id"] == self.robot_id]
            visits = [v for v in visits if v.robot_id == self.robot_id]
        out: dict[str, Any] = {"type": "snapshot", "app": self.app, "seq": self.seq, "t_unix_s": time.time(),
                               "visits": [visit_public(m, v) for v in visits], "robots": robots}
        if self.app == "kiosk":
            out["directory"] = m.directory.public()
        if self.app == "tablet" and robots:
            self._robot_key = self._key(robots[0])
        return out

    @staticmethod
    def _key(r: dict[str, Any]) -> tuple[Any, ...]:
        b = r.get("battery_pct")
        return (r["state"], tuple(r["lights"]), None if b is None else int(b), tuple(r["commands"]),
                r["recovery"], r["available"])

    def _deltas(self) -> list[dict[str, Any]]:
        m = self.manager
        out = []
        for e in m.store.events(self.seq, 500):
            self.seq = e.seq
            if not self._for_me(e):
                continue
            msg: dict[str, Any] = {"type": "event", "event": e.public()}
            if e.visit_id is not None:
                v = m.store.get_visit(e.visit_id)
                msg["visit"] = visit_public(m, v) if v is not None else None
            if e.robot_id is not None:
                rec = m.store.get_robot(e.robot_id)
                msg["robot"] = m.robot_public(rec) if rec is not None else None
            out.append(msg)
        if self.app == "tablet" and self.robot_id is not None:
            rec = m.store.get_robot(self.robot_id)
            if rec is not None:
                rp = m.robot_public(rec)
                if self._key(rp) != self._robot_key:
                    self._robot_key = self._key(rp)
                    out.append({"type": "robot", "t_unix_s": time.time(), "robot": rp})
        return out

    async def snapshot(self) -> dict[str, Any]:
        return await run_in_threadpool(self._snapshot)

    async def deltas(self) -> Deltas:
        return Deltas(messages=await run_in_threadpool(self._deltas))


@router.websocket("/channel")
async def courier_channel(websocket: WebSocket, _: StreamReader, app: str = "",
                          receiver_id: str | None = None, robot_id: str | None = None) -> None:
    """``?app=kiosk|receiver|tablet`` (``&receiver_id=`` for a receiver, ``&robot_id=`` for a tablet):
    snapshot, then the events of that app in order. ``?token=`` authenticates (4401 / 4403); 1008 for a bad
    ``app``, 4404 for an unknown receiver or robot; 1013 when the service is off."""
    manager: CourierManager | None = getattr(websocket.app.state, "courier", None)
    if manager is None:
        raise WebSocketException(1013, "the Courier service is off")
    if app not in APPS:
        raise WebSocketException(1008, f"app must be one of {', '.join(APPS)}")
    if app == "receiver":
        if not receiver_id or manager.directory.person(receiver_id) is None:
            raise WebSocketException(WS_NOT_FOUND, "receiver_id must name a person of the directory")
    else:
        receiver_id = None
    if app == "tablet":
        try:
            await run_in_threadpool(manager.get_robot, robot_id or "")
        except RobotNotFound:
            raise WebSocketException(WS_NOT_FOUND, "robot_id must name a Courier robot") from None
    else:
        robot_id = None
    await serve_stream(websocket, CourierChannel(manager, app, receiver_id, robot_id))


__all__ = ["CourierChannel", "RobotNav", "router", "visit_public"]
