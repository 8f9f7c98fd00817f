"""Borderland (Alg. 3) after each kind of map change, against riskA* from scratch and the old path."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from app.navigation.borderland import GridPathState, borderland_repair, initial_state
from app.navigation.contract import PlanningProblem, risk_cost_grid
from app.navigation.exceptions import GoalBlocked, NoPathFound
from app.navigation.grid import grid_search, path_cost, path_is_valid, polyline_cost

ELOS = 1e-6
Planned = tuple[np.random.Generator, np.ndarray, GridPathState]


def smooth_risk(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    f = ndimage.gaussian_filter(rng.random(shape), 4.0)
    f = (f - f.min()) / (f.max() - f.min())
    risk = 0.6 * ELOS * f
    risk[ndimage.binary_dilation(rng.random(shape) < 0.004, iterations=2)] = -1.0
    return risk


def disk(shape: tuple[int, int], centre: np.ndarray, radius: float) -> np.ndarray:
    rr, cc = np.mgrid[: shape[0], : shape[1]]
    return True & ((rr - centre[0]) ** 2 + (cc - centre[1]) ** 2 <= radius**2)


def check_repair(state: GridPathState, new_risk: np.ndarray, pos_i: int) -> tuple[float, float, float]:
    """Run a repair and check the invariants; return (repaired cost, old-path cost, optimum), new map."""
    out = borderland_repair(state, new_risk, pos_i)
    rc_new = risk_cost_grid(state.problem.with_risk(new_risk))
    cells = out.state.cells
    assert cells[0].tolist() == state.cells[pos_i].tolist()  # starts at the vehicle
    assert cells[-1].tolist() == list(state.problem.goal_cell)
    assert path_is_valid(rc_new, cells)
    assert np.isfinite(polyline_cost(rc_new, out.result.waypoints_cells))  # post-optimised polyline flyable
    new_cost = polyline_cost(rc_new, out.result.waypoints_cells)
    old_cost = path_cost(rc_new, state.cells[pos_i:])
    if not path_is_valid(rc_new, state.cells[pos_i:]):
        old_cost = np.inf
    opt = grid_search(rc_new, tuple(cells[0]), state.problem.goal_cell, k=0.0).cost
    # no 8-connected path beats the optimum (independent check); shortcuts only lower the cost
    assert path_cost(rc_new, cells) >= opt * (1 - 1e-9)
    assert new_cost <= path_cost(rc_new, cells) * (1 + 1e-9)
    assert new_cost <= old_cost * (1 + 1e-9)  # never worse than keeping a still-valid old path
    return new_cost, old_cost, opt


@pytest.fixture
def planned() -> Planned:
    rng = np.random.default_rng(2024)
    risk = smooth_risk(rng, (80, 120))
    risk[40, 5] = risk[40, 114] = 0.0
    p = PlanningProblem(risk, 5.0, (40, 5), (40, 114), elos_per_h=ELOS)
    return rng, risk, initial_state(p).state


def test_risk_raised_on_the_path(planned: Planned) -> None:
    _, risk, st = planned
    new = risk.copy()
    centre = st.cells[len(st.cells) // 2]
    new[disk(risk.shape, centre, 8) & (risk >= 0)] = 0.95 * ELOS
    new_cost, old_cost, opt = check_repair(st, new, 10)
    assert np.isfinite(old_cost) and new_cost < old_cost  # the old path is valid, the detour is cheaper
    assert new_cost <= 1.25 * opt


def test_new_no_fly_zone_across_the_path(planned: Planned) -> None:
    _, risk, st = planned
    new = risk.copy()
    centre = st.cells[len(st.cells) // 2]
    new[disk(risk.shape, centre, 6)] = -1.0
    out = borderland_repair(st, new, 5)
    assert "circumnavigate" in out.report.cases
    new_cost, old_cost, opt = check_repair(st, new, 5)
    assert old_cost == np.inf and new_cost <= 1.25 * opt


def test_obstacle_removed_keeps_a_valid_path(planned: Planned) -> None:
    _, risk, st = planned
    new = np.where(risk < 0, 0.0, risk)
    out = borderland_repair(st, new, 0)
    assert out.report.segments == ()  # nothing on the path got worse: nothing to repair
    check_repair(st, new, 0)


def test_escape_when_the_vehicle_is_inside_the_changed_area(
    planned: Planned,
) -> None:
    _, risk, st = planned
    new = risk.copy()
    pos = st.cells[20]
    new[disk(risk.shape, pos, 5) & (risk >= 0)] = 0.9 * ELOS
    out = borderland_repair(st, new, 20)
    assert out.report.cases[0] == "escape"
    check_repair(st, new, 20)


def test_reduce_when_a_flyable_wall_cannot_be_circumnavigated() -> None:
    risk = np.zeros((30, 40))
    p = PlanningProblem(risk, 5.0, (15, 2), (15, 37))
    st = initial_state(p).state
    new = risk.copy()
    new[:, 18:22] = 0.8 * ELOS  # a full-height high-risk band: must be crossed
    new[10:20, 18:22] = 0.95 * ELOS  # thicker (riskier) where the old path crosses
    out = borderland_repair(st, new, 3)
    assert out.report.cases == ("reduce",)
    check_repair(st, new, 3)


def test_no_fly_fallback_searches_the_new_map() -> None:
    """A new no-fly zone closes the gap of an old wall; the other gap lies far outside the window."""
    risk = np.zeros((80, 40))
    risk[2:80, 20] = -1.0  # old wall, gaps at rows 0-1 and 38-42
    risk[38:43, 20] = 0.0
    p = PlanningProblem(risk, 5.0, (40, 2), (40, 37))
    st = initial_state(p).state
    new = risk.copy()
    new[38:43, 20] = -1.0
    out = borderland_repair(st, new, 0)
    assert out.report.cases == ("no-fly",)
    check_repair(st, new, 0)


def test_goal_cut_off_and_goal_blocked() -> None:
    risk = np.zeros((30, 30))
    p = PlanningProblem(risk, 5.0, (2, 2), (20, 20))
    st = initial_state(p).state
    ring = risk.copy()
    ring[disk(risk.shape, np.array([20, 20]), 4) & ~disk(risk.shape, np.array([20, 20]), 2)] = -1.0
    with pytest.raises(NoPathFound):
        borderland_repair(st, ring, 1)
    blocked = risk.copy()
    blocked[20, 20] = -1.0
    with pytest.raises(GoalBlocked):
        borderland_repair(st, blocked, 1)


def test_random_changes_and_chained_repairs() -> None:
    rng = np.random.default_rng(99)
    n_done = 0
    for trial in range(12):
        risk = smooth_risk(rng, (60, 80))
        free = np.argwhere(risk >= 0)
        s, g = free[rng.choice(len(free), 2, replace=False)]
        p = PlanningProblem(risk, 5.0, tuple(s), tuple(g), elos_per_h=ELOS)
        try:
            st = initial_state(p).state
        except NoPathFound:
            continue
        for step in range(3):  # the state of one repair feeds the next
            new = st.problem.risk_per_h.copy()
            centre = st.cells[rng.integers(len(st.cells))]
            blob = disk(new.shape, centre, rng.uniform(2, 7))
            kind = (trial + step) % 3
            if kind == 0:
                new[blob & (new >= 0)] = 0.97 * ELOS
            elif kind == 1:
                new[blob] = -1.0
            else:
                new[blob] = 0.0
            pos_i = int(rng.integers(0, max(1, len(st.cells) // 3)))
            here = tuple(st.cells[pos_i])
            new[here] = max(new[here], 0.0)  # the vehicle's cell stays flyable
            new[tuple(g)] = max(new[tuple(g)], 0.0)
            try:
                check_repair(st, new, pos_i)
            except NoPathFound:
                with pytest.raises(NoPathFound):  # confirmed by a search on the whole new map
                    grid_search(risk_cost_grid(p.with_risk(new)), tuple(st.cells[pos_i]), tuple(g))
                break
            st = borderland_repair(st, new, pos_i).state
            n_done += 1
    assert n_done >= 20
