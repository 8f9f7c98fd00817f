"""Passing a person head-on in a narrow free space: keep right and keep moving (issue 11).

Two walkers who meet in a corridor pass when both move to one side and neither stops. A robot that
holds the middle of a corridor leaves a person no side to choose, and one that stops in front of the
person is met face to face (the person stops too). While a person walks at the robot (within
``oncoming_rad`` of head-on along the path, ahead within ``range_m``, within ``band_m`` of the path's
line) and the free space across the path is narrow (less than ``narrow_m`` between the nearest obstacle
points left and right of the path, measured over a strip from ``behind_m`` behind to ``probe_m`` ahead
of the robot's projection, the oncoming people's own points left out), the robot drives a lane offset
to the right of the path: as far as the right clearance allows (``robot radius + wall_margin_m`` from
the nearest point on the right), at most ``max_offset_m``, at ``speed_mps``. In open space nothing
changes (the local planner goes round people as before).

Pure: numpy only, no I/O, no randomness.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Passing", "clear_speed", "lane_offset"]


@dataclass(frozen=True)
class Passing:
    """Settings of the passing manoeuvre (see the module docstring)."""

    range_m: float = 6.0
    band_m: float = 1.0
    oncoming_rad: float = math.radians(60.0)
    min_speed_mps: float = 0.3
    narrow_m: float = 2.6
    probe_m: float = 1.0
    behind_m: float = 0.5
    wall_margin_m: float = 0.2
    max_offset_m: float = 1.0
    tie_m: float = 0.1
    speed_mps: float = 0.4
    lookahead_m: float = 0.7
    """Local goal distance while passing (shorter than the navigator's: the robot reaches its lane sooner)."""
    person_clear_m: float = 0.45
    """Scan points this close to a walking person, or to where they walked in the last ``trail_s`` (the
    scan memory), are that person's body, not a wall."""
    trail_s: float = 1.0
    step_m: float | None = 0.35
    """Local goal distance while the robot is more than ``step_off_m`` off its lane (a steeper approach: a
    sideways step first, the lane reached before the meeting); None: always ``lookahead_m``."""
    step_off_m: float = 0.1
    no_slowdown: bool = True
    """Drive to the lane's goal without the waypoint follower's slow-down near a goal (it is aimed at from
    at least 0.8 m along the same bearing): with the goal 0.35-0.7 m ahead the follower halved the speed."""
    guard_s: float | None = None
    """Time-to-collision guard on the pass's command (:func:`clear_speed`): over this horizon the robot's
    arc and each person's constant-velocity prediction must stay ``guard_margin_m`` apart beyond contact
    (robot radius + person radius); None: no guard (the velocity manager's safety stop alone)."""
    guard_margin_m: float = 0.1

    def __post_init__(self) -> None:
        if not (self.range_m > 0.0 and self.narrow_m > 0.0 and self.probe_m > 0.0 and self.speed_mps > 0.0):
            raise ValueError("range_m, narrow_m, probe_m and speed_mps must be > 0")
        if self.max_offset_m < 0.0 or self.wall_margin_m < 0.0:
            raise ValueError("max_offset_m and wall_margin_m must be >= 0")


def lane_offset(proj_xy_m: Any, heading_rad: float, robot_radius_m: float, obstacle_points_xy_m: Any,
                people_xy_m: Any, people_vel_mps: Any, params: Passing, side: float | None = None,
                at_xy_m: Any = None, robot_xy_m: Any = None) -> float | None:
    """The signed lane offset (m, + right of the path, - left) while passing, or None when not passing.

    ``proj_xy_m`` is the robot's projection on the path and ``heading_rad`` the path's direction there
    (map frame: the right of direction (1, 0) is (0, -1)); obstacle points and people in the map frame.
    ``side`` (+1 right, -1 left): the side of the last cycle's pass, kept; then a person ahead in the band
    keeps it going whatever their speed (a person slows down or stops in front of the robot before
    stepping aside). None (not passing yet): the right, unless the nearest oncoming person is already
    more than ``tie_m`` right of the robot (``robot_xy_m``, default ``proj_xy_m``): then the left.
    ``at_xy_m``: the point of the path where the clearance is measured and from which the offset
    counts (the local goal: a path that bends round the people still gives a lane at the same
    distance from the right wall); default ``proj_xy_m``.

    Examples
    --------
    A 1.8 m corridor along x (walls at y = +-0.9), a person 3 m ahead walking at the robot: the robot
    keeps 0.25 + 0.2 m from the right wall, 0.45 m right of the middle.

    >>> xs = np.arange(-1.0, 3.0, 0.05)
    >>> walls = np.concatenate([np.stack([xs, np.full_like(xs, -0.9)], 1),
    ...                         np.stack([xs, np.full_like(xs, 0.9)], 1)])
    >>> round(lane_offset((0.0, 0.0), 0.0, 0.25, walls, [[3.0, 0.1]], [[-1.2, 0.0]], Passing()), 6)
    0.45
    >>> round(lane_offset((0.0, 0.0), 0.0, 0.25, walls, [[3.0, -0.3]], [[-1.2, 0.0]], Passing()), 6)
    -0.45
    >>> lane_offset((0.0, 0.0), 0.0, 0.25, walls, [[3.0, 0.1]], [[1.2, 0.0]], Passing()) is None  # same way
    True
    >>> lane_offset((0.0, 0.0), 0.0, 0.25, 3 * walls, [[3.0, 0.1]], [[-1.2, 0.0]], Passing()) is None  # open
    True
    """
    p = np.asarray(people_xy_m, dtype=float).reshape(-1, 2)
    if p.shape[0] == 0:
        return None
    u = np.asarray(people_vel_mps, dtype=float).reshape(-1, 2)
    c = np.asarray(proj_xy_m, dtype=float)[:2]
    d = np.array([math.cos(heading_rad), math.sin(heading_rad)])
    right = np.array([d[1], -d[0]])
    rel = p - c
    ahead, lat = rel @ d, rel @ right
    speed = np.hypot(u[:, 0], u[:, 1])
    oncoming = (ahead <= params.range_m) & (np.abs(lat) <= params.band_m)
    if side is not None:  # until the people met are past (alongside counts)
        oncoming &= ahead > -params.behind_m
    else:
        oncoming &= ((ahead > 0.0) & (speed >= params.min_speed_mps)
                     & (u @ d <= -math.cos(params.oncoming_rad) * speed))
    if not oncoming.any():
        return None
    q = np.asarray(obstacle_points_xy_m, dtype=float).reshape(-1, 2)
    walking = speed >= params.min_speed_mps
    if q.shape[0]:  # distance of each point to each person (a standing one too) and each walker's trail
        trail = np.where(walking[:, None], params.trail_s * u, 0.0)
        a, b = p, p - trail
        ab = b - a
        t = np.clip(((q[:, None, :] - a[None]) * ab[None]).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12),
                    0.0, 1.0)
        near = q[:, None, :] - (a[None] + t[..., None] * ab[None])
        q = q[np.hypot(near[..., 0], near[..., 1]).min(axis=1) > params.person_clear_m]
    qr = q - (c if at_xy_m is None else np.asarray(at_xy_m, dtype=float)[:2])
    along, across = qr @ d, qr @ right
    strip = (along >= -params.behind_m) & (along <= params.probe_m)
    dist = np.hypot(along, across)  # the distance, not the offset across: a path at an angle to the walls
    r_side, l_side = dist[strip & (across > 0.0)], dist[strip & (across < 0.0)]
    clear_r = float(r_side.min()) if r_side.size else math.inf
    clear_l = float(l_side.min()) if l_side.size else math.inf
    if not clear_r + clear_l < params.narrow_m:
        return None
    if side is None:
        rob = c if robot_xy_m is None else np.asarray(robot_xy_m, dtype=float)[:2]
        i = int(np.argmin(np.where(oncoming, ahead, np.inf)))
        side = -1.0 if float((p[i] - rob) @ right) > params.tie_m else 1.0
    clear = clear_r if side > 0 else clear_l
    return side * min(max(clear - robot_radius_m - params.wall_margin_m, 0.0), params.max_offset_m)


def clear_speed(pose: Any, v_mps: float, w_radps: float, robot_radius_m: float, people_xy_m: Any,
                people_vel_mps: Any, person_radius_m: float, horizon_s: float, margin_m: float,
                dt_s: float = 0.1, scales: tuple[float, ...] = (1.0, 0.5, 0.0)) -> float:
    """The forward speed of the command ``(v_mps, w_radps)`` that keeps clear of people: the largest of
    ``scales`` times ``v_mps`` whose arc (constant command from ``pose`` = (x, y, theta)) stays
    ``robot_radius + person_radius + margin`` from every person's constant-velocity prediction over
    ``horizon_s``; people whose predicted distance does not fall below the present one (moving away,
    alongside at a steady distance) are left out. 0 when none of them is clear (a person who reacts
    then steps aside).

    Examples
    --------
    A person 1.5 m ahead walking at the robot at 1 m/s; a person 1.5 m ahead and 1 m to the side:

    >>> clear_speed((0.0, 0.0, 0.0), 0.3, 0.0, 0.25, [[1.5, 0.0]], [[-1.0, 0.0]], 0.25, 1.0, 0.1)
    0.0
    >>> clear_speed((0.0, 0.0, 0.0), 0.3, 0.0, 0.25, [[1.5, 1.0]], [[-1.0, 0.0]], 0.25, 1.0, 0.1)
    0.3
    """
    p = np.asarray(people_xy_m, dtype=float).reshape(-1, 2)
    if p.shape[0] == 0 or v_mps <= 0.0:
        return v_mps
    u = np.asarray(people_vel_mps, dtype=float).reshape(-1, 2)
    x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
    steps = max(1, math.ceil(horizon_s / dt_s - 1e-9))
    t = np.arange(1, steps + 1, dtype=float) * dt_s
    ahead = p[:, None, :] + u[:, None, :] * t[None, :, None]  # (P, K, 2)
    now = np.hypot(p[:, 0] - x, p[:, 1] - y)
    reach = robot_radius_m + person_radius_m + margin_m
    for k in scales:
        v = k * v_mps
        if abs(w_radps) > 1e-9:
            hx = x + v / w_radps * (np.sin(th + w_radps * t) - math.sin(th))
            hy = y - v / w_radps * (np.cos(th + w_radps * t) - math.cos(th))
        else:
            hx, hy = x + v * t * math.cos(th), y + v * t * math.sin(th)
        d = np.hypot(ahead[..., 0] - hx[None], ahead[..., 1] - hy[None]).min(axis=1)
        if not ((d < reach) & (d < now)).any():
            return v
    return 0.0
