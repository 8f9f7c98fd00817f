"""The camera seam: what the robot agent needs from a camera, and the streamer that publishes its frames.

A camera implements :class:`Camera`: ``frame()`` returns the latest image as JPEG bytes with its capture
time (UNIX seconds, taken when the image was grabbed, not when it was encoded or sent); ``point()`` turns a
pan/tilt head (a fixed camera returns ``(0.0, 0.0)``). The simulator's implementation is
``sim.camera.SimCamera`` (a rendered view of the simulated world).

A real camera implements the same four members, e.g. over OpenCV on a V4L2 device::

    cap = cv2.VideoCapture("/dev/video0", cv2.CAP_V4L2)
    cap.set(cv2.CAP_PROP_FRAME_WIDTH, 320); cap.set(cv2.CAP_PROP_FRAME_HEIGHT, 240)
    ok, bgr = cap.read(); stamp = time.time()          # grab, then stamp
    ok, jpeg = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 75])
    return jpeg.tobytes(), stamp

(a camera that already sends MJPEG, ``CAP_PROP_FOURCC = MJPG``, can pass its frames through without
re-encoding); ``point()`` drives the pan/tilt unit (V4L2 ``V4L2_CID_PAN_ABSOLUTE`` / ``TILT_ABSOLUTE``, or
the servo controller of the head). :class:`CameraStreamer` needs nothing else.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Protocol

from protocol import CameraFrameHeader, camera_key, encode

log = logging.getLogger(__name__)

__all__ = ["Camera", "CameraStreamer"]


class Camera(Protocol):
    """A (possibly pan/tilt) camera giving JPEG frames."""

    source: str

    @property
    def width_px(self) -> int: ...

    @property
    def height_px(self) -> int: ...

    def frame(self) -> tuple[bytes, float]:
        """``(jpeg_bytes, capture_unix_s)`` of the latest image."""

    def point(self, pan_rad: float, tilt_rad: float) -> tuple[float, float]:
        """Turn the head; returns the pan and tilt it points at now (rad)."""


PutBytes = Callable[[str, bytes, bytes], None]


class CameraStreamer:
    """Grabs a frame every ``1 / rate_hz`` s and publishes it on ``camera_key(robot_id)``: the JPEG as the
    payload, its :class:`~protocol.CameraFrameHeader` (seq, capture time, size, pan/tilt) as the attachment.

    ``put(key, payload, attachment)`` is the link's raw publisher (dropped while there is no session).
    A failed grab is logged and skipped (the sequence number only counts frames captured).
    """

    def __init__(self, robot_id: str, camera: Camera, put: PutBytes, rate_hz: float = 4.0) -> None:
        if not rate_hz > 0.0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.robot_id = robot_id
        self.camera = camera
        self.period_s = 1.0 / rate_hz
        self._put = put
        self.seq = 0
        self._pan_tilt = (0.0, 0.0)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    def point(self, pan_rad: float, tilt_rad: float) -> tuple[float, float]:
        """Point the camera; later frames carry the new pan/tilt."""
        self._pan_tilt = self.camera.point(pan_rad, tilt_rad)
        return self._pan_tilt

    def publish_one(self) -> CameraFrameHeader | None:
        """Grab and publish one frame; its header (None when the grab failed)."""
        try:
            jpeg, stamp = self.camera.frame()
        except Exception as exc:
            log.warning("camera frame failed: %s", exc)
            return None
        pan, tilt = self._pan_tilt
        header = CameraFrameHeader(robot_id=self.robot_id, seq=self.seq, t_unix_s=stamp,
                                   width_px=self.camera.width_px, height_px=self.camera.height_px,
                                   pan_rad=pan, tilt_rad=tilt, source=self.camera.source)
        self.seq += 1
        self._put(camera_key(self.robot_id), jpeg, encode(header))
        return header

    def start(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="camera", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            self.publish_one()
            next_t += self.period_s
            delay = next_t - time.monotonic()
            if delay < -5 * self.period_s:  # fell far behind: do not burst to catch up
                next_t = time.monotonic()
            self._stop.wait(max(0.0, delay))
