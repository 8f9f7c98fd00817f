"""The robot's on-board stack closed around a simulated world, in-process and faster than real time.

One episode: a :class:`sim.robot.RobotWorld` (map, base, lidar, people), a global planner that hands
out paths (the cloud's dynamic planner, its replan-from-scratch baseline, a straight line, or a fixed
path) called every ``plan_every`` world steps, the :class:`~agents.ground_robot.follower.PathNavigator`
called every ``control_every`` world steps, the velocity manager's safety stop and the recovery
sequence. Used by the closed-loop tests and by ``bench/crowd.py``; the metrics are the CrowdNav /
HuNavSim ones.

The global planner is anything with ``step(scan_points_xy_m, people, robot_pose, now_s)`` returning an
object with ``path_or_partial_xy_m`` (the interface of ``app.navigation.crowd.DynamicPlanner``), so
this module imports no cloud code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from agents.ground_robot.follower import NavState, PathNavigator
from agents.ground_robot.lights import LightsInput, lights_for
from agents.ground_robot.recovery import Recovery, RecoveryAction, RecoveryParams
from agents.ground_robot.velocity_manager import (
    VelocityManagerConfig,
    VelocitySource,
    arbitrate,
    nearest_obstacle_ahead_m,
)
from protocol import LinkState
from sim.robot.world import RobotObservation, RobotWorld

__all__ = ["EpisodeConfig", "EpisodeResult", "GlobalPlanner", "StraightLine", "run_episode"]

FloatArray = NDArray[np.float64]


class GlobalPlanner(Protocol):
    """What the episode needs from a global planner."""

    def step(self, scan_points_xy_m: Any, people: Any, robot_pose: Any, now_s: float) -> Any:
        """One loop; the result has ``path_or_partial_xy_m``."""


@dataclass
class _Path:
    path_or_partial_xy_m: FloatArray


class StraightLine:
    """The straight-line baseline "planner": the segment robot -> goal, every loop."""

    def __init__(self, goal_xy_m: Any) -> None:
        self.goal = np.asarray(goal_xy_m, dtype=float).reshape(2)

    def step(self, scan_points_xy_m: Any, people: Any, robot_pose: Any, now_s: float) -> _Path:
        """The segment from the robot to the goal."""
        del scan_points_xy_m, people, now_s
        r = np.asarray(robot_pose, dtype=float)[:2]
        return _Path(np.stack([r, self.goal]))


@dataclass(frozen=True)
class EpisodeConfig:
    """Episode settings: world steps per control / planning cycle, limits and the success rule."""

    goal_xy_m: tuple[float, float]
    max_time_s: float = 60.0
    control_every: int = 2
    plan_every: int = 5
    goal_tolerance_m: float = 0.3
    velocity: VelocityManagerConfig = field(
        default_factory=lambda: VelocityManagerConfig(stop_distance_m=0.1))
    recovery: RecoveryParams = field(default_factory=RecoveryParams)
    stop_on_collision: bool = False
    people_from_scan_range_m: float = 4.0
    danger_m: float = 0.2
    stopped_below_mps: float = 0.02


@dataclass(frozen=True, eq=False)
class EpisodeResult:
    """Outcome and metrics of one episode (times in s, distances in m)."""

    outcome: str  # "success" | "collision" | "timeout"
    time_s: float
    path_length_m: float
    straight_m: float
    min_person_distance_m: float
    danger_fraction: float
    longest_stop_with_path_s: float
    time_stopped_s: float
    mean_jerk_mps3: float
    collisions: int
    wall_collisions: int
    recoveries: tuple[str, ...]
    poses: FloatArray
    lights: tuple[tuple[str, ...], ...]

    goal_tolerance_m: float = 0.0

    @property
    def path_length_ratio(self) -> float:
        """Driven length over the straight distance from the start to the goal region's edge."""
        d = self.straight_m - self.goal_tolerance_m
        return self.path_length_m / d if d > 0 else math.nan


def _people_seen(obs: RobotObservation, range_m: float) -> tuple[FloatArray, FloatArray]:
    p = obs.people
    if p.ids.size == 0:
        return np.zeros((0, 2)), np.zeros((0, 2))
    est = obs.pose_estimate
    near = np.hypot(p.xy_m[:, 0] - est.x_m, p.xy_m[:, 1] - est.y_m) <= range_m
    return p.xy_m[near], p.vel_mps[near]


def run_episode(world: RobotWorld, planner: GlobalPlanner | None, navigator: PathNavigator,
                config: EpisodeConfig, fixed_path_xy_m: Any = None) -> EpisodeResult:
    """Run one episode until the goal, the time limit, or (``stop_on_collision``) the first collision.

    ``planner`` None with ``fixed_path_xy_m`` follows that path; people are perceived within
    ``people_from_scan_range_m`` (ground-truth positions and velocities, as a tracker would give them).
    """
    goal = np.asarray(config.goal_xy_m, dtype=float)
    obs = world.observe()
    start = np.array([obs.true_pose.x_m, obs.true_pose.y_m])
    if fixed_path_xy_m is not None:
        navigator.set_path(fixed_path_xy_m, "fixed")
        path_known = True
    recovery = Recovery(config.recovery)
    path_known = False  # whether the planner's latest path reaches the goal (stops then count as freezing)
    cmd = (0.0, 0.0)
    poses = [obs.true_pose.as_array()]
    speeds: list[float] = []
    lights_log: list[tuple[str, ...]] = []
    min_d = math.inf
    danger = 0
    stopped_run = longest = stopped_total = 0.0
    collisions = walls = 0
    outcome = "timeout"
    n_steps = round(config.max_time_s / world.dt_s)
    recoveries: list[str] = []
    nav_state = NavState.IDLE
    for k in range(n_steps):
        est = obs.pose_estimate
        pose = (est.x_m, est.y_m, est.theta_rad)
        if k % config.control_every == 0:
            scan_pts = obs.scan.points_world()
            navigator.observe(scan_pts, pose[:2])
            ppl_xy, ppl_v = _people_seen(obs, config.people_from_scan_range_m)
            if planner is not None and k % config.plan_every == 0:
                out = planner.step(scan_pts, ppl_xy, pose, obs.time_s)
                path = np.asarray(out.path_or_partial_xy_m, dtype=float).reshape(-1, 2)
                if len(path) >= 2:
                    final = math.hypot(*(path[-1] - goal)) <= config.goal_tolerance_m
                    navigator.set_path(path, "episode", final=final)
                path_known = len(path) >= 2 and math.hypot(*(path[-1] - goal)) <= config.goal_tolerance_m
            step = navigator.step(pose, obs.velocity, ppl_xy, ppl_v)
            nav_state = step.state
            act = recovery.update(step.state is NavState.BLOCKED, obs.time_s, pose)
            v, w = step.command
            if act is RecoveryAction.CLEAR_OUTSIDE:
                navigator.clear_obstacles(pose[:2], config.recovery.keep_radius_m)
            elif act is RecoveryAction.CLEAR_ALL:
                navigator.clear_obstacles()
            if recovery.rotating:
                v, w = 0.0, recovery.rotate_command_radps
            if recovery.active is not None and (not recoveries or recoveries[-1] != recovery.active.value):
                recoveries.append(recovery.active.value)
            nearest = nearest_obstacle_ahead_m(obs.scan.ranges_m, obs.scan.angles_rad, world.robot_radius_m)
            source = VelocitySource.IDLE if recovery.blocked else VelocitySource.LOCAL_PLANNER
            dec = arbitrate(source, v, w, LinkState.CONNECTED, nearest, config.velocity)
            prev_cmd = cmd
            cmd = (dec.v_mps, dec.w_radps)
            lights_log.append(tuple(lights_for(LightsInput(
                v_mps=obs.velocity[0], cmd_v_mps=cmd[0], cmd_w_radps=cmd[1], prev_cmd_v_mps=prev_cmd[0],
                pose=pose, path_xy_m=navigator.path_xy_m, blocked=recovery.blocked))))
        obs = world.step(*cmd)
        tp = obs.true_pose
        poses.append(tp.as_array())
        speeds.append(obs.velocity[0])
        min_d = min(min_d, obs.min_person_distance_m)
        danger += int(obs.min_person_distance_m < config.danger_m)
        if obs.collided:
            collisions += 1
            walls += int(obs.collided_wall)
        if abs(obs.velocity[0]) < config.stopped_below_mps and abs(obs.velocity[1]) < 0.05:
            stopped_total += world.dt_s
            if path_known and nav_state is not NavState.GOAL_REACHED:  # a complete path exists: freezing
                stopped_run += world.dt_s
                longest = max(longest, stopped_run)
        else:
            stopped_run = 0.0
        if collisions and config.stop_on_collision:
            outcome = "collision"
            break
        if math.hypot(tp.x_m - goal[0], tp.y_m - goal[1]) <= config.goal_tolerance_m:
            outcome = "collision" if collisions else "success"
            break
    else:
        if collisions:
            outcome = "collision"
    pa = np.array(poses)
    length = float(np.hypot(*np.diff(pa[:, :2], axis=0).T).sum())
    sp = np.asarray(speeds)
    jerk = float(np.abs(np.diff(sp, n=2)).mean() / world.dt_s**2) if sp.size > 2 else 0.0
    n = len(speeds)
    return EpisodeResult(outcome, n * world.dt_s, length, float(np.hypot(*(goal - start))), min_d,
                         danger / max(n, 1), longest, stopped_total, jerk, collisions, walls,
                         tuple(recoveries), pa, tuple(lights_log), config.goal_tolerance_m)
