"""Robot camera routes: the latest frame as a JPEG, and the WebSocket on the same resource that pushes frames.

Frames reach this process through the fleet's bus (``cloudnav/v1/robot/{id}/camera``, JPEG bytes with a
:class:`~protocol.CameraFrameHeader` attachment) into a :class:`~app.fleet.camera.CameraFrames` kept on
``app.state.camera``, wired when the API starts (:func:`camera_frames`).

The WebSocket sends JSON text messages (the one stream helper, :func:`~app.api.streaming.serve_stream`):
the snapshot carries the latest frame (or ``null``), then one ``{"type": "frame", ...}`` per new frame, at
most one every ``min_interval_s`` (latest wins), each with ``seq``, ``t_unix_s`` (capture time), size,
pan/tilt and the JPEG base64-encoded in ``jpeg_b64`` (a 320x240 frame is ~10 kB, ~14 kB in base64).
"""

from __future__ import annotations

import base64
import threading
import time
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from typing import Any

from fastapi import APIRouter, FastAPI, Request, Response, WebSocket
from starlette.exceptions import WebSocketException

from app.api.deps import WS_NOT_FOUND, FleetDep, Reader, StreamReader
from app.api.errors import ApiError, error_responses
from app.api.routes.fleet import agent_or_404
from app.api.streaming import Deltas, StreamSource, serve_stream
from app.fleet.camera import CameraFrame, CameraFrames
from app.fleet.service import FleetService
from protocol import camera_pattern

__all__ = ["camera_frames", "frame_public", "router"]


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    camera_frames(app)
    yield


router = APIRouter(prefix="/api/v1", tags=["robot camera"], lifespan=_lifespan)

_WIRE_LOCK = threading.Lock()
_JPEG = {200: {"description": "The latest frame (JPEG); headers X-Frame-Seq, X-Frame-Timestamp (capture, "
                              "UNIX s), X-Frame-Width, X-Frame-Height",
               "content": {"image/jpeg": {"schema": {"type": "string", "format": "binary"}}}}}
#: WebSocket frames: at most one every this many seconds per client (10 Hz)
MIN_INTERVAL_S = 0.1


def camera_frames(app: Any) -> CameraFrames:
    """The process's :class:`CameraFrames`, subscribed to every robot's camera on first use."""
    frames = getattr(app.state, "camera", None)
    if frames is not None:
        return frames  # type: ignore[no-any-return]
    with _WIRE_LOCK:
        frames = getattr(app.state, "camera", None)
        if frames is None:
            frames = CameraFrames()
            fleet: FleetService = app.state.fleet
            if fleet.bus is not None and fleet.bus.is_open:
                fleet.bus.subscribe_bytes(camera_pattern(), frames.on_sample)
            app.state.camera = frames
        return frames  # type: ignore[no-any-return]


def frame_public(frame: CameraFrame, with_jpeg: bool = True) -> dict[str, Any]:
    """A frame as JSON (the JPEG base64-encoded)."""
    h = frame.header
    out: dict[str, Any] = {"robot_id": h.robot_id, "seq": h.seq, "t_unix_s": h.t_unix_s,
                           "width_px": h.width_px, "height_px": h.height_px, "encoding": h.encoding,
                           "pan_rad": h.pan_rad,
                           "tilt_rad": h.tilt_rad, "source": h.source, "bytes": len(frame.jpeg)}
    if with_jpeg:
        out["jpeg_b64"] = base64.b64encode(frame.jpeg).decode("ascii")
    return out


@router.get("/robots/{robot_id}/camera.jpg", response_class=Response,
            responses={**_JPEG, **error_responses(401, 404, 422, 503)},
            summary="The robot's latest camera frame (503 until one has arrived; the WebSocket "
                    "/robots/{id}/camera pushes them)")
def get_camera_jpg(robot_id: str, request: Request, fleet: FleetDep, _: Reader) -> Response:
    agent_or_404(fleet, "robot", robot_id)
    frame = camera_frames(request.app).latest(robot_id)
    if frame is None:
        raise ApiError(503, "no_camera_frame", f"no camera frame of robot '{robot_id}' has arrived yet",
                       headers={"Retry-After": "1"})
    h = frame.header
    return Response(frame.jpeg, media_type="image/jpeg", headers={
        "Cache-Control": "no-store", "X-Frame-Seq": str(h.seq), "X-Frame-Timestamp": f"{h.t_unix_s:.6f}",
        "X-Frame-Width": str(h.width_px), "X-Frame-Height": str(h.height_px),
        "X-Frame-Pan": f"{h.pan_rad:.6f}", "X-Frame-Tilt": f"{h.tilt_rad:.6f}",
    })


class CameraStream(StreamSource):
    """Snapshot ``{"type": "snapshot", "frame": {...} | null}``, then ``{"type": "frame", "frame": ...}``."""

    def __init__(self, frames: CameraFrames, robot_id: str, min_interval_s: float = MIN_INTERVAL_S) -> None:
        self.frames, self.robot_id, self.min_interval_s = frames, robot_id, min_interval_s
        self.sent_seq: int | None = None
        self.sent_t = 0.0
        self._wake: Callable[[], None] = lambda: None

    def _on_frame(self, rid: str) -> None:
        if rid == self.robot_id:
            self._wake()

    def subscribe(self, wake: Callable[[], None]) -> None:
        self._wake = wake
        self.frames.add_listener(self._on_frame)

    def unsubscribe(self) -> None:
        self.frames.remove_listener(self._on_frame)

    async def snapshot(self) -> dict[str, Any]:
        f = self.frames.latest(self.robot_id)
        if f is not None:
            self.sent_seq, self.sent_t = f.header.seq, time.monotonic()
        return {"type": "snapshot", "robot_id": self.robot_id, "t_unix_s": time.time(),
                "frame": None if f is None else frame_public(f)}

    async def deltas(self) -> Deltas:
        out = Deltas()
        f = self.frames.latest(self.robot_id)
        if f is None or f.header.seq == self.sent_seq:
            return out
        wait = self.sent_t + self.min_interval_s - time.monotonic()
        if wait > 0:
            out.due_in_s = wait
            return out
        self.sent_seq, self.sent_t = f.header.seq, time.monotonic()
        out.messages.append({"type": "frame", "robot_id": self.robot_id, "frame": frame_public(f)})
        return out


@router.websocket("/robots/{robot_id}/camera")
async def camera_stream(websocket: WebSocket, robot_id: str, _: StreamReader) -> None:
    """Snapshot (latest frame or null), then every new frame as JSON with the JPEG in base64; at most one
    every 0.1 s. Authenticate with ``?token=`` (4401 / 4403; 4404 no such robot)."""
    app = websocket.app
    if app.state.fleet.state.view("robot", robot_id) is None:
        raise WebSocketException(WS_NOT_FOUND, f"no robot with id '{robot_id}'")
    await serve_stream(websocket, CameraStream(camera_frames(app), robot_id))
