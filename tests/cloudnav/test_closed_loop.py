"""Closed loop in the simulator, in-process and faster than real time: the cloud's dynamic planner
(thesis Ch. 7) hands out paths, the on-board navigator follows them with PF-MPEPC (Ch. 8), the velocity
manager and the recovery sequence run as on board, in the real G4S office and Collection museum maps.

Judged independently of the controller: collisions by the world's exact disc-square / disc-disc tests,
wall clearance of every true pose by a KD-tree over the map's blocked cells, arrival by the true pose.
The sudden-person case is shown to be hard: the plain follower without the safety stop hits the person.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from agents.ground_robot.control import PFMPEPCParams
from agents.ground_robot.follower import LocalPlannerKind, NavigationParams, PathNavigator
from agents.ground_robot.recovery import SEQUENCE, RecoveryParams
from agents.ground_robot.velocity_manager import VelocityManagerConfig
from app.navigation.crowd.planner import DynamicPlanner, DynamicPlannerParams
from cloudnav.closed_loop import EpisodeConfig, run_episode
from sim.robot import (
    DiffDriveBase,
    Lidar,
    LidarConfig,
    OccupancyGrid,
    PedestrianReplay,
    Pose2D,
    RobotWorld,
    ShuttleCrowd,
    SocialForceCrowd,
    grid_from_rectangles,
    load_map,
    parse_eth_ucy,
)
from sim.robot.world import disc_hits_cells
from sim.world_driver import free_cells_xy

R_ROBOT = 0.25
# a lighter PF-MPEPC budget keeps the suite fast; the full Table 9.1 budget runs in bench/crowd.py
FAST = PFMPEPCParams(n_candidates=120, n_particles=20)
LIDAR = LidarConfig(n_beams=271, range_max_m=5.5)
# from-scratch solves counted in iterations, not seconds: an episode does not depend on the machine's load
PLANNER = DynamicPlannerParams(robot_radius_m=0.4, replan_iterations=2000, replan_max_iterations=60_000)


@pytest.fixture(scope="module")
def maps(datasets: Path) -> dict[str, OccupancyGrid]:
    return {"office": load_map(datasets / "maps/g4s_office/g4s_y2.yaml"),
            "museum": load_map(datasets / "maps/collection_museum/collection1-cropped.yaml")}


def _wall_distance(grid: OccupancyGrid, xy: np.ndarray) -> np.ndarray:
    blocked = grid.occupied | ~grid.free
    rc = np.argwhere(blocked)
    x, y = grid.cell_to_world(rc[:, 0], rc[:, 1])
    # distance from a point to a cell square >= centre distance - half diagonal
    return cKDTree(np.stack([x, y], 1)).query(xy)[0] - grid.resolution_m / math.sqrt(2)


def _pair(grid: OccupancyGrid, seed: int, lo: float = 8.0, hi: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    free = free_cells_xy(grid, 0.6)
    rng = np.random.default_rng(seed)
    for _ in range(1000):
        a, b = free[rng.integers(len(free), size=2)]
        if lo <= math.hypot(*(a - b)) <= hi:
            return a, b
    raise AssertionError("no start/goal pair")


def _navigator(seed: int, planner: LocalPlannerKind = LocalPlannerKind.PFMPEPC) -> PathNavigator:
    return PathNavigator(NavigationParams(planner=planner, robot_radius_m=R_ROBOT, pfmpepc=FAST),
                         np.random.default_rng(seed))


def _world(grid: OccupancyGrid, start: np.ndarray, goal: np.ndarray, people, seed: int) -> RobotWorld:
    th = math.atan2(goal[1] - start[1], goal[0] - start[0])
    return RobotWorld(grid, DiffDriveBase(Pose2D(start[0], start[1], th)), Lidar(LIDAR),
                      np.random.default_rng(seed), people=people, robot_radius_m=R_ROBOT)


def _walks_through(grid: OccupancyGrid, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether a social-force person alone walks from ``a`` to ``b`` (wall forces at door frames and clutter
    can hold one on a line that is geometrically free)."""
    alone = SocialForceCrowd(a[None], b[None], grid=grid, rng=np.random.default_rng(0))
    for _ in range(round((math.hypot(*(b - a)) / 0.8 + 5.0) / 0.1)):
        alone.step(0.1)
        if alone.arrived[0]:
            return True
    return False


def _crossing_people(grid: OccupancyGrid, start: np.ndarray, goal: np.ndarray, n: int,
                     rng: np.random.Generator) -> ShuttleCrowd | None:
    """Social-force people (they react to the robot) who cross the robot's route, back and forth.

    Social-force people walk straight to their goals (no path planning), so each one gets a start and a
    goal with a free straight line between them (0.3 m clearance), both at least 0.7 m off the route (they
    turn round there), the line passing within 1 m of the route's middle part, crossing it at more than
    45 degrees (people walking head-on along a corridor narrower than a robot and a person side by side
    are a different case: the robot can only wait, see the crowd benchmark), and not within 3 m of the
    robot's start, and a person alone must actually walk it (:func:`_walks_through`). None if the map has
    fewer than ``n`` such lines for this route.
    """
    pl = DynamicPlanner(grid, goal, PLANNER, np.random.default_rng(9))
    route = pl.step(np.zeros((0, 2)), None, (*start, 0.0), 0.0).path_xy_m
    tree = cKDTree(route)
    mid = route[len(route) // 6 : -len(route) // 6]
    free = free_cells_xy(grid, 0.3)
    free = free[tree.query(free)[0] > 0.7]
    starts, goals = [], []
    for _ in range(40000):
        a, b = free[rng.integers(len(free), size=2)]
        if not 2.0 < math.hypot(*(a - b)) < 9.0:
            continue
        line = a + np.linspace(0.0, 1.0, 40)[:, None] * (b - a)
        d_mid, i_mid = cKDTree(mid).query(line)
        if d_mid.min() > 1.0 or np.hypot(*(line - start).T).min() < 3.0:
            continue
        k = int(i_mid[np.argmin(d_mid)])  # where the line meets the route: it must cross, not run along
        along = mid[min(k + 3, len(mid) - 1)] - mid[max(k - 3, 0)]
        cos = abs(float(np.dot(along, b - a))) / (np.hypot(*along) * np.hypot(*(b - a)) + 1e-12)
        if cos > math.cos(math.radians(45.0)):
            continue
        if any(disc_hits_cells(grid, x, y, 0.3, unknown_is_obstacle=True) for x, y in line):
            continue
        if not _walks_through(grid, a, b):
            continue
        starts.append(a)
        goals.append(b)
        if len(starts) == n:
            break
    if len(starts) < n:
        return None
    return ShuttleCrowd(np.array(starts), np.array(goals), grid=grid, rng=rng)


@pytest.mark.parametrize(("which", "n_people"), [("office", 0), ("museum", 0), ("office", 3), ("museum", 4)])
def test_reaches_goals_in_real_maps_without_collision(maps, which: str, n_people: int) -> None:
    grid = maps[which]
    people = None
    for seed in range(10 if which == "office" else 7, 40):  # the first seeded pair with crossing lines
        start, goal = _pair(grid, seed)
        people = _crossing_people(grid, start, goal, n_people, np.random.default_rng(3)) if n_people else None
        if people is not None or not n_people:
            break
    assert people is not None or not n_people
    # OMPL draws from one generator per process (seeded once), so an episode depends on what was planned
    # before it in the process: randomised planners are judged on their success rate over seeds
    # (CONVENTIONS §3) — here at least 2 of 3 planner seeds; the empty maps must succeed on the first.
    # Walls are never touched in any episode.
    outcomes = []
    for planner_seed in (2, 5, 8) if n_people else (2,):
        people_now = copy.deepcopy(people)
        world = _world(grid, start, goal, people_now, seed=1)
        planner = DynamicPlanner(grid, goal, PLANNER, np.random.default_rng(planner_seed))
        config = EpisodeConfig(goal_xy_m=tuple(goal), max_time_s=90.0)
        res = run_episode(world, planner, _navigator(4), config)
        assert _wall_distance(grid, res.poses[:, :2]).min() > R_ROBOT  # independent of the world's own test
        ok = res.outcome == "success" and res.collisions == 0 and world.collision_count == 0
        if ok:
            assert math.hypot(res.poses[-1, 0] - goal[0], res.poses[-1, 1] - goal[1]) <= 0.3
            assert res.longest_stop_with_path_s < 2.0  # no freezing
            if n_people:
                assert np.isfinite(res.min_person_distance_m) and res.min_person_distance_m > 0.0
                assert res.min_person_distance_m < 2.0  # the people came near the robot: a real encounter
        outcomes.append((res.outcome, res.collisions, res.recoveries))
        if sum(o[0] == "success" and o[1] == 0 for o in outcomes) >= (2 if n_people else 1):
            break
    successes = sum(o[0] == "success" and o[1] == 0 for o in outcomes)
    assert successes >= (2 if n_people else 1), outcomes


def _room() -> OccupancyGrid:
    return grid_from_rectangles(12.0, 8.0, 0.05, [], wall_thickness_m=0.1)


def _crossing_person(t_appear_s: float, x_m: float, y0_m: float, vy_mps: float) -> PedestrianReplay:
    """One person appearing at ``t_appear_s`` at (x, y0), walking across y at ``vy``; blind to the robot."""
    rows = []
    for k in range(0, 200):
        t = t_appear_s + 0.4 * k
        rows.append(f"{round(t / 0.04)} 1 {x_m} {y0_m + vy_mps * 0.4 * k}")
    return PedestrianReplay(parse_eth_ucy("\n".join(rows) + "\n", frame_dt_s=0.04))


def _sudden(planner: LocalPlannerKind, velocity: VelocityManagerConfig) -> tuple:
    grid = _room()
    start, goal = np.array([1.5, 4.0]), np.array([10.5, 4.0])
    # the robot reaches x = 4 after ~8 s; the person appears 2.5 m to its side and crosses its path there
    person = _crossing_person(6.0, 4.8, 1.5, 0.9)
    world = _world(grid, start, goal, person, seed=0)
    path = np.stack([np.linspace(start[0], goal[0], 91), np.full(91, 4.0)], 1)
    cfg = EpisodeConfig(goal_xy_m=tuple(goal), max_time_s=60.0, velocity=velocity)
    return run_episode(world, None, _navigator(0, planner), cfg, fixed_path_xy_m=path), world


def test_sudden_person_across_the_path_is_avoided() -> None:
    res, world = _sudden(LocalPlannerKind.PFMPEPC, VelocityManagerConfig(stop_distance_m=0.1))
    assert res.outcome == "success" and world.collision_count == 0
    assert res.min_person_distance_m > 0.0
    # the same scene is a collision for the follower without the safety stop: the test can fail
    blind, world2 = _sudden(LocalPlannerKind.FOLLOWER, VelocityManagerConfig(stop_distance_m=-1.0))
    assert world2.collision_count > 0 and blind.min_person_distance_m < 0.0


def test_boxed_in_robot_runs_the_recovery_sequence_in_order_then_blocked() -> None:
    """People standing all around the robot: PF-MPEPC is blocked, the four behaviours run, then hazard."""
    grid = _room()
    ang = np.linspace(0.0, 2 * math.pi, 10, endpoint=False)
    ring = np.stack([6.0 + 0.62 * np.cos(ang), 4.0 + 0.62 * np.sin(ang)], 1)
    rows = [f"{f} {i} {x} {y}" for f in (0, 10_000) for i, (x, y) in enumerate(ring)]
    crowd = PedestrianReplay(parse_eth_ucy("\n".join(rows) + "\n"))  # they stand still
    world = _world(grid, np.array([6.0, 4.0]), np.array([10.0, 4.0]), crowd, seed=0)
    path = np.stack([np.linspace(6.0, 10.0, 41), np.full(41, 4.0)], 1)
    rec = RecoveryParams(patience_s=1.0, settle_s=1.0, rotate_speed_radps=0.5)
    cfg = EpisodeConfig(goal_xy_m=(10.0, 4.0), max_time_s=45.0, recovery=rec)
    res = run_episode(world, None, _navigator(1), cfg, fixed_path_xy_m=path)
    assert res.outcome == "timeout"
    assert res.recoveries == tuple(b.value for b in SEQUENCE)
    assert res.lights[-1] == ("hazard",)
    assert any("rotate" in lt for lt in res.lights)  # all lights blink while rotating in place
    heading = np.unwrap(res.poses[:, 2])
    assert heading.max() - heading.min() > 2 * 2 * math.pi - 0.5  # two full turns in place
    assert np.hypot(*(res.poses[:, :2] - res.poses[0, :2]).T).max() < 0.1  # never pushed into people
    assert world.collision_count == 0


def _corridor(width_m: float = 1.8, length_m: float = 10.0) -> OccupancyGrid:
    """A corridor ``width_m`` wide along x, its axis at y = 2 + width/2, walls 2 m thick either side."""
    height = width_m + 4.0
    return grid_from_rectangles(length_m, height, 0.05,
                                [(0.0, 0.0, length_m, 2.0), (0.0, 2.0 + width_m, length_m, height)],
                                wall_thickness_m=0.1)


@pytest.mark.parametrize("turn", [True, False])
def test_facing_a_person_next_to_a_wall_with_the_path_behind_the_robot_turns_on_the_spot(turn: bool) -> None:
    """The robot 0.1 m from a corridor wall, a person standing 0.2 m in front of it, the route behind it.
    PF-MPEPC only searches ahead of the robot, and ahead are the wall and the person: without the turn on
    the spot it dithers until the time limit; with it the robot turns and drives off."""
    grid = _corridor()
    people = SocialForceCrowd(np.array([[0.9, 3.0]]), np.array([[0.9, 3.0]]), grid=grid,
                              rng=np.random.default_rng(0))  # stands where it is
    world = RobotWorld(grid, DiffDriveBase(Pose2D(1.2, 2.35, 3.0)), Lidar(LIDAR), np.random.default_rng(1),
                       people=people, robot_radius_m=R_ROBOT)
    goal = np.array([6.0, 2.9])
    # a fixed path from beside the robot along the corridor (no OMPL: the episode does not depend on what
    # the process planned before)
    path = np.stack([np.linspace(1.2, goal[0], 49), np.linspace(2.5, goal[1], 49)], 1)
    prm = NavigationParams(robot_radius_m=R_ROBOT, pfmpepc=FAST,
                           rotate_in_place_rad=math.radians(100.0) if turn else None)
    res = run_episode(world, None, PathNavigator(prm, np.random.default_rng(4)),
                      EpisodeConfig(goal_xy_m=tuple(goal), max_time_s=40.0), fixed_path_xy_m=path)
    assert world.collision_count == 0
    assert _wall_distance(grid, res.poses[:, :2]).min() > R_ROBOT
    if turn:
        assert res.outcome == "success", res.recoveries
        assert res.time_s < 30.0  # 4.8 m at 0.4 m/s plus a half turn at 0.5 rad/s: 18 s
    else:
        assert res.outcome == "timeout"

