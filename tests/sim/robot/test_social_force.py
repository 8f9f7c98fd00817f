"""Social-force crowd: vectorised forces vs the per-pair loop, goals reached, no collisions, walls, robot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.robot.maps import CellClass, grid_from_rectangles
from sim.robot.social_force import (
    SocialForceCrowd,
    SocialForceParams,
    WallField,
    circle_crossing,
    social_forces,
    social_forces_reference,
)


def _min_pair_distance(pos):
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    d[np.diag_indices(len(pos))] = np.inf
    return d.min()


def test_vectorised_forces_equal_the_plain_loop():
    rng = np.random.default_rng(8)
    p = SocialForceParams()
    for n in (2, 5, 9):
        pos = rng.uniform(-2, 2, (n, 2))
        vel = rng.uniform(-1.3, 1.3, (n, 2))
        vel[0] = 0.0  # a standing person: zero-length ellipse
        ang = rng.uniform(-math.pi, math.pi, n)
        e = np.stack([np.cos(ang), np.sin(ang)], 1)
        v0 = rng.uniform(0.8, 1.5, n)
        radii = rng.uniform(0.2, 0.3, n)
        assert social_forces(pos, vel, e, v0, radii, p) == pytest.approx(
            social_forces_reference(pos, vel, e, v0, radii, p), rel=1e-10, abs=1e-10)


def test_potential_gradient_matches_finite_differences():
    """The analytic HM eq. 4 gradient equals a central difference of V(b(r)) (alone pair, no body contact)."""
    p = SocialForceParams(c_outside=1.0)
    v_b = np.array([0.7, -0.4])

    def potential(ra):
        r = ra - np.zeros(2)
        s = np.linalg.norm(v_b) * p.dt_pred_s
        e = v_b / np.linalg.norm(v_b)
        b = 0.5 * math.sqrt((np.linalg.norm(r) + np.linalg.norm(r - s * e)) ** 2 - s * s)
        return p.V0_m2ps2 * math.exp(-max(b - 0.5, 0.0) / p.sigma_m)

    for ra in (np.array([1.5, 0.8]), np.array([-0.9, 1.7]), np.array([2.5, -2.0])):
        h = 1e-6
        grad = np.array([(potential(ra + np.array([h, 0])) - potential(ra - np.array([h, 0]))) / (2 * h),
                         (potential(ra + np.array([0, h])) - potential(ra - np.array([0, h]))) / (2 * h)])
        pos = np.stack([ra, np.zeros(2)])
        vel = np.stack([np.zeros(2), v_b])
        f = social_forces(pos, vel, np.zeros((2, 2)), np.zeros(2), np.full(2, 0.25), p)
        assert f[0] == pytest.approx(-grad, rel=1e-5, abs=1e-8)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_circle_crossing_people_reach_their_antipodes_on_an_empty_map(seed):
    starts, goals = circle_crossing(6, 4.0, np.random.default_rng(seed))
    crowd = SocialForceCrowd(starts, goals)
    min_d = np.inf
    for _ in range(600):
        crowd.step(0.1)
        min_d = min(min_d, _min_pair_distance(crowd.pos))
        if crowd.arrived.all():
            break
    assert crowd.arrived.all()
    for _ in range(50):  # let them settle (a neighbour standing 0.6 m away may keep one slightly off)
        crowd.step(0.1)
    assert np.median(np.linalg.norm(crowd.pos - goals, axis=1)) < 0.05
    assert min_d > 2 * 0.25  # bodies never overlapped


@pytest.mark.parametrize(("lateral_m", "noise"), [(0.05, 0.0), (0.3, 0.0), (0.0, 0.1)])
def test_two_people_walking_at_each_other_do_not_collide(lateral_m, noise):
    p = SocialForceParams(noise_std_mps2=noise)
    starts = np.array([[-5.0, 0.0], [5.0, lateral_m]])
    crowd = SocialForceCrowd(starts, starts[::-1].copy(), p, rng=np.random.default_rng(3))
    min_d = np.inf
    for _ in range(300):
        crowd.step(0.1)
        min_d = min(min_d, float(np.linalg.norm(crowd.pos[0] - crowd.pos[1])))
    assert crowd.arrived.all()
    assert min_d > 2 * p.radius_m


def test_robot_is_avoided_only_when_visible():
    robot = np.array([0.0, 0.0])
    dists = {}
    for sees in (True, False):
        crowd = SocialForceCrowd(np.array([[-4.0, 0.02]]), np.array([[4.0, 0.02]]), sees_robot=sees)
        d = np.inf
        for _ in range(200):
            crowd.step(0.1, robot_xy=robot, robot_vel=np.zeros(2), robot_radius_m=0.3)
            d = min(d, float(np.linalg.norm(crowd.pos[0] - robot)))
        assert crowd.arrived[0]
        dists[sees] = d
    assert dists[True] > 0.25 + 0.3
    assert dists[False] < 0.1  # invisible robot: walked straight through it (0.13 m per step)


def test_walls_are_avoided_in_a_corridor():
    # 12 x 3 m room with 0.3 m walls and a pillar just off the walking line (a pillar dead ahead is the
    # social-force model's known local minimum: without route choice people stop in front of it)
    grid = grid_from_rectangles(12.0, 3.0, 0.05, [(5.8, 1.7, 6.2, 2.1)], wall_thickness_m=0.3)
    crowd = SocialForceCrowd(np.array([[1.0, 1.5], [11.0, 1.0]]), np.array([[11.0, 1.5], [1.0, 1.0]]),
                             grid=grid)
    wf = WallField(grid)
    closest = np.inf
    for _ in range(400):
        crowd.step(0.1)
        d, _ = wf.query(crowd.pos)
        closest = min(closest, float(d.min()))
        assert np.all(grid.classify(crowd.pos[:, 0], crowd.pos[:, 1]) == CellClass.FREE)
    assert crowd.arrived.all()
    assert closest > 0.1  # the body (0.25 m) may touch, the centre stays well out of the wall


def test_wall_field_distance_matches_brute_force():
    grid = grid_from_rectangles(4.0, 4.0, 0.1, [(1.0, 1.0, 1.5, 3.0)])
    wf = WallField(grid)
    pts = np.random.default_rng(1).uniform(0, 4, (200, 2))
    d, _ = wf.query(pts)
    rows, cols = np.nonzero(grid.occupied)
    cx, cy = grid.cell_to_world(rows, cols)
    brute = np.min(np.hypot(pts[:, 0, None] - cx, pts[:, 1, None] - cy), axis=1) - 0.05
    assert d == pytest.approx(np.maximum(brute, 0.0), abs=1e-9)


def test_circle_crossing_geometry():
    s, g = circle_crossing(12, 5.0, np.random.default_rng(4), centre_m=(2.0, -1.0), jitter_m=0.5)
    c = np.array([2.0, -1.0])
    assert np.allclose(s - c, -(g - c))
    r = np.linalg.norm(s - c, axis=1)
    assert np.all(np.abs(r - 5.0) <= 0.5 * math.sqrt(2) * 0.5 + 1e-9)
    assert _min_pair_distance(s) >= 0.6 - 1e-9 and _min_pair_distance(g) >= 0.6 - 1e-9
    s2, _ = circle_crossing(12, 5.0, np.random.default_rng(4), centre_m=(2.0, -1.0))
    assert np.array_equal(s, s2)
    with pytest.raises(RuntimeError):
        circle_crossing(40, 0.5, np.random.default_rng(0), max_tries=50)
