"""The contract shared by the local planners (PF-MPEPC, VFH+): one problem in, one result out.

Frames: every pose and point is in the map frame (planar, x/y in metres, theta in radians
counter-clockwise from +x, origin at the map origin). Velocities are the robot's body-frame
forward speed ``v_mps`` and yaw rate ``w_radps``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .exceptions import EmptyPath, InvalidProblem

__all__ = ["LocalPlanProblem", "LocalPlanResult", "PlanStatus", "local_goal_on_path"]


class PlanStatus(enum.Enum):
    """Outcome of one local planning cycle."""

    OK = "ok"
    GOAL_REACHED = "goal_reached"
    """Within the goal tolerance: the command brakes to a stop."""
    BLOCKED = "blocked"
    """No admissible motion (every candidate collides / no free direction): the command brakes."""


@dataclass(frozen=True)
class LocalPlanProblem:
    """Inputs of one local planning cycle.

    Parameters
    ----------
    robot_pose : (x_m, y_m, theta_rad), map frame.
    robot_velocity : (v_mps, w_radps), the current command / odometry velocity.
    goal_pose : (x_m, y_m, theta_rad), the local goal (see :func:`local_goal_on_path`).
    obstacle_points_xy_m : (N, 2) scan endpoints in the map frame (may be empty).
    people_xy_m : optional predicted people positions, (P, 2) static or (P, S, 2) at the
        controller's prediction steps ``0..S-1`` (the last one is held beyond).
    costmap : optional prebuilt :class:`~agents.ground_robot.control.costmap.Costmap`
        (e.g. from the occupancy grid); when given, PF-MPEPC uses it and still adds the scan points.
    """

    robot_pose: tuple[float, float, float]
    robot_velocity: tuple[float, float]
    goal_pose: tuple[float, float, float]
    obstacle_points_xy_m: NDArray[np.float64] = field(default_factory=lambda: np.empty((0, 2)))
    people_xy_m: NDArray[np.float64] | None = None
    people_radius_m: float = 0.25
    costmap: Any = None

    def __post_init__(self) -> None:
        vals = [*self.robot_pose, *self.robot_velocity, *self.goal_pose]
        if len(self.robot_pose) != 3 or len(self.goal_pose) != 3 or len(self.robot_velocity) != 2:
            raise InvalidProblem("robot_pose/goal_pose need 3 values, robot_velocity 2")
        if not all(math.isfinite(float(x)) for x in vals):
            raise InvalidProblem("robot pose, velocity and goal must be finite")
        pts = np.asarray(self.obstacle_points_xy_m, dtype=float).reshape(-1, 2)
        object.__setattr__(self, "obstacle_points_xy_m", pts[np.all(np.isfinite(pts), axis=1)])
        if self.people_xy_m is not None:
            ppl = np.asarray(self.people_xy_m, dtype=float)
            if ppl.ndim not in (2, 3) or ppl.shape[-1] != 2:
                raise InvalidProblem("people_xy_m must be (P, 2) or (P, S, 2)")
            object.__setattr__(self, "people_xy_m", ppl)


@dataclass(frozen=True)
class LocalPlanResult:
    """Output of one local planning cycle.

    ``command`` is ``(v_mps, w_radps)`` to apply now; ``equilibrium_point`` the chosen
    ``(rho_m, alpha_rad, beta_rad)`` relative to the robot (PF-MPEPC) or ``None`` (VFH+);
    ``trajectory`` the predicted mean poses ``(S+1, 3)`` from the current pose (for the dashboard);
    ``trajectory_cov`` the predicted position covariances ``(S+1, 2, 2)`` or ``None``;
    ``cost`` the value of the planner's objective for the choice (J of (8.28) for PF-MPEPC).
    """

    status: PlanStatus
    command: tuple[float, float]
    equilibrium_point: tuple[float, float, float] | None
    trajectory: NDArray[np.float64]
    cost: float
    trajectory_cov: NDArray[np.float64] | None = None
    n_evaluated: int = 0
    extras: dict[str, Any] = field(default_factory=dict)


def local_goal_on_path(path_xy_m: Any, robot_xy_m: Any, lookahead_m: float) -> tuple[float, float, float]:
    """Target pose on a global path at ``lookahead_m`` ahead of the robot's closest point.

    The robot is projected on the nearest segment; the goal is the point ``lookahead_m`` further
    along the polyline (or its last point), with the heading of the path tangent there.

    Raises
    ------
    EmptyPath
        if the path has no point.

    Examples
    --------
    >>> local_goal_on_path([[0, 0], [4, 0]], [1.0, 0.5], 1.5)
    (2.5, 0.0, 0.0)
    >>> local_goal_on_path([[2, 2]], [0.0, 0.0], 1.0)     # degenerate: one point, face it
    (2.0, 2.0, 0.7853981633974483)
    """
    path = np.asarray(path_xy_m, dtype=float).reshape(-1, 2)
    if path.shape[0] == 0:
        raise EmptyPath("the global path is empty")
    r = np.asarray(robot_xy_m, dtype=float)[:2]
    if path.shape[0] == 1:
        d = path[0] - r
        return (float(path[0, 0]), float(path[0, 1]), math.atan2(d[1], d[0]) if np.any(d) else 0.0)
    seg = np.diff(path, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.clip(np.einsum("ij,ij->i", r - path[:-1], seg) / seg_len**2, 0.0, 1.0)
    t = np.where(seg_len > 0.0, t, 0.0)
    proj = path[:-1] + t[:, None] * seg
    i = int(np.argmin(np.hypot(*(proj - r).T)))
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    s_goal = cum[i] + t[i] * seg_len[i] + max(lookahead_m, 0.0)
    if s_goal >= cum[-1]:
        nz = np.nonzero(seg_len > 0.0)[0]
        k = int(nz[-1]) if nz.size else len(seg) - 1
        return (float(path[-1, 0]), float(path[-1, 1]), math.atan2(seg[k, 1], seg[k, 0]))
    k = int(np.searchsorted(cum, s_goal, side="right") - 1)
    k = min(max(k, 0), len(seg) - 1)
    frac = (s_goal - cum[k]) / seg_len[k]
    p = path[k] + frac * seg[k]
    return (float(p[0]), float(p[1]), math.atan2(seg[k, 1], seg[k, 0]))
