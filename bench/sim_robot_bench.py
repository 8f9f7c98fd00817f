"""Benchmark of sim/robot hot paths against their plain reference implementations (ratios side by side).

Run: ``.venv/bin/python bench/sim_robot_bench.py`` from the project root. Not a test: timings vary.
"""

from __future__ import annotations

import math
import time

import numpy as np

from app.resources import default_datasets_dir
from sim.robot.base import DiffDriveBase, Pose2D
from sim.robot.lidar import Lidar, cast_rays_grid, cast_rays_grid_reference
from sim.robot.localisation import ScanMatchParams
from sim.robot.maps import load_map
from sim.robot.social_force import (
    SocialForceCrowd,
    SocialForceParams,
    circle_crossing,
    social_forces,
    social_forces_reference,
)
from sim.robot.world import RobotWorld

DATA = default_datasets_dir()


def _time(fn, repeat: int) -> float:
    fn()  # warm-up (numba compile)
    t = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - t) / repeat


def bench_lidar() -> None:
    print("lidar: 541 beams, 270 deg, 30 m; numba grid traversal vs ray marching (1 mm steps)")
    for folder, name in (("g4s_office", "g4s_y2.yaml"), ("mit_csail", "csail.yaml"),
                         ("willow_garage", "willow-2010-02-18-0.10_walls.yaml")):
        grid = load_map(DATA / "maps" / folder / name)
        rows, cols = np.nonzero(grid.free & (grid.distance_to_occupied_m > 0.5))
        rng = np.random.default_rng(0)
        poses = []
        for _ in range(20):
            i = rng.integers(rows.size)
            x, y = grid.cell_to_world(rows[i], cols[i])
            poses.append(Pose2D(float(x), float(y), rng.uniform(-math.pi, math.pi)))
        lidar = Lidar()
        bearings = lidar.angles_rad

        def fast(grid=grid, poses=poses, bearings=bearings):
            for p in poses:
                cast_rays_grid(grid, p.x_m, p.y_m, p.theta_rad + bearings, 30.0)

        def slow(grid=grid, poses=poses[:2], bearings=bearings):
            for p in poses:
                cast_rays_grid_reference(grid, p.x_m, p.y_m, p.theta_rad + bearings, 30.0)

        t_fast = _time(fast, 10) / len(poses)
        t_slow = _time(slow, 1) / 2
        t_scan = _time(lambda grid=grid, p=poses[0], lidar=lidar, rng=rng: lidar.scan(grid, p, rng), 200)
        print(f"  {folder:14s} res {grid.resolution_m:.2f} m: traversal {t_fast * 1e3:7.3f} ms/scan, "
              f"full scan() {t_scan * 1e3:6.3f} ms, reference {t_slow * 1e3:8.1f} ms/scan, "
              f"ratio {t_slow / t_fast:7.0f}x")


def bench_social_force() -> None:
    print("social force: vectorised forces vs per-pair loop")
    p = SocialForceParams()
    for n in (10, 30, 100):
        rng = np.random.default_rng(1)
        pos = rng.uniform(-5, 5, (n, 2))
        vel = rng.uniform(-1, 1, (n, 2))
        e = vel / np.linalg.norm(vel, axis=1)[:, None]
        v0 = np.full(n, 1.34)
        radii = np.full(n, 0.25)
        t_v = _time(lambda pos=pos, vel=vel, e=e, v0=v0, radii=radii:
                    social_forces(pos, vel, e, v0, radii, p), 50)
        t_r = _time(lambda pos=pos, vel=vel, e=e, v0=v0, radii=radii:
                    social_forces_reference(pos, vel, e, v0, radii, p), 2)
        print(f"  N = {n:3d}: vectorised {t_v * 1e3:7.3f} ms, loop {t_r * 1e3:8.2f} ms, "
              f"ratio {t_r / t_v:6.0f}x")


def bench_world() -> None:
    grid = load_map(DATA / "maps" / "g4s_office" / "g4s_y2.yaml")
    starts, goals = circle_crossing(10, 3.0, np.random.default_rng(2), centre_m=(8.0, 9.0))
    crowd = SocialForceCrowd(starts, goals, grid=grid)
    world = RobotWorld(grid, DiffDriveBase(Pose2D(8.0, 9.0, 0.0)), Lidar(), np.random.default_rng(3),
                       people=crowd)
    t = _time(lambda: world.step(0.2, 0.1), 100)
    print(f"world step (g4s map, 10 social-force people, 541-beam scan, dt 0.1 s): {t * 1e3:.2f} ms "
          f"= {0.1 / t:.0f}x real time")
    world_sm = RobotWorld(grid, DiffDriveBase(Pose2D(8.0, 9.0, 0.0)), Lidar(), np.random.default_rng(3),
                          localisation=ScanMatchParams())
    t_sm = _time(lambda: world_sm.step(0.2, 0.1), 50)
    print(f"world step with scan-matching localisation (no people): {t_sm * 1e3:.2f} ms "
          f"= {0.1 / t_sm:.0f}x real time")


if __name__ == "__main__":
    bench_lidar()
    bench_social_force()
    bench_world()
