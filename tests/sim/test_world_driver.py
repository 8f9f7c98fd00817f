"""sim.world_driver: the RobotWorld behind the driver seam, its physics thread and sensor interface."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from sim.robot import (
    DiffDriveBase,
    Lidar,
    LidarConfig,
    Pose2D,
    RobotWorld,
    SocialForceCrowd,
    grid_from_rectangles,
)
from sim.robot.lidar import cast_rays_grid_reference
from sim.robot.maps import CellClass
from sim.robot.world import disc_hits_cells
from sim.world_driver import WanderingCrowd, WorldDriver, build_world, free_cells_xy


def _world(people=None) -> RobotWorld:
    grid = grid_from_rectangles(10.0, 6.0, 0.05, [(6.0, 2.0, 6.5, 4.0)], wall_thickness_m=0.1)
    lidar = Lidar(LidarConfig(n_beams=91, range_max_m=8.0))
    base = DiffDriveBase(Pose2D(1.0, 3.0, 0.0))
    return RobotWorld(grid, base, lidar, np.random.default_rng(0), people=people, robot_radius_m=0.25)


def test_stepped_driver_moves_as_commanded_and_scans_match_a_ray_marching_oracle() -> None:
    drv = WorldDriver(_world(), autostart=False)
    drv.command_velocity(0.3, 0.0)
    for _ in range(40):  # 4 s: 0.6 s ramp at 0.5 m/s^2 (0.09 m) then 3.4 s at 0.3 m/s
        drv.step()
    r, true = drv.read(), drv.truth().true_pose
    assert true.x_m == pytest.approx(1.0 + 0.09 + 0.3 * 3.4, abs=1e-6) and true.y_m == pytest.approx(3.0)
    assert math.hypot(r.x_m - true.x_m, r.y_m - true.y_m) < 0.1  # read() is the localisation estimate
    assert (r.v_mps, r.w_radps) == pytest.approx((0.3, 0.0))
    s = drv.latest_scan()
    assert s.pose.x_m == pytest.approx(r.x_m)  # the scan comes with the pose estimate it goes with
    bearings = true.theta_rad + s.scan.angles_rad  # ... and was taken from the true pose
    ref = cast_rays_grid_reference(drv.world.grid, true.x_m, true.y_m, bearings, 8.0)
    ok = np.isfinite(ref)
    assert np.array_equal(ok, np.isfinite(s.scan.ranges_m))
    assert np.abs(s.scan.ranges_m[ok] - ref[ok]).max() < 2e-3
    drv.close()


def test_people_seen_are_those_within_range() -> None:
    pts = np.array([[2.0, 3.0], [4.0, 3.5], [8.5, 1.0]])
    crowd = SocialForceCrowd(pts, pts.copy(), sees_robot=False)
    drv = WorldDriver(_world(crowd), autostart=False)
    drv.step()
    seen = drv.people_seen(range_m=3.5)
    truth = drv.truth()
    d = np.hypot(*(truth.people.xy_m - [truth.pose_estimate.x_m, truth.pose_estimate.y_m]).T)
    assert sorted(seen.ids.tolist()) == sorted(truth.people.ids[d <= 3.5].tolist()) == [0, 1]
    drv.close()


def test_physics_thread_runs_faster_than_real_time_and_close_stops_it() -> None:
    drv = WorldDriver(_world(), speedup=10.0)
    drv.command_velocity(0.2, 0.0)
    t0 = time.monotonic()
    time.sleep(0.6)
    elapsed = time.monotonic() - t0
    sim_t = drv.world.time_s
    drv.close()
    assert 2.0 < sim_t <= 10.0 * elapsed + 0.2  # ~10x wall time (loose: the machine is shared)
    t_closed = drv.world.time_s
    time.sleep(0.2)
    assert drv.world.time_s == t_closed
    assert drv.world.base.target_velocity == (0.0, 0.0)
    with pytest.raises(ValueError):
        drv.command_velocity(math.nan, 0.0)


def test_build_world_from_the_real_office_map(datasets: Path) -> None:
    yaml = datasets / "maps/g4s_office/g4s_y2.yaml"
    w = build_world(yaml, Pose2D(-2.5, 6.8, 0.0), "social:4", seed=1)
    ppl = w.people_state()
    assert ppl.ids.size == 4
    assert np.all(np.hypot(*(ppl.xy_m - [-2.5, 6.8]).T) > 1.5)
    assert not any(disc_hits_cells(w.grid, x, y, 0.25, unknown_is_obstacle=True) for x, y in ppl.xy_m)
    rep = build_world(yaml, Pose2D(-2.5, 6.8, 0.0), "replay:zara01", data_dir=datasets / "pedestrians")
    assert rep.people_state().ids.size > 0
    for bad in ("crowd:3", "replay:nowhere", "social:-1"):
        with pytest.raises(ValueError):
            build_world(yaml, Pose2D(-2.5, 6.8, 0.0), bad, data_dir=datasets / "pedestrians")
    free = free_cells_xy(w.grid, 0.5, (-2.5, 6.8))
    assert len(free) > 100 and not any(disc_hits_cells(w.grid, x, y, 0.45) for x, y in free[::50])


def test_social_people_keep_walking_from_place_to_place(datasets: Path) -> None:
    """In the agent's world people do not park on their goals (they would block doors for ever)."""
    yaml = datasets / "maps" / "g4s_office" / "g4s_y2.yaml"
    w = build_world(yaml, Pose2D(-2.5, 6.8, 0.0), "social:4", seed=3)
    crowd = w.people
    assert isinstance(crowd, WanderingCrowd)
    for _ in range(1800):  # 180 s of simulated time, robot standing still
        w.step(0.0, 0.0)
    assert (crowd.goals_reached >= 2).all(), crowd.goals_reached
    # every goal handed out is a free place of the map
    assert (w.grid.classify(crowd.goals[:, 0], crowd.goals[:, 1]) == CellClass.FREE).all(), crowd.goals


def test_obstacles_close_a_room_and_the_battery_starts_where_asked(datasets: Path) -> None:
    """The hooks of ``cloudnav agent robot --obstacle / --battery`` (the Courier scenarios: a closed door, a
    robot docked low): the walls are in the world the lidar sees, the rest of the map is unchanged."""
    office = datasets / "maps" / "g4s_office" / "g4s_y2.yaml"
    walls = [(3.3, 7.6, 4.7, 7.75), (3.3, 8.65, 4.7, 8.8), (3.3, 7.6, 3.45, 8.8), (4.55, 7.6, 4.7, 8.8)]
    plain = build_world(office, Pose2D(0.5, 7.3, 0.0))
    closed = build_world(office, Pose2D(0.5, 7.3, 0.0), obstacles_m=walls)
    assert int(plain.grid.classify(4.0, 7.68)) == CellClass.FREE
    assert int(closed.grid.classify(4.0, 7.68)) == CellClass.OCCUPIED
    assert int(closed.grid.classify(4.0, 8.2)) == CellClass.FREE  # the office inside stays free
    added = closed.grid.occupied & ~plain.grid.occupied
    assert 0 < int(added.sum()) <= int(1.4 * 0.15 * 4 / 0.05**2) + 200
    d = WorldDriver(closed, autostart=False, battery_pct=15.0)
    assert d.read().battery_pct == 15.0
    with pytest.raises(ValueError, match="battery_pct"):
        WorldDriver(closed, autostart=False, battery_pct=120.0)
