"""Velocity manager and waypoint follower (pure)."""

import math

import numpy as np
import pytest

from agents.ground_robot.velocity_manager import (
    StopReason,
    VelocityManagerConfig,
    VelocitySource,
    arbitrate,
    limit_blind_reverse,
    nearest_map_obstacle_behind_m,
    nearest_obstacle_ahead_m,
    nearest_obstacle_behind_m,
    rear_blind_half_angle_rad,
)
from agents.ground_robot.waypoints import FollowerLimits, follow
from protocol import LinkState


@pytest.mark.parametrize(
    ("link", "reason"),
    [(LinkState.DEGRADED, StopReason.LINK_DEGRADED), (LinkState.DISCONNECTED, StopReason.LINK_LOST)],
)
def test_bad_link_stops_every_source(link, reason):
    for src in (VelocitySource.TELEOP, VelocitySource.LOCAL_PLANNER, VelocitySource.DOCKING):
        d = arbitrate(src, 0.3, 0.2, link, None)
        assert (d.v_mps, d.w_radps, d.stop_reason) == (0.0, 0.0, reason)


def test_degraded_can_be_allowed_and_obstacle_stops_forward_motion_only():
    cfg = VelocityManagerConfig(stop_on_degraded_link=False, stop_distance_m=0.3)
    assert arbitrate(VelocitySource.TELEOP, 0.3, 0.0, LinkState.DEGRADED, None, cfg).v_mps == 0.3
    d = arbitrate(VelocitySource.TELEOP, 0.3, 0.2, LinkState.CONNECTED, 0.2, cfg)
    assert (d.v_mps, d.w_radps, d.stop_reason) == (0.0, 0.2, StopReason.OBSTACLE)
    assert arbitrate(VelocitySource.TELEOP, -0.1, 0.0, LinkState.CONNECTED, 0.2, cfg).v_mps == -0.1


def test_obstacle_behind_stops_reverse_motion_only_and_never_the_turn_or_docking():
    cfg = VelocityManagerConfig(stop_distance_m=0.3)
    c = LinkState.CONNECTED
    for src in (VelocitySource.TELEOP, VelocitySource.LOCAL_PLANNER):
        d = arbitrate(src, -0.2, 0.4, c, 5.0, cfg, nearest_behind_m=0.29)
        assert (d.v_mps, d.w_radps, d.stop_reason) == (0.0, 0.4, StopReason.OBSTACLE)
    assert arbitrate(VelocitySource.TELEOP, -0.2, 0.0, c, 5.0, cfg, nearest_behind_m=0.31).v_mps == -0.2
    assert arbitrate(VelocitySource.TELEOP, 0.2, 0.0, c, 5.0, cfg, nearest_behind_m=0.05).v_mps == 0.2
    assert arbitrate(VelocitySource.TELEOP, 0.0, 0.5, c, 0.0, cfg, nearest_behind_m=0.0).w_radps == 0.5
    assert arbitrate(VelocitySource.DOCKING, -0.1, 0.0, c, 5.0, cfg, nearest_behind_m=0.05).v_mps == -0.1


def _scan_270(wall_x_m: float) -> tuple[np.ndarray, np.ndarray]:
    """A 270 deg, 541-beam scan from the origin, heading +x, of an infinite wall x = wall_x_m < 0 behind."""
    a = np.linspace(-0.75 * math.pi, 0.75 * math.pi, 541)
    with np.errstate(divide="ignore"):
        r = np.where(np.cos(a) < -1e-9, wall_x_m / np.cos(a), np.inf)
    return r, a


def test_a_wall_in_the_blind_sector_is_seen_on_the_static_map_closer_than_by_the_scan():
    r, a = _scan_270(-0.6)  # a wall 0.6 m behind the centre, robot radius 0.25 m: clearance 0.35 m
    assert math.degrees(rear_blind_half_angle_rad(a)) == pytest.approx(45.0)
    assert nearest_obstacle_ahead_m(r, a, 0.25) is None
    # the scan sees the wall only at +-135 deg: 0.6 / cos 45 = 0.849 m, an over-estimate of 0.25 m
    assert nearest_obstacle_behind_m(r, a, 0.25) == pytest.approx(0.6 / math.cos(math.pi / 4) - 0.25)
    wall = np.stack([np.full(81, -0.6), np.linspace(-2.0, 2.0, 81)], axis=1)
    assert nearest_map_obstacle_behind_m(wall, (0.0, 0.0, 0.0), 0.25, math.pi / 4) == pytest.approx(0.35)
    # the same wall ahead of a robot turned round is not behind it
    assert nearest_map_obstacle_behind_m(wall, (0.0, 0.0, math.pi), 0.25, math.pi / 4) is None
    # localised 0.5 m closer, the wall 0.1 m from the centre: inside the disc, -0.15 m
    assert nearest_map_obstacle_behind_m(wall, (-0.5, 0.3, 0.0), 0.25, math.pi / 4) == pytest.approx(-0.15)
    assert nearest_map_obstacle_behind_m(wall, (3.0, 0.0, 0.0), 0.25, math.pi / 4, range_m=3.0) is None


def test_blind_reverse_is_capped_in_speed_and_distance_per_run():
    cfg = VelocityManagerConfig(blind_reverse_max_mps=0.1, blind_reverse_max_m=0.2)
    assert limit_blind_reverse(-0.4, 0.0, cfg) == -0.1
    assert limit_blind_reverse(-0.05, 0.19, cfg) == -0.05
    assert limit_blind_reverse(-0.05, 0.2, cfg) == 0.0
    assert limit_blind_reverse(0.3, 10.0, cfg) == 0.3 and limit_blind_reverse(0.0, 10.0, cfg) == 0.0


def test_follower_reaches_goals_from_many_headings_within_limits():
    lim = FollowerLimits()
    for start_heading in [k * math.pi / 4 for k in range(8)]:
        x, y, th = 0.0, 0.0, start_heading
        for _ in range(2000):
            v, w, arrived = follow(x, y, th, 3.0, 2.0, lim)
            assert abs(v) <= lim.v_max_mps + 1e-12 and abs(w) <= lim.w_max_radps + 1e-12
            if arrived:
                break
            dt = 0.05
            x += v * math.cos(th) * dt
            y += v * math.sin(th) * dt
            th += w * dt
        assert arrived, f"did not arrive from heading {start_heading:.2f}"
        assert math.hypot(3.0 - x, 2.0 - y) < lim.arrive_m
