"""The simulated robot's camera behind the agent's camera seam: the rendered first-person view as JPEG.

:class:`SimCamera` offers what ``agents.ground_robot.camera.Camera`` asks for (``frame()``, ``point()``,
``width_px``, ``height_px``, ``source``; repeated structurally, the simulator never imports the agents): each
``frame()`` renders :func:`sim.robot.camera.render_view` from the true pose of a
:class:`~sim.world_driver.WorldDriver`'s world with the people of that instant, and encodes it with Pillow.
"""

from __future__ import annotations

import io
import threading
import time

from PIL import Image

from sim.robot.camera import CameraConfig, render_view
from sim.world_driver import WorldDriver

__all__ = ["SimCamera", "encode_jpeg"]


def encode_jpeg(rgb: object, quality: int = 75) -> bytes:
    """JPEG bytes of an ``(H, W, 3)`` uint8 RGB array (the Pillow image is closed)."""
    buf = io.BytesIO()
    with Image.fromarray(rgb) as im:  # type: ignore[arg-type]
        im.save(buf, format="JPEG", quality=quality)
    return buf.getvalue()


class SimCamera:
    """A pan/tilt camera on the simulated robot (pan turns the rendered view)."""

    source = "sim"

    def __init__(self, driver: WorldDriver, config: CameraConfig = CameraConfig(), quality: int = 75,
                 clock: object = time.time) -> None:
        self.driver = driver
        self.config = config
        self.quality = int(quality)
        self._clock = clock
        self._lock = threading.Lock()
        self._pan_tilt = (0.0, 0.0)

    @property
    def width_px(self) -> int:
        return self.config.width_px

    @property
    def height_px(self) -> int:
        return self.config.height_px

    def point(self, pan_rad: float, tilt_rad: float) -> tuple[float, float]:
        """Point the camera (clamped to +-pi pan, +-pi/2 tilt); returns where it points now."""
        pan = max(-3.14159, min(3.14159, float(pan_rad)))
        tilt = max(-1.5707, min(1.5707, float(tilt_rad)))
        with self._lock:
            self._pan_tilt = (pan, tilt)
        return pan, tilt

    @property
    def pan_tilt(self) -> tuple[float, float]:
        with self._lock:
            return self._pan_tilt

    def frame(self) -> tuple[bytes, float]:
        """``(jpeg_bytes, capture_unix_s)``: the view from the robot now."""
        obs = self.driver.truth()
        stamp = float(self._clock())  # type: ignore[operator]
        pan, tilt = self.pan_tilt
        p = obs.people
        img = render_view(self.driver.world.grid, obs.true_pose, self.config, people_xy_m=p.xy_m,
                          people_radius_m=p.radius_m, people_ids=p.ids, pan_rad=pan, tilt_rad=tilt)
        return encode_jpeg(img, self.quality), stamp
