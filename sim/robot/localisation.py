"""A simple localisation model: odometry dead reckoning plus periodic noisy corrections toward the truth.

Model (what the robot's "AMCL" reports in simulation)
----------------------------------------------------
Between corrections the estimate ``x_hat`` is propagated with the odometry increments: with consecutive
odometry poses ``o_k-1``, ``o_k`` the relative motion ``d = o_k-1^-1 (+) o_k`` (in the odometry frame of
``o_k-1``) is composed onto the estimate, ``x_hat <- x_hat (+) d``, so the estimate drifts exactly as the
odometry does. Every ``period_s`` a fix ``z = x + n`` arrives, ``n ~ N(0, diag(sigma_xy², sigma_xy²,
sigma_theta²))`` drawn from ``rng``, and the estimate moves a fraction ``gain`` toward it (component-wise,
angle wrapped): ``x_hat <- x_hat + gain (z - x_hat)``. ``gain = 1`` replaces the estimate with the fix.

With perfect odometry the post-correction error ``e`` follows ``e' = (1 - g) e + g n``, whose stationary
variance is ``g sigma² / (2 - g)`` per component (tested). ``period_s = inf`` gives pure odometry.

:class:`ScanMatchLocalisation` is the sensor-only alternative: odometry prediction refined by a correlative
scan match against the map's likelihood field (:func:`match_scan`); it never looks at the true pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sim.robot.base import Pose2D, wrap_angle
from sim.robot.maps import OccupancyGrid

__all__ = [
    "LikelihoodField",
    "LocalisationParams",
    "OdometryCorrectedLocalisation",
    "ScanMatchLocalisation",
    "ScanMatchParams",
    "compose",
    "match_scan",
    "relative",
]

FloatArray = NDArray[np.float64]


def compose(a: Pose2D, d: Pose2D) -> Pose2D:
    """``a (+) d``: apply the motion ``d`` expressed in ``a``'s frame.

    Examples
    --------
    >>> compose(Pose2D(1, 0, math.pi / 2), Pose2D(1, 0, 0))   # one metre forward while facing +y
    Pose2D(x_m=1.0, y_m=1.0, theta_rad=1.5707963267948966)
    """
    c, s = math.cos(a.theta_rad), math.sin(a.theta_rad)
    return Pose2D(a.x_m + c * d.x_m - s * d.y_m, a.y_m + s * d.x_m + c * d.y_m,
                  wrap_angle(a.theta_rad + d.theta_rad))


def relative(a: Pose2D, b: Pose2D) -> Pose2D:
    """``a^-1 (+) b``: the motion from ``a`` to ``b`` in ``a``'s frame (inverse of :func:`compose`)."""
    c, s = math.cos(a.theta_rad), math.sin(a.theta_rad)
    dx, dy = b.x_m - a.x_m, b.y_m - a.y_m
    return Pose2D(c * dx + s * dy, -s * dx + c * dy, wrap_angle(b.theta_rad - a.theta_rad))


@dataclass(frozen=True)
class LocalisationParams:
    """Correction period (s), fix noise (m, rad) and gain in (0, 1]."""

    period_s: float = 1.0
    sigma_xy_m: float = 0.05
    sigma_theta_rad: float = math.radians(2.0)
    gain: float = 0.5

    def __post_init__(self) -> None:
        if not 0.0 < self.gain <= 1.0:
            raise ValueError(f"gain must be in (0, 1], got {self.gain}")
        if not self.period_s > 0.0:
            raise ValueError(f"period_s must be > 0, got {self.period_s}")


class OdometryCorrectedLocalisation:
    """Pose estimate = odometry, corrected every ``period_s`` toward a noisy fix of the truth.

    Examples
    --------
    >>> loc = OdometryCorrectedLocalisation(Pose2D(0, 0, 0), Pose2D(0, 0, 0),
    ...                                     LocalisationParams(gain=1.0, sigma_xy_m=0.0, sigma_theta_rad=0.0),
    ...                                     np.random.default_rng(0))
    >>> loc.update(1.0, odom_pose=Pose2D(1.0, 0, 0), true_pose=Pose2D(1.2, 0, 0))   # fix due at t = 1 s
    Pose2D(x_m=1.2, y_m=0.0, theta_rad=0.0)
    """

    def __init__(self, initial_estimate: Pose2D, initial_odom: Pose2D, params: LocalisationParams,
                 rng: np.random.Generator, t0_s: float = 0.0) -> None:
        self.params = params
        self._rng = rng
        self._est = initial_estimate
        self._odom = initial_odom
        self._next_fix_s = t0_s + params.period_s

    @property
    def estimate(self) -> Pose2D:
        """Current pose estimate (map frame)."""
        return self._est

    def reset(self, estimate: Pose2D, odom_pose: Pose2D, t_s: float) -> None:
        """Set the estimate (e.g. the operator's "initial pose") and restart the correction clock."""
        self._est = estimate
        self._odom = odom_pose
        self._next_fix_s = t_s + self.params.period_s

    def update(self, t_s: float, odom_pose: Pose2D, true_pose: Pose2D,
               scan_ranges_m: FloatArray | None = None, scan_angles_rad: FloatArray | None = None) -> Pose2D:
        """Propagate with the odometry increment, then apply a fix if one is due (the scan is unused)."""
        self._est = compose(self._est, relative(self._odom, odom_pose))
        self._odom = odom_pose
        if t_s + 1e-9 >= self._next_fix_s:
            p = self.params
            n = self._rng.standard_normal(3)
            zx = true_pose.x_m + p.sigma_xy_m * n[0]
            zy = true_pose.y_m + p.sigma_xy_m * n[1]
            zt = true_pose.theta_rad + p.sigma_theta_rad * n[2]
            e = self._est
            g = p.gain
            self._est = Pose2D(e.x_m + g * (zx - e.x_m), e.y_m + g * (zy - e.y_m),
                               wrap_angle(e.theta_rad + g * wrap_angle(zt - e.theta_rad)))
            while self._next_fix_s <= t_s + 1e-9:
                self._next_fix_s += p.period_s
        return self._est


@dataclass(frozen=True)
class ScanMatchParams:
    """Correlative scan matching: search window and resolution, likelihood-field width, beam stride."""

    window_xy_m: float = 0.2
    window_theta_rad: float = math.radians(6.0)
    step_xy_m: float = 0.05
    step_theta_rad: float = math.radians(1.0)
    sigma_m: float = 0.1
    beam_stride: int = 3
    min_valid_beams: int = 20


class LikelihoodField:
    """Distance (m) from any map-frame point to the nearest occupied cell centre, from the grid's EDT."""

    def __init__(self, grid: OccupancyGrid, max_distance_m: float = 2.0) -> None:
        self.grid = grid
        self.max_distance_m = max_distance_m
        self._d = np.minimum(grid.distance_to_occupied_m, max_distance_m)

    def distance(self, x_m: FloatArray, y_m: FloatArray) -> FloatArray:
        """Distances for points (any shape); ``max_distance_m`` off the grid."""
        row, col = self.grid.world_to_cell(x_m, y_m)
        inside = self.grid.in_bounds(row, col)
        rr = np.where(inside, row, 0)
        cc = np.where(inside, col, 0)
        out: FloatArray = np.where(inside, self._d[rr, cc], self.max_distance_m)
        return out


def match_scan(field: LikelihoodField, ranges_m: FloatArray, angles_rad: FloatArray, guess: Pose2D,
               params: ScanMatchParams = ScanMatchParams(), mount_x_m: float = 0.0) -> tuple[Pose2D, float]:
    """Best robot pose near ``guess`` for a scan: exhaustive search of the likelihood-field score.

    The score of a candidate pose is the mean over valid beams of ``exp(-d^2 / (2 sigma^2))``, ``d`` the
    distance from the beam end point to the nearest occupied cell (Thrun et al., *Probabilistic Robotics*
    §6.4 likelihood field; correlative search as in Olson 2009). Search: a full grid over the window at
    ``step``, then a second grid of half the step around the best candidate.

    Returns
    -------
    (Pose2D, float)
        Best pose and its score in [0, 1]; the guess with score 0 if fewer than ``min_valid_beams`` beams.

    Examples
    --------
    >>> from sim.robot.maps import grid_from_rectangles
    >>> g = grid_from_rectangles(4.0, 4.0, 0.05, [], wall_thickness_m=0.2)
    >>> pose, score = match_scan(LikelihoodField(g), np.array([]), np.array([]), Pose2D(2, 2, 0))
    >>> pose, score
    (Pose2D(x_m=2.0, y_m=2.0, theta_rad=0.0), 0.0)
    """
    p = params
    ok = np.isfinite(ranges_m)
    idx = np.flatnonzero(ok)[:: max(1, p.beam_stride)]
    if idx.size < p.min_valid_beams:
        return guess, 0.0
    r = ranges_m[idx]
    a = angles_rad[idx]
    # beam end points in the robot frame
    bx = mount_x_m + r * np.cos(a)
    by = r * np.sin(a)

    def search(centre: Pose2D, half_xy: float, half_th: float, sxy: float,
               sth: float) -> tuple[Pose2D, float]:
        dxs = np.arange(-half_xy, half_xy + 1e-9, sxy)
        dts = np.arange(-half_th, half_th + 1e-12, sth)
        best_pose, best = centre, -1.0
        for dt in dts:
            th = centre.theta_rad + dt
            c, s = math.cos(th), math.sin(th)
            ex = c * bx - s * by  # rotated end points (B,)
            ey = s * bx + c * by
            X = centre.x_m + dxs[:, None, None] + ex[None, None, :]
            Y = centre.y_m + dxs[None, :, None] + ey[None, None, :]
            d = field.distance(X, Y)
            score = np.exp(-0.5 * (d / p.sigma_m) ** 2).mean(axis=2)
            k = int(np.argmax(score))
            if score.flat[k] > best:
                i, j = np.unravel_index(k, score.shape)
                best = float(score.flat[k])
                best_pose = Pose2D(centre.x_m + dxs[i], centre.y_m + dxs[j], wrap_angle(th))
        return best_pose, best

    coarse, _ = search(guess, p.window_xy_m, p.window_theta_rad, p.step_xy_m, p.step_theta_rad)
    return search(coarse, 0.5 * p.step_xy_m, 0.5 * p.step_theta_rad, 0.25 * p.step_xy_m,
                  0.25 * p.step_theta_rad)


class ScanMatchLocalisation:
    """Pose estimate = odometry prediction refined by :func:`match_scan` against the map at every update.

    A match is accepted when its score is at least ``min_score``; otherwise the odometry prediction is kept
    (e.g. when people hide the walls).
    """

    def __init__(self, grid: OccupancyGrid, initial_estimate: Pose2D, initial_odom: Pose2D,
                 params: ScanMatchParams = ScanMatchParams(), min_score: float = 0.3,
                 mount_x_m: float = 0.0) -> None:
        self.field = LikelihoodField(grid)
        self.params = params
        self.min_score = min_score
        self.mount_x_m = mount_x_m
        self._est = initial_estimate
        self._odom = initial_odom
        self.last_score = 0.0

    @property
    def estimate(self) -> Pose2D:
        """Current pose estimate (map frame)."""
        return self._est

    def reset(self, estimate: Pose2D, odom_pose: Pose2D, t_s: float) -> None:
        """Set the estimate (initial pose)."""
        self._est = estimate
        self._odom = odom_pose

    def update(self, t_s: float, odom_pose: Pose2D, true_pose: Pose2D,
               scan_ranges_m: FloatArray | None = None, scan_angles_rad: FloatArray | None = None) -> Pose2D:
        """Predict with odometry, then match the scan (``true_pose`` is ignored: only sensors are used)."""
        pred = compose(self._est, relative(self._odom, odom_pose))
        self._odom = odom_pose
        self._est = pred
        if scan_ranges_m is not None and scan_angles_rad is not None:
            pose, score = match_scan(self.field, scan_ranges_m, scan_angles_rad, pred, self.params,
                                     self.mount_x_m)
            self.last_score = score
            if score >= self.min_score:
                self._est = pose
        return self._est
