"""Robot navigation routes: goals and stops (to the navigator process), the nav state of a robot (REST and
the WebSocket on the same path: snapshot, then deltas), and the robot maps for the dashboard.

The API plans nothing (OMPL holds the GIL): a goal is validated here and published as a
:class:`~protocol.NavGoal` on ``cloudnav/v1/robot/{id}/nav``; the navigator (``cloudnav navigator``) plans
and streams :class:`~protocol.RobotPath` to the robot. The robot topics reach this process through the
fleet's bus (``app.state.fleet.bus.subscribe``), wired on first use (:func:`nav_view`).
"""

from __future__ import annotations

import asyncio
import math
import threading
import time
from typing import Any, Literal

from fastapi import APIRouter, HTTPException, Query, Request, WebSocket, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, Field

from app.api.auth import READ_ROLES, authenticate
from app.api.deps import Commander, FleetDep, Reader
from app.api.streaming import run_until_disconnect
from app.fleet.service import FleetService
from app.navigator.robots.maps import MapError, RobotMap, load_map, map_png
from app.navigator.robots.service import NAV_EVENT_KEY
from app.navigator.robots.settings import RobotNavSettings
from app.navigator.robots.view import RobotNavView
from protocol import Event, NavGoal, Pose, RobotControl, RobotPath, RobotScan, robot_key, robot_pattern

router = APIRouter(prefix="/api/v1", tags=["robot navigation"])

_WIRE_LOCK = threading.Lock()


class GoalIn(BaseModel):
    """A pose goal in the robot's map frame (x right/east, y up/north, metres; theta CCW from +x)."""

    x_m: float = Field(description="goal x, map frame [m]")
    y_m: float = Field(description="goal y, map frame [m]")
    theta_rad: float = Field(default=0.0, description="goal heading [rad]")
    planner: Literal["dynamic", "courier", "from_scratch"] = Field(
        default="dynamic",
        description="dynamic (Ch. 7, Alg. 9), courier (RRT* on (9.1), then kept by the dynamic loop), "
        "from_scratch (Informed-RRT* every loop: the baseline)",
    )


class GoalAccepted(BaseModel):
    robot_id: str
    action: str
    goal: dict[str, float] | None
    planner: str
    issued_unix_s: float
    map_id: str | None


def _unprocessable(field: str, reason: str) -> JSONResponse:
    return JSONResponse(
        {"detail": [{"loc": ["body", field], "msg": reason, "type": "value_error"}], "field": field,
         "reason": reason},
        status_code=status.HTTP_422_UNPROCESSABLE_CONTENT,
    )


def nav_settings(app: Any) -> RobotNavSettings:
    s = getattr(app.state, "robot_nav_settings", None)
    if s is None:
        s = app.state.robot_nav_settings = RobotNavSettings()
    return s  # type: ignore[no-any-return]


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


def on_startup(app: Any) -> None:
    """Subscribe to the robot topics when the API starts (not at the first request)."""
    nav_view(app)


def _robot_map(app: Any, fleet: FleetService, view: RobotNavView, robot_id: str) -> RobotMap | None:
    map_id = view.map_id(robot_id)
    if not map_id:
        v = fleet.state.view("robot", robot_id)
        map_id = ((v.telemetry if v is not None else None) or {}).get("map_id") or None
    maps_dir = nav_settings(app).resolved_maps_dir()
    if not map_id or maps_dir is None:
        return None
    try:
        return load_map(maps_dir, map_id)
    except (MapError, OSError):
        return None


def _robot_or_404(fleet: FleetService, robot_id: str) -> Any:
    v = fleet.state.view("robot", robot_id)
    if v is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"no robot with id '{robot_id}'")
    return v


@router.post("/robots/{robot_id}/goal", status_code=status.HTTP_202_ACCEPTED, response_model=GoalAccepted,
             summary="Send a robot to a pose: the navigator plans and streams the path, and keeps it valid")
def post_goal(robot_id: str, body: GoalIn, request: Request, fleet: FleetDep, _: Commander) -> Any:
    for name in ("x_m", "y_m", "theta_rad"):  # checked here: FastAPI's own 422 cannot serialise a NaN input
        if not math.isfinite(getattr(body, name)):
            return _unprocessable(name, f"must be a finite number, got {getattr(body, name)}")
    v = _robot_or_404(fleet, robot_id)
    if not v.present:
        raise HTTPException(status.HTTP_409_CONFLICT,
                            detail=f"'{robot_id}' is disconnected: the goal cannot reach it")
    view = nav_view(request.app)
    m = _robot_map(request.app, fleet, view, robot_id)
    if m is not None:
        cls = m.classify(body.x_m, body.y_m)
        if cls == "outside":
            rows, cols = m.shape
            return _unprocessable("x_m" if not (0 <= m.to_cells(body.x_m, body.y_m)[0] < cols) else "y_m",
                                  f"goal ({body.x_m:g}, {body.y_m:g}) m lies outside map '{m.map_id}' "
                                  f"({cols * m.resolution_m:g} x {rows * m.resolution_m:g} m from origin "
                                  f"({m.origin.x_m:g}, {m.origin.y_m:g}))")
        if cls != "free":
            return _unprocessable("x_m", f"goal ({body.x_m:g}, {body.y_m:g}) m lies in an {cls} cell of "
                                  f"map '{m.map_id}'")
    theta = math.remainder(body.theta_rad, 2 * math.pi)
    goal = NavGoal(robot_id=robot_id, action="goal", planner=body.planner, issued_unix_s=time.time(),
                   goal=Pose(x_m=body.x_m, y_m=body.y_m, theta_rad=theta))
    _publish(fleet, goal)
    return GoalAccepted(robot_id=robot_id, action="goal", goal=goal.goal.model_dump(exclude={"type"})
                        if goal.goal else None, planner=body.planner, issued_unix_s=goal.issued_unix_s,
                        map_id=None if m is None else m.map_id)


@router.post("/robots/{robot_id}/stop", status_code=status.HTTP_202_ACCEPTED, response_model=GoalAccepted,
             summary="Cancel the robot's goal: the navigator sends a cancelled path")
def post_stop(robot_id: str, fleet: FleetDep, _: Commander) -> Any:
    _robot_or_404(fleet, robot_id)
    goal = NavGoal(robot_id=robot_id, action="stop", issued_unix_s=time.time())
    _publish(fleet, goal)
    return GoalAccepted(robot_id=robot_id, action="stop", goal=None, planner=goal.planner,
                        issued_unix_s=goal.issued_unix_s, map_id=None)


def _publish(fleet: FleetService, goal: NavGoal) -> None:
    if fleet.bus is None or not fleet.bus.is_open:
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, detail="the cloud's Zenoh bus is not open")
    fleet.bus.publish(robot_key(goal.robot_id, "nav"), goal)


@router.get("/robots/{robot_id}/nav",
            summary="Latest scan, people, path, controller state and nav events (the WebSocket on the same "
                    "path streams snapshot, then deltas)")
def get_nav(robot_id: str, request: Request, fleet: FleetDep, _: Reader) -> dict[str, Any]:
    _robot_or_404(fleet, robot_id)
    return {"type": "snapshot", "t_unix_s": time.time(), **nav_view(request.app).snapshot(robot_id)}


@router.websocket("/robots/{robot_id}/nav")
async def nav_stream(websocket: WebSocket, robot_id: str, token: str = Query(default="")) -> None:
    """Snapshot first, then ``{"type": "delta", "topic": ..., "data": ...}`` with each topic at most every
    ``CLOUDNAV_NAV_WS_MIN_INTERVAL_S`` (latest wins), and every nav event. Authenticate with ``?token=``."""
    app = websocket.app
    principal = await run_in_threadpool(authenticate, app.state.store, token) if token else None
    if principal is None or principal.role not in READ_ROLES:
        await websocket.close(code=4401 if principal is None else 4403, reason="invalid or missing token")
        return
    await websocket.accept()
    view = nav_view(app)
    min_interval = nav_settings(app).nav_ws_min_interval_s
    loop = asyncio.get_running_loop()
    wake = asyncio.Event()
    events: list[dict[str, Any]] = []

    def on_change(rid: str, topic: str) -> None:
        if rid != robot_id:
            return
        if topic == "event":
            _, ev = view.latest(rid, "event")
            loop.call_soon_threadsafe(lambda: (events.append(ev), wake.set()))
        else:
            loop.call_soon_threadsafe(wake.set)

    view.add_listener(on_change)
    sent_versions: dict[str, int] = {}
    last_sent: dict[str, float] = {}

    async def sender() -> None:
        snap = view.snapshot(robot_id)
        for t in ("scan", "control", "path", "goal"):
            sent_versions[t] = view.latest(robot_id, t)[0]
        await websocket.send_json({"type": "snapshot", "t_unix_s": time.time(), **snap})
        while True:
            try:
                await asyncio.wait_for(wake.wait(), timeout=15.0)
            except TimeoutError:
                await websocket.send_json({"type": "keepalive", "t_unix_s": time.time()})
                continue
            wake.clear()
            while events:
                await websocket.send_json({"type": "event", "event": events.pop(0)})
            now = time.monotonic()
            next_due = None
            for t in ("path", "goal", "control", "scan"):
                ver, data = view.latest(robot_id, t)
                if ver == sent_versions.get(t, 0):
                    continue
                wait = last_sent.get(t, -1e9) + min_interval - now
                if wait > 0 and t in ("scan", "control"):
                    next_due = wait if next_due is None else min(next_due, wait)
                    continue
                sent_versions[t] = ver
                last_sent[t] = now
                await websocket.send_json(
                    {"type": "delta", "topic": t, "t_unix_s": time.time(), "data": data})
            if next_due is not None:
                loop.call_later(next_due, wake.set)

    try:
        await run_until_disconnect(websocket, sender)
    finally:
        view.remove_listener(on_change)


def _map_or_404(request: Request, map_id: str) -> RobotMap:
    maps_dir = nav_settings(request.app).resolved_maps_dir()
    if maps_dir is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail="no maps folder (CLOUDNAV_MAPS_DIR)")
    try:
        return load_map(maps_dir, map_id)
    except MapError as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=str(exc)) from exc


@router.get("/maps/{map_id:path}/image.png", summary="The robot map as a PNG (row 0 = top = largest y)",
            response_class=Response)
def get_map_image(map_id: str, request: Request, _: Reader) -> Response:
    m = _map_or_404(request, map_id)
    return Response(map_png(m), media_type="image/png", headers={"Cache-Control": "max-age=300"})


@router.get("/maps/{map_id:path}", summary="A robot map's metadata (resolution, origin, extent)")
def get_map(map_id: str, request: Request, _: Reader) -> dict[str, Any]:
    return _map_or_404(request, map_id).public()
