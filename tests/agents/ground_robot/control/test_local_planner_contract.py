"""One contract, one conformance test: every local planner through the same cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.ground_robot.control import (
    EmptyPath,
    InvalidProblem,
    LocalPlanProblem,
    LocalPlanResult,
    PFMPEPCParams,
    PlanStatus,
    VFHParams,
    local_goal_on_path,
    pfmpepc_plan,
)
from agents.ground_robot.control.vfh import vfh_plan

PLANNERS = {
    "pfmpepc": lambda prob: pfmpepc_plan(prob, PFMPEPCParams(n_candidates=60, n_particles=12),
                                         np.random.default_rng(0)),
    "vfh+": lambda prob: vfh_plan(prob, VFHParams()),
}
LIMITS = {"pfmpepc": PFMPEPCParams(), "vfh+": VFHParams()}

CASES = {
    "open": LocalPlanProblem((0.0, 0.0, 0.0), (0.0, 0.0), (2.0, 0.5, 0.0)),
    "moving, goal behind": LocalPlanProblem((0.0, 0.0, 0.0), (0.3, 0.2), (-2.0, 0.6, math.pi)),
    "obstacle ahead": LocalPlanProblem((0.0, 0.0, 0.0), (0.2, 0.0), (2.0, 0.0, 0.0),
                                       obstacle_points_xy_m=np.column_stack([np.full(9, 1.0),
                                                                             np.linspace(-0.2, 0.2, 9)])),
    "at goal": LocalPlanProblem((1.0, 1.0, 0.0), (0.1, 0.0), (1.0, 1.05, 0.0)),
}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("name", list(PLANNERS))
def test_every_planner_honours_the_contract(name, case):
    prob = CASES[case]
    res = PLANNERS[name](prob)
    lim = LIMITS[name]
    assert isinstance(res, LocalPlanResult) and isinstance(res.status, PlanStatus)
    v, w = res.command
    v0, w0 = prob.robot_velocity
    assert lim.v_min_mps - 1e-9 <= v <= lim.v_max_mps + 1e-9 and abs(w) <= lim.w_max_radps + 1e-9
    assert abs(v - v0) <= lim.a_max_mps2 * lim.dt_s + 1e-9
    assert abs(w - w0) <= lim.dw_max_radps2 * lim.dt_s + 1e-9
    assert res.trajectory.ndim == 2 and res.trajectory.shape[1] == 3
    np.testing.assert_allclose(res.trajectory[0, :2], prob.robot_pose[:2])
    if case == "at goal":
        assert res.status is PlanStatus.GOAL_REACHED and v < v0
    else:
        assert res.status is PlanStatus.OK and math.isfinite(res.cost)
    if case == "moving, goal behind":
        assert w >= w0 - 1e-9  # keeps turning toward the goal (behind, to the left), not away


def test_invalid_problems_raise_typed_errors():
    with pytest.raises(InvalidProblem):
        LocalPlanProblem((0.0, 0.0, math.nan), (0.0, 0.0), (1.0, 0.0, 0.0))
    with pytest.raises(InvalidProblem):
        LocalPlanProblem((0.0, 0.0, 0.0), (0.0, 0.0), (1.0, 0.0, 0.0), people_xy_m=np.zeros((2, 3)))
    with pytest.raises(EmptyPath):
        local_goal_on_path(np.empty((0, 2)), (0.0, 0.0), 1.0)


def test_local_goal_walks_the_lookahead_along_the_path():
    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    rng = np.random.default_rng(5)
    for _ in range(50):
        s_robot = rng.uniform(0.0, 6.0)
        look = rng.uniform(0.0, 3.0)
        # arc-length parametrisation of the same polyline, independently
        def at(s):
            s = min(s, 6.0)
            if s <= 2.0:
                return (s, 0.0, 0.0)
            if s <= 4.0:
                return (2.0, s - 2.0, math.pi / 2)
            return (2.0 - (s - 4.0), 2.0, math.pi)
        rx, ry, _ = at(s_robot)
        gx, gy, gth = local_goal_on_path(path, (rx, ry), look)
        ex, ey, eth = at(s_robot + look)
        assert (gx, gy) == pytest.approx((ex, ey), abs=1e-9)
        if s_robot + look not in (2.0, 4.0):
            assert gth == pytest.approx(eth, abs=1e-9)
    # off the path: projection on the nearest segment
    assert local_goal_on_path(path, (1.0, -0.7), 0.5)[:2] == pytest.approx((1.5, 0.0))
