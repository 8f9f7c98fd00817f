"""Camera frames of a ground robot (Virgil's live video, thesis §9.3.1): JPEG bytes with a small header.

Key (``{id}`` the robot id)::

    cloudnav/v1/robot/{id}/camera     agent -> cloud   JPEG bytes; attachment: CameraFrameHeader (JSON)

The Zenoh payload is the JPEG image itself (no base64, no JSON wrapping: zenoh-python 1.x carries bytes as
they are); the sample's *attachment* is the UTF-8 JSON of :class:`CameraFrameHeader`, versioned like every
payload. Frames are published best-effort at a few hertz: a lost one is simply replaced by the next.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from protocol.keys import PREFIX, check_agent_id
from protocol.messages import Payload

__all__ = ["MAX_FRAME_BYTES", "CameraFrameHeader", "camera_key", "camera_pattern"]

#: a frame larger than this is dropped by the cloud (a 640x480 JPEG at quality 75 is ~40 kB)
MAX_FRAME_BYTES = 2_000_000


def camera_key(robot_id: str) -> str:
    """Key of a robot's camera frames, e.g. ``cloudnav/v1/robot/r1/camera``."""
    return f"{PREFIX}/robot/{check_agent_id(robot_id)}/camera"


def camera_pattern() -> str:
    """Key expression matching every robot's camera frames."""
    return f"{PREFIX}/robot/*/camera"


class CameraFrameHeader(Payload):
    """What goes with one JPEG frame: whose it is, its capture time and order, size and camera pointing.

    ``t_unix_s`` is the capture time (the camera's clock, UNIX seconds); ``seq`` increases by one per
    frame captured since the agent started (a gap means frames were dropped). ``pan_rad`` is CCW from the
    robot heading, ``tilt_rad`` up from horizontal.
    """

    type: Literal["robot.camera"] = "robot.camera"
    robot_id: str
    seq: int = Field(ge=0)
    t_unix_s: float
    width_px: int = Field(gt=0, le=4096)
    height_px: int = Field(gt=0, le=4096)
    encoding: Literal["jpeg"] = "jpeg"
    pan_rad: float = 0.0
    tilt_rad: float = 0.0
    source: str = ""  # "sim" or the device, e.g. "/dev/video0"
