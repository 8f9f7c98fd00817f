"""The robot's lights (Courier): turn signals before sharp bends, all blinking when rotating in
place, stop lights when braking, hazard when blocked. Pure.

Rules, in priority order:

1. blocked -> ``["hazard"]`` only;
2. rotating in place (``|cmd_v| < rotate_v_mps`` and ``|cmd_w| > rotate_w_radps``) -> ``["rotate"]``
   (all lights blink), plus ``"brake"`` if braking;
3. otherwise ``"turn_left"`` / ``"turn_right"`` when the path ahead bends by more than ``sharp_bend_rad``
   within ``bend_lookahead_m`` (the direction of the path at the robot's projection versus the
   direction ``bend_lookahead_m`` further on), and ``"brake"`` when the commanded speed is below the
   measured or the last commanded forward speed by more than ``brake_mps``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.ground_robot.control import local_goal_on_path

__all__ = ["LightsInput", "LightsParams", "lights_for", "path_bend_rad"]


@dataclass(frozen=True)
class LightsParams:
    """Thresholds of the light rules."""

    bend_lookahead_m: float = 1.5
    sharp_bend_rad: float = math.radians(45.0)
    rotate_v_mps: float = 0.02
    rotate_w_radps: float = 0.1
    brake_mps: float = 0.03


@dataclass(frozen=True, eq=False)
class LightsInput:
    """What the lights depend on (map frame; velocities of the base)."""

    v_mps: float
    cmd_v_mps: float
    cmd_w_radps: float
    prev_cmd_v_mps: float
    pose: tuple[float, float, float]
    path_xy_m: Any = field(default_factory=lambda: np.zeros((0, 2)))
    blocked: bool = False


def path_bend_rad(path_xy_m: Any, robot_xy_m: Any, lookahead_m: float) -> float:
    """Signed change of the path direction between the robot's projection and ``lookahead_m`` ahead.

    Positive = the path turns left (counter-clockwise).

    >>> round(math.degrees(path_bend_rad([[0, 0], [1, 0], [1, 1]], [0.2, 0.0], 1.5)), 6)
    90.0
    >>> path_bend_rad([[0, 0], [5, 0]], [1.0, 0.0], 1.5)
    0.0
    >>> path_bend_rad(np.zeros((0, 2)), [0.0, 0.0], 1.5)              # no path
    0.0
    """
    path = np.asarray(path_xy_m, dtype=float).reshape(-1, 2)
    if len(path) < 2:
        return 0.0
    th0 = local_goal_on_path(path, robot_xy_m, 1e-3)[2]
    th1 = local_goal_on_path(path, robot_xy_m, lookahead_m)[2]
    return math.atan2(math.sin(th1 - th0), math.cos(th1 - th0))


def lights_for(inp: LightsInput, params: LightsParams = LightsParams()) -> list[str]:
    """The lights that are on for this cycle.

    >>> lights_for(LightsInput(0.3, 0.3, 0.0, 0.3, (0.0, 0.0, 0.0), blocked=True))
    ['hazard']
    >>> lights_for(LightsInput(0.0, 0.0, 0.5, 0.0, (0.0, 0.0, 0.0)))
    ['rotate']
    >>> lights_for(LightsInput(0.3, 0.1, 0.0, 0.3, (0.0, 0.0, 0.0)))
    ['brake']
    >>> lights_for(LightsInput(0.3, 0.3, 0.0, 0.3, (0.0, 0.0, 0.0), [[0, 0], [1, 0], [1, -2]]))
    ['turn_right']
    """
    if inp.blocked:
        return ["hazard"]
    out: list[str] = []
    braking = inp.cmd_v_mps < max(inp.v_mps, inp.prev_cmd_v_mps) - params.brake_mps
    if abs(inp.cmd_v_mps) < params.rotate_v_mps and abs(inp.cmd_w_radps) > params.rotate_w_radps:
        out.append("rotate")
    else:
        bend = path_bend_rad(inp.path_xy_m, inp.pose[:2], params.bend_lookahead_m)
        if bend > params.sharp_bend_rad:
            out.append("turn_left")
        elif bend < -params.sharp_bend_rad:
            out.append("turn_right")
    if braking:
        out.append("brake")
    return out
