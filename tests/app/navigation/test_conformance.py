"""One conformance test for every registered planner (CONVENTIONS §3; OMPL tests/base/PlannerTest.h).

Planners join through the registry (:func:`app.navigation.registry.default_registry`), including the
plugin module's. Randomised planners are judged on their success rate over seeds. Settings come from
the registration's ``quick_params``; integer budgets named ``n_*`` / ``*_samples`` / ``*_iterations``
are also capped so the suite stays fast on two cores.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pytest

from app.navigation.contract import PlanningProblem, risk_cost_grid
from app.navigation.exceptions import (
    GoalBlocked,
    InvalidParameter,
    NavigationError,
    OutsideMap,
    PlanStatus,
    StartBlocked,
    UnknownPlanner,
)
from app.navigation.grid import polyline_cost
from app.navigation.registry import PlannerRegistry, default_registry

REGISTRY = default_registry()
NAMES = REGISTRY.names()
SEEDS = (0, 1, 2, 3, 4)
BUDGET_CAP = 1500


def quick(reg: PlannerRegistry, name: str) -> dict[str, Any]:
    info = reg.info(name)
    params: dict[str, Any] = dict(info.quick_params)
    for spec in info.params:
        budget = spec.name.startswith("n_") or spec.name.endswith(("_samples", "_iterations"))
        if spec.kind is int and budget and spec.name not in params and isinstance(spec.default, int):
            params[spec.name] = min(spec.default, BUDGET_CAP)
    return params


def make(name: str, seed: int = 0) -> Any:
    rng = np.random.default_rng(seed) if REGISTRY.info(name).randomised else None
    return REGISTRY.make(name, rng=rng, **quick(REGISTRY, name))


def seeds_for(name: str) -> tuple[int, ...]:
    return SEEDS if REGISTRY.info(name).randomised else (0,)


def base_risk() -> np.ndarray:
    risk = np.full((30, 40), 1e-8)
    risk[5:25, 20] = -1.0  # a no-fly wall to go around
    risk[10:20, 8:12] = 5e-7  # a riskier patch
    return risk


def problem(**kw: Any) -> PlanningProblem:
    args: dict[str, Any] = dict(
        risk_per_h=base_risk(), cell_size_m=5.0, start_cell=(15, 3), goal_cell=(15, 36),
        cruise_speed_mps=12.0, map_version="conformance-v1",
        to_wgs84=lambda xy: np.column_stack([45.0 + xy[:, 1] / 111e3, 7.6 + xy[:, 0] / 78e3]),
    )
    args.update(kw)
    return PlanningProblem(**args)


def test_registry_has_the_grid_planners_and_rejects_bad_names() -> None:
    assert {"riskastar", "astar", "rastar"} <= set(NAMES)
    with pytest.raises(UnknownPlanner) as e:
        REGISTRY.make("no-such-planner")
    assert "no-such-planner" in str(e.value) and isinstance(e.value, KeyError)


@pytest.mark.parametrize("name", NAMES)
def test_parameter_validation(name: str) -> None:
    info = REGISTRY.info(name)
    with pytest.raises(InvalidParameter) as e:
        REGISTRY.make(name, rng=np.random.default_rng(0), not_a_parameter=1)
    assert e.value.name == "not_a_parameter"
    for spec in info.params:
        if spec.low is not None and spec.kind in (int, float):
            with pytest.raises(InvalidParameter) as e:
                REGISTRY.make(name, rng=np.random.default_rng(0), **{spec.name: spec.low - 1})
            assert e.value.name == spec.name


def check_success(p: PlanningProblem, res: Any, name: str) -> None:
    assert res.status is PlanStatus.SUCCESS, res.message
    assert res.planner == name and res.map_version == p.map_version
    W = res.waypoints_cells
    assert np.allclose(W[0], p.start_cell, atol=0.5) and np.allclose(W[-1], p.goal_cell, atol=0.5)
    rc = risk_cost_grid(p)
    assert np.isfinite(polyline_cost(rc, W))  # never crosses a forbidden cell
    assert np.allclose(res.waypoints_local_m, p.frame.cells_to_local_xy(W))
    assert res.waypoints_wgs84 is not None and res.waypoints_wgs84.shape == W.shape
    straight = np.hypot(*(np.subtract(p.goal_cell, p.start_cell))) * p.cell_size_m
    assert res.length_m >= straight * (1 - 1e-9)
    assert res.flight_time_s == pytest.approx(res.length_m / p.cruise_speed_mps)
    prof = res.risk_profile
    assert prof is not None and prof.length_m.sum() == pytest.approx(res.length_m)
    # integral of R dt from the profile, independently: sum R_i * (l_i / v) / 3600
    exp_cas = float((prof.risk_per_h * prof.length_m).sum() / p.cruise_speed_mps / 3600)
    assert res.expected_casualties == pytest.approx(exp_cas, rel=1e-9)
    assert 0 <= res.mean_risk_per_h <= res.max_risk_per_h < p.elos_per_h and res.elos_compliant
    assert res.solve_time_s >= 0 and res.nodes >= 0


@pytest.mark.parametrize("name", NAMES)
def test_trivial_and_obstacle(name: str) -> None:
    ok = 0
    for seed in seeds_for(name):
        p = problem()
        res = make(name, seed).plan(p, deadline_s=30.0)
        if res.ok:
            check_success(p, res, name)
            ok += 1
    assert ok / len(seeds_for(name)) >= 0.8


@pytest.mark.parametrize("name", NAMES)
def test_start_equals_goal(name: str) -> None:
    p = problem(start_cell=(2, 2), goal_cell=(2, 2))
    res = make(name).plan(p, deadline_s=10.0)
    assert res.status is PlanStatus.SUCCESS and res.length_m == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize(
    ("case", "status", "exc"),
    [
        ("blocked_start", PlanStatus.START_BLOCKED, StartBlocked),
        ("blocked_goal", PlanStatus.GOAL_BLOCKED, GoalBlocked),
        ("start_outside", PlanStatus.OUTSIDE_MAP, OutsideMap),
        ("goal_outside", PlanStatus.OUTSIDE_MAP, OutsideMap),
    ],
)
def test_bad_endpoints(name: str, case: str, status: PlanStatus, exc: type[NavigationError]) -> None:
    risk = base_risk()
    kw: dict[str, Any] = {}
    if case == "blocked_start":
        risk[15, 3] = -1.0
    elif case == "blocked_goal":
        risk[15, 36] = 2e-6  # above the ELOS: not flyable
    elif case == "start_outside":
        kw["start_cell"] = (-1, 3)
    else:
        kw["goal_cell"] = (15, 40)
    p = problem(risk_per_h=risk, **kw)
    res = make(name).plan(p, deadline_s=10.0)
    assert res.status is status and not res.ok
    assert len(res.waypoints_cells) == 0
    with pytest.raises(exc) as e:
        res.raise_for_status()
    if isinstance(e.value, OutsideMap):
        assert e.value.which == ("start" if case == "start_outside" else "goal")


@pytest.mark.parametrize("name", NAMES)
def test_unreachable_goal(name: str) -> None:
    risk = base_risk()
    risk[12:19, 33] = risk[12:19, 39] = -1.0
    risk[12, 33:40] = risk[18, 33:40] = -1.0  # a closed no-fly box around the goal
    p = problem(risk_per_h=risk)
    for seed in seeds_for(name):
        res = make(name, seed).plan(p, deadline_s=10.0)
        allowed = {PlanStatus.NO_PATH} if not REGISTRY.info(name).randomised else {
            PlanStatus.NO_PATH, PlanStatus.TIMEOUT}
        assert res.status in allowed and not res.ok


@pytest.mark.parametrize("name", NAMES)
def test_tiny_deadline(name: str) -> None:
    """A big map and a 1 ms budget: the planner gives up promptly or succeeds; never a wrong status."""
    risk = np.full((600, 600), 1e-8)
    risk[50:550, 300] = -1.0
    p = problem(risk_per_h=risk, start_cell=(300, 5), goal_cell=(300, 595))
    t0 = time.perf_counter()
    res = make(name).plan(p, deadline_s=1e-3)
    elapsed = time.perf_counter() - t0
    allowed = {PlanStatus.TIMEOUT, PlanStatus.SUCCESS}
    if REGISTRY.info(name).randomised:  # a capped sample budget may run out before the deadline
        allowed.add(PlanStatus.NO_PATH)
    assert res.status in allowed, res.message
    assert elapsed < 5.0
    if res.status is PlanStatus.TIMEOUT:
        assert len(res.waypoints_cells) == 0
