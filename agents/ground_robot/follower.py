"""Path following on board (thesis §9.2.2): the local planner drives the robot along the cloud's path.

The target pose given to the local planner is the pose of the global path at a constant distance
(``lookahead_m``) ahead of the robot's projection on it, so it changes at every step until the global
goal is reached (§9.2.2, "the target of the PF-MPEPC changes at every step according to the global
path"). Three local planners sit behind the same call: PF-MPEPC (Ch. 8, default), VFH+ [202] (Virgil,
§9.3.2) and the plain waypoint follower (no obstacle avoidance; a baseline).

Obstacles come from the scan end points (map frame) of the last ``memory_scans`` scans (so what
left the 270 deg field of view is still known for a moment) and, optionally, from the people the
robot tracks, predicted at constant velocity over the controller horizon. The obstacle memory is what
the recovery behaviours clear (:meth:`PathNavigator.clear_obstacles`).

A local goal of a complete path far behind the robot's heading is turned to on the spot before the local
planner takes over again (``NavigationParams.rotate_in_place_rad``).

Pure: numpy and the controller cores only; randomness from the ``rng`` given; no I/O.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents.ground_robot.control import (
    CostmapParams,
    LocalPlanProblem,
    PFMPEPCParams,
    PlanStatus,
    VFHParams,
    VFHState,
    build_costmap,
    local_goal_on_path,
    pfmpepc_plan,
    vfh_plan,
)
from agents.ground_robot.control.passing import Passing, clear_speed, lane_offset
from agents.ground_robot.waypoints import FollowerLimits, follow

__all__ = [
    "LocalPlannerKind",
    "NavState",
    "NavStep",
    "NavigationParams",
    "PathNavigator",
    "predict_people",
]

FloatArray = NDArray[np.float64]


class LocalPlannerKind(enum.StrEnum):
    """Which local planner follows the path."""

    PFMPEPC = "pfmpepc"
    VFH = "vfh"
    FOLLOWER = "follower"


class NavState(enum.StrEnum):
    """What the navigator is doing (the ``state`` field of ``protocol.robot.RobotControl``)."""

    IDLE = "idle"
    FOLLOWING = "following"
    GOAL_REACHED = "goal_reached"
    BLOCKED = "blocked"


@dataclass(frozen=True)
class NavigationParams:
    """Settings of the on-board path following.

    ``robot_radius_m`` is written into the local planners' parameters (one robot, one radius).
    ``sensing_range_m`` cuts scan points and people farther than that from the robot.
    """

    planner: LocalPlannerKind = LocalPlannerKind.PFMPEPC
    lookahead_m: float = 1.0
    goal_tolerance_m: float = 0.15
    robot_radius_m: float = 0.25
    person_radius_m: float = 0.25
    sensing_range_m: float = 4.0
    memory_scans: int = 3
    pfmpepc: PFMPEPCParams = field(default_factory=PFMPEPCParams)
    vfh: VFHParams = field(default_factory=VFHParams)
    follower: FollowerLimits = field(default_factory=FollowerLimits)
    costmap: CostmapParams | None = field(
        default_factory=lambda: CostmapParams(inflation_radius_m=0.55, decay_per_m=10.0))
    """Inflation of the PF-MPEPC obstacle costmap built from the remembered scan points (ROS
    costmap_2d-like: 0.55 m, cost_scaling_factor 10); None: the controller's own rolling costmap."""
    time_budget_s: float | None = None
    """Deadline of one PF-MPEPC cycle (None: fixed budget, result a pure function of the inputs)."""
    rotate_in_place_rad: float | None = math.radians(100.0)
    """Local goal of a complete path farther off the heading than this: PF-MPEPC and VFH+ give way to a
    turn on the spot towards it, until it is within ``rotate_until_rad`` (Nav2's rotation shim). Their
    searches only look ahead of the robot (PF-MPEPC: |alpha| <= pi/2, §8.6), so with the path behind
    and a wall and a person in front they dither; a disc turning on the spot sweeps no new ground.
    Not after a partial path (its end flips sides as people move). None: never."""
    rotate_until_rad: float = math.radians(30.0)
    rotate_on_path_m: float = 0.3
    """Only while the robot is this close to the path: farther off it, the local planner is going round
    something on the path (a waypoint path through a pillar, a person) and keeps control."""
    rotate_clear_m: float = 2.0
    """No turn on the spot while a tracked person walking faster than 0.3 m/s is this close: among moving
    people the local planner, which predicts them, keeps control (a standing person does not count)."""
    pass_walking_m: float | None = None
    """A partial path (the cloud found none past something) whose end is this close to a tracked person
    walking faster than ``walking_mps`` is cut by that person, not by the map: the navigator keeps
    following the last complete path and leaves the person to the local planner, which predicts them
    (a person who walks moves on; a robot that waits at the cut in a corridor meets them face to face).
    None: stop at the end of every partial path (the thesis' behaviour)."""
    walking_mps: float = 0.3
    passing: Passing | None = None
    """Pass a person walking head-on in a narrow free space on the right, without stopping
    (:mod:`.control.passing`): a lane offset to the right of the path, driven by the waypoint follower at
    ``passing.speed_mps`` (the velocity manager's safety stop stays the guard), following the last complete
    path when the cloud's is cut. None: the local planner alone (PF-MPEPC stops face to face)."""

    def __post_init__(self) -> None:
        if not self.lookahead_m > 0.0 or not self.goal_tolerance_m > 0.0:
            raise ValueError("lookahead_m and goal_tolerance_m must be > 0")
        if self.memory_scans < 1:
            raise ValueError("memory_scans must be >= 1")
        if self.rotate_in_place_rad is not None and not (
                0.0 < self.rotate_until_rad < self.rotate_in_place_rad <= math.pi):
            raise ValueError("rotate_in_place_rad must be in (rotate_until_rad, pi], rotate_until_rad > 0; "
                             f"got {self.rotate_in_place_rad} and {self.rotate_until_rad}")


@dataclass(frozen=True, eq=False)
class NavStep:
    """One navigation cycle: the command, the state, the local goal and the predicted trajectory."""

    command: tuple[float, float]
    state: NavState
    local_goal: tuple[float, float, float] | None
    predicted_xy_m: FloatArray
    planner_status: PlanStatus | None = None
    cost: float = math.nan


def predict_people(xy_m: Any, vel_mps: Any, steps: int, dt_s: float) -> FloatArray:
    """Constant-velocity prediction ``(P, steps + 1, 2)`` of tracked people, map frame.

    >>> predict_people([[0.0, 0.0]], [[1.0, 0.0]], 2, 0.5)[0].tolist()
    [[0.0, 0.0], [0.5, 0.0], [1.0, 0.0]]
    >>> predict_people(np.zeros((0, 2)), np.zeros((0, 2)), 3, 0.1).shape   # nobody
    (0, 4, 2)
    """
    p = np.asarray(xy_m, dtype=float).reshape(-1, 2)
    v = np.asarray(vel_mps, dtype=float).reshape(-1, 2)
    k = np.arange(steps + 1, dtype=float)[None, :, None] * dt_s
    out: FloatArray = p[:, None, :] + v[:, None, :] * k
    return out


class PathNavigator:
    """Follows the newest global path with the chosen local planner.

    Examples
    --------
    >>> nav = PathNavigator(NavigationParams(planner=LocalPlannerKind.FOLLOWER), np.random.default_rng(0))
    >>> nav.step((0.0, 0.0, 0.0), (0.0, 0.0)).state.value          # no path yet
    'idle'
    >>> nav.set_path(np.array([[0.0, 0.0], [3.0, 0.0]]))
    >>> s = nav.step((0.0, 0.0, 0.0), (0.0, 0.0)); s.state.value, s.command[0] > 0.0, s.local_goal
    ('following', True, (1.0, 0.0, 0.0))
    >>> nav.step((3.0, 0.05, 0.0), (0.0, 0.0)).state.value
    'goal_reached'
    """

    def __init__(self, params: NavigationParams, rng: np.random.Generator) -> None:
        self.params = params
        self.rng = rng
        self._pf = replace(params.pfmpepc, robot_radius_m=params.robot_radius_m)
        self._vfh = replace(params.vfh, robot_radius_m=params.robot_radius_m)
        self.path_xy_m: FloatArray = np.zeros((0, 2))
        self.path_id: str | None = None
        self.goal_theta_rad: float | None = None
        self._memory: deque[FloatArray] = deque(maxlen=params.memory_scans)
        self._warm: Any = None
        self._vfh_state: VFHState | None = None
        self.reached = False
        self.final = True
        self._turning = False
        self._complete: FloatArray = np.zeros((0, 2))
        self._lane_side: float | None = None
        self.passing = False
        """Whether the last step followed the last complete path past a walking person (pass_walking_m)."""

    # ------------------------------------------------------------------ path
    def set_path(self, path_xy_m: Any, path_id: str | None = None,
                 goal_theta_rad: float | None = None, final: bool = True) -> None:
        """Follow this path from now on.

        ``final`` False: the path is only the valid part of a path towards the goal (the planner found
        none this loop); its end is not the goal, the robot stops there and waits for a new path.
        """
        path = np.asarray(path_xy_m, dtype=float).reshape(-1, 2)
        if path_id != self.path_id or len(path) == 0:
            self._warm = None
        self.reached = False
        self.final = final
        if final:
            self._complete = path
        elif path_id != self.path_id:
            self._complete = np.zeros((0, 2))
        self.path_xy_m = path
        self.path_id = path_id
        self.goal_theta_rad = goal_theta_rad

    def clear_path(self) -> None:
        """Stop following (no path)."""
        self._turning = False
        self._complete = np.zeros((0, 2))
        self.path_xy_m = np.zeros((0, 2))
        self.path_id = None
        self.reached = False
        self._warm = None

    @property
    def has_path(self) -> bool:
        """Whether a non-empty path is being followed (and its goal not reached)."""
        return len(self.path_xy_m) > 0 and not self.reached

    # ------------------------------------------------------------- obstacles
    def observe(self, scan_points_xy_m: Any, robot_xy_m: Any) -> None:
        """Add one scan's end points (map frame) to the obstacle memory (cut at the sensing range)."""
        pts = np.asarray(scan_points_xy_m, dtype=float).reshape(-1, 2)
        r = np.asarray(robot_xy_m, dtype=float)[:2]
        pts = pts[np.hypot(pts[:, 0] - r[0], pts[:, 1] - r[1]) <= self.params.sensing_range_m]
        self._memory.append(pts)

    def obstacle_points(self) -> FloatArray:
        """All remembered scan end points ``(N, 2)``."""
        if not self._memory:
            return np.zeros((0, 2))
        return np.concatenate(list(self._memory))

    def clear_obstacles(self, robot_xy_m: Any = None, keep_radius_m: float | None = None) -> None:
        """Recovery: forget remembered obstacles outside ``keep_radius_m`` of the robot, or all (None)."""
        if keep_radius_m is None or robot_xy_m is None:
            self._memory.clear()
            return
        r = np.asarray(robot_xy_m, dtype=float)[:2]
        kept = [m[np.hypot(m[:, 0] - r[0], m[:, 1] - r[1]) <= keep_radius_m] for m in self._memory]
        self._memory.clear()
        self._memory.extend(kept)

    def _costmap(self, pose: tuple[float, float, float], pts: FloatArray, cp: CostmapParams) -> Any:
        """Square costmap around the robot, large enough for the horizon (v_max T_h + inflation)."""
        cp = replace(cp, robot_radius_m=self.params.robot_radius_m)
        half = self._pf.v_max_mps * self._pf.horizon_s + cp.inflation_radius_m + 0.25
        n = math.ceil(2.0 * half / cp.resolution_m)
        origin = (pose[0] - half, pose[1] - half)
        return build_costmap(origin, (n, n), cp, obstacle_points_xy_m=pts)

    def _cut_by_walking_person(self, p_near: FloatArray, v_near: FloatArray) -> bool:
        """Whether the partial path being followed ends next to a walking person and a complete path is
        known (``pass_walking_m``): the cut is that person's, who will have moved on."""
        reach = self.params.pass_walking_m
        if reach is None or len(self._complete) < 2 or len(p_near) == 0 or len(self.path_xy_m) == 0:
            return False
        end = self.path_xy_m[-1]
        walking = np.hypot(v_near[:, 0], v_near[:, 1]) > self.params.walking_mps
        close = np.hypot(p_near[:, 0] - end[0], p_near[:, 1] - end[1]) <= reach
        return bool((walking & close).any())

    def _lane(self, pose: tuple[float, float, float], p_near: FloatArray, v_near: FloatArray,
              path: FloatArray) -> NavStep | None:
        """The passing manoeuvre's step (``NavigationParams.passing``), or None when not passing."""
        prm = self.params
        assert prm.passing is not None
        px, py, _ = local_goal_on_path(path, pose[:2], 0.0)
        ax, ay, _ = local_goal_on_path(path, pose[:2], 2.0)  # the path's direction over 2 m, not a kink
        pth = math.atan2(ay - py, ax - px) if math.hypot(ax - px, ay - py) > 1e-6 else pose[2]
        gx, gy, gth = local_goal_on_path(path, pose[:2], prm.passing.lookahead_m)
        off = lane_offset((px, py), pth, prm.robot_radius_m, self.obstacle_points(), p_near, v_near,
                          prm.passing, side=self._lane_side, at_xy_m=(gx, gy), robot_xy_m=pose[:2])
        self._lane_side = None if off is None else (self._lane_side or (-1.0 if off < 0.0 else 1.0))
        if off is None:
            return None
        gth = pth
        ps = prm.passing
        # how far the robot is from its lane (+ right of it): a sideways step first while far
        miss = (pose[0] - px) * math.sin(pth) - (pose[1] - py) * math.cos(pth) - off
        if ps.step_m is not None and abs(miss) > ps.step_off_m and ps.step_m < ps.lookahead_m:
            gx, gy = px + ps.step_m * math.cos(pth), py + ps.step_m * math.sin(pth)
        gx, gy = gx + off * math.sin(gth), gy - off * math.cos(gth)
        lim = replace(prm.follower, v_max_mps=min(prm.follower.v_max_mps, ps.speed_mps))
        # the lane's goal is not one to arrive at: aimed at from at least 0.8 m (the follower's slow-down)
        dx, dy = gx - pose[0], gy - pose[1]
        k = 0.8 / max(math.hypot(dx, dy), 1e-9) if ps.no_slowdown else 1.0
        k = max(k, 1.0)
        v_cmd, w_cmd, _ = follow(pose[0], pose[1], pose[2], pose[0] + k * dx, pose[1] + k * dy, lim)
        if ps.guard_s is not None:
            v_cmd = clear_speed(pose, v_cmd, w_cmd, prm.robot_radius_m, p_near, v_near, prm.person_radius_m,
                                ps.guard_s, ps.guard_margin_m)
        self.passing = True
        self._turning = False
        self._warm = None
        return NavStep((v_cmd, w_cmd), NavState.FOLLOWING, (gx, gy, gth),
                       np.array([[pose[0], pose[1]], [gx, gy]]))

    # ------------------------------------------------------------------ step
    def step(self, pose: tuple[float, float, float], velocity: tuple[float, float],
             people_xy_m: Any = None, people_vel_mps: Any = None) -> NavStep:
        """One cycle: the local goal on the path and the local planner's command.

        ``pose`` (x_m, y_m, theta_rad) is the pose estimate; ``velocity`` (v_mps, w_radps) the base's.
        People (optional) are ``(P, 2)`` positions and velocities in the map frame.
        """
        prm = self.params
        here = np.array([[pose[0], pose[1]]])
        self.passing = False
        if not self.has_path:
            return NavStep((0.0, 0.0), NavState.GOAL_REACHED if self.reached else NavState.IDLE, None, here)
        p_near = v_near = np.zeros((0, 2))
        if people_xy_m is not None:
            p = np.asarray(people_xy_m, dtype=float).reshape(-1, 2)
            v = (np.zeros_like(p) if people_vel_mps is None
                 else np.asarray(people_vel_mps, dtype=float).reshape(-1, 2))
            near = np.hypot(p[:, 0] - pose[0], p[:, 1] - pose[1]) <= prm.sensing_range_m
            p_near, v_near = p[near], v[near]
        path, final = self.path_xy_m, self.final
        if not final and self._cut_by_walking_person(p_near, v_near):
            path, final = self._complete, True
            self.passing = True
        if prm.passing is not None and prm.planner is not LocalPlannerKind.FOLLOWER:
            p_all, v_all = p_near, v_near
            if people_xy_m is not None:  # every tracked person: a head-on meeting is seen coming from afar
                p_all = np.asarray(people_xy_m, dtype=float).reshape(-1, 2)
                v_all = (np.zeros_like(p_all) if people_vel_mps is None
                         else np.asarray(people_vel_mps, dtype=float).reshape(-1, 2))
            known = path if final or len(self._complete) < 2 else self._complete
            lane = self._lane(pose, p_all, v_all, known)
            if lane is not None:
                return lane
        end = path[-1]
        if math.hypot(end[0] - pose[0], end[1] - pose[1]) <= prm.goal_tolerance_m:
            if not final:  # the end of a partial path: wait there for a new one
                return NavStep((0.0, 0.0), NavState.FOLLOWING, None, here)
            self.reached = True
            return NavStep((0.0, 0.0), NavState.GOAL_REACHED, None, here)
        gx, gy, gth = local_goal_on_path(path, pose[:2], prm.lookahead_m)
        if self.goal_theta_rad is not None and math.hypot(gx - end[0], gy - end[1]) < 1e-9:
            gth = self.goal_theta_rad
        goal = (gx, gy, gth)
        start_turn = prm.rotate_in_place_rad
        if start_turn is not None and prm.planner is not LocalPlannerKind.FOLLOWER and final:
            err = math.atan2(gy - pose[1], gx - pose[0]) - pose[2]
            err = math.atan2(math.sin(err), math.cos(err))
            turn = abs(err) > (prm.rotate_until_rad if self._turning else start_turn)
            if turn:  # the rest only when the heading calls for a turn (most cycles it does not)
                walking = np.hypot(v_near[:, 0], v_near[:, 1]) > 0.3
                close = np.hypot(p_near[:, 0] - pose[0], p_near[:, 1] - pose[1]) < prm.rotate_clear_m
                px, py, _ = local_goal_on_path(path, pose[:2], 0.0)  # the robot's projection
                turn = (math.hypot(px - pose[0], py - pose[1]) <= prm.rotate_on_path_m
                        and not (walking & close).any())
            self._turning = turn
            if turn:
                w_max = (self._pf if prm.planner is LocalPlannerKind.PFMPEPC else self._vfh).w_max_radps
                w = max(-w_max, min(w_max, prm.follower.k_heading * err))  # the follower's heading gain
                self._warm = None
                return NavStep((0.0, w), NavState.FOLLOWING, goal, here)
        ppl = None
        if people_xy_m is not None:
            ppl = predict_people(p_near, v_near, self._pf.horizon_steps, self._pf.dt_s)
        pts = self.obstacle_points()
        costmap = None
        if prm.planner is LocalPlannerKind.PFMPEPC and prm.costmap is not None:
            costmap = self._costmap(pose, pts, prm.costmap)
            pts = np.zeros((0, 2))
        pose3 = (float(pose[0]), float(pose[1]), float(pose[2]))
        problem = LocalPlanProblem(pose3, (float(velocity[0]), float(velocity[1])),
                                   goal, pts, people_xy_m=ppl, people_radius_m=prm.person_radius_m,
                                   costmap=costmap)
        if prm.planner is LocalPlannerKind.FOLLOWER:
            v_cmd, w_cmd, _ = follow(pose[0], pose[1], pose[2], gx, gy, prm.follower)
            return NavStep((v_cmd, w_cmd), NavState.FOLLOWING, goal, np.array([[pose[0], pose[1]], [gx, gy]]))
        if prm.planner is LocalPlannerKind.VFH:
            res = vfh_plan(problem, self._vfh, self._vfh_state)
            self._vfh_state = res.extras.get("state", self._vfh_state)
        else:
            res = pfmpepc_plan(problem, self._pf, self.rng, warm_start_pose=self._warm,
                               time_budget_s=prm.time_budget_s)
            self._warm = res.extras.get("equilibrium_pose_map")
        state = NavState.BLOCKED if res.status is PlanStatus.BLOCKED else NavState.FOLLOWING
        traj = np.asarray(res.trajectory, dtype=float)[:, :2]
        return NavStep((float(res.command[0]), float(res.command[1])), state, goal, traj, res.status,
                       float(res.cost))
