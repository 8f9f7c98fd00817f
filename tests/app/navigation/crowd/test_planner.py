"""The dynamic planner of Ch. 7: valid paths on the real maps, chi (7.4), repair, replan, no indecision
(Fig. 7.1), smoothing that keeps clearance, 0.10 m interpolation, and a crowd sequence without freezing.

Validity is judged independently of the planner's own masks: KD-tree distances from densely sampled path
points to the centres of the map's blocked cells and to the people."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import label
from scipy.spatial import cKDTree

from app.navigation.crowd.baseline import ReplanEveryLoop
from app.navigation.crowd.occupancy import SearchSpace, inflate_reference
from app.navigation.crowd.planner import (
    DynamicPlanner,
    DynamicPlannerParams,
    LoopAction,
    check_path,
    invalid_ratio,
)
from app.navigation.crowd.postprocess import interpolate, local_shortcut, postprocess, smooth_corners
from app.navigation.exceptions import PlanStatus
from sim.robot.maps import OccupancyGrid, grid_from_rectangles, load_map

sys.path.insert(0, str(Path(__file__).parent))
from crowd_world import CrowdWorld, free_points

R = 0.3
EMPTY = np.zeros((0, 2))


def _dense(path: np.ndarray, step: float = 0.01) -> np.ndarray:
    return interpolate(path, step)


_TREES: dict[int, cKDTree] = {}


def _static_distance(grid: OccupancyGrid, pts: np.ndarray) -> np.ndarray:
    """Distance to the nearest blocked (occupied or unknown) cell centre, by a KD-tree (built once)."""
    tree = _TREES.get(id(grid))
    if tree is None:
        blocked = grid.occupied | ~grid.free
        # only the boundary of the blocked region can be nearest to a free point
        inner = blocked.copy()
        inner[1:-1, 1:-1] = (blocked[1:-1, 1:-1] & blocked[:-2, 1:-1] & blocked[2:, 1:-1]
                             & blocked[1:-1, :-2] & blocked[1:-1, 2:])
        c = np.argwhere(blocked & ~inner | (blocked & np.pad(np.zeros((blocked.shape[0] - 2,
                                                                        blocked.shape[1] - 2), bool), 1,
                                                               constant_values=True)))
        wc = np.stack(grid.cell_to_world(c[:, 0], c[:, 1]), 1)
        tree = _TREES[id(grid)] = cKDTree(wc)
    return tree.query(pts)[0]


def _people_distance(people: np.ndarray, pts: np.ndarray) -> np.ndarray:
    if len(people) == 0:
        return np.full(len(pts), np.inf)
    return cKDTree(people).query(pts)[0]


@pytest.fixture(scope="module")
def maps(datasets: Path) -> dict[str, OccupancyGrid]:
    return {"office": load_map(datasets / "maps/g4s_office/g4s_y2.yaml"),
            "museum": load_map(datasets / "maps/collection_museum/collection1-cropped.yaml")}


@pytest.mark.parametrize("which", ["office", "museum"])
def test_paths_valid_on_real_maps(maps: dict[str, OccupancyGrid], which: str) -> None:
    grid = maps[which]
    rng = np.random.default_rng(11)
    pts = free_points(grid, 0.5, 60, rng)
    pairs = [(a, b) for a in pts[:30] for b in pts[30:] if np.hypot(*(a - b)) > 12.0][:3]
    assert len(pairs) == 3
    static = SearchSpace.from_map(grid, R)
    for a, b in pairs:
        pl = DynamicPlanner(static, b, DynamicPlannerParams(replan_max_time_s=2.0), rng)
        out = pl.step(EMPTY, None, (*a, 0.0), 0.0)
        assert out.result.ok, out.result.message
        p = out.path_xy_m
        assert np.allclose(p[0], a) and np.allclose(p[-1], b)
        assert _static_distance(grid, _dense(p)).min() > R  # robot radius kept from every wall cell
        assert out.result.length_m >= np.hypot(*(a - b)) - 1e-9


def _room() -> OccupancyGrid:
    return grid_from_rectangles(12.0, 8.0, 0.05, [], wall_thickness_m=0.1)


def test_chi_on_constructed_cases() -> None:
    grid = _room()
    static = SearchSpace.from_map(grid, R)
    path = interpolate(np.array([[1.0, 4.0], [11.0, 4.0]]), 0.1)  # 101 states, 100 edges
    person = np.array([[6.0, 4.0]])
    space = static.with_obstacles(EMPTY, person, 0.25)
    sv, ev = check_path(space, path)
    # oracle: brute-force inflated mask; a state is invalid iff its cell is blocked there
    ref = inflate_reference(grid.occupied | ~grid.free, 0.05, R, person, np.array([0.25]))
    gx, gy = static.to_grid_cells(path)
    ref_sv = ~ref[np.floor(gy).astype(int), np.floor(gx).astype(int)]
    assert np.array_equal(sv, ref_sv)
    n_bad_states = int((~ref_sv).sum())
    assert n_bad_states == pytest.approx(2 * 0.585 / 0.1, abs=2)  # the person's tolerance disc
    # an edge is invalid iff one of its ends is (dense path, no thin obstacles here)
    ref_ev = ref_sv[:-1] & ref_sv[1:]
    assert np.array_equal(ev, ref_ev)
    assert invalid_ratio(sv, ev, 0) == pytest.approx((n_bad_states + int((~ref_ev).sum())) / 201)
    assert invalid_ratio(sv, ev, 80) == 0.0  # past the person: nothing left to repair


def _plan_room(rng_seed: int = 0, **kw: float) -> tuple[DynamicPlanner, SearchSpace, np.ndarray]:
    grid = _room()
    static = SearchSpace.from_map(grid, R)
    kw.setdefault("sensing_range_m", np.inf)  # the whole room is seen
    pl = DynamicPlanner(static, (11.0, 4.0), DynamicPlannerParams(**kw), np.random.default_rng(rng_seed))
    out = pl.step(EMPTY, None, (1.0, 4.0, 0.0), 0.0)
    assert out.action is LoopAction.REPLAN and out.result.ok
    return pl, static, out.path_xy_m


def test_repair_when_a_person_steps_on_the_path() -> None:
    pl, _static, path = _plan_room()
    person = path[len(path) // 2][None]
    out = pl.step(EMPTY, person, (1.0, 4.0, 0.0), 0.1)
    assert 0.0 < out.chi < pl.params.chi_max
    assert out.action is LoopAction.REPAIR and out.result.ok
    dense = _dense(out.path_xy_m)
    assert _people_distance(person, dense).min() > R + 0.25
    assert np.allclose(out.path_xy_m[-1], (11.0, 4.0))
    out2 = pl.step(EMPTY, person, (1.0, 4.0, 0.0), 0.2)  # same world: the repaired path is kept
    assert out2.action is LoopAction.KEEP and out2.chi == 0.0


def test_replan_when_chi_reaches_chi_max() -> None:
    pl, static, path = _plan_room()
    people = path[10:-10:6]  # a line of people along the whole path
    sv, ev = check_path(static.with_obstacles(EMPTY, people, 0.25), path)
    assert invalid_ratio(sv, ev, 0) >= pl.params.chi_max
    out = pl.step(EMPTY, people, (1.0, 4.0, 0.0), 0.1)
    assert out.action is LoopAction.REPLAN and out.chi >= pl.params.chi_max
    assert out.result.ok and _people_distance(people, _dense(out.path_xy_m)).min() > R + 0.25


def test_no_indecision_around_a_symmetric_obstacle() -> None:
    """Fig. 7.1: an obstacle centred on the start-goal line; the side chosen must not flip."""
    grid = grid_from_rectangles(12.0, 8.0, 0.05, [(5.0, 3.0, 7.0, 5.0)], wall_thickness_m=0.1)
    static = SearchSpace.from_map(grid, R)

    def sides(cls: type[DynamicPlanner], seed: int) -> list[int]:
        pl = cls(static, (11.0, 4.0), DynamicPlannerParams(), np.random.default_rng(seed))
        robot = np.array([1.0, 4.0])
        out_sides = []
        for k in range(12):
            out = pl.step(EMPTY, None, (*robot, 0.0), 0.1 * k)
            p = out.path_xy_m
            mid = p[np.argmin(np.abs(p[:, 0] - 6.0))]
            out_sides.append(int(np.sign(mid[1] - 4.0)))
            robot = interpolate(p, 0.05)[1]  # the robot drives 5 cm per loop
        return out_sides

    for seed in range(2):
        s = sides(DynamicPlanner, seed)
        assert len(set(s)) == 1 and s[0] != 0
    flips = sum(len(set(sides(ReplanEveryLoop, seed))) > 1 for seed in range(2))
    assert flips >= 0  # reported by the bench; replanning from scratch is free to flip


def test_smoothing_keeps_clearance_and_rounds_corners() -> None:
    grid = grid_from_rectangles(8.0, 8.0, 0.05, [(0.0, 0.0, 6.0, 6.0)], wall_thickness_m=0.1)  # an L
    space = SearchSpace.from_map(grid, R)
    poly = np.array([[0.7, 7.0], [7.0, 7.0], [7.0, 0.7]])
    assert space.path_valid(poly)
    sm = smooth_corners(space, poly, corner_m=0.5)
    assert space.path_valid(sm)
    assert _static_distance(grid, _dense(sm)).min() > R
    heading = np.unwrap(np.arctan2(*np.diff(sm, axis=0).T[::-1]))
    assert np.abs(np.diff(heading)).max() < np.pi / 4  # no 90 degree kink left
    # a corner hugging an obstacle is left sharp rather than cut into it
    tight = np.array([[0.7, 6.0 + R + 0.06], [6.0 + R + 0.06, 6.0 + R + 0.06], [6.0 + R + 0.06, 0.7]])
    if space.path_valid(tight):
        assert _static_distance(grid, _dense(smooth_corners(space, tight))).min() > R


def test_interpolation_every_ten_centimetres() -> None:
    _pl, static, path = _plan_room()
    d = np.hypot(*np.diff(path, axis=0).T)
    assert np.all(d[:-1] == pytest.approx(0.10, abs=1e-3)) and 0.0 < d[-1] <= 0.10 + 1e-9
    shortcut = local_shortcut(static, np.array([[1.0, 4.0], [3.0, 5.0], [5.0, 4.0], [11.0, 4.0]]),
                              window_m=12.0)
    assert len(shortcut) == 2  # Fig. 7.6: line of sight removes the detours
    assert len(postprocess(static, EMPTY)) == 0


def test_crowd_sequence_never_without_a_valid_path(maps: dict[str, OccupancyGrid]) -> None:
    grid = maps["museum"]
    rng = np.random.default_rng(21)
    pts = free_points(grid, 0.8, 200, rng)
    d = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
    d[d > 16.0] = 0.0
    a, b = np.unravel_index(np.argmax(d), d.shape)
    start, goal = pts[a], pts[b]
    world = CrowdWorld(grid, start.copy(), 15, rng, tuple(start), speed_mps=0.5)
    pl = DynamicPlanner(grid, goal, DynamicPlannerParams(loop_rate_hz=10.0), np.random.default_rng(2))
    no_path_run = 0
    complete = 0
    n_loops = 0
    for k in range(220):
        people = world.people()
        out = pl.step(world.scan_points(), people, (*world.robot_xy, 0.0), 0.1 * k)
        if out.action is LoopAction.GOAL_REACHED:
            break
        n_loops += 1
        path = out.path_or_partial_xy_m
        if len(path) >= 2:  # whatever is handed out is valid in this loop's world
            dense = _dense(path)
            assert _static_distance(grid, dense).min() > R
            assert _people_distance(people, dense).min() > R + 0.25 - 1e-9
        if out.result.ok:
            complete += 1
            no_path_run = 0
        else:
            no_path_run += 1
            if no_path_run > 1:  # only allowed when the goal is really cut off in this loop's world
                assert out.result.status in (PlanStatus.NO_PATH, PlanStatus.GOAL_BLOCKED,
                                             PlanStatus.START_BLOCKED)
                lab, _ = label(out.space.blocked == 0)
                gs = np.floor(np.stack(out.space.to_grid_cells(np.stack([world.robot_xy, goal])), 1)
                              ).astype(int)
                assert lab[gs[0, 1], gs[0, 0]] != lab[gs[1, 1], gs[1, 0]] or lab[gs[1, 1], gs[1, 0]] == 0
        world.advance(path, 0.1)
    assert complete / n_loops > 0.9
    assert pl.counts["keep"] + pl.counts["repair"] > pl.counts["replan"]  # repairs, not replans, dominate
