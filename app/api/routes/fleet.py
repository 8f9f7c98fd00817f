"""Fleet routes: vehicles, robots, links, events, commands, operator holds (release), retirement, and the
fleet stream (snapshot, then deltas).

An operator's command takes the vehicle's or robot's hold (:mod:`app.api.holds`): automatic clients'
goals and missions for it are refused (409 ``operator_hold``) until ``POST .../{id}/release``.
``DELETE /vehicles/{id}`` and ``DELETE /robots/{id}`` retire an agent: its certificate is revoked (as
``POST /agents/{id}/revoke``) and it leaves the registry for good (409 while a mission of it is active).
"""

from __future__ import annotations

import collections
import time
from collections.abc import Callable
from typing import Any

from fastapi import APIRouter, Query, Request, WebSocket, status
from fastapi.concurrency import run_in_threadpool

from app.api.audit import audited
from app.api.auth import Principal
from app.api.deps import Commander, FleetDep, Reader, StoreDep, StreamReader
from app.api.errors import ApiError, error_responses
from app.api.holds import release_hold, take_hold
from app.api.schemas import (
    AgentPublic,
    CommandPublic,
    EventPublic,
    FleetSnapshotPublic,
    LinkPublic,
    ReleasedPublic,
    RetiredPublic,
    RobotCommandCreate,
    UavCommandCreate,
)
from app.api.streaming import Deltas, StreamSource, Throttle, serve_stream
from app.fleet.holds import hold_public as fleet_hold_public
from app.fleet.service import FleetService
from app.fleet.state import AgentView
from app.store import Store
from protocol import CommandResult

router = APIRouter(prefix="/api/v1", tags=["fleet"])

#: The HTTP status of an acknowledgement that is not ``accepted`` (the body is the error, code
#: ``command_<result>``, the agent's message as the reason).
_NOT_ACCEPTED = {
    CommandResult.REJECTED: status.HTTP_409_CONFLICT,
    CommandResult.UNSUPPORTED: status.HTTP_422_UNPROCESSABLE_CONTENT,
    CommandResult.INVALID: status.HTTP_422_UNPROCESSABLE_CONTENT,
    CommandResult.FAILED: status.HTTP_502_BAD_GATEWAY,
    CommandResult.TIMEOUT: status.HTTP_504_GATEWAY_TIMEOUT,
}

_READ = error_responses(401, 422)
_ONE = error_responses(401, 404, 422)
_COMMAND = error_responses(401, 403, 404, 409, 422, 502, 503, 504)
_RELEASE = error_responses(401, 403, 404, 422)
_RETIRE = error_responses(401, 403, 404, 409, 422, 503)


def _noun(kind: str) -> str:
    return "vehicle" if kind == "uav" else "robot"


def agent_or_404(fleet: FleetService, kind: str, agent_id: str) -> AgentView:
    view = fleet.state.view(kind, agent_id)
    if view is None:
        raise ApiError(404, f"{_noun(kind)}_not_found", f"no {_noun(kind)} with id '{agent_id}'")
    return view


@router.get("/vehicles", response_model=list[AgentPublic], responses=_READ,
            summary="Every registered drone with its latest state")
def list_vehicles(fleet: FleetDep, _: Reader) -> list[dict[str, Any]]:
    return [v.public() for v in fleet.state.views("uav")]


@router.get("/vehicles/{vehicle_id}", response_model=AgentPublic, responses=_ONE, summary="One drone")
def get_vehicle(vehicle_id: str, fleet: FleetDep, _: Reader) -> dict[str, Any]:
    return agent_or_404(fleet, "uav", vehicle_id).public()


@router.get("/robots", response_model=list[AgentPublic], responses=_READ,
            summary="Every registered ground robot with its latest state")
def list_robots(fleet: FleetDep, _: Reader) -> list[dict[str, Any]]:
    return [v.public() for v in fleet.state.views("robot")]


@router.get("/robots/{robot_id}", response_model=AgentPublic, responses=_ONE, summary="One robot")
def get_robot(robot_id: str, fleet: FleetDep, _: Reader) -> dict[str, Any]:
    return agent_or_404(fleet, "robot", robot_id).public()


@router.get("/links", response_model=list[LinkPublic], responses=_READ,
            summary="The cloud's connection diagnostic for every agent")
def list_links(fleet: FleetDep, _: Reader) -> list[LinkPublic]:
    return [
        LinkPublic(
            kind=v.kind,  # type: ignore[arg-type]
            id=v.agent_id,
            state=v.link_state,
            rtt_ms=v.link_rtt_ms,
            since_unix_s=v.link_since_unix_s,
            present=v.present,
            agent_view=v.agent_link,
        )
        for v in fleet.state.views()
    ]


@router.get("/events", response_model=list[EventPublic], responses=_READ,
            summary="Recent events and alerts, newest first")
def list_events(
    fleet: FleetDep, _: Reader, limit: int = Query(default=100, ge=1, le=500)
) -> list[dict[str, Any]]:
    return fleet.recent_events(limit)


def _send_command(
    fleet: FleetService, kind: str, agent_id: str, name: str, params: dict[str, Any], timeout_s: float
) -> CommandPublic:
    view = agent_or_404(fleet, kind, agent_id)
    if not view.present:
        raise ApiError(409, "agent_disconnected",
                       f"'{agent_id}' is disconnected: the command cannot reach it")
    ack = fleet.command(kind, agent_id, name, params, timeout_s)
    if ack is None:
        raise ApiError(504, "command_timeout",
                       f"'{agent_id}' did not acknowledge '{name}' within {timeout_s:g} s")
    if ack.result is not CommandResult.ACCEPTED:
        raise ApiError(
            _NOT_ACCEPTED[ack.result],
            f"command_{ack.result.value}",
            f"'{agent_id}' answered {ack.result.value} to '{name}' (command {ack.command_id}): {ack.message}",
            reason=ack.message or ack.result.value,
        )
    return CommandPublic(command_id=ack.command_id, result=ack.result, message=ack.message,
                         t_unix_s=ack.t_unix_s)


def _timeout(fleet: FleetService, asked_s: float | None) -> float:
    """The ack wait of a command: the body's ``timeout_s``, else ``fleet.command_timeout_s``."""
    return asked_s if asked_s is not None else fleet.settings.fleet.command_timeout_s


def _operator_command(
    fleet: FleetService, store: Store, principal: Principal, kind: str, agent_id: str, name: str,
    params: dict[str, Any], timeout_s: float,
) -> CommandPublic:
    """An operator's command to a known agent holds it (:mod:`app.api.holds`), then it is sent."""
    if fleet.state.view(kind, agent_id) is not None:
        take_hold(store, fleet, principal, kind, agent_id, name)
    return _send_command(fleet, kind, agent_id, name, params, timeout_s)


@router.post("/vehicles/{vehicle_id}/commands", response_model=CommandPublic, responses=_COMMAND,
             summary="Command a drone (waits for its ack: 200 accepted; 409 rejected or disconnected, "
                     "422 invalid or unsupported, 502 failed, 503 bus not open, 504 no answer within "
                     "timeout_s)")
async def command_vehicle(
    vehicle_id: str, body: UavCommandCreate, fleet: FleetDep, store: StoreDep, principal: Commander
) -> CommandPublic:
    params = body.params.model_dump(mode="json", exclude_unset=True)
    return await run_in_threadpool(
        audited, store, principal, body.name, "uav", vehicle_id, params,
        lambda: _operator_command(fleet, store, principal, "uav", vehicle_id, body.name, params,
                                  _timeout(fleet, body.timeout_s)),
    )


@router.post("/robots/{robot_id}/commands", response_model=CommandPublic, responses=_COMMAND,
             summary="Command a robot (waits for its ack, as for drones)")
async def command_robot(
    robot_id: str, body: RobotCommandCreate, fleet: FleetDep, store: StoreDep, principal: Commander
) -> CommandPublic:
    params = body.params.model_dump(mode="json", exclude_unset=True)
    return await run_in_threadpool(
        audited, store, principal, body.name, "robot", robot_id, params,
        lambda: _operator_command(fleet, store, principal, "robot", robot_id, body.name, params,
                                  _timeout(fleet, body.timeout_s)),
    )


def _release(fleet: FleetService, store: Store, principal: Principal, kind: str, agent_id: str
             ) -> dict[str, Any]:
    agent_or_404(fleet, kind, agent_id)
    hold = release_hold(store, fleet, principal, kind, agent_id)
    return {"kind": kind, "id": agent_id, "released": None if hold is None else fleet_hold_public(hold)}


@router.post("/vehicles/{vehicle_id}/release", response_model=ReleasedPublic, responses=_RELEASE,
             summary="Release the operator hold of a drone: automatic clients may send it missions again")
def release_vehicle(vehicle_id: str, fleet: FleetDep, store: StoreDep, principal: Commander
                    ) -> dict[str, Any]:
    return _release(fleet, store, principal, "uav", vehicle_id)


@router.post("/robots/{robot_id}/release", response_model=ReleasedPublic, responses=_RELEASE,
             summary="Release the operator hold of a robot: automatic clients may send it goals again")
def release_robot(robot_id: str, fleet: FleetDep, store: StoreDep, principal: Commander) -> dict[str, Any]:
    return _release(fleet, store, principal, "robot", robot_id)


def _retire(request: Request, fleet: FleetService, principal: Principal, kind: str, agent_id: str
            ) -> dict[str, Any]:
    agent_or_404(fleet, kind, agent_id)
    manager = getattr(request.app.state, "missions", None)
    if kind == "uav" and manager is not None:
        active = [m for m in manager.list(10_000, active_only=True) if m.vehicle_id == agent_id]
        if active:
            raise ApiError(409, "vehicle_has_active_mission",
                           f"'{agent_id}' flies mission '{active[0].mission_id}' ({active[0].state}): "
                           "abort it or let it end before retiring the vehicle")
    actor = f"token {principal.token_id} ({principal.role.value})"
    rec = fleet.retire(kind, agent_id, actor)  # the PKI unavailable: 503 by the handlers
    return {"kind": kind, "id": agent_id, "revoked": rec is not None,
            "cut_off_s": fleet.last_revocation_s if rec is not None else None}


@router.delete("/vehicles/{vehicle_id}", response_model=RetiredPublic, responses=_RETIRE,
               summary="Retire a drone: revoke its certificate and remove it from the registry for good "
                       "(409 while a mission of it is active)")
async def retire_vehicle(vehicle_id: str, request: Request, fleet: FleetDep, store: StoreDep,
                         principal: Commander) -> dict[str, Any]:
    return await run_in_threadpool(audited, store, principal, "retire", "uav", vehicle_id, {},
                                   lambda: _retire(request, fleet, principal, "uav", vehicle_id))


@router.delete("/robots/{robot_id}", response_model=RetiredPublic, responses=_RETIRE,
               summary="Retire a robot: revoke its certificate and remove it from the registry for good")
async def retire_robot(robot_id: str, request: Request, fleet: FleetDep, store: StoreDep,
                       principal: Commander) -> dict[str, Any]:
    return await run_in_threadpool(audited, store, principal, "retire", "robot", robot_id, {},
                                   lambda: _retire(request, fleet, principal, "robot", robot_id))


@router.get("/fleet", response_model=FleetSnapshotPublic, responses=error_responses(401),
            summary="Fleet snapshot (the WebSocket on the same path streams snapshot, then deltas)")
def fleet_snapshot(fleet: FleetDep, _: Reader) -> dict[str, Any]:
    return {"type": "snapshot", "t_unix_s": time.time(), "agents": [v.public() for v in fleet.state.views()]}


class FleetStream(StreamSource):
    """Snapshot (agents and recent events), then ``event`` messages as they happen and ``delta`` messages of
    the agents that changed, each agent at most every ``ws_min_interval_s``."""

    def __init__(self, fleet: FleetService, min_interval_s: float) -> None:
        self.fleet = fleet
        self.throttle = Throttle(min_interval_s)
        self.versions: dict[tuple[str, str], int] = {}
        self.events: collections.deque[dict[str, Any]] = collections.deque()  # appended from bus threads
        self._wake: Callable[[], None] = lambda: None

    def _on_event(self, ev: dict[str, Any]) -> None:
        self.events.append(ev)
        self._wake()

    def _on_change(self) -> None:
        self._wake()

    def subscribe(self, wake: Callable[[], None]) -> None:
        self._wake = wake
        self.fleet.state.add_listener(self._on_change)
        self.fleet.add_event_listener(self._on_event)

    def unsubscribe(self) -> None:
        self.fleet.state.remove_listener(self._on_change)
        self.fleet.remove_event_listener(self._on_event)

    async def snapshot(self) -> dict[str, Any]:
        views = self.fleet.state.views()
        now = time.monotonic()
        for v in views:
            self.versions[(v.kind, v.agent_id)] = v.version
            self.throttle.sent((v.kind, v.agent_id), now)
        return {"type": "snapshot", "t_unix_s": time.time(), "agents": [v.public() for v in views],
                "events": self.fleet.recent_events(20)}

    async def deltas(self) -> Deltas:
        out = Deltas()
        while self.events:
            out.messages.append({"type": "event", "event": self.events.popleft()})
        now = time.monotonic()
        due = []
        for v in self.fleet.state.changed_since(self.versions):
            key = (v.kind, v.agent_id)
            wait = self.throttle.wait(key, now)
            if wait <= 0:
                due.append(v)
                self.versions[key] = v.version
                self.throttle.sent(key, now)
            else:
                out.due_in_s = wait if out.due_in_s is None else min(out.due_in_s, wait)
        if due:
            agents = [v.public() for v in due]
            out.messages.append({"type": "delta", "t_unix_s": time.time(), "agents": agents})
        return out


@router.websocket("/fleet")
async def fleet_stream(websocket: WebSocket, _: StreamReader) -> None:
    """Snapshot first, then deltas of the agents that changed (each agent at most every ws_min_interval_s),
    and events as they happen. Authenticate with ``?token=`` (4401 / 4403 close codes when refused)."""
    app = websocket.app
    await serve_stream(websocket, FleetStream(app.state.fleet, app.state.settings.fleet.ws_min_interval_s))
