"""The velocity manager (thesis §6.2.2, §9.2.2): which velocity source drives the base, and safety stops.

Sources are the local planner, docking and teleoperation; the manager forwards the active source's
command and overrides it with zero when the cloud link is degraded or lost (the Courier rule: stopped
while the round trip exceeds 400 ms or the link is down, resumed when it recovers) or an obstacle is
closer than ``stop_distance_m``. Pure.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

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
    """Safety settings; ``stop_on_degraded_link`` is the Courier behaviour."""

    stop_distance_m: float = 0.25
    stop_on_degraded_link: bool = True


def arbitrate(
    source: VelocitySource,
    v_mps: float,
    w_radps: float,
    link: LinkState,
    nearest_obstacle_m: float | None,
    config: VelocityManagerConfig = VelocityManagerConfig(),
) -> VelocityDecision:
    """Decide the velocity command for the base.

    >>> arbitrate(VelocitySource.TELEOP, 0.3, 0.0, LinkState.DEGRADED, None).stop_reason.value
    'link_degraded'
    >>> arbitrate(VelocitySource.TELEOP, 0.3, 0.1, LinkState.CONNECTED, 2.0).v_mps
    0.3
    >>> arbitrate(VelocitySource.IDLE, 0.0, 0.0, LinkState.CONNECTED, None).stop_reason.value
    'idle'
    """
    if source is VelocitySource.IDLE:
        return VelocityDecision(0.0, 0.0, source, StopReason.IDLE)
    if link is LinkState.DISCONNECTED:
        return VelocityDecision(0.0, 0.0, source, StopReason.LINK_LOST)
    if link is LinkState.DEGRADED and config.stop_on_degraded_link:
        return VelocityDecision(0.0, 0.0, source, StopReason.LINK_DEGRADED)
    if nearest_obstacle_m is not None and nearest_obstacle_m < config.stop_distance_m and v_mps > 0.0:
        return VelocityDecision(0.0, w_radps, source, StopReason.OBSTACLE)
    return VelocityDecision(v_mps, w_radps, source, None)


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
