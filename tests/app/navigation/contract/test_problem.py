"""The planning problem (app.navigation.contract.problem): its frame, validation, frozen grid, endpoints.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.navigation.contract import (
    PlanningProblem,
    check_endpoints,
)
from app.navigation.exceptions import GoalBlocked, InvalidParameter, OutsideMap, StartBlocked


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
