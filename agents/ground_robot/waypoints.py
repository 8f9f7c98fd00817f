"""A simple waypoint follower for goals and patrols (a proportional heading controller).

Stands in for the local planner until PF-MPEPC drives the robot; pure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class FollowerLimits:
    """Speed limits (v <= 0.4 m/s, w <= 0.5 rad/s by default) and the arrival tolerance."""

    v_max_mps: float = 0.4
    w_max_radps: float = 0.5
    arrive_m: float = 0.15
    k_heading: float = 1.5


def follow(
    x_m: float,
    y_m: float,
    theta_rad: float,
    goal_x_m: float,
    goal_y_m: float,
    limits: FollowerLimits = FollowerLimits(),
) -> tuple[float, float, bool]:
    """Velocity toward a goal point: returns ``(v_mps, w_radps, arrived)``.

    Turns on the spot while the goal is behind, slows down near it.

    >>> follow(0.0, 0.0, 0.0, 0.0, 0.0)
    (0.0, 0.0, True)
    >>> v, w, arrived = follow(0.0, 0.0, 0.0, 5.0, 0.0); (round(v, 2), w, arrived)
    (0.4, 0.0, False)
    """
    dx, dy = goal_x_m - x_m, goal_y_m - y_m
    dist = math.hypot(dx, dy)
    if dist < limits.arrive_m:
        return 0.0, 0.0, True
    err = math.atan2(dy, dx) - theta_rad
    err = math.atan2(math.sin(err), math.cos(err))
    w = max(-limits.w_max_radps, min(limits.w_max_radps, limits.k_heading * err))
    v = limits.v_max_mps * max(0.0, math.cos(err)) ** 2 * min(1.0, dist / 0.8)
    if abs(err) > math.pi / 2:
        v = 0.0
    return v, w, False
