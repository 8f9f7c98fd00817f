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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.robot.base import Pose2D, wrap_angle

__all__ = ["LocalisationParams", "OdometryCorrectedLocalisation", "compose", "relative"]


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

    def update(self, t_s: float, odom_pose: Pose2D, true_pose: Pose2D) -> Pose2D:
        """Propagate with the odometry increment, then apply a fix if one is due at ``t_s``."""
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
