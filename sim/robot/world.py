"""RobotWorld: map + differential-drive base + lidar + people + localisation, stepped at a fixed dt.

One :meth:`RobotWorld.step` (period ``dt_s``): the velocity command goes to the base, the base integrates,
the people move (replayed data at the new time, or social-force agents that see the robot's *previous*
pose and velocity), the lidar scans from the new true pose, the localisation takes the new odometry (and
the scan), and collisions are checked at the new poses. Collisions are reported, not resolved: the robot
keeps moving (metrics count them; a caller that wants a bumper can stop the base on ``collided``).

Collision geometry: the robot is a disc of ``robot_radius_m``; it hits a wall when the disc intersects an
occupied cell square (exact disc-square test, unknown cells count if ``unknown_is_obstacle``), and a person
when the centre distance is below the sum of radii.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from sim.robot.base import DiffDriveBase, Pose2D
from sim.robot.lidar import LaserScan, Lidar
from sim.robot.localisation import (
    LocalisationParams,
    OdometryCorrectedLocalisation,
    ScanMatchLocalisation,
    ScanMatchParams,
)
from sim.robot.maps import OccupancyGrid
from sim.robot.people import PedestrianReplay, PeopleState
from sim.robot.social_force import SocialForceCrowd

__all__ = ["RobotObservation", "RobotWorld", "disc_hits_cells"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def disc_hits_cells(grid: OccupancyGrid, x_m: float, y_m: float, radius_m: float,
                    unknown_is_obstacle: bool = False) -> bool:
    """True if the disc intersects any blocked cell (exact: nearest point of each cell square).

    Examples
    --------
    >>> from sim.robot.maps import grid_from_rectangles
    >>> g = grid_from_rectangles(2.0, 2.0, 0.1, [(1.5, 0.0, 2.0, 2.0)])   # cells with centre x >= 1.5
    >>> disc_hits_cells(g, 1.1, 1.0, 0.3), disc_hits_cells(g, 1.1, 1.0, 0.41)
    (False, True)
    """
    blocked = grid.blocked_mask(unknown_is_obstacle)
    gx, gy = grid.world_to_grid(x_m, y_m)
    gxf, gyf = float(gx), float(gy)
    res = grid.resolution_m
    c0 = max(math.floor((gxf - radius_m) / res), 0)
    c1 = min(math.floor((gxf + radius_m) / res), grid.shape[1] - 1)
    r0 = max(math.floor((gyf - radius_m) / res), 0)
    r1 = min(math.floor((gyf + radius_m) / res), grid.shape[0] - 1)
    if c0 > c1 or r0 > r1:
        return False
    patch = blocked[r0 : r1 + 1, c0 : c1 + 1]
    if not patch.any():
        return False
    rr, cc = np.nonzero(patch)
    rr = rr + r0
    cc = cc + c0
    nx = np.clip(gxf, cc * res, (cc + 1) * res)
    ny = np.clip(gyf, rr * res, (rr + 1) * res)
    return bool(np.any((nx - gxf) ** 2 + (ny - gyf) ** 2 < radius_m * radius_m))


@dataclass(frozen=True, eq=False)
class RobotObservation:
    """What the world reports after a step (map frame throughout).

    ``scan``, ``pose_estimate``, ``odom_pose`` and ``velocity`` are what the robot itself knows;
    ``true_pose``, ``people`` and the collision fields are ground truth for metrics.
    """

    time_s: float
    scan: LaserScan
    pose_estimate: Pose2D
    odom_pose: Pose2D
    velocity: tuple[float, float]
    true_pose: Pose2D
    people: PeopleState
    collided_wall: bool
    collided_people_ids: IntArray = field(default_factory=lambda: np.zeros(0, np.int64))
    min_person_distance_m: float = math.inf  # centre distance minus both radii (negative = overlap)

    @property
    def collided(self) -> bool:
        """Any collision this step."""
        return self.collided_wall or self.collided_people_ids.size > 0


class RobotWorld:
    """The simulated world of one ground robot.

    Parameters
    ----------
    grid : OccupancyGrid
        Static map.
    base : DiffDriveBase
        The robot's base (its pose is the truth).
    lidar : Lidar
        The 2-D lidar.
    rng : numpy.random.Generator
        Randomness for lidar noise and localisation fixes.
    people : PedestrianReplay | SocialForceCrowd | None
        Replayed or simulated people (None: nobody).
    localisation : LocalisationParams | ScanMatchParams
        :class:`~sim.robot.localisation.OdometryCorrectedLocalisation` (periodic noisy fixes of the truth)
        or, with ``ScanMatchParams``, :class:`~sim.robot.localisation.ScanMatchLocalisation` (sensors only).
    robot_radius_m : float
        Robot disc radius for collisions and for the people's robot avoidance.
    dt_s : float
        Fixed step.
    unknown_is_obstacle : bool
        Whether unknown cells count as walls for collisions.

    Examples
    --------
    >>> from sim.robot.maps import grid_from_rectangles
    >>> from sim.robot.lidar import LidarConfig
    >>> g = grid_from_rectangles(6.0, 4.0, 0.05, [], wall_thickness_m=0.2)
    >>> w = RobotWorld(g, DiffDriveBase(Pose2D(1.0, 2.0, 0.0)), Lidar(LidarConfig(n_beams=5)),
    ...                np.random.default_rng(0))
    >>> obs = w.step(0.4, 0.0)
    >>> round(obs.time_s, 6), obs.collided, obs.scan.ranges_m.shape
    (0.1, False, (5,))
    """

    def __init__(self, grid: OccupancyGrid, base: DiffDriveBase, lidar: Lidar, rng: np.random.Generator,
                 people: PedestrianReplay | SocialForceCrowd | None = None,
                 localisation: LocalisationParams | ScanMatchParams = LocalisationParams(),
                 robot_radius_m: float = 0.3,
                 dt_s: float = 0.1, unknown_is_obstacle: bool = False, t0_s: float = 0.0) -> None:
        if not dt_s > 0.0:
            raise ValueError(f"dt_s must be > 0, got {dt_s}")
        self.grid = grid
        self.base = base
        self.lidar = lidar
        self.people = people
        self.robot_radius_m = float(robot_radius_m)
        self.dt_s = float(dt_s)
        self.unknown_is_obstacle = unknown_is_obstacle
        self.rng = rng
        self.time_s = float(t0_s)
        self.localisation: OdometryCorrectedLocalisation | ScanMatchLocalisation
        if isinstance(localisation, ScanMatchParams):
            self.localisation = ScanMatchLocalisation(grid, base.pose, base.odom_pose, localisation,
                                                      mount_x_m=lidar.config.mount_x_m)
        else:
            self.localisation = OdometryCorrectedLocalisation(base.pose, base.odom_pose, localisation, rng,
                                                              t0_s)
        self.collision_count = 0

    def people_state(self) -> PeopleState:
        """People at the current time (map frame)."""
        if self.people is None:
            return PeopleState.empty()
        if isinstance(self.people, PedestrianReplay):
            return self.people.state_at(self.time_s)
        return self.people.state()

    def set_robot_pose(self, pose: Pose2D) -> None:
        """Teleport the robot; the localisation is reset to the same pose."""
        self.base.set_pose(pose)
        self.localisation.reset(pose, self.base.odom_pose, self.time_s)

    def observe(self) -> RobotObservation:
        """Observation at the current state without stepping (a fresh scan; no localisation update)."""
        people = self.people_state()
        return self._observation(people, self._scan(people))

    def _scan(self, people: PeopleState) -> LaserScan:
        return self.lidar.scan(self.grid, self.base.pose, self.rng, people_xy_m=people.xy_m,
                               people_radius_m=people.radius_m)

    def _observation(self, people: PeopleState, scan: LaserScan) -> RobotObservation:
        pose = self.base.pose
        wall = disc_hits_cells(self.grid, pose.x_m, pose.y_m, self.robot_radius_m, self.unknown_is_obstacle)
        if people.ids.size:
            gap = np.hypot(people.xy_m[:, 0] - pose.x_m, people.xy_m[:, 1] - pose.y_m) - \
                people.radius_m - self.robot_radius_m
            hit_ids = people.ids[gap < 0.0]
            min_gap = float(gap.min())
        else:
            hit_ids = np.zeros(0, np.int64)
            min_gap = math.inf
        return RobotObservation(self.time_s, scan, self.localisation.estimate, self.base.odom_pose,
                                self.base.velocity, pose, people, wall, hit_ids, min_gap)

    def step(self, v_mps: float, w_radps: float) -> RobotObservation:
        """Command the base, advance everything by ``dt_s`` and return the new observation."""
        prev_pose = self.base.pose
        v_prev, _ = self.base.velocity
        self.base.command(v_mps, w_radps)
        self.base.step(self.dt_s)
        self.time_s += self.dt_s
        if isinstance(self.people, SocialForceCrowd):
            rv = np.array([v_prev * math.cos(prev_pose.theta_rad), v_prev * math.sin(prev_pose.theta_rad)])
            self.people.step(self.dt_s, robot_xy=np.array([prev_pose.x_m, prev_pose.y_m]), robot_vel=rv,
                             robot_radius_m=self.robot_radius_m)
        people = self.people_state()
        scan = self._scan(people)
        self.localisation.update(self.time_s, self.base.odom_pose, self.base.pose, scan.ranges_m,
                                 scan.angles_rad)
        obs = self._observation(people, scan)
        if obs.collided:
            self.collision_count += 1
        return obs
