"""The velocity manager (thesis §6.2.2, §9.2.2): which velocity source drives the base, and safety stops.

Sources are the local planner, docking and teleoperation; the manager forwards the active source's
command and overrides it with zero when the cloud link is degraded or lost (the Courier rule: stopped
while the round trip exceeds 400 ms or the link is down, resumed when it recovers) or an obstacle is
closer than ``stop_distance_m`` in the direction of motion: ahead for forward motion, behind for reverse
motion (teleoperation and the local planner; docking backs into its dock on purpose). Turning in place is
never stopped.

Behind, the laser usually has a blind sector (the simulated one covers 270 deg: the 90 deg behind are
unseen). The clearance behind is the nearest scan return in the rear half-plane
(:func:`nearest_obstacle_behind_m`) and, in the blind sector (:func:`rear_blind_half_angle_rad`), the
nearest obstacle of the robot's static map from the localised pose (:func:`nearest_map_obstacle_behind_m`).
A robot without a static map cannot see its blind sector: its reverse teleoperation is limited instead
(:func:`limit_blind_reverse`: at most ``blind_reverse_max_mps`` and ``blind_reverse_max_m`` per reverse run).
Frames: bearings relative to the robot heading, CCW positive; poses in the map frame. Pure.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from protocol import LinkState


class VelocitySource(enum.StrEnum):
    """Who may drive the base."""

    IDLE = "idle"
    LOCAL_PLANNER = "local_planner"
    DOCKING = "docking"
    TELEOP = "teleop"


class StopReason(enum.StrEnum):
    """Why the manager is holding the base still."""

    LINK_DEGRADED = "link_degraded"
    LINK_LOST = "link_lost"
    OBSTACLE = "obstacle"
    REVERSE_LIMIT = "reverse_limit"
    IDLE = "idle"


@dataclass(frozen=True)
class VelocityDecision:
    """The command sent to the base and, when it is forced to zero, why."""

    v_mps: float
    w_radps: float
    source: VelocitySource
    stop_reason: StopReason | None


@dataclass(frozen=True)
class VelocityManagerConfig:
    """Safety settings; ``stop_on_degraded_link`` is the Courier behaviour.

    ``stop_distance_m`` is the clearance (robot disc to obstacle) under which motion towards the obstacle
    stops, ahead and behind. ``blind_reverse_max_mps`` and ``blind_reverse_max_m`` bound reverse
    teleoperation of a robot that cannot see its blind sector behind (no static map): speed, and distance
    travelled per reverse run (consecutive reverse commands, until a forward, turn-only or stop command).
    """

    stop_distance_m: float = 0.25
    stop_on_degraded_link: bool = True
    blind_reverse_max_mps: float = 0.15
    blind_reverse_max_m: float = 0.3


def arbitrate(
    source: VelocitySource,
    v_mps: float,
    w_radps: float,
    link: LinkState,
    nearest_obstacle_m: float | None,
    config: VelocityManagerConfig = VelocityManagerConfig(),
    nearest_behind_m: float | None = None,
) -> VelocityDecision:
    """Decide the velocity command for the base.

    ``nearest_obstacle_m`` is the clearance ahead, ``nearest_behind_m`` the clearance behind (m, None:
    nothing seen); forward motion stops under ``stop_distance_m`` ahead, reverse motion (except docking)
    under ``stop_distance_m`` behind; the turn rate is kept.

    >>> arbitrate(VelocitySource.TELEOP, 0.3, 0.0, LinkState.DEGRADED, None).stop_reason.value
    'link_degraded'
    >>> arbitrate(VelocitySource.TELEOP, 0.3, 0.1, LinkState.CONNECTED, 2.0).v_mps
    0.3
    >>> arbitrate(VelocitySource.IDLE, 0.0, 0.0, LinkState.CONNECTED, None).stop_reason.value
    'idle'
    >>> d = arbitrate(VelocitySource.TELEOP, -0.2, 0.3, LinkState.CONNECTED, 2.0, nearest_behind_m=0.1)
    >>> d.v_mps, d.w_radps, d.stop_reason.value
    (0.0, 0.3, 'obstacle')
    """
    if source is VelocitySource.IDLE:
        return VelocityDecision(0.0, 0.0, source, StopReason.IDLE)
    if link is LinkState.DISCONNECTED:
        return VelocityDecision(0.0, 0.0, source, StopReason.LINK_LOST)
    if link is LinkState.DEGRADED and config.stop_on_degraded_link:
        return VelocityDecision(0.0, 0.0, source, StopReason.LINK_DEGRADED)
    if nearest_obstacle_m is not None and nearest_obstacle_m < config.stop_distance_m and v_mps > 0.0:
        return VelocityDecision(0.0, w_radps, source, StopReason.OBSTACLE)
    if (nearest_behind_m is not None and nearest_behind_m < config.stop_distance_m and v_mps < 0.0
            and source is not VelocitySource.DOCKING):
        return VelocityDecision(0.0, w_radps, source, StopReason.OBSTACLE)
    return VelocityDecision(v_mps, w_radps, source, None)


def limit_blind_reverse(v_mps: float, reversed_m: float,
                        config: VelocityManagerConfig = VelocityManagerConfig()) -> float:
    """The reverse speed (m/s) allowed to a robot that cannot see behind, ``reversed_m`` into a reverse run.

    Forward and zero speeds pass; a reverse speed is capped at ``blind_reverse_max_mps`` and becomes 0
    once the run has covered ``blind_reverse_max_m``.

    >>> limit_blind_reverse(-0.4, 0.0), limit_blind_reverse(-0.1, 0.29), limit_blind_reverse(-0.1, 0.3)
    (-0.15, -0.1, 0.0)
    >>> limit_blind_reverse(0.4, 5.0)
    0.4
    """
    if v_mps >= 0.0:
        return v_mps
    if reversed_m >= config.blind_reverse_max_m:
        return 0.0
    return max(v_mps, -config.blind_reverse_max_mps)


def _wrap(a: Any) -> Any:
    return np.arctan2(np.sin(a), np.cos(a))


def nearest_obstacle_behind_m(ranges_m: object, angles_rad: object, robot_radius_m: float,
                              half_angle_rad: float = 1.5707963267948966) -> float | None:
    """Clearance (m) from the robot's disc to the nearest scan return within ``half_angle_rad`` of behind.

    As :func:`nearest_obstacle_ahead_m`, for the sector centred on the heading + pi.

    >>> nearest_obstacle_behind_m([1.0, 0.5, 2.0], [-0.5, 3.0, 0.5], 0.25)   # only the 0.5 m return is behind
    0.25
    >>> nearest_obstacle_behind_m([1.0], [0.0], 0.25) is None
    True
    """
    a = np.asarray(angles_rad, dtype=float).reshape(-1)
    return nearest_obstacle_ahead_m(ranges_m, a - np.pi, robot_radius_m, half_angle_rad)


def rear_blind_half_angle_rad(angles_rad: object) -> float:
    """Half-width (rad) of the sector centred straight behind that no beam covers (0: a beam looks behind).

    >>> round(math.degrees(rear_blind_half_angle_rad(np.linspace(-0.75 * np.pi, 0.75 * np.pi, 541))), 6)
    45.0
    >>> rear_blind_half_angle_rad([])   # no beams: all blind
    3.141592653589793
    """
    a = np.asarray(angles_rad, dtype=float).reshape(-1)
    if a.size == 0:
        return math.pi
    return float(np.abs(_wrap(a - np.pi)).min())


def nearest_map_obstacle_behind_m(obstacles_xy_m: object, pose: tuple[float, float, float],
                                  robot_radius_m: float, half_angle_rad: float,
                                  range_m: float = 3.0) -> float | None:
    """Clearance (m) from the robot's disc to the nearest static-map obstacle within ``half_angle_rad`` of
    behind.

    ``obstacles_xy_m`` ``(N, 2)``: the occupied cell centres of the robot's static map (map frame);
    ``pose`` ``(x_m, y_m, theta_rad)`` the localised robot pose in that frame. Obstacles farther than
    ``range_m`` are ignored; None when none is behind within it.

    >>> walls = np.array([[0.0, 0.0], [3.0, 0.0]])
    >>> nearest_map_obstacle_behind_m(walls, (1.0, 0.0, 0.0), 0.25, math.pi / 4)   # the wall 1 m behind
    0.75
    >>> nearest_map_obstacle_behind_m(walls, (1.0, 0.0, math.pi), 0.25, math.pi / 4)   # turned: 2 m
    1.75
    >>> nearest_map_obstacle_behind_m(np.zeros((0, 2)), (1.0, 0.0, 0.0), 0.25, math.pi / 4) is None
    True
    """
    pts = np.asarray(obstacles_xy_m, dtype=float).reshape(-1, 2)
    x, y, th = pose
    d = pts - np.array([x, y])
    near = (np.abs(d[:, 0]) <= range_m) & (np.abs(d[:, 1]) <= range_m)
    d = d[near]
    if not len(d):
        return None
    r = np.hypot(d[:, 0], d[:, 1])
    behind = (np.abs(_wrap(np.arctan2(d[:, 1], d[:, 0]) - th - np.pi)) <= half_angle_rad) & (r <= range_m)
    if not behind.any():
        return None
    return float(r[behind].min()) - robot_radius_m


def nearest_obstacle_ahead_m(ranges_m: object, angles_rad: object, robot_radius_m: float,
                             half_angle_rad: float = 1.5707963267948966) -> float | None:
    """Clearance (m) from the robot's disc to the nearest scan return within ``half_angle_rad`` of ahead.

    ``ranges_m`` from the robot centre (``nan``/``inf`` for no return), ``angles_rad`` relative to the
    heading. None when nothing is seen there.

    >>> nearest_obstacle_ahead_m([1.0, 0.5, 2.0], [-0.5, 3.0, 0.5], 0.25)   # the 0.5 m return is behind
    0.75
    >>> nearest_obstacle_ahead_m([float("inf")], [0.0], 0.25) is None
    True
    """
    r = np.asarray(ranges_m, dtype=float).reshape(-1)
    a = np.asarray(angles_rad, dtype=float).reshape(-1)
    ok = np.isfinite(r) & (np.abs(np.arctan2(np.sin(a), np.cos(a))) <= half_angle_rad)
    if not ok.any():
        return None
    return float(r[ok].min()) - robot_radius_m
