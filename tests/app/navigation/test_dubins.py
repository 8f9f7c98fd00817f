"""Dubins curves against OMPL's DubinsStateSpace and against their own sampled geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.navigation.contract import PlanningProblem
from app.navigation.dubins import WORDS, dubins_shortest, dubins_word, smooth_path

ob = pytest.importorskip("ompl.base")


def ompl_distance(space: object, q0: np.ndarray, q1: np.ndarray) -> float:
    a = space.allocState()  # type: ignore[attr-defined]
    b = space.allocState()  # type: ignore[attr-defined]
    a.setX(float(q0[0]))
    a.setY(float(q0[1]))
    a.setYaw(float(q0[2]))
    b.setX(float(q1[0]))
    b.setY(float(q1[1]))
    b.setYaw(float(q1[2]))
    return float(space.distance(a, b))  # type: ignore[attr-defined]  (states owned by Python: no freeState)


@pytest.mark.parametrize("radius", [0.5, 2.0, 10.0])
def test_shortest_length_equals_ompl(radius: float) -> None:
    rng = np.random.default_rng(int(radius * 10))
    space = ob.DubinsStateSpace(radius)
    seen_words = set()
    for _ in range(400):
        q0 = np.array([*rng.uniform(-20, 20, 2), rng.uniform(-math.pi, math.pi)])
        # mix far and near goals (near goals exercise RLR / LRL)
        spread = 20.0 if rng.random() < 0.5 else 2.0 * radius
        q1 = np.array([*(q0[:2] + rng.uniform(-spread, spread, 2)), rng.uniform(-math.pi, math.pi)])
        p = dubins_shortest(tuple(q0), tuple(q1), radius)
        seen_words.add(p.word)
        assert p.length_m == pytest.approx(ompl_distance(space, q0, q1), abs=1e-6, rel=1e-9)
    assert len(seen_words) >= 5


def test_every_word_reaches_the_goal_pose() -> None:
    """Integrating (4.12)-(4.14) along each word's segments lands on the goal pose, with the sampled
    polyline length matching the analytic length."""
    rng = np.random.default_rng(5)
    found = dict.fromkeys(WORDS, 0)
    for _ in range(120):
        q0 = (0.0, 0.0, rng.uniform(-math.pi, math.pi))
        q1 = (*rng.uniform(-4, 4, 2), rng.uniform(-math.pi, math.pi))
        for w in WORDS:
            p = dubins_word(w, q0, q1, 1.3)
            if p is None:
                continue
            found[w] += 1
            poses = p.sample(0.03)
            assert poses[-1, 0] == pytest.approx(q1[0], abs=1e-9)
            assert poses[-1, 1] == pytest.approx(q1[1], abs=1e-9)
            dth = (poses[-1, 2] - q1[2] + math.pi) % (2 * math.pi) - math.pi
            assert abs(dth) < 1e-9
            chord = np.hypot(*np.diff(poses[:, :2], axis=0).T).sum()
            assert chord == pytest.approx(p.length_m, rel=1e-4)
    assert all(n > 0 for n in found.values()), found


def test_smoothing_reports_collisions() -> None:
    """An L-shaped corridor: a tight radius stays inside, a wide one cuts the inner corner."""
    risk = np.full((30, 30), -1.0)
    risk[3:5, 2:27] = 0.0  # horizontal corridor, 2 cells wide (rows 3-4), centre line y = 26 m
    risk[3:28, 25:27] = 0.0  # vertical corridor, 2 cells wide (cols 25-26), centre line x = 26 m
    p = PlanningProblem(risk, 1.0, (3, 3), (27, 25))
    wps = p.frame.cells_to_local_xy(np.array([[3.5, 3.0], [3.5, 25.5], [27.0, 25.5]]))
    tight = smooth_path(p, wps, radius_m=0.3)
    wide = smooth_path(p, wps, radius_m=6.0)
    assert tight.clear and not wide.clear
    assert tight.length_m >= np.hypot(*np.diff(wps, axis=0).T).sum() - 2 * 0.3


def test_riskastar_attaches_dubins_smoothing() -> None:
    from app.navigation.riskastar import riskastar

    risk = np.zeros((40, 40))
    risk[5:35, 20] = -1.0
    p = PlanningProblem(risk, 5.0, (20, 2), (20, 37), turn_radius_m=4.0)
    r = riskastar(p)
    sm = r.extras["dubins"]
    assert r.extras["dubins_length_m"] == pytest.approx(sm.length_m)
    assert sm.length_m >= r.length_m * (1 - 1e-9)  # a curvature-bounded path is never shorter
    assert np.allclose(sm.poses[0, :2], r.waypoints_local_m[0]) and np.allclose(sm.poses[-1, :2],
                                                                               r.waypoints_local_m[-1])
    assert isinstance(r.extras["dubins_clear"], bool)
