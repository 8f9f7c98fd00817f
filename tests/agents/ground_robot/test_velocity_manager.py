"""Velocity manager and waypoint follower (pure)."""

import math

import pytest

from agents.ground_robot.velocity_manager import StopReason, VelocityManagerConfig, VelocitySource, arbitrate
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
