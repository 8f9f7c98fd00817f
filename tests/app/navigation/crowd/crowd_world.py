"""A small closed-loop world for the planner tests and bench: a map, social-force people, a lidar and a
robot that follows the path handed out (kinematically, at a fixed speed). Not a test module."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.ndimage import label

from app.navigation.crowd.occupancy import SearchSpace
from sim.robot.base import Pose2D
from sim.robot.lidar import Lidar, LidarConfig
from sim.robot.maps import OccupancyGrid
from sim.robot.social_force import SocialForceCrowd


def free_points(grid: OccupancyGrid, clearance_m: float, n: int, rng: np.random.Generator,
                component_of: tuple[float, float] | None = None) -> np.ndarray:
    """n random map-frame points with static clearance >= clearance_m, in the largest free region."""
    del component_of
    s = SearchSpace.from_map(grid, 0.0)
    ok = s.static_clearance_m >= clearance_m
    lab, _ = label(ok)
    sizes = np.bincount(lab.ravel())
    sizes[0] = 0
    ok &= lab == int(sizes.argmax())  # the largest connected free region
    ii, jj = np.nonzero(ok)
    k = rng.choice(len(ii), size=n, replace=len(ii) < n)
    return s.cells_to_world(ii[k], jj[k])


@dataclass
class CrowdWorld:
    grid: OccupancyGrid
    robot_xy: np.ndarray
    n_people: int
    rng: np.random.Generator
    anchor: tuple[float, float]
    speed_mps: float = 0.5
    lidar: Lidar = field(default_factory=lambda: Lidar(LidarConfig(n_beams=271, range_max_m=5.5)))
    crowd: Any = None
    heading: float = 0.0

    def __post_init__(self) -> None:
        starts = free_points(self.grid, 0.5, self.n_people, self.rng, self.anchor)
        far = np.hypot(*(starts - self.robot_xy).T) > 1.5  # nobody starts on the robot
        starts = starts[far]
        goals = free_points(self.grid, 0.5, len(starts), self.rng, self.anchor)
        self.crowd = SocialForceCrowd(starts, goals, grid=self.grid, rng=self.rng, sees_robot=True)

    def people(self, range_m: float = 5.5) -> np.ndarray:
        """People the robot detects: within the laser range."""
        p = self.crowd.positions_m
        return p[np.hypot(*(p - self.robot_xy).T) <= range_m]

    def scan_points(self) -> np.ndarray:
        pose = Pose2D(float(self.robot_xy[0]), float(self.robot_xy[1]), self.heading)
        sc = self.lidar.scan(self.grid, pose, self.rng, self.crowd.positions_m, self.crowd.radii)
        return sc.points_world()

    def advance(self, path: np.ndarray, dt_s: float) -> None:
        """People walk dt_s (new goals on arrival); the robot moves speed*dt along the path."""
        if self.crowd.arrived.any():
            g = self.crowd.goals.copy()
            idx = np.nonzero(self.crowd.arrived)[0]
            g[idx] = free_points(self.grid, 0.5, len(idx), self.rng, self.anchor)
            self.crowd.goals = g
            self.crowd.arrived[idx] = False
        vel = np.zeros(2)
        if len(path) >= 2:
            seg = np.hypot(*np.diff(path, axis=0).T)
            s = np.concatenate([[0.0], np.cumsum(seg)])
            d = min(self.speed_mps * dt_s, float(s[-1]))
            new = np.array([np.interp(d, s, path[:, 0]), np.interp(d, s, path[:, 1])])
            vel = (new - self.robot_xy) / dt_s
            if np.hypot(*vel) > 1e-9:
                self.heading = math.atan2(vel[1], vel[0])
            self.robot_xy = new
        self.crowd.step(dt_s, self.robot_xy, vel, 0.3)
