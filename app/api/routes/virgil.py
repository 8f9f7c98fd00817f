"""Virgil routes (thesis §9.3): the museum catalogue and its media, a guide session per robot with the guide
device's commands, and the apps' WebSocket channel.

Who: the guide device uses an **operator** token (the guide is the person in charge of the robot: goals,
teleoperation, stop, initial pose, camera, what the screen shows; an operator's goal, teleoperation or stop
holds the robot like the robots page's, :mod:`app.api.holds`); the wide screen a **service** token (it only
listens: ``app=screen`` on the channel, the camera and the media; it can command nothing). Commands are
audited.

Routes (all under ``/api/v1/virgil``)::

    GET  /stops                            the catalogue: stops and multimedia items (with their href)
    GET  /media/{media_id}                 a multimedia item's file
    GET  /sessions/{robot_id}              the robot's guide session (and its obstacle panel)
    POST /sessions/{robot_id}/goal         {"stop_id"} or {"x_m", "y_m", "theta_rad"}: autonomous navigation
    POST /sessions/{robot_id}/teleop       {"v_mps", "w_radps", "duration_s" <= 3}
    POST /sessions/{robot_id}/stop         stop at once
    POST /sessions/{robot_id}/initial-pose {"x_m", "y_m", "theta_rad"}
    POST /sessions/{robot_id}/camera       {"pan_rad", "tilt_rad"}
    POST /sessions/{robot_id}/screen       {"media_id"} or {"media_id": null}
    WS   /channel?app=guide|screen&robot_id=...&token=...

The channel sends a snapshot (session, catalogue, obstacle panel for the guide, the camera's addresses), then
``{"type": "event", "name": "goal.sent" | "goal.reached" | "teleop" | "stopped" | "pose.set" |
"camera.pointed" | "screen.changed", "session": ...}`` to both apps and ``{"type": "obstacles", ...}``
(at most 2 Hz) to the guide. Every event carries the session's ``seq``; each client gets each once, in
``seq`` order, whichever API replica handled the command (the store keeps the messages, the channel polls
it; ``session.changed`` to a client further behind than the store keeps). Errors: 404 unknown robot, stop
or media; 409 robot offline or refusing, or ``session_busy`` when other replicas kept changing the session
under a command; 422 naming the field; 504 no answer from the robot.
"""

from __future__ import annotations

import collections
import json
import mimetypes
import threading
import time
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar

from fastapi import APIRouter, Depends, FastAPI, Query, Request, Response, WebSocket
from fastapi.concurrency import run_in_threadpool
from starlette.exceptions import WebSocketException

from app.api.audit import audited
from app.api.auth import COMMAND_ROLES, Principal, Role
from app.api.deps import WS_FORBIDDEN, WS_NOT_FOUND, Commander, FleetDep, Reader, StoreDep, require_ws
from app.api.errors import ApiError, error_responses
from app.api.holds import take_hold
from app.api.routes.fleet import agent_or_404
from app.api.routes.robot_nav import nav_view
from app.api.schemas.virgil import (
    CataloguePublic,
    GuideSessionPublic,
    VirgilCameraCreate,
    VirgilGoalCreate,
    VirgilPoseCreate,
    VirgilScreenCreate,
    VirgilTeleopCreate,
)
from app.api.streaming import Deltas, StreamSource, serve_stream
from app.coordinator.virgil import Catalogue, parse_catalogue
from app.coordinator.virgil.exceptions import RobotOffline, UnknownMedia, UnknownStop, VirgilError
from app.coordinator.virgil.service import CommandRefused, GoalNotFree, SessionBusy, VirgilService
from app.navigator.robots.maps import MapError, load_map
from app.store.virgil import VirgilStore

__all__ = ["router", "virgil_service"]

T = TypeVar("T")


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    service = virgil_service(app)
    try:
        yield
    finally:
        service.close()


router = APIRouter(prefix="/api/v1/virgil", tags=["virgil"], lifespan=_lifespan)
_WIRE_LOCK = threading.Lock()
#: the channel's roles: the guide device an operator, the wide screen a service token (or an operator)
CHANNEL_ROLES: dict[str, frozenset[Role]] = {"guide": COMMAND_ROLES, "screen": frozenset({Role.SERVICE,
                                                                                          Role.OPERATOR})}
ChannelPrincipal = Annotated[Principal, Depends(require_ws(frozenset({Role.OPERATOR, Role.SERVICE}),
                                                          "open the Virgil channel"))]


def load_catalogue(data_dir: Path) -> Catalogue:
    """``<data_dir>/stops.json`` (the carried ``data/virgil``)."""
    return parse_catalogue(json.loads((data_dir / "stops.json").read_text(encoding="utf-8")))


def virgil_service(app: Any) -> VirgilService:
    """The process's :class:`VirgilService`, made when the API starts."""
    service = getattr(app.state, "virgil", None)
    if service is not None:
        return service  # type: ignore[no-any-return]
    with _WIRE_LOCK:
        service = getattr(app.state, "virgil", None)
        if service is None:
            settings = app.state.settings
            data_dir = settings.resolved_datasets_dir() / "virgil"
            catalogue = load_catalogue(data_dir)
            try:
                museum = load_map(settings.robots.resolved_maps_dir(), catalogue.map_id)
                classify: Callable[[float, float], str] | None = museum.classify
            except (MapError, OSError):
                classify = None
            service = VirgilService(catalogue, data_dir / "media", VirgilStore(app.state.store),
                                    app.state.fleet, nav_view(app), classify=classify)
            app.state.virgil = service
        return service  # type: ignore[no-any-return]


def _call(action: Callable[[], T]) -> T:
    """Run a service call; its typed errors become the one error body."""
    try:
        return action()
    except (UnknownStop, UnknownMedia) as exc:
        raise ApiError(404, exc.code, str(exc), field=exc.field) from None
    except (RobotOffline, SessionBusy) as exc:
        raise ApiError(409, exc.code, str(exc), field=exc.field) from None
    except GoalNotFree as exc:
        raise ApiError(422, exc.code, str(exc), field=exc.field) from None
    except CommandRefused as exc:
        if exc.timeout:
            raise ApiError(504, "robot_timeout", str(exc)) from None
        raise ApiError(409, exc.code, str(exc)) from None
    except VirgilError as exc:  # pragma: no cover - every subclass is above
        raise ApiError(409, exc.code, str(exc), field=exc.field) from None


def _session_public(service: VirgilService, robot_id: str) -> dict[str, Any]:
    return {**service.public(service.session(robot_id)), "obstacles": service.obstacles(robot_id)}


# ------------------------------------------------------------------------------------------ catalogue
@router.get("/stops", response_model=CataloguePublic, responses=error_responses(401),
            summary="The museum's stops (map frame) and multimedia items")
def get_stops(request: Request, _: Reader) -> dict[str, Any]:
    s = virgil_service(request.app)
    c = s.catalogue
    return {"map_id": c.map_id,
            "stops": [{**st.__dict__, "media_ids": list(st.media_ids)} for st in c.stops],
            "media": [s.media_public(m) for m in c.media]}


_FILE = {200: {"description": "The item's file (SVG, PNG, text ...)",
               "content": {"application/octet-stream": {"schema": {"type": "string", "format": "binary"}}}}}


@router.get("/media/{media_id}", response_class=Response,
            responses={**_FILE, **error_responses(401, 404, 422)},
            summary="A multimedia item's file (items with an outside url are not served here)")
def get_media(media_id: str, request: Request, _: Reader) -> Response:
    s = virgil_service(request.app)
    item = _call(lambda: s.catalogue.item(media_id))
    if item.file is None:
        raise ApiError(404, "media_not_local", f"item '{media_id}' is at {item.url}, not served here",
                       field="media_id")
    path = s.media_dir / item.file
    if not path.is_file():
        raise ApiError(404, "media_missing", f"the file of item '{media_id}' is missing", field="media_id")
    media_type = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
    if media_type.startswith("text/"):
        media_type += "; charset=utf-8"
    return Response(path.read_bytes(), media_type=media_type, headers={"Cache-Control": "max-age=300"})


# ------------------------------------------------------------------------------------------ sessions
_CMD = error_responses(401, 403, 404, 409, 422, 504)


@router.get("/sessions/{robot_id}", response_model=GuideSessionPublic,
            responses=error_responses(401, 404, 422),
            summary="The robot's guide session: mode, goal, what the wide screen shows, camera, obstacles")
def get_session(robot_id: str, request: Request, fleet: FleetDep, _: Reader) -> dict[str, Any]:
    agent_or_404(fleet, "robot", robot_id)
    return _session_public(virgil_service(request.app), robot_id)


def _command(request: Request, fleet: FleetDep, store: StoreDep, principal: Principal, robot_id: str,
             name: str, params: dict[str, Any], action: Callable[[VirgilService], object],
             hold: bool = True) -> dict[str, Any]:
    def run() -> dict[str, Any]:
        agent_or_404(fleet, "robot", robot_id)
        service = virgil_service(request.app)
        _call(lambda: action(service))
        if hold:
            take_hold(store, fleet, principal, "robot", robot_id, name)
        return _session_public(service, robot_id)

    return audited(store, principal, name, "robot", robot_id, params, run)


@router.post("/sessions/{robot_id}/goal", response_model=GuideSessionPublic, responses=_CMD,
             summary="Send the robot to a stop of the museum or a point of the map (the navigator plans)")
def post_goal(robot_id: str, body: VirgilGoalCreate, request: Request, fleet: FleetDep, store: StoreDep,
              principal: Commander) -> dict[str, Any]:
    return _command(request, fleet, store, principal, robot_id, "virgil.goal", body.model_dump(mode="json"),
                    lambda s: s.go_to(robot_id, body.x_m, body.y_m, body.theta_rad, body.stop_id))


@router.post("/sessions/{robot_id}/teleop", response_model=GuideSessionPublic, responses=_CMD,
             summary="Teleoperate for a moment (stopped on board before obstacles)")
def post_teleop(robot_id: str, body: VirgilTeleopCreate, request: Request, fleet: FleetDep, store: StoreDep,
                principal: Commander) -> dict[str, Any]:
    return _command(request, fleet, store, principal, robot_id, "virgil.teleop", body.model_dump(mode="json"),
                    lambda s: s.teleoperate(robot_id, body.v_mps, body.w_radps, body.duration_s))


@router.post("/sessions/{robot_id}/stop", response_model=GuideSessionPublic, responses=_CMD,
             summary="Stop the robot at once (the goal is cancelled)")
def post_stop(robot_id: str, request: Request, fleet: FleetDep, store: StoreDep,
              principal: Commander) -> dict[str, Any]:
    return _command(request, fleet, store, principal, robot_id, "virgil.stop", {},
                    lambda s: s.stop(robot_id))


@router.post("/sessions/{robot_id}/initial-pose", response_model=GuideSessionPublic, responses=_CMD,
             summary="Tell the robot where it is (re-initialises its localisation)")
def post_initial_pose(robot_id: str, body: VirgilPoseCreate, request: Request, fleet: FleetDep,
                      store: StoreDep, principal: Commander) -> dict[str, Any]:
    return _command(request, fleet, store, principal, robot_id, "virgil.initial_pose",
                    body.model_dump(mode="json"),
                    lambda s: s.set_initial_pose(robot_id, body.x_m, body.y_m, body.theta_rad))


@router.post("/sessions/{robot_id}/camera", response_model=GuideSessionPublic, responses=_CMD,
             summary="Pan/tilt the robot's camera")
def post_camera(robot_id: str, body: VirgilCameraCreate, request: Request, fleet: FleetDep, store: StoreDep,
                principal: Commander) -> dict[str, Any]:
    return _command(request, fleet, store, principal, robot_id, "virgil.camera", body.model_dump(mode="json"),
                    lambda s: s.point_camera(robot_id, body.pan_rad, body.tilt_rad), hold=False)


@router.post("/sessions/{robot_id}/screen", response_model=GuideSessionPublic,
             responses=error_responses(401, 403, 404, 422),
             summary="Put a multimedia item on the wide screen (null: only the live video)")
def post_screen(robot_id: str, body: VirgilScreenCreate, request: Request, fleet: FleetDep, store: StoreDep,
                principal: Commander) -> dict[str, Any]:
    return _command(request, fleet, store, principal, robot_id, "virgil.screen", body.model_dump(mode="json"),
                    lambda s: s.show(robot_id, body.media_id), hold=False)


# ------------------------------------------------------------------------------------------ channel
class VirgilChannel(StreamSource):
    """Snapshot, then the session's events (both apps) and the obstacle panel (the guide, at most 2 Hz).

    Replica-safe: every session change is stored with its message, keyed by the session's ``seq``
    (:class:`~app.store.virgil.VirgilStore`). The service of this process wakes the channel with its own
    changes; every ``poll_s`` (0.5 s) the channel reads the stored ``seq`` and, when it moved past the last
    one this client got (a change made through another API replica), sends the stored messages after it.
    Events go out in ``seq`` order, each once: a message at or below the client's ``seq`` is dropped (the
    snapshot or the store already gave it), and one that skips a ``seq`` (two changes told out of order)
    sends the missing ones from the store first. A client so far behind that the store no longer keeps the
    messages between gets one ``session.changed`` event with the session as it is now.

    The obstacle panel is not replicated: it comes from the live scan the fleet of *this* process receives
    (every replica hosting the bus gets it), through the service's listeners only.
    """

    poll_s = 0.5

    def __init__(self, service: VirgilService, robot_id: str, app: str) -> None:
        self.service, self.robot_id, self.app = service, robot_id, app
        self.pending: collections.deque[dict[str, Any]] = collections.deque(maxlen=200)
        self._wake: Callable[[], None] = lambda: None
        self.seq = 0  # the session's seq this client has seen
        self._polled = 0.0  # time.monotonic() of the last look at the store

    def _on_message(self, robot_id: str, message: dict[str, Any]) -> None:
        if robot_id != self.robot_id or (message["type"] == "obstacles" and self.app != "guide"):
            return
        self.pending.append(message)
        self._wake()

    def subscribe(self, wake: Callable[[], None]) -> None:
        self._wake = wake
        self.service.add_listener(self._on_message)

    def unsubscribe(self) -> None:
        self.service.remove_listener(self._on_message)

    def _snapshot(self) -> dict[str, Any]:
        s = self.service
        c = s.catalogue
        session = s.session(self.robot_id)
        self.seq, self._polled = session.seq, time.monotonic()
        return {
            "type": "snapshot", "app": self.app, "robot_id": self.robot_id, "t_unix_s": time.time(),
            "session": s.public(session),
            "obstacles": s.obstacles(self.robot_id) if self.app == "guide" else None,
            "catalogue": {"map_id": c.map_id, "stops": [st.stop_id for st in c.stops],
                          "media": [s.media_public(m) for m in c.media]},
            "camera": {"jpeg": f"/api/v1/robots/{self.robot_id}/camera.jpg",
                       "stream": f"/api/v1/robots/{self.robot_id}/camera"},
        }

    async def snapshot(self) -> dict[str, Any]:
        return await run_in_threadpool(self._snapshot)

    def _deltas(self) -> list[dict[str, Any]]:
        out: list[dict[str, Any]] = []
        gap = False
        while self.pending:
            m = self.pending.popleft()
            if m["type"] != "event":
                out.append(m)
            elif gap or int(m["seq"]) <= self.seq:
                continue  # already sent, or the store gives it below, in order
            elif int(m["seq"]) == self.seq + 1:
                out.append(m)
                self.seq += 1
            else:
                gap = True
        now = time.monotonic()
        if gap or now - self._polled >= 0.9 * self.poll_s:
            self._polled = now
            store = self.service.sessions
            if store.seq(self.robot_id) > self.seq:
                missed = store.events(self.robot_id, self.seq)
                if not missed or int(missed[0]["seq"]) != self.seq + 1:  # beyond what the store keeps
                    session = self.service.session(self.robot_id)
                    missed = [{"type": "event", "name": "session.changed", "robot_id": self.robot_id,
                               "seq": session.seq, "t_unix_s": session.updated_unix_s, "data": {},
                               "session": self.service.public(session)}]
                for m in missed:
                    if int(m["seq"]) > self.seq:
                        out.append(m)
                        self.seq = int(m["seq"])
        return out

    async def deltas(self) -> Deltas:
        return Deltas(messages=await run_in_threadpool(self._deltas))


@router.websocket("/channel")
async def channel(websocket: WebSocket, principal: ChannelPrincipal,
                  app: Annotated[Literal["guide", "screen"], Query(description="which app")] = "screen",
                  robot_id: Annotated[str, Query(min_length=1, max_length=64)] = "") -> None:
    """The apps' channel: ``?app=guide`` (operator token) or ``?app=screen`` (service token), ``&robot_id=``,
    ``&token=``. Snapshot, then events; 4401 / 4403 when refused, 4404 unknown robot."""
    if principal.role not in CHANNEL_ROLES[app]:
        raise WebSocketException(WS_FORBIDDEN,
                                 f"role '{principal.role.value}' may not open the {app} channel")
    if websocket.app.state.fleet.state.view("robot", robot_id) is None:
        raise WebSocketException(WS_NOT_FOUND, f"no robot with id '{robot_id}'")
    await serve_stream(websocket, VirgilChannel(virgil_service(websocket.app), robot_id, app))
