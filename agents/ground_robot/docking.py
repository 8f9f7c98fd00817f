"""Docking to a dock pose (thesis §9.2.2, "Docking"). Pure.

The dock pose is the pose of the robot when docked: the robot stands in front of the station facing
away from it and backs in. Two phases:

1. ``APPROACH``: drive forward to the pre-dock pose, ``approach_offset_m`` in front of the dock pose
   along its heading and with the same heading, with the polar control law (8.8)-(8.9) (it converges to
   a pose, position and heading, from any start), saturated (8.29);
2. ``REVERSE``: back in along the dock axis at ``reverse_speed_mps``, steering the heading towards
   ``atan(k_lateral * lateral error)`` so that the lateral error shrinks while reversing;
3. ``DOCKED`` within ``dock_tolerance_m`` along the axis: the command is zero (the real robot's rear
   camera and marker would take over for the last centimetres).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from agents.ground_robot.control import control_law, pose_to_polar, saturate_velocity

__all__ = ["DockPhase", "DockingController", "DockingParams", "pre_dock_pose"]


class DockPhase(enum.StrEnum):
    """Where the docking manoeuvre is."""

    IDLE = "idle"
    APPROACH = "approach"
    REVERSE = "reverse"
    DOCKED = "docked"


@dataclass(frozen=True)
class DockingParams:
    """Docking geometry and gains (control law gains of Table 9.1)."""

    approach_offset_m: float = 0.8
    approach_tolerance_m: float = 0.06
    approach_heading_tolerance_rad: float = 0.12
    reverse_speed_mps: float = 0.1
    k_lateral_per_m: float = 2.0
    k_heading_per_s: float = 1.5
    dock_tolerance_m: float = 0.03
    gamma_per_s: float = 0.2
    k_per_s: float = 0.7
    h: float = 0.5
    v_max_mps: float = 0.3
    w_max_radps: float = 0.5
    v_min_approach_mps: float = 0.05
    """Floor of the forward speed in the approach (the law slows down as rho -> 0)."""


def pre_dock_pose(dock: tuple[float, float, float], offset_m: float) -> tuple[float, float, float]:
    """The pose ``offset_m`` in front of the dock pose, same heading.

    >>> pre_dock_pose((1.0, 2.0, math.pi / 2), 0.5)[:2] == (1.0, 2.5)
    True
    """
    x, y, th = dock
    return (x + offset_m * math.cos(th), y + offset_m * math.sin(th), th)


Pose3 = tuple[float, float, float]


def _in_frame(pose: Pose3, frame: Pose3) -> Pose3:
    dx, dy = pose[0] - frame[0], pose[1] - frame[1]
    c, s = math.cos(frame[2]), math.sin(frame[2])
    dth = math.atan2(math.sin(pose[2] - frame[2]), math.cos(pose[2] - frame[2]))
    return (c * dx + s * dy, -s * dx + c * dy, dth)


class DockingController:
    """The docking state machine.

    Examples
    --------
    >>> dc = DockingController()
    >>> dc.step((0.0, 0.0, 0.0)), dc.phase.value                     # no dock pose: nothing to do
    ((0.0, 0.0), 'idle')
    >>> dc.start((0.0, 0.0, 0.0)); dc.step((0.8, 0.0, 0.0))[0] < 0.0   # at the pre-dock pose: back in
    True
    >>> dc.step((0.01, 0.0, 0.0)), dc.phase.value
    ((0.0, 0.0), 'docked')
    """

    def __init__(self, params: DockingParams = DockingParams()) -> None:
        self.params = params
        self.phase = DockPhase.IDLE
        self.dock: tuple[float, float, float] | None = None

    def start(self, dock: tuple[float, float, float]) -> None:
        """Start docking to ``dock`` (x_m, y_m, theta_rad), map frame."""
        self.dock = (float(dock[0]), float(dock[1]), float(dock[2]))
        self.phase = DockPhase.APPROACH

    def step(self, pose: tuple[float, float, float]) -> tuple[float, float]:
        """The command ``(v_mps, w_radps)`` for this cycle from the pose estimate."""
        p = self.params
        if self.dock is None or self.phase in (DockPhase.IDLE, DockPhase.DOCKED):
            return (0.0, 0.0)
        pre = pre_dock_pose(self.dock, p.approach_offset_m)
        if self.phase is DockPhase.APPROACH:
            ex, ey, eth = _in_frame(pose, pre)
            if math.hypot(ex, ey) <= p.approach_tolerance_m and abs(eth) <= p.approach_heading_tolerance_rad:
                self.phase = DockPhase.REVERSE
            else:
                polar = pose_to_polar(list(pose), list(pre))
                v, w = control_law(polar, p.gamma_per_s, p.k_per_s, p.h)  # (8.8)-(8.9)
                v, w = float(v), float(w)
                if 0.0 <= v < p.v_min_approach_mps and math.cos(float(polar[1])) > 0.0:
                    scale = p.v_min_approach_mps / max(v, 1e-9)
                    v, w = v * scale, w * scale
                vs, ws = saturate_velocity(v, w, p.v_max_mps, p.w_max_radps, 0.0)  # (8.29)
                return (float(vs), float(ws))
        ex, ey, eth = _in_frame(pose, self.dock)
        if ex <= p.dock_tolerance_m:
            self.phase = DockPhase.DOCKED
            return (0.0, 0.0)
        want = math.atan(p.k_lateral_per_m * ey)
        w = max(-p.w_max_radps, min(p.w_max_radps, p.k_heading_per_s * (want - eth)))
        v = -p.reverse_speed_mps * min(1.0, max(ex, 0.0) / 0.1 + 0.3)
        return (v, w)
