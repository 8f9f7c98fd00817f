"""The latest camera frame of every robot, in memory (what ``GET /api/v1/robots/{id}/camera.jpg`` serves).

Fed by the fleet's bus (:meth:`app.fleet.bus.CloudBus.subscribe_bytes` on ``camera_pattern()``): each sample
is validated once, here at the edge — the attachment must be a :class:`~protocol.CameraFrameHeader` naming the
robot of its key, the payload a JPEG (``FF D8`` ... ``FF D9``) of at most :data:`~protocol.MAX_FRAME_BYTES`,
and the frame newer than the one kept (a higher ``seq``, or a restarted agent's ``seq`` 0). Only the newest
frame is kept: frames are a live view, not a recording. Thread-safe: bus callbacks write, routes read;
listeners are told ``robot_id`` on every new frame.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass

from pydantic import ValidationError

from protocol import CameraFrameHeader, decode, parse_agent_key
from protocol.camera import MAX_FRAME_BYTES

__all__ = ["CameraFrame", "CameraFrames"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """One received frame: the JPEG and its header."""

    header: CameraFrameHeader
    jpeg: bytes
    received_unix_s: float


class CameraFrames:
    """Latest frame per robot."""

    def __init__(self, clock: Callable[[], float] | None = None) -> None:
        import time

        self._clock = clock or time.time
        self._lock = threading.Lock()
        self._frames: dict[str, CameraFrame] = {}
        self._listeners: list[Callable[[str], None]] = []
        self.received = 0
        self.rejected = 0

    def on_sample(self, key: str, payload: bytes, attachment: bytes | None) -> None:
        """A camera sample from the bus; invalid or foreign ones are counted in ``rejected`` and dropped."""
        self.received += 1
        try:
            kind, robot_id, rest = parse_agent_key(key)
            if kind != "robot" or rest != "camera":
                raise ValueError(f"{key} is not a robot camera key")
            if attachment is None:
                raise ValueError("no CameraFrameHeader attachment")
            header = decode(attachment, CameraFrameHeader)
            if header.robot_id != robot_id:
                raise ValueError(f"header names {header.robot_id!r}, not the robot of the key")
            if len(payload) > MAX_FRAME_BYTES:
                raise ValueError(f"frame of {len(payload)} bytes > {MAX_FRAME_BYTES}")
            if not (payload[:2] == b"\xff\xd8" and payload[-2:] == b"\xff\xd9"):
                raise ValueError("payload is not a JPEG image")
        except (ValueError, ValidationError) as exc:
            self.rejected += 1
            log.warning("camera frame on %s rejected: %s", key, exc)
            return
        frame = CameraFrame(header, payload, self._clock())
        with self._lock:
            old = self._frames.get(robot_id)
            if old is not None and header.seq <= old.header.seq and header.seq != 0:
                return  # late or repeated
            self._frames[robot_id] = frame
            listeners = list(self._listeners)
        for f in listeners:
            try:
                f(robot_id)
            except Exception:
                pass

    def latest(self, robot_id: str) -> CameraFrame | None:
        """The newest frame of a robot (None: none yet)."""
        with self._lock:
            return self._frames.get(robot_id)

    def add_listener(self, f: Callable[[str], None]) -> None:
        with self._lock:
            self._listeners.append(f)

    def remove_listener(self, f: Callable[[str], None]) -> None:
        with self._lock:
            if f in self._listeners:
                self._listeners.remove(f)
