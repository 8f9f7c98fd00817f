"""Result metrics (app.navigation.contract.result) on a hand-computed path.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.navigation.contract import (
    PlanningProblem,
    success_result,
)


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
