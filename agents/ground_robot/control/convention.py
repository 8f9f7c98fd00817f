"""A passing convention for PF-MPEPC: keep right of a person walking head-on (issue 11).

Two walkers who meet head-on in a corridor pass when both step to the same side; a robot that
holds the middle gives a person no side to choose, and the person stops in front of it. While a
person walks at the robot (within ``oncoming_rad`` of head-on along the path, ahead within
``range_m``, within ``band_m`` of the path's line) the local goal of PF-MPEPC is moved sideways so
the robot passes ``pass_m`` (centre to centre, across the person's line of walking) to the
person's side: to the robot's right when there is room there, else to its left, as far as the
costmaps allow (goal cost at most ``max_cost``), at most ``max_shift_m``. No room either side
(less than ``min_pass_m``): the goal stays (the cloud planner and the prediction decide).

Measured (issue 11): with the cost (8.28) in costmap units squared, the obstacle term outweighs the
goal term by about 10^3 whenever a wall or a person is within the inflation radius, so moving the
goal alone barely changes the chosen equilibrium point; off by default (``PFMPEPCParams.keep_right``).

Pure: numpy only, no I/O, no randomness.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .costmap import Costmap
from .params import KeepRight

__all__ = ["keep_right_goal"]


def _cost(costmaps: Sequence[Costmap], xy: Any) -> float:
    c = 0.0
    for cm in costmaps:
        c = max(c, float(cm.cost_at(np.asarray(xy, dtype=float)[None])[0]))
    return c


def keep_right_goal(robot_pose: Any, goal_pose: Any, people_xy_m: Any, dt_s: float, params: KeepRight,
                    costmaps: Sequence[Costmap] = ()) -> tuple[tuple[float, float, float], float]:
    """The local goal moved to pass an oncoming person on the robot's right, and the shift (m, + right).

    ``goal_pose`` (x_m, y_m, theta_rad) is on the path, theta its direction (map frame, ENU-like:
    the right of direction (1, 0) is (0, -1)); ``people_xy_m`` the (P, S, 2) prediction, step 1 -
    step 0 the velocity times ``dt_s`` (a (P, 2) array or None: nobody walking).

    Examples
    --------
    A person 3 m ahead walking head-on on the path's line, no walls: the goal moves 0.8 m right.

    >>> person = np.array([[[3.0, 0.0], [2.74, 0.0]]])
    >>> keep_right_goal((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), person, 0.2, KeepRight())
    ((1.0, -0.8, 0.0), 0.8)
    >>> keep_right_goal((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), None, 0.2, KeepRight())   # nobody
    ((1.0, 0.0, 0.0), 0.0)
    """
    goal = (float(goal_pose[0]), float(goal_pose[1]), float(goal_pose[2]))
    ppl = None if people_xy_m is None else np.asarray(people_xy_m, dtype=float)
    if ppl is None or ppl.ndim != 3 or ppl.shape[0] == 0 or ppl.shape[1] < 2:
        return goal, 0.0
    r = np.asarray(robot_pose, dtype=float)[:2]
    g = np.array(goal[:2])
    d = np.array([math.cos(goal[2]), math.sin(goal[2])])
    right = np.array([d[1], -d[0]])
    q = ppl[:, 0]
    u = (ppl[:, 1] - ppl[:, 0]) / dt_s
    speed = np.hypot(u[:, 0], u[:, 1])
    ahead = (q - r) @ d
    lat = (q - g) @ right  # the person's offset from the path's line
    head_on = (u @ d) <= -np.cos(params.oncoming_rad) * speed
    meets = ((speed >= params.min_speed_mps) & head_on & (ahead > 0.0) & (ahead <= params.range_m)
             & (np.abs(lat) <= params.band_m))
    if not meets.any():
        return goal, 0.0
    i = int(np.argmin(np.where(meets, ahead, np.inf)))
    # across the person's line of walking (robot's travel direction opposite to it): + right
    dd = -u[i] / speed[i]
    side_dir = np.array([dd[1], -dd[0]])
    lg = float((g - q[i]) @ side_dir)  # the goal's offset from the person's line, + on the robot's right
    for sign in (1.0, -1.0):  # right first, then left
        want = min(max(0.0, params.pass_m - sign * lg), params.max_shift_m)
        shift = want
        while shift > 0.0 and _cost(costmaps, g + sign * shift * side_dir) > params.max_cost:
            shift = round(shift - params.step_m, 9)
        shift = max(shift, 0.0)
        if sign * lg + shift >= params.min_pass_m:
            if shift == 0.0:
                return goal, 0.0
            p = g + sign * shift * side_dir
            return (float(p[0]), float(p[1]), goal[2]), sign * shift
    return goal, 0.0
