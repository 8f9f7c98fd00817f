"""The planning contract: frames, risk-cost normalisation, result metrics, registry validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.navigation.contract import (
    PlanningProblem,
    RiskNormalisation,
    check_endpoints,
    polyline_pieces,
    success_result,
)
from app.navigation.exceptions import GoalBlocked, InvalidParameter, OutsideMap, StartBlocked
from app.navigation.registry import ParamSpec, PlannerRegistry


def test_local_frame_round_trip_and_orientation() -> None:
    frame = PlanningProblem(np.zeros((50, 40)), 2.5, (0, 0), (0, 0)).frame
    assert (frame.shape, frame.cell_size_m, frame.row0) == ((50, 40), 2.5, "north")
    rng = np.random.default_rng(0)
    cells = rng.uniform(-0.5, 49.5, (100, 2))
    xy = frame.cells_to_local_xy(cells)
    assert np.allclose(frame.local_xy_to_cells(xy), cells)
    # row 0 is north: moving down one row lowers y_north by one cell; col +1 raises x_east
    a, b, c = frame.cells_to_local_xy(np.array([[10, 10], [11, 10], [10, 11]]))
    assert b[1] - a[1] == pytest.approx(-2.5) and c[0] - a[0] == pytest.approx(2.5)
    # the south-west corner of the grid is the origin
    assert np.allclose(frame.cells_to_local_xy(np.array([[49.5, -0.5]])), 0.0)
    p = PlanningProblem.from_local_m(np.zeros((50, 40)), 2.5, (0.1, 0.1), (99.9, 124.9))
    assert p.start_cell == (49, 0) and p.goal_cell == (0, 39)


@pytest.mark.parametrize("method", ["linear", "log"])
def test_normalisation_range_and_order(method: str) -> None:
    rng = np.random.default_rng(1)
    R = np.concatenate([rng.uniform(0, 1e-6, 1000), [0.0, 1e-6, 2e-6, -1.0, np.nan, 9.999999e-7]])
    norm = RiskNormalisation(method=method, r_min=0.05)  # type: ignore[arg-type]
    rc = norm.apply(R, 1e-6)
    fly = (R >= 0) & (R < 1e-6)
    assert np.all(rc[fly] >= 0.05) and np.all(rc[fly] < 1.0)  # never 0, flyable never 1
    assert np.all(rc[~fly] == 1.0)  # -1, NaN and >= ELOS are not flyable
    order = np.argsort(R[fly])
    assert np.all(np.diff(rc[fly][order]) >= 0)  # monotone in the risk
    if method == "linear":  # the documented formula, independently
        assert np.allclose(rc[fly], 0.05 + 0.95 * R[fly] / 1e-6)


def test_normalisation_parameters_are_validated() -> None:
    with pytest.raises(InvalidParameter) as e:
        RiskNormalisation(r_min=0.0)
    assert e.value.name == "normalisation.r_min"
    with pytest.raises(InvalidParameter):
        RiskNormalisation(method="cubic")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("field", "value"),
    [("cell_size_m", 0.0), ("cruise_speed_mps", -1.0), ("elos_per_h", 0.0), ("turn_radius_m", -3.0)],
)
def test_problem_fields_validated(field: str, value: float) -> None:
    with pytest.raises(InvalidParameter) as e:
        PlanningProblem(np.zeros((3, 3)), **{"cell_size_m": 1.0, "start_cell": (0, 0), "goal_cell": (1, 1),
                                              field: value})
    assert e.value.name == field


def test_problem_copies_and_freezes_the_grid() -> None:
    risk = np.zeros((3, 3))
    p = PlanningProblem(risk, 1.0, (0, 0), (2, 2))
    risk[1, 1] = -1.0
    assert p.risk_per_h[1, 1] == 0.0 and not p.risk_per_h.flags.writeable


def test_check_endpoints() -> None:
    risk = np.zeros((4, 4))
    risk[0, 0] = -1.0
    risk[3, 3] = 5e-6
    with pytest.raises(StartBlocked):
        check_endpoints(PlanningProblem(risk, 1.0, (0, 0), (1, 1)))
    with pytest.raises(GoalBlocked):
        check_endpoints(PlanningProblem(risk, 1.0, (1, 1), (3, 3)))
    with pytest.raises(OutsideMap) as e:
        check_endpoints(PlanningProblem(risk, 1.0, (1, 1), (4, 0)))
    assert e.value.which == "goal"


def test_polyline_pieces_agree_with_dense_sampling() -> None:
    rng = np.random.default_rng(2)
    P = rng.uniform(0, 19, (6, 2))
    cells, lengths = polyline_pieces(P)
    seg = np.hypot(*np.diff(P, axis=0).T)
    assert lengths.sum() == pytest.approx(seg.sum(), rel=1e-12)
    # dense sampling: length per cell
    t = np.linspace(0, 1, 200001)[:-1] + 0.5 / 200000
    dense: dict[tuple[int, int], float] = {}
    for a, b, L in zip(P[:-1], P[1:], seg, strict=True):
        pts = np.floor(a + t[:, None] * (b - a) + 0.5).astype(int)
        u, n = np.unique(pts, axis=0, return_counts=True)
        for c, k in zip(map(tuple, u), n, strict=True):
            dense[c] = dense.get(c, 0.0) + k / len(t) * L
    exact: dict[tuple[int, int], float] = {}
    for c, L in zip(map(tuple, cells), lengths, strict=True):
        exact[c] = exact.get(c, 0.0) + L
    assert set(dense) <= set(exact)
    for c, L in exact.items():
        assert dense.get(c, 0.0) == pytest.approx(L, abs=2e-3)


def test_result_metrics_on_a_hand_computed_path() -> None:
    risk = np.full((3, 4), 2e-7)
    risk[:, 2:] = 6e-7
    p = PlanningProblem(risk, 10.0, (1, 0), (1, 3), cruise_speed_mps=20.0,
                        to_wgs84=lambda xy: xy[:, ::-1] * 1e-5)
    r = success_result(p, np.array([[1.0, 0.0], [1.0, 3.0]]), planner="x", params={}, solve_time_s=0, nodes=0)
    # 30 m: 15 m over 2e-7 (cells 0 and 1 halves), 15 m over 6e-7
    assert r.length_m == pytest.approx(30.0) and r.flight_time_s == pytest.approx(1.5)
    assert r.expected_casualties == pytest.approx((15 * 2e-7 + 15 * 6e-7) / 20.0 / 3600.0)
    assert r.mean_risk_per_h == pytest.approx(4e-7) and r.max_risk_per_h == pytest.approx(6e-7)
    rc_lo, rc_hi = 0.1 + 0.9 * 0.2, 0.1 + 0.9 * 0.6
    assert r.cost == pytest.approx(15 * rc_lo + 15 * rc_hi)
    assert r.elos_compliant
    assert r.waypoints_wgs84 is not None
    assert np.allclose(r.waypoints_wgs84, r.waypoints_local_m[:, ::-1] * 1e-5)
    assert r.risk_profile is not None and r.risk_profile.distance_m.tolist() == [0.0, 5.0, 15.0, 25.0]


def test_param_spec_validation() -> None:
    reg = PlannerRegistry()
    reg.register("p", lambda prm, rng: None, (ParamSpec("n", int, 3, 1, 10), ParamSpec("f", bool, False)))  # type: ignore[arg-type,return-value]
    assert reg.validate("p", {}) == {"n": 3, "f": False}
    for bad in ({"n": 0}, {"n": 11}, {"n": 2.5}, {"n": True}, {"f": 1}, {"g": 1}):
        with pytest.raises(InvalidParameter):
            reg.validate("p", bad)
    with pytest.raises(InvalidParameter):
        reg.register("p", lambda prm, rng: None)  # type: ignore[arg-type,return-value]
    assert math.isfinite(reg.validate("p", {"n": 10})["n"])  # type: ignore[arg-type]
