"""2-D lidar by ray casting on an occupancy grid, with people as circles.

Model
-----
Beams leave the sensor (the robot pose plus a forward mounting offset) at bearings evenly spaced over
the field of view, ``angle_min = -fov/2`` to ``angle_max = +fov/2`` relative to the robot heading, CCW
positive (as ``sensor_msgs/LaserScan``). A beam's true range is the distance to the first *blocked* cell
it enters (grid traversal of Amanatides & Woo, 1987, exact for the cell boundaries) or to the first person
circle it meets (exact ray-circle intersection), whichever is nearer. Cells outside the grid do not block.
Zero-mean Gaussian noise (``noise_std_m``, from ``rng``) is then added.

Invalid readings follow ROS REP 117: ``+inf`` when nothing is within ``range_max_m``, ``-inf`` when the
(noisy) return is closer than ``range_min_m``; a sensor inside a blocked cell or a person reads ``-inf``.

The traversal runs in a numba kernel (:func:`cast_rays_grid`); :func:`cast_rays_grid_reference` is a
plain ray-marching oracle (independent algorithm) kept for tests and the benchmark.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from sim.robot.base import Pose2D
from sim.robot.maps import OccupancyGrid

__all__ = [
    "LaserScan",
    "Lidar",
    "LidarConfig",
    "cast_rays_circles",
    "cast_rays_grid",
    "cast_rays_grid_reference",
]

FloatArray = NDArray[np.float64]


@numba.njit(cache=False, nogil=True)
def _dda_kernel(blocked: NDArray[np.uint8], u0: float, v0: float, angles: FloatArray,
                max_t: float) -> FloatArray:  # pragma: no cover - compiled
    """Distances (in cells) to the first blocked cell along each angle; inf if none within max_t.

    ``blocked[row, col]``: row = floor(v), col = floor(u); (u0, v0) is the start in cell units.
    """
    rows, cols = blocked.shape
    n = angles.shape[0]
    out = np.full(n, np.inf)
    for k in range(n):
        dx = math.cos(angles[k])
        dy = math.sin(angles[k])
        # clip the ray to the grid box [0, cols] x [0, rows] (slab method)
        t_enter = 0.0
        t_exit = max_t
        if abs(dx) < 1e-12:
            if u0 < 0.0 or u0 >= cols:
                continue
        else:
            ta = (0.0 - u0) / dx
            tb = (cols - u0) / dx
            if ta > tb:
                ta, tb = tb, ta
            t_enter = max(t_enter, ta)
            t_exit = min(t_exit, tb)
        if abs(dy) < 1e-12:
            if v0 < 0.0 or v0 >= rows:
                continue
        else:
            ta = (0.0 - v0) / dy
            tb = (rows - v0) / dy
            if ta > tb:
                ta, tb = tb, ta
            t_enter = max(t_enter, ta)
            t_exit = min(t_exit, tb)
        if t_enter > t_exit:
            continue
        # start cell (nudged inside when entering from outside)
        ue = u0 + dx * t_enter
        ve = v0 + dy * t_enter
        j = int(np.floor(ue))
        i = int(np.floor(ve))
        if t_enter > 0.0:
            if dx < 0.0 and ue == math.floor(ue):
                j -= 1
            if dy < 0.0 and ve == math.floor(ve):
                i -= 1
        j = min(max(j, 0), cols - 1)
        i = min(max(i, 0), rows - 1)
        if blocked[i, j]:
            out[k] = t_enter
            continue
        if dx > 0.0:
            step_j = 1
            t_max_x = (j + 1 - u0) / dx
            t_dx = 1.0 / dx
        elif dx < 0.0:
            step_j = -1
            t_max_x = (j - u0) / dx
            t_dx = -1.0 / dx
        else:
            step_j = 0
            t_max_x = np.inf
            t_dx = np.inf
        if dy > 0.0:
            step_i = 1
            t_max_y = (i + 1 - v0) / dy
            t_dy = 1.0 / dy
        elif dy < 0.0:
            step_i = -1
            t_max_y = (i - v0) / dy
            t_dy = -1.0 / dy
        else:
            step_i = 0
            t_max_y = np.inf
            t_dy = np.inf
        while True:
            if t_max_x < t_max_y:
                t = t_max_x
                j += step_j
                t_max_x += t_dx
            else:
                t = t_max_y
                i += step_i
                t_max_y += t_dy
            if t > t_exit or j < 0 or j >= cols or i < 0 or i >= rows:
                break
            if blocked[i, j]:
                out[k] = t
                break
    return out


def _sensor_in_grid(grid: OccupancyGrid, x_m: float, y_m: float,
                    heading_rad: float) -> tuple[float, float, float]:
    gx, gy = grid.world_to_grid(x_m, y_m)
    return float(gx) / grid.resolution_m, float(gy) / grid.resolution_m, heading_rad - grid.origin.theta_rad


def cast_rays_grid(grid: OccupancyGrid, x_m: float, y_m: float, bearings_rad: FloatArray,
                   range_max_m: float, unknown_is_obstacle: bool = False) -> FloatArray:
    """Exact range (m) from ``(x_m, y_m)`` to the first blocked cell along each map-frame bearing.

    Parameters
    ----------
    grid : OccupancyGrid
        The map; occupied cells block (and unknown ones if ``unknown_is_obstacle``).
    x_m, y_m : float
        Ray origin, map frame.
    bearings_rad : ndarray, shape (B,)
        Absolute ray directions in the map frame (CCW from +x).
    range_max_m : float
        Rays reaching this far return ``inf``.

    Returns
    -------
    ndarray, shape (B,)
        Range in metres to the boundary of the first blocked cell entered; 0 if the origin is in a blocked
        cell; ``inf`` if none within ``range_max_m``.

    Examples
    --------
    >>> from sim.robot.maps import grid_from_rectangles
    >>> g = grid_from_rectangles(4.0, 4.0, 0.1, [(3.0, 0.0, 4.0, 4.0)])    # wall from x = 3 m
    >>> cast_rays_grid(g, 1.0, 2.0, np.array([0.0, np.pi]), 30.0).tolist()
    [2.0, inf]
    >>> cast_rays_grid(g, 1.0, 2.0, np.zeros(0), 30.0).shape
    (0,)
    """
    mask = grid.blocked_u8(unknown_is_obstacle)
    u0, v0, rot = _sensor_in_grid(grid, x_m, y_m, 0.0)
    ang = np.ascontiguousarray(np.asarray(bearings_rad, dtype=float) + rot)
    t = _dda_kernel(mask, u0, v0, ang, range_max_m / grid.resolution_m)
    r: FloatArray = t * grid.resolution_m
    r[r > range_max_m] = np.inf
    return r


def cast_rays_grid_reference(grid: OccupancyGrid, x_m: float, y_m: float, bearings_rad: FloatArray,
                             range_max_m: float, step_m: float | None = None,
                             unknown_is_obstacle: bool = False) -> FloatArray:
    """Plain ray-marching oracle: sample each ray every ``step_m`` (default res/50), first blocked sample.

    Accurate to ``step_m`` (it can miss a corner clipped by less than a step). Slow; tests and bench only.
    """
    step = grid.resolution_m / 50.0 if step_m is None else step_m
    blocked = grid.blocked_mask(unknown_is_obstacle)
    t = np.arange(0.0, range_max_m + step, step)
    out = np.full(len(bearings_rad), np.inf)
    for k, b in enumerate(np.asarray(bearings_rad, dtype=float)):
        px = x_m + t * math.cos(b)
        py = y_m + t * math.sin(b)
        row, col = grid.world_to_cell(px, py)
        inside = grid.in_bounds(row, col)
        hit = np.zeros_like(inside)
        hit[inside] = blocked[row[inside], col[inside]]
        idx = np.flatnonzero(hit)
        if idx.size:
            out[k] = t[idx[0]]
    return out


def cast_rays_circles(x_m: float, y_m: float, bearings_rad: FloatArray, centres_m: FloatArray,
                      radii_m: FloatArray | float) -> FloatArray:
    """Exact range from ``(x_m, y_m)`` to the nearest circle along each bearing (inf if none; 0 if inside).

    Solves ``|o + t d - c|^2 = r^2`` for the smallest ``t >= 0``, vectorised over beams x circles.

    Examples
    --------
    >>> cast_rays_circles(0.0, 0.0, np.array([0.0, np.pi / 2]), np.array([[2.0, 0.0]]), 0.5).tolist()
    [1.5, inf]
    >>> cast_rays_circles(0.0, 0.0, np.array([0.0]), np.zeros((0, 2)), 0.5).tolist()
    [inf]
    """
    b = np.asarray(bearings_rad, dtype=float)
    c = np.asarray(centres_m, dtype=float).reshape(-1, 2)
    if c.shape[0] == 0:
        return np.full(b.shape, np.inf)
    r = np.broadcast_to(np.asarray(radii_m, dtype=float), (c.shape[0],))
    d = np.stack([np.cos(b), np.sin(b)], axis=1)  # (B, 2)
    f = c - np.array([x_m, y_m])  # (P, 2)
    tca = d @ f.T  # (B, P): projection of centre on the ray
    f2 = np.einsum("ij,ij->i", f, f)  # (P,)
    disc = tca * tca - (f2 - r * r)[None, :]
    with np.errstate(invalid="ignore"):
        sq = np.sqrt(np.where(disc >= 0.0, disc, np.nan))
    t_near = tca - sq
    t_far = tca + sq
    inside = (f2 <= r * r)[None, :] & np.ones_like(tca, dtype=bool)
    t = np.where(inside, 0.0, np.where((disc >= 0.0) & (t_near >= 0.0), t_near, np.inf))
    t = np.where(~inside & (disc >= 0.0) & (t_far < 0.0), np.inf, t)
    out: FloatArray = np.min(t, axis=1)
    return out


@dataclass(frozen=True)
class LidarConfig:
    """2-D lidar settings (defaults: a Hokuyo UTM-30LX-like 270 deg, 541 beams, 0.05-30 m)."""

    fov_rad: float = math.radians(270.0)
    n_beams: int = 541
    range_min_m: float = 0.05
    range_max_m: float = 30.0
    noise_std_m: float = 0.0
    mount_x_m: float = 0.0  # sensor offset forward of the robot centre, along the heading
    unknown_is_obstacle: bool = False

    def __post_init__(self) -> None:
        if self.n_beams < 1 or not 0.0 < self.fov_rad <= 2.0 * math.pi:
            raise ValueError("need n_beams >= 1 and 0 < fov_rad <= 2 pi")
        if not 0.0 <= self.range_min_m < self.range_max_m:
            raise ValueError("need 0 <= range_min_m < range_max_m")
        if self.noise_std_m < 0.0:
            raise ValueError("noise_std_m must be >= 0")


@dataclass(frozen=True, eq=False)
class LaserScan:
    """One scan: ``ranges_m[k]`` along bearing ``angles_rad[k]`` relative to the sensor heading (REP 117)."""

    angles_rad: FloatArray
    ranges_m: FloatArray
    sensor_pose: Pose2D
    range_min_m: float
    range_max_m: float

    @property
    def angle_min_rad(self) -> float:
        """First bearing."""
        return float(self.angles_rad[0])

    @property
    def angle_increment_rad(self) -> float:
        """Bearing step (0 for a single beam)."""
        return float(self.angles_rad[1] - self.angles_rad[0]) if self.angles_rad.size > 1 else 0.0

    def valid(self) -> NDArray[np.bool_]:
        """Beams with a finite return."""
        out: NDArray[np.bool_] = np.isfinite(self.ranges_m)
        return out

    def points_world(self) -> FloatArray:
        """Map-frame ``(N, 2)`` end points of the valid beams."""
        ok = self.valid()
        p = self.sensor_pose
        a = p.theta_rad + self.angles_rad[ok]
        r = self.ranges_m[ok]
        return np.stack([p.x_m + r * np.cos(a), p.y_m + r * np.sin(a)], axis=1)


class Lidar:
    """A simulated 2-D lidar.

    Examples
    --------
    >>> from sim.robot.maps import grid_from_rectangles
    >>> g = grid_from_rectangles(10.0, 10.0, 0.05, [], wall_thickness_m=0.5)
    >>> lidar = Lidar(LidarConfig(n_beams=3, fov_rad=math.pi))
    >>> s = lidar.scan(g, Pose2D(5.0, 5.0, 0.0), np.random.default_rng(0))
    >>> np.round(s.ranges_m, 6).tolist()     # right wall, front wall, left wall: 4.5 m each
    [4.5, 4.5, 4.5]
    """

    def __init__(self, config: LidarConfig = LidarConfig()) -> None:
        self.config = config
        c = config
        if c.n_beams == 1:
            self._angles = np.zeros(1)
        else:
            self._angles = np.linspace(-0.5 * c.fov_rad, 0.5 * c.fov_rad, c.n_beams)

    @property
    def angles_rad(self) -> FloatArray:
        """Beam bearings relative to the sensor heading."""
        return self._angles.copy()

    def sensor_pose(self, robot_pose: Pose2D) -> Pose2D:
        """Sensor pose for a robot pose (forward mounting offset)."""
        th = robot_pose.theta_rad
        m = self.config.mount_x_m
        return Pose2D(robot_pose.x_m + m * math.cos(th), robot_pose.y_m + m * math.sin(th), th)

    def true_ranges(self, grid: OccupancyGrid | None, robot_pose: Pose2D,
                    people_xy_m: FloatArray | None = None,
                    people_radius_m: FloatArray | float = 0.25) -> FloatArray:
        """Noise-free ranges (inf when nothing within ``range_max_m``), before REP 117 clipping."""
        c = self.config
        sp = self.sensor_pose(robot_pose)
        bearings = sp.theta_rad + self._angles
        if grid is not None:
            r = cast_rays_grid(grid, sp.x_m, sp.y_m, bearings, c.range_max_m, c.unknown_is_obstacle)
        else:
            r = np.full(self._angles.shape, np.inf)
        if people_xy_m is not None and len(people_xy_m):
            r = np.minimum(r, cast_rays_circles(sp.x_m, sp.y_m, bearings, people_xy_m, people_radius_m))
        r[r > c.range_max_m] = np.inf
        return r

    def scan(self, grid: OccupancyGrid | None, robot_pose: Pose2D, rng: np.random.Generator,
             people_xy_m: FloatArray | None = None,
             people_radius_m: FloatArray | float = 0.25) -> LaserScan:
        """Simulate one scan from ``robot_pose`` (map frame); people are circles at ``people_xy_m`` (N, 2)."""
        c = self.config
        r = self.true_ranges(grid, robot_pose, people_xy_m, people_radius_m)
        finite = np.isfinite(r)
        if c.noise_std_m > 0.0:
            r = r.copy()
            r[finite] += c.noise_std_m * rng.standard_normal(int(finite.sum()))
        r = np.where(finite & (r < c.range_min_m), -np.inf, r)
        r = np.where(finite & (r > c.range_max_m), np.inf, r)
        return LaserScan(self._angles.copy(), r, self.sensor_pose(robot_pose), c.range_min_m, c.range_max_m)
