"""Fleet routes: vehicles, robots, links, events, commands, and the fleet stream (snapshot, then deltas)."""

from __future__ import annotations

import asyncio
import time
from typing import Any

from fastapi import APIRouter, HTTPException, Query, WebSocket, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse

from app.api.auth import READ_ROLES, authenticate
from app.api.deps import Commander, FleetDep, Reader
from app.api.schemas import CommandOut, LinkOut, RobotCommandIn, UavCommandIn
from app.api.streaming import run_until_disconnect
from app.fleet.service import FleetService
from app.fleet.state import AgentView
from protocol import CommandResult

router = APIRouter(prefix="/api/v1", tags=["fleet"])

_STATUS = {
    CommandResult.ACCEPTED: status.HTTP_200_OK,
    CommandResult.REJECTED: status.HTTP_409_CONFLICT,
    CommandResult.UNSUPPORTED: status.HTTP_422_UNPROCESSABLE_CONTENT,
    CommandResult.INVALID: status.HTTP_422_UNPROCESSABLE_CONTENT,
    CommandResult.FAILED: status.HTTP_502_BAD_GATEWAY,
    CommandResult.TIMEOUT: status.HTTP_504_GATEWAY_TIMEOUT,
}


def _agent_or_404(fleet: FleetService, kind: str, agent_id: str) -> AgentView:
    view = fleet.state.view(kind, agent_id)
    if view is None:
        noun = "vehicle" if kind == "uav" else "robot"
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"no {noun} with id '{agent_id}'")
    return view


@router.get("/vehicles", summary="Every registered drone with its latest state")
def list_vehicles(fleet: FleetDep, _: Reader) -> list[dict[str, Any]]:
    return [v.public() for v in fleet.state.views("uav")]


@router.get("/vehicles/{vehicle_id}", summary="One drone")
def get_vehicle(vehicle_id: str, fleet: FleetDep, _: Reader) -> dict[str, Any]:
    return _agent_or_404(fleet, "uav", vehicle_id).public()


@router.get("/robots", summary="Every registered ground robot with its latest state")
def list_robots(fleet: FleetDep, _: Reader) -> list[dict[str, Any]]:
    return [v.public() for v in fleet.state.views("robot")]


@router.get("/robots/{robot_id}", summary="One robot")
def get_robot(robot_id: str, fleet: FleetDep, _: Reader) -> dict[str, Any]:
    return _agent_or_404(fleet, "robot", robot_id).public()


@router.get(
    "/links", response_model=list[LinkOut], summary="The cloud's connection diagnostic for every agent"
)
def list_links(fleet: FleetDep, _: Reader) -> list[LinkOut]:
    return [
        LinkOut(
            kind=v.kind,
            id=v.agent_id,
            state=v.link_state,
            rtt_ms=v.link_rtt_ms,
            since_unix_s=v.link_since_unix_s,
            present=v.present,
            agent_view=v.agent_link,
        )
        for v in fleet.state.views()
    ]


@router.get("/events", summary="Recent events and alerts, newest first")
def list_events(
    fleet: FleetDep, _: Reader, limit: int = Query(default=100, ge=1, le=500)
) -> list[dict[str, Any]]:
    return fleet.recent_events(limit)


def _send_command(
    fleet: FleetService, kind: str, agent_id: str, name: str, params: dict[str, Any], timeout_s: float
) -> JSONResponse:
    view = _agent_or_404(fleet, kind, agent_id)
    if not view.present:
        raise HTTPException(
            status.HTTP_409_CONFLICT, detail=f"'{agent_id}' is disconnected: the command cannot reach it"
        )
    ack = fleet.command(kind, agent_id, name, params, timeout_s)
    if ack is None:
        raise HTTPException(
            status.HTTP_504_GATEWAY_TIMEOUT,
            detail=f"'{agent_id}' did not acknowledge '{name}' within {timeout_s:g} s",
        )
    out = CommandOut(
        command_id=ack.command_id, result=ack.result.value, message=ack.message, t_unix_s=ack.t_unix_s
    )
    return JSONResponse(out.model_dump(), status_code=_STATUS[ack.result])


@router.post(
    "/vehicles/{vehicle_id}/commands",
    response_model=CommandOut,
    summary="Command a drone (waits for its ack)",
)
async def command_vehicle(vehicle_id: str, body: UavCommandIn, fleet: FleetDep, _: Commander) -> JSONResponse:
    return await run_in_threadpool(
        _send_command, fleet, "uav", vehicle_id, body.name.value, body.params, body.timeout_s
    )


@router.post(
    "/robots/{robot_id}/commands", response_model=CommandOut, summary="Command a robot (waits for its ack)"
)
async def command_robot(robot_id: str, body: RobotCommandIn, fleet: FleetDep, _: Commander) -> JSONResponse:
    return await run_in_threadpool(
        _send_command, fleet, "robot", robot_id, body.name.value, body.params, body.timeout_s
    )


@router.get("/fleet", summary="Fleet snapshot (the WebSocket on the same path streams snapshot, then deltas)")
def fleet_snapshot(fleet: FleetDep, _: Reader) -> dict[str, Any]:
    return {"type": "snapshot", "t_unix_s": time.time(), "agents": [v.public() for v in fleet.state.views()]}


@router.websocket("/fleet")
async def fleet_stream(websocket: WebSocket, token: str = Query(default="")) -> None:
    """Snapshot first, then deltas of the agents that changed (each agent at most every ws_min_interval_s),
    and events as they happen. Authenticate with ``?token=``."""
    app = websocket.app
    principal = await run_in_threadpool(authenticate, app.state.store, token) if token else None
    if principal is None or principal.role not in READ_ROLES:
        await websocket.close(code=4401 if principal is None else 4403, reason="invalid or missing token")
        return
    await websocket.accept()
    fleet: FleetService = app.state.fleet
    min_interval = app.state.settings.ws_min_interval_s
    loop = asyncio.get_running_loop()
    wake = asyncio.Event()
    events: list[dict[str, Any]] = []

    def on_change() -> None:
        loop.call_soon_threadsafe(wake.set)

    def on_event(ev: dict[str, Any]) -> None:
        def add() -> None:
            events.append(ev)
            wake.set()

        loop.call_soon_threadsafe(add)

    fleet.state.add_listener(on_change)
    fleet.add_event_listener(on_event)
    versions: dict[tuple[str, str], int] = {}
    last_sent: dict[tuple[str, str], float] = {}

    async def sender() -> None:
        views = fleet.state.views()
        now = time.monotonic()
        for v in views:
            versions[(v.kind, v.agent_id)] = v.version
            last_sent[(v.kind, v.agent_id)] = now
        await websocket.send_json(
            {
                "type": "snapshot",
                "t_unix_s": time.time(),
                "agents": [v.public() for v in views],
                "events": fleet.recent_events(20),
            }
        )
        while True:
            try:
                await asyncio.wait_for(wake.wait(), timeout=15.0)
            except TimeoutError:
                await websocket.send_json({"type": "keepalive", "t_unix_s": time.time()})
                continue
            wake.clear()
            if events:
                batch = events[:]
                events.clear()
                for ev in batch:
                    await websocket.send_json({"type": "event", "event": ev})
            now = time.monotonic()
            due, next_due = [], None
            for v in fleet.state.changed_since(versions):
                key = (v.kind, v.agent_id)
                wait = last_sent.get(key, -1e9) + min_interval - now
                if wait <= 0:
                    due.append(v)
                    versions[key] = v.version
                    last_sent[key] = now
                else:
                    next_due = wait if next_due is None else min(next_due, wait)
            if due:
                await websocket.send_json(
                    {"type": "delta", "t_unix_s": time.time(), "agents": [v.public() for v in due]}
                )
            if next_due is not None:
                loop.call_later(next_due, wake.set)

    try:
        await run_until_disconnect(websocket, sender)
    finally:
        fleet.state.remove_listener(on_change)
        fleet.remove_event_listener(on_event)
