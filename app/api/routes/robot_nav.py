"""Robot navigation routes: goals and stops (to the navigator process), the nav state of a robot (REST and
the WebSocket on the same path: snapshot, then deltas), and the robot maps for the dashboard.

The API plans nothing (OMPL holds the GIL): a goal is validated here and published as a
:class:`~protocol.NavGoal` on ``cloudnav/v1/robot/{id}/nav``; the navigator (``cloudnav navigator``) plans
and streams :class:`~protocol.RobotPath` to the robot. The robot topics reach this process through the
fleet's bus (``app.state.fleet.bus.subscribe``), wired on first use (:func:`nav_view`).
"""

from __future__ import annotations

import collections
import math
import threading
import time
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from typing import Annotated, Any

from fastapi import APIRouter, Depends, FastAPI, Request, Response, WebSocket, status

from app.api.audit import audited
from app.api.auth import GOAL_ROLES, Principal
from app.api.deps import Commander, FleetDep, Reader, StoreDep, StreamReader, require
from app.api.errors import ApiError, error_responses
from app.api.holds import refuse_if_held, take_hold
from app.api.routes.fleet import agent_or_404
from app.api.schemas import GoalCreate, NavGoalPublic, NavSnapshotPublic, RobotMapPublic
from app.api.streaming import Deltas, StreamSource, Throttle, serve_stream
from app.fleet.service import FleetService
from app.navigator.robots.maps import MapError, RobotMap, load_map, map_png
from app.navigator.robots.service import NAV_EVENT_KEY
from app.navigator.robots.view import RobotNavView
from app.store import Store
from protocol import Event, NavGoal, Pose, RobotControl, RobotPath, RobotScan, robot_key, robot_pattern


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    """Subscribe to the robot topics when the API starts (not at the first request)."""
    nav_view(app)
    yield


router = APIRouter(prefix="/api/v1", tags=["robot navigation"], lifespan=_lifespan)

#: operators, and automatic clients (``service`` tokens: refused 409 ``operator_hold`` while a robot is held)
GoalSender = Annotated[Principal, Depends(require(GOAL_ROLES, "send robot goals"))]

_WIRE_LOCK = threading.Lock()
_PNG = {200: {"description": "A PNG image", "content": {"image/png": {"schema": {"type": "string",
                                                                               "format": "binary"}}}}}


def nav_view(app: Any) -> RobotNavView:
    """The process's :class:`RobotNavView`, subscribed to the robot topics on first use."""
    view = getattr(app.state, "robot_nav", None)
    if view is not None:
        return view  # type: ignore[no-any-return]
    with _WIRE_LOCK:
        view = getattr(app.state, "robot_nav", None)
        if view is not None:
            return view  # type: ignore[no-any-return]
        fleet: FleetService = app.state.fleet
        view = RobotNavView(on_event=fleet.record_event)
        bus = fleet.bus
        if bus is not None and bus.is_open:
            bus.subscribe(robot_pattern("scan"), RobotScan, view.on_scan)
            bus.subscribe(robot_pattern("control"), RobotControl, view.on_control)
            bus.subscribe(robot_pattern("path"), RobotPath, view.on_path)
            bus.subscribe(robot_pattern("nav"), NavGoal, view.on_goal)
            bus.subscribe(NAV_EVENT_KEY, Event, view.on_nav_event)
        app.state.robot_nav = view
        return view


def _robot_map(app: Any, fleet: FleetService, view: RobotNavView, robot_id: str) -> RobotMap | None:
    map_id = view.map_id(robot_id)
    if not map_id:
        v = fleet.state.view("robot", robot_id)
        map_id = ((v.telemetry if v is not None else None) or {}).get("map_id") or None
    maps_dir = app.state.settings.robots.resolved_maps_dir()
    if not map_id:
        return None
    try:
        return load_map(maps_dir, map_id)
    except (MapError, OSError):
        return None


@router.post("/robots/{robot_id}/goal", status_code=status.HTTP_202_ACCEPTED, response_model=NavGoalPublic,
             responses=error_responses(401, 403, 404, 409, 422, 503),
             summary="Send a robot to a pose: the navigator plans and streams the path, and keeps it valid "
                     "(an operator's goal holds the robot; an automatic client's is refused while held)")
def post_goal(
    robot_id: str, body: GoalCreate, request: Request, fleet: FleetDep, store: StoreDep, principal: GoalSender
) -> NavGoalPublic:
    return audited(store, principal, "goal", "robot", robot_id, body.model_dump(mode="json"),
                   lambda: _send_goal(robot_id, body, request, fleet, store, principal),
                   status_code=status.HTTP_202_ACCEPTED)


def _send_goal(robot_id: str, body: GoalCreate, request: Request, fleet: FleetService, store: Store,
               principal: Principal) -> NavGoalPublic:
    v = agent_or_404(fleet, "robot", robot_id)
    refuse_if_held(fleet, principal, "robot", robot_id)
    if not v.present:
        raise ApiError(409, "agent_disconnected", f"'{robot_id}' is disconnected: the goal cannot reach it")
    view = nav_view(request.app)
    m = _robot_map(request.app, fleet, view, robot_id)
    if m is not None:
        _check_goal(m, body.x_m, body.y_m)
    theta = math.remainder(body.theta_rad, 2 * math.pi)
    goal = NavGoal(robot_id=robot_id, action="goal", planner=body.planner, issued_unix_s=time.time(),
                   goal=Pose(x_m=body.x_m, y_m=body.y_m, theta_rad=theta))
    take_hold(store, fleet, principal, "robot", robot_id, "goal")
    _publish(fleet, goal)
    return NavGoalPublic(robot_id=robot_id, action="goal", goal=goal.goal.model_dump(exclude={"type"})
                         if goal.goal else None, planner=body.planner, issued_unix_s=goal.issued_unix_s,
                         map_id=None if m is None else m.map_id)


def _check_goal(m: RobotMap, x_m: float, y_m: float) -> None:
    """422 for a goal outside the map or in a cell that is not free."""
    cls = m.classify(x_m, y_m)
    if cls == "outside":
        rows, cols = m.shape
        field = "x_m" if not (0 <= m.to_cells(x_m, y_m)[0] < cols) else "y_m"
        raise ApiError(422, "goal_outside_map",
                       f"goal ({x_m:g}, {y_m:g}) m lies outside map '{m.map_id}' "
                       f"({cols * m.resolution_m:g} x {rows * m.resolution_m:g} m from origin "
                       f"({m.origin.x_m:g}, {m.origin.y_m:g}))",
                       field=field)
    if cls != "free":
        raise ApiError(422, f"goal_{cls}", f"goal ({x_m:g}, {y_m:g}) m lies in an {cls} cell of map "
                       f"'{m.map_id}'", field="x_m")


@router.post("/robots/{robot_id}/stop", status_code=status.HTTP_202_ACCEPTED, response_model=NavGoalPublic,
             responses=error_responses(401, 403, 404, 422, 503),
             summary="Cancel the robot's goal: the navigator sends a cancelled path; the robot is held (no "
                     "automatic goal) until an operator releases it")
def post_stop(robot_id: str, fleet: FleetDep, store: StoreDep, principal: Commander) -> NavGoalPublic:
    return audited(store, principal, "stop", "robot", robot_id, {},
                   lambda: _send_stop(robot_id, fleet, store, principal),
                   status_code=status.HTTP_202_ACCEPTED)


def _send_stop(robot_id: str, fleet: FleetService, store: Store, principal: Principal) -> NavGoalPublic:
    agent_or_404(fleet, "robot", robot_id)
    take_hold(store, fleet, principal, "robot", robot_id, "stop")
    goal = NavGoal(robot_id=robot_id, action="stop", issued_unix_s=time.time())
    _publish(fleet, goal)
    return NavGoalPublic(robot_id=robot_id, action="stop", goal=None, planner=goal.planner,
                         issued_unix_s=goal.issued_unix_s, map_id=None)


def _publish(fleet: FleetService, goal: NavGoal) -> None:
    if fleet.bus is None or not fleet.bus.is_open:
        raise ApiError(503, "bus_unavailable", "the cloud's Zenoh bus is not open")
    fleet.bus.publish(robot_key(goal.robot_id, "nav"), goal)


@router.get("/robots/{robot_id}/nav", response_model=NavSnapshotPublic,
            responses=error_responses(401, 404, 422),
            summary="Latest scan, people, path, controller state and nav events (the WebSocket on the same "
                    "path streams snapshot, then deltas)")
def get_nav(robot_id: str, request: Request, fleet: FleetDep, _: Reader) -> dict[str, Any]:
    agent_or_404(fleet, "robot", robot_id)
    return {"type": "snapshot", "t_unix_s": time.time(), **nav_view(request.app).snapshot(robot_id)}


class NavStream(StreamSource):
    """Snapshot, then ``{"type": "delta", "topic": ..., "data": ...}`` with the scan and control topics each
    at most every ``min_interval_s`` (latest wins), path and goal at once, and every nav event."""

    THROTTLED = ("scan", "control")

    def __init__(self, view: RobotNavView, robot_id: str, min_interval_s: float) -> None:
        self.view, self.robot_id = view, robot_id
        self.throttle = Throttle(min_interval_s)
        self.sent_versions: dict[str, int] = {}
        self.events: collections.deque[dict[str, Any]] = collections.deque()  # appended from bus threads
        self._wake: Callable[[], None] = lambda: None

    def _on_change(self, rid: str, topic: str) -> None:
        if rid != self.robot_id:
            return
        if topic == "event":
            _, ev = self.view.latest(rid, "event")
            if ev is not None:
                self.events.append(ev)
        self._wake()

    def subscribe(self, wake: Callable[[], None]) -> None:
        self._wake = wake
        self.view.add_listener(self._on_change)

    def unsubscribe(self) -> None:
        self.view.remove_listener(self._on_change)

    async def snapshot(self) -> dict[str, Any]:
        snap = self.view.snapshot(self.robot_id)
        for t in ("scan", "control", "path", "goal"):
            self.sent_versions[t] = self.view.latest(self.robot_id, t)[0]
        return {"type": "snapshot", "t_unix_s": time.time(), **snap}

    async def deltas(self) -> Deltas:
        out = Deltas()
        while self.events:
            out.messages.append({"type": "event", "event": self.events.popleft()})
        now = time.monotonic()
        for t in ("path", "goal", "control", "scan"):
            ver, data = self.view.latest(self.robot_id, t)
            if ver == self.sent_versions.get(t, 0):
                continue
            wait = self.throttle.wait(t, now) if t in self.THROTTLED else 0.0
            if wait > 0:
                out.due_in_s = wait if out.due_in_s is None else min(out.due_in_s, wait)
                continue
            self.sent_versions[t] = ver
            self.throttle.sent(t, now)
            out.messages.append({"type": "delta", "topic": t, "t_unix_s": time.time(), "data": data})
        return out


@router.websocket("/robots/{robot_id}/nav")
async def nav_stream(websocket: WebSocket, robot_id: str, _: StreamReader) -> None:
    """Snapshot first, then ``{"type": "delta", "topic": ..., "data": ...}`` with each topic at most every
    ``CLOUDNAV_NAV_WS_MIN_INTERVAL_S`` (latest wins), and every nav event. Authenticate with ``?token=``
    (4401 / 4403 close codes when refused)."""
    app = websocket.app
    source = NavStream(nav_view(app), robot_id, app.state.settings.robots.nav_ws_min_interval_s)
    await serve_stream(websocket, source)


def _map_or_404(request: Request, map_id: str) -> RobotMap:
    return load_map(request.app.state.settings.robots.resolved_maps_dir(), map_id)  # MapError: 404


@router.get("/maps/{map_id:path}/image.png", response_class=Response,
            responses={**_PNG, **error_responses(401, 404, 422)},
            summary="The robot map as a PNG (row 0 = top = largest y)")
def get_map_image(map_id: str, request: Request, _: Reader) -> Response:
    m = _map_or_404(request, map_id)
    return Response(map_png(m), media_type="image/png", headers={"Cache-Control": "max-age=300"})


@router.get("/maps/{map_id:path}", response_model=RobotMapPublic, responses=error_responses(401, 404, 422),
            summary="A robot map's metadata (resolution, origin, extent)")
def get_map(map_id: str, request: Request, _: Reader) -> dict[str, Any]:
    return _map_or_404(request, map_id).public()
