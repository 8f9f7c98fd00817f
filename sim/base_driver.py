"""A simulated differential-drive base behind the agent's driver seam, stepped by its own physics thread."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from sim.robot.base import DiffDriveBase, DiffDriveLimits, Pose2D


@dataclass(frozen=True)
class SimReading:
    """Matches the fields of ``agents.ground_robot.driver.BaseReading`` (structural, no import of agents)."""

    x_m: float
    y_m: float
    theta_rad: float
    v_mps: float
    w_radps: float
    battery_pct: float


class SimulatedBaseDriver:
    """Integrates velocity commands at ``rate_hz`` in a thread; reports the odometry pose."""

    def __init__(
        self,
        pose: Pose2D,
        limits: DiffDriveLimits = DiffDriveLimits(),
        odom_noise: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
        seed: int = 0,
        rate_hz: float = 50.0,
        battery_drain_pct_per_h: float = 20.0,
    ) -> None:
        self.base = DiffDriveBase(pose, limits, odom_noise, np.random.default_rng(seed))
        self._lock = threading.Lock()
        self._dt = 1.0 / rate_hz
        self._battery = 100.0
        self._drain_per_s = battery_drain_pct_per_h / 3600.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sim-base", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(self._dt):
            now = time.monotonic()
            with self._lock:
                self.base.step(now - last)
                if self.base.velocity != (0.0, 0.0):
                    self._battery = max(0.0, self._battery - self._drain_per_s * (now - last))
            last = now

    def command_velocity(self, v_mps: float, w_radps: float) -> None:
        """Set the target velocity (clamped by the base's limits)."""
        with self._lock:
            self.base.command(v_mps, w_radps)

    def read(self) -> SimReading:
        """Odometry pose and current velocity."""
        with self._lock:
            p = self.base.odom_pose
            v, w = self.base.velocity
            return SimReading(p.x_m, p.y_m, p.theta_rad, v, w, self._battery)

    def close(self) -> None:
        """Stop the base and the physics thread."""
        with self._lock:
            self.base.command(0.0, 0.0)
        self._stop.set()
        self._thread.join(timeout=2.0)
