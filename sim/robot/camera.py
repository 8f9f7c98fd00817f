"""A simulated first-person camera: the robot's view of the map rendered by ray casting (pure numpy).

Model
-----
One ray per image column leaves the camera (the robot pose, turned by ``pan_rad``) over the horizontal field
of view, column 0 at the left (``+fov/2``, CCW positive) and column ``W - 1`` at the right. Its range to the
walls comes from the lidar's ray caster (:func:`sim.robot.lidar.cast_rays_grid`), to the people from the exact
ray-circle intersection (:func:`sim.robot.lidar.cast_rays_circles`). A pinhole camera of focal length
``f = (W / 2) / tan(fov / 2)`` px at ``camera_height_m`` above the floor then draws, per column, a wall slice
between the floor and ``wall_height_m`` (grey, darker with distance), or a person as a coloured column of
``person_height_m`` (one colour per person id) where a person is nearer than the wall; ceiling and floor are
flat colours. Distances are corrected by ``cos`` of the column's angle (no fish-eye). ``tilt_rad`` moves the
horizon up (tilt down) or down (tilt up) by ``f tan(tilt)`` px.

Frames: map frame (x east, y north, theta CCW from +x), metres and radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sim.robot.base import Pose2D
from sim.robot.lidar import cast_rays_circles, cast_rays_grid
from sim.robot.maps import OccupancyGrid

__all__ = ["PERSON_COLOURS", "CameraConfig", "render_view"]

FloatArray = NDArray[np.float64]

#: RGB colour of person ``id % len(PERSON_COLOURS)``
PERSON_COLOURS = np.array([
    (220, 60, 50), (40, 140, 220), (240, 180, 30), (60, 180, 90), (170, 80, 200), (240, 120, 40),
], dtype=np.uint8)
CEILING_RGB = np.array((205, 210, 220), dtype=np.uint8)
FLOOR_RGB = np.array((110, 90, 70), dtype=np.uint8)


@dataclass(frozen=True)
class CameraConfig:
    """Image size (px), horizontal field of view and the heights of the simple 2.5-D world (m)."""

    width_px: int = 320
    height_px: int = 240
    fov_rad: float = math.radians(60.0)
    range_max_m: float = 20.0
    camera_height_m: float = 1.0
    wall_height_m: float = 2.5
    person_height_m: float = 1.7
    shade_distance_m: float = 8.0  # wall brightness halves about every 0.7 of this

    def __post_init__(self) -> None:
        if not (8 <= self.width_px <= 4096 and 8 <= self.height_px <= 4096):
            raise ValueError("width_px and height_px must be in [8, 4096]")
        if not 0.0 < self.fov_rad < math.pi:
            raise ValueError("fov_rad must be in (0, pi)")

    @property
    def focal_px(self) -> float:
        """Pinhole focal length in pixels."""
        return 0.5 * self.width_px / math.tan(0.5 * self.fov_rad)

    def column_angles_rad(self) -> FloatArray:
        """Angle of each column's ray relative to the optical axis, left (+) to right (-)."""
        f = self.focal_px
        u = np.arange(self.width_px, dtype=float) + 0.5 - 0.5 * self.width_px
        out: FloatArray = np.arctan2(-u, f)
        return out


def render_view(grid: OccupancyGrid | None, pose: Pose2D, config: CameraConfig = CameraConfig(),
                people_xy_m: FloatArray | None = None, people_radius_m: FloatArray | float = 0.25,
                people_ids: NDArray[np.int64] | None = None, pan_rad: float = 0.0,
                tilt_rad: float = 0.0) -> NDArray[np.uint8]:
    """The camera image ``(height_px, width_px, 3)`` RGB seen from ``pose``.

    Examples
    --------
    >>> from sim.robot.maps import grid_from_rectangles
    >>> g = grid_from_rectangles(6.0, 4.0, 0.05, [], wall_thickness_m=0.2)
    >>> img = render_view(g, Pose2D(3.0, 2.0, 0.0), CameraConfig(width_px=32, height_px=24))
    >>> img.shape, img.dtype.name
    ((24, 32, 3), 'uint8')
    >>> empty = render_view(None, Pose2D(0.0, 0.0, 0.0), CameraConfig(width_px=8, height_px=8))
    >>> bool((empty[0, 0] == CEILING_RGB).all() and (empty[-1, 0] == FLOOR_RGB).all())   # nothing to see
    True
    """
    c = config
    w, h = c.width_px, c.height_px
    rel = c.column_angles_rad()
    bearings = pose.theta_rad + pan_rad + rel
    if grid is not None:
        wall = cast_rays_grid(grid, pose.x_m, pose.y_m, bearings, c.range_max_m)
    else:
        wall = np.full(w, np.inf)
    person_d = np.full(w, np.inf)
    person_k = np.full(w, -1, dtype=np.int64)
    if people_xy_m is not None and len(people_xy_m):
        xy = np.asarray(people_xy_m, dtype=float).reshape(-1, 2)
        radii = np.broadcast_to(np.asarray(people_radius_m, dtype=float), (len(xy),))
        per = np.stack([cast_rays_circles(pose.x_m, pose.y_m, bearings, xy[i:i + 1], radii[i])
                        for i in range(len(xy))])  # (P, W)
        k = np.argmin(per, axis=0)
        person_d = per[k, np.arange(w)]
        ids = np.arange(len(xy)) if people_ids is None else np.asarray(people_ids, dtype=np.int64)
        person_k = np.where(np.isfinite(person_d), ids[k], -1)
    cos_rel = np.cos(rel)
    f = c.focal_px
    horizon = 0.5 * h + f * math.tan(tilt_rad)  # tilt up: the world moves down in the image
    rows = np.arange(h, dtype=float)[:, None] + 0.5

    img = np.empty((h, w, 3), dtype=np.uint8)
    img[:] = np.where((rows < horizon)[..., None], CEILING_RGB, FLOOR_RGB)

    def slab(dist: FloatArray, height_m: float) -> NDArray[np.bool_]:
        z = np.maximum(dist * cos_rel, 1e-3)
        top = horizon - f * (height_m - c.camera_height_m) / z
        bottom = horizon + f * c.camera_height_m / z
        finite = np.isfinite(dist)
        return (rows >= top[None, :]) & (rows < bottom[None, :]) & finite[None, :]  # type: ignore[no-any-return]

    wall_mask = slab(wall, c.wall_height_m)
    shade = np.where(np.isfinite(wall), 30.0 + 200.0 * np.exp(-np.nan_to_num(wall, posinf=1e3) /
                                                               c.shade_distance_m), 0.0)
    img[wall_mask] = np.broadcast_to(shade.astype(np.uint8)[None, :, None], (h, w, 3))[wall_mask]
    nearer = person_d < wall
    if nearer.any():
        pmask = slab(np.where(nearer, person_d, np.inf), c.person_height_m)
        colours = PERSON_COLOURS[np.maximum(person_k, 0) % len(PERSON_COLOURS)]  # (W, 3)
        img[pmask] = np.broadcast_to(colours[None, :, :], (h, w, 3))[pmask]
    return img
