"""The simulated world of a ground robot behind the agent's driver seam, stepped by its own physics thread.

:class:`WorldDriver` owns a :class:`sim.robot.RobotWorld` (map, base, lidar, people, localisation) and
steps it every ``world.dt_s / speedup`` seconds of wall time with the latest velocity command. It offers
what ``agents.ground_robot.driver.BaseDriver`` asks for (``command_velocity``, ``read``, ``close``) and
the sensor interface of the agent (``latest_scan``, ``people_seen``). The structural types are
repeated here because the simulator never imports the agents (import-linter contract).

:func:`build_world` makes the world the CLI asks for: a ROS map yaml, people ``none``,
``replay:<scene>`` (ETH/UCY, placed in the map by a rigid transform) or ``social:<n>`` (social-force
people walking between random free places, reacting to the robot).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt, label

from sim.robot.base import DiffDriveBase, DiffDriveLimits, Pose2D
from sim.robot.lidar import LaserScan, Lidar, LidarConfig
from sim.robot.maps import CellClass, OccupancyGrid, load_map, with_obstacles
from sim.robot.people import PedestrianReplay, PeopleState, RigidTransform2D, load_pedestrians
from sim.robot.social_force import SocialForceCrowd
from sim.robot.world import RobotObservation, RobotWorld

__all__ = [
    "REPLAY_SCENES",
    "ScanReading",
    "SimReading",
    "WanderingCrowd",
    "WorldDriver",
    "build_world",
    "free_cells_xy",
]

FloatArray = NDArray[np.float64]

#: Replay scene -> file under the pedestrians folder. The UCY scenes are carried (``data/pedestrians``);
#: the ETH ones (no licence stated by their authors) are read from a copy of your own at these paths.
REPLAY_SCENES: dict[str, str] = {
    "zara01": "ucy/crowds_zara01.txt",
    "zara02": "ucy/crowds_zara02.txt",
    "zara03": "ucy/crowds_zara03.txt",
    "students003": "ucy/students003.txt",
    "students001": "ucy/students001.txt",
    "hotel": "eth_ucy/biwi_hotel.txt",
    "eth": "ewap_original/seq_eth/obsmat.txt",  # ETH's time-step pitfall: not eth_ucy/biwi_eth.txt
}


@dataclass(frozen=True)
class SimReading:
    """Matches ``agents.ground_robot.driver.BaseReading`` (structural)."""

    x_m: float
    y_m: float
    theta_rad: float
    v_mps: float
    w_radps: float
    battery_pct: float


@dataclass(frozen=True, eq=False)
class ScanReading:
    """The latest scan with the pose estimate it was taken at (map frame)."""

    t_s: float
    pose: Pose2D
    scan: LaserScan


class WorldDriver:
    """A :class:`RobotWorld` stepped in a physics thread; the robot's driver and sensors.

    Parameters
    ----------
    world : RobotWorld
    speedup : float
        World seconds per wall second (1.0: real time).
    battery_drain_pct_per_h : float
        Battery drain while moving.
    battery_pct : float
        The battery at start (%, 0-100; ``cloudnav agent robot --battery``: a robot docked low).
    autostart : bool
        Start the physics thread at once (False: call :meth:`step` yourself, e.g. in tests).
    """

    def __init__(self, world: RobotWorld, speedup: float = 1.0, battery_drain_pct_per_h: float = 20.0,
                 autostart: bool = True, battery_pct: float = 100.0) -> None:
        if not speedup > 0.0:
            raise ValueError(f"speedup must be > 0, got {speedup}")
        if not 0.0 <= battery_pct <= 100.0:
            raise ValueError(f"battery_pct must be in [0, 100], got {battery_pct}")
        self.world = world
        self.speedup = float(speedup)
        self._lock = threading.Lock()
        self._cmd = (0.0, 0.0)
        self._battery = float(battery_pct)
        self._drain_per_s = battery_drain_pct_per_h / 3600.0
        self._obs: RobotObservation = world.observe()
        self.collisions = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if autostart:
            self.start()

    def start(self) -> None:
        """Start the physics thread."""
        self._thread = threading.Thread(target=self._run, name="sim-world", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        period = self.world.dt_s / self.speedup
        next_t = time.monotonic()
        while not self._stop.is_set():
            self.step()
            next_t += period
            delay = next_t - time.monotonic()
            if delay < -10 * period:  # fell far behind (a slow machine): do not try to catch up
                next_t = time.monotonic()
            self._stop.wait(max(0.0, delay))

    def step(self) -> RobotObservation:
        """Advance the world by one ``dt_s`` with the current command."""
        with self._lock:
            v, w = self._cmd
        obs = self.world.step(v, w)
        with self._lock:
            self._obs = obs
            self.collisions += int(obs.collided)
            if obs.velocity != (0.0, 0.0):
                self._battery = max(0.0, self._battery - self._drain_per_s * self.world.dt_s)
        return obs

    # ------------------------------------------------------------- driver seam
    def command_velocity(self, v_mps: float, w_radps: float) -> None:
        """Set the velocity command (the base clamps it and applies its acceleration limits)."""
        if not (math.isfinite(v_mps) and math.isfinite(w_radps)):
            raise ValueError(f"velocity command must be finite, got ({v_mps}, {w_radps})")
        with self._lock:
            self._cmd = (float(v_mps), float(w_radps))

    def read(self) -> SimReading:
        """Pose estimate (localisation) and velocity."""
        with self._lock:
            o = self._obs
            battery = self._battery
        p = o.pose_estimate
        return SimReading(p.x_m, p.y_m, p.theta_rad, o.velocity[0], o.velocity[1], battery)

    def close(self) -> None:
        """Stop the base and the physics thread."""
        self.command_velocity(0.0, 0.0)
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        with self._lock:
            self.world.base.command(0.0, 0.0)

    def set_pose_estimate(self, x_m: float, y_m: float, theta_rad: float) -> None:
        """Re-initialise the localisation at this pose (the truth stays: an operator's *initial pose*)."""
        w = self.world
        with self._lock:
            w.localisation.reset(Pose2D(float(x_m), float(y_m), float(theta_rad)), w.base.odom_pose, w.time_s)
            o = self._obs
            self._obs = RobotObservation(o.time_s, o.scan, w.localisation.estimate, o.odom_pose, o.velocity,
                                         o.true_pose, o.people, o.collided_wall, o.collided_people_ids,
                                         o.min_person_distance_m)

    # ---------------------------------------------------------------- sensors
    def latest_scan(self) -> ScanReading:
        """The last scan and the pose estimate it goes with."""
        with self._lock:
            o = self._obs
        return ScanReading(o.time_s, o.pose_estimate, o.scan)

    def people_seen(self, range_m: float = 5.5) -> PeopleState:
        """People within ``range_m`` of the robot (a perfect tracker within the sensor range)."""
        with self._lock:
            o = self._obs
        p = o.people
        if p.ids.size == 0:
            return p
        est = o.pose_estimate
        near = np.hypot(p.xy_m[:, 0] - est.x_m, p.xy_m[:, 1] - est.y_m) <= range_m
        return PeopleState(p.ids[near], p.xy_m[near], p.vel_mps[near], p.radius_m[near])

    def truth(self) -> RobotObservation:
        """The last observation with the ground truth (for tests and metrics)."""
        with self._lock:
            return self._obs


def free_cells_xy(grid: OccupancyGrid, clearance_m: float, component_of: tuple[float, float] | None = None
                  ) -> FloatArray:
    """Map-frame centres of free cells with at least ``clearance_m`` to any non-free cell, in the
    connected free region of ``component_of`` (or the largest one)."""
    blocked = grid.occupied | ~grid.free
    dist = distance_transform_edt(~blocked) * grid.resolution_m
    ok = dist >= clearance_m
    lab, _ = label(ok)
    if component_of is not None:
        c, r = grid.world_to_grid(*component_of)
        pick = int(lab[int(float(r) / grid.resolution_m), int(float(c) / grid.resolution_m)])
    else:
        sizes = np.bincount(lab.ravel())
        sizes[0] = 0
        pick = int(sizes.argmax())
    rows, cols = np.nonzero(lab == pick) if pick else (np.zeros(0, int), np.zeros(0, int))
    x, y = grid.cell_to_world(rows, cols)
    return np.stack([np.asarray(x, float), np.asarray(y, float)], axis=1)


class WanderingCrowd(SocialForceCrowd):
    """Social-force people who walk on from place to place for as long as the simulation runs (people who
    stood on their goals for ever would end up parked in doorways).

    Social-force pedestrians walk straight at their goal (they plan no route), so each new goal is a free
    place in plain sight — every point of the straight line to it free — within ``reach_m``; a person who has
    not come closer to the goal for ``stuck_s`` is given another one.
    """

    def __init__(self, positions_m: np.ndarray, goals_m: np.ndarray, places_m: np.ndarray, *,
                 grid: OccupancyGrid, rng: np.random.Generator, sees_robot: bool = True,
                 reach_m: float = 8.0, stuck_s: float = 8.0) -> None:
        super().__init__(positions_m, goals_m, grid=grid, rng=rng, sees_robot=sees_robot)
        self._grid = grid
        self._places = np.asarray(places_m, dtype=float)
        self._rng = rng
        self._reach_m = reach_m
        self._stuck_s = stuck_s
        n = len(self._places)
        self.goals_reached = np.zeros(len(positions_m), dtype=int)
        self._best = np.full(len(positions_m), np.inf)
        self._since = np.zeros(len(positions_m))
        goals = self.goals.copy()
        for i in range(len(goals)):
            goals[i] = self._pick(self.pos[i]) if n else goals[i]
        self.set_goals(goals)

    def _in_sight(self, a: np.ndarray, b: np.ndarray) -> bool:
        k = max(2, int(np.hypot(*(b - a)) / 0.1) + 1)
        line = a + np.linspace(0.0, 1.0, k)[:, None] * (b - a)
        return bool(np.all(self._grid.classify(line[:, 0], line[:, 1]) == CellClass.FREE))

    def _pick(self, at: np.ndarray) -> np.ndarray:
        near = self._places[np.hypot(*(self._places - at).T) < self._reach_m]
        for _ in range(40):
            cand = near[self._rng.integers(len(near))] if len(near) else at
            if np.hypot(*(cand - at)) > 1.0 and self._in_sight(at, cand):
                return np.asarray(cand, dtype=float)
        return np.asarray(at, dtype=float)

    def step(self, dt_s: float, robot_xy: np.ndarray | None = None, robot_vel: np.ndarray | None = None,
             robot_radius_m: float = 0.3) -> None:
        super().step(dt_s, robot_xy, robot_vel, robot_radius_m)
        dist = np.hypot(*(self.goals - self.pos).T)
        better = dist < self._best - 0.05
        self._best = np.where(better, dist, self._best)
        self._since = np.where(better, 0.0, self._since + dt_s)
        renew = np.flatnonzero(self.arrived | (self._since > self._stuck_s))
        if len(renew):
            goals = self.goals.copy()
            for i in renew:
                goals[i] = self._pick(self.pos[i])
            self.goals_reached[renew[self.arrived[renew]]] += 1
            self._best[renew] = np.inf
            self._since[renew] = 0.0
            self.set_goals(goals)


def build_world(map_yaml: str | Path, pose: Pose2D, people: str = "none", seed: int = 0,
                data_dir: str | Path | None = None, robot_radius_m: float = 0.25,
                lidar: LidarConfig = LidarConfig(range_max_m=5.5), dt_s: float = 0.1,
                obstacles_m: list[tuple[float, float, float, float]] | None = None) -> RobotWorld:
    """The world of ``cloudnav agent robot --sim --map ... --people ...``.

    ``people``: ``none``; ``social:<n>`` n social-force people starting at least 1.5 m from the robot and
    walking from one random free place to the next (:class:`WanderingCrowd`); ``replay:<scene>`` a scene
    of :data:`REPLAY_SCENES` whose data centre is placed on
    the robot's free region centre (``data_dir`` is the pedestrians folder of the data sets).
    ``obstacles_m``: map-frame rectangles ``(x0, y0, x1, y1)`` added to the map as walls (a closed door).
    """
    grid = with_obstacles(load_map(map_yaml), list(obstacles_m or []))
    rng = np.random.default_rng(seed)
    crowd: SocialForceCrowd | PedestrianReplay | None = None
    kind, _, arg = people.partition(":")
    if kind == "social":
        n = int(arg)
        if n < 0:
            raise ValueError("social:<n> needs n >= 0")
        free = free_cells_xy(grid, 0.5, (pose.x_m, pose.y_m))
        far = free[np.hypot(free[:, 0] - pose.x_m, free[:, 1] - pose.y_m) > 1.5]
        if len(far) == 0:
            raise ValueError("no free place for people away from the robot")
        starts = far[rng.choice(len(far), size=n)]
        goals = free[rng.choice(len(free), size=n)]
        crowd = WanderingCrowd(starts, goals, free, grid=grid, rng=rng, sees_robot=True)
    elif kind == "replay":
        if arg not in REPLAY_SCENES:
            raise ValueError(f"unknown replay scene {arg!r}; known: {sorted(REPLAY_SCENES)}")
        if data_dir is None:
            raise ValueError("replay people need data_dir (the pedestrians folder of the data sets)")
        path = Path(data_dir) / REPLAY_SCENES[arg]
        if not path.is_file():
            raise ValueError(f"replay scene {arg!r} needs {path}, which is not there (ETH is not carried)")
        tracks = load_pedestrians(path)
        centre = tracks.xy_m.mean(axis=0)
        tf = RigidTransform2D.placing((float(centre[0]), float(centre[1])), (pose.x_m, pose.y_m))
        crowd = PedestrianReplay(tracks, tf)
    elif kind != "none":
        raise ValueError(f"people must be none, replay:<scene> or social:<n>, got {people!r}")
    base = DiffDriveBase(pose, DiffDriveLimits(), rng=rng)
    return RobotWorld(grid, base, Lidar(lidar), rng, people=crowd, robot_radius_m=robot_radius_m, dt_s=dt_s)
