"""Pure on-board behaviours: lights rules (vs a shapely reference), the recovery state machine (order,
timings, progress resets it), docking (in the simulated world from many starts), the path navigator's
lookahead target (vs shapely arc length) and partial paths."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString, Point

from agents.ground_robot.docking import DockingController, DockingParams, DockPhase, pre_dock_pose
from agents.ground_robot.follower import LocalPlannerKind, NavigationParams, NavState, PathNavigator
from agents.ground_robot.lights import LightsInput, LightsParams, lights_for, path_bend_rad
from agents.ground_robot.recovery import SEQUENCE, Recovery, RecoveryAction, RecoveryParams
from sim.robot import DiffDriveBase, Lidar, LidarConfig, Pose2D, RobotWorld, grid_from_rectangles


# ------------------------------------------------------------------------------------------ lights
def _heading_at(line: LineString, s: float) -> float:
    a = line.interpolate(max(s - 1e-4, 0.0))
    b = line.interpolate(min(s + 1e-4, line.length))
    return math.atan2(b.y - a.y, b.x - a.x)


def test_bend_matches_a_shapely_reference_on_random_polylines() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        pts = np.cumsum(rng.uniform(0.3, 1.2, (6, 1)) * np.stack(
            [np.cos(a := np.cumsum(rng.uniform(-1.2, 1.2, 6))), np.sin(a)], 1), axis=0)
        line = LineString(pts)
        robot = pts[1] + rng.normal(0.0, 0.05, 2)
        s = line.project(Point(robot))
        if s + 1.5 >= line.length - 1e-3 or min(abs(s - line.project(Point(p))) for p in pts) < 1e-3:
            continue  # keep off vertices and the end (the tangent is ambiguous there)
        if min(abs(s + 1.5 - line.project(Point(p))) for p in pts) < 1e-3:
            continue
        ref = _heading_at(line, s + 1.5) - _heading_at(line, s)
        ref = math.atan2(math.sin(ref), math.cos(ref))
        assert path_bend_rad(pts, robot, 1.5) == pytest.approx(ref, abs=1e-3)


def test_light_rules() -> None:
    pose = (0.0, 0.0, 0.0)
    left = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    right = left * [1.0, -1.0]
    gentle = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.5]])  # 14 deg: no signal
    cruise = dict(v_mps=0.3, cmd_v_mps=0.3, cmd_w_radps=0.0, prev_cmd_v_mps=0.3, pose=pose)
    assert lights_for(LightsInput(**cruise, path_xy_m=left)) == ["turn_left"]
    assert lights_for(LightsInput(**cruise, path_xy_m=right)) == ["turn_right"]
    assert lights_for(LightsInput(**cruise, path_xy_m=gentle)) == []
    # braking: the command drops below the measured / last commanded speed
    assert lights_for(LightsInput(0.3, 0.1, 0.0, 0.3, pose, gentle)) == ["brake"]
    assert lights_for(LightsInput(0.3, 0.28, 0.0, 0.3, pose, gentle)) == []  # within brake_mps
    # rotating in place: all lights blink; turn signals are then off even before a bend
    assert lights_for(LightsInput(0.0, 0.0, 0.4, 0.0, pose, left)) == ["rotate"]
    assert lights_for(LightsInput(0.3, 0.0, 0.4, 0.3, pose, left)) == ["rotate", "brake"]
    # blocked: hazard only, whatever else holds
    assert lights_for(LightsInput(0.3, 0.0, 0.4, 0.3, pose, left, blocked=True)) == ["hazard"]
    # the bend threshold is a parameter
    low = LightsParams(sharp_bend_rad=0.1)
    assert lights_for(LightsInput(**cruise, path_xy_m=gentle), low) == ["turn_left"]


# ---------------------------------------------------------------------------------------- recovery
def _drive_recovery(rec: Recovery, stuck_until_s: float, t_end_s: float, dt: float = 0.2):
    """Closed loop of the machine with a kinematic robot: it rotates when told, moves once unstuck."""
    x, th, t = 0.0, 0.0, 0.0
    starts: list[tuple[str, float]] = []
    actions = []
    while t < t_end_s:
        before = rec.active
        act = rec.update(t < stuck_until_s, t, (x, 0.0, th))
        if act is not RecoveryAction.NONE:
            actions.append(act)
        if rec.active is not None and rec.active is not before:
            starts.append((rec.active.value, round(t, 6)))
        if rec.rotating:
            th += rec.rotate_command_radps * dt
        elif t >= stuck_until_s:
            x += 0.3 * dt
        t += dt
    return starts, actions


def test_recovery_runs_the_four_behaviours_in_order_with_their_timings_then_blocked() -> None:
    p = RecoveryParams(patience_s=2.0, settle_s=1.0, rotate_speed_radps=0.5)
    rec = Recovery(p)
    starts, actions = _drive_recovery(rec, stuck_until_s=1e9, t_end_s=60.0)
    assert [b for b, _ in starts] == [b.value for b in SEQUENCE]
    assert actions == [RecoveryAction.CLEAR_OUTSIDE, RecoveryAction.CLEAR_ALL]
    rot = math.ceil(2 * math.pi / (0.5 * 0.2)) * 0.2  # a full turn in 0.2 s steps at 0.5 rad/s
    times = [t for _, t in starts]
    assert times[0] == pytest.approx(2.0, abs=0.21)  # patience
    gaps = np.diff(times)
    # settle after a clear; a full turn then settle; settle (each within two 0.2 s cycles: float steps)
    assert gaps == pytest.approx([1.0, rot + 1.0, 1.0], abs=0.41)
    assert rec.blocked and rec.active is None
    assert rec.update(False, 61.0, (5.0, 0.0, 0.0)) is RecoveryAction.NONE and rec.blocked  # until reset
    rec.reset()
    assert not rec.blocked


def test_progress_during_the_sequence_recovers_and_the_next_stall_starts_over() -> None:
    rec = Recovery(RecoveryParams(patience_s=2.0, settle_s=1.0))
    starts, _ = _drive_recovery(rec, stuck_until_s=4.0, t_end_s=20.0)  # a rotation is never cut short
    assert [b for b, _ in starts] == ["clear_outside", "rotate"]
    assert rec.active is None and not rec.blocked  # it moved on after the rotation: recovered
    starts2, _ = _drive_recovery(rec, stuck_until_s=1e9, t_end_s=3.0)
    assert starts2 and starts2[0][0] == "clear_outside"


# ----------------------------------------------------------------------------------------- docking
@pytest.mark.parametrize("seed", range(4))
def test_docking_in_the_simulated_world_from_random_starts(seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid = grid_from_rectangles(8.0, 8.0, 0.05, [], wall_thickness_m=0.1)
    dock = (4.0, 1.0, math.pi / 2)  # the station is against the bottom wall; docked, the robot faces away
    start = Pose2D(rng.uniform(2.0, 6.0), rng.uniform(4.0, 6.5), rng.uniform(-math.pi, math.pi))
    world = RobotWorld(grid, DiffDriveBase(start), Lidar(LidarConfig(n_beams=31)), rng, robot_radius_m=0.25)
    dc = DockingController()
    dc.start(dock)
    obs = world.observe()
    phases = []
    for _ in range(900):
        p = obs.true_pose
        v, w = dc.step((p.x_m, p.y_m, p.theta_rad))
        phases.append(dc.phase)
        if dc.phase is DockPhase.DOCKED:
            break
        obs = world.step(v, w)
        assert not obs.collided
    assert dc.phase is DockPhase.DOCKED
    p = obs.true_pose
    assert math.hypot(p.x_m - dock[0], p.y_m - dock[1]) < 0.06
    assert abs(math.atan2(math.sin(p.theta_rad - dock[2]), math.cos(p.theta_rad - dock[2]))) < 0.1
    assert DockPhase.REVERSE in phases  # it backed in from the pre-dock pose
    pre = pre_dock_pose(dock, DockingParams().approach_offset_m)
    assert pre == pytest.approx((4.0, 1.8, math.pi / 2))


# -------------------------------------------------------------------------------------- navigator
def test_the_target_is_the_path_pose_at_the_lookahead_and_moves_every_step() -> None:
    path = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 3.0], [6.0, 3.0]])
    line = LineString(path)
    nav = PathNavigator(NavigationParams(planner=LocalPlannerKind.FOLLOWER, lookahead_m=1.2),
                        np.random.default_rng(0))
    nav.set_path(path)
    goals = []
    for robot in ([0.5, 0.1], [2.5, -0.1], [3.1, 1.0], [4.0, 3.05]):
        step = nav.step((robot[0], robot[1], 0.0), (0.0, 0.0))
        gx, gy, gth = step.local_goal
        s = line.project(Point(robot))
        ref = line.interpolate(s + 1.2)
        assert (gx, gy) == pytest.approx((ref.x, ref.y), abs=1e-9)
        assert gth == pytest.approx(_heading_at(line, min(s + 1.2, line.length - 1e-3)), abs=1e-6)
        goals.append((gx, gy))
    assert len(set(goals)) == 4


def test_partial_path_end_is_not_the_goal_and_a_full_path_resumes() -> None:
    nav = PathNavigator(NavigationParams(planner=LocalPlannerKind.FOLLOWER), np.random.default_rng(0))
    nav.set_path(np.array([[0.0, 0.0], [1.0, 0.0]]), "p", final=False)
    s = nav.step((1.0, 0.0, 0.0), (0.0, 0.0))
    assert s.state is NavState.FOLLOWING and s.command == (0.0, 0.0) and not nav.reached
    nav.set_path(np.array([[1.0, 0.0], [3.0, 0.0]]), "p")
    assert nav.step((1.0, 0.0, 0.0), (0.0, 0.0)).command[0] > 0.0
    assert nav.step((3.0, 0.0, 0.0), (0.0, 0.0)).state is NavState.GOAL_REACHED


def test_obstacle_memory_and_its_clearing() -> None:
    nav = PathNavigator(NavigationParams(memory_scans=2, sensing_range_m=4.0), np.random.default_rng(0))
    nav.observe(np.array([[1.0, 0.0], [3.5, 0.0], [9.0, 0.0]]), (0.0, 0.0))  # 9 m: beyond the range
    nav.observe(np.array([[0.0, 2.0]]), (0.0, 0.0))
    assert len(nav.obstacle_points()) == 3
    nav.clear_obstacles((0.0, 0.0), keep_radius_m=2.5)
    assert sorted(map(tuple, nav.obstacle_points().tolist())) == [(0.0, 2.0), (1.0, 0.0)]
    nav.observe(np.array([[0.5, 0.5]]), (0.0, 0.0))
    nav.observe(np.array([[0.6, 0.5]]), (0.0, 0.0))  # the memory keeps the last 2 scans
    assert len(nav.obstacle_points()) == 2
    nav.clear_obstacles()
    assert len(nav.obstacle_points()) == 0
