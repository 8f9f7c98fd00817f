"""The driver seam: what the robot agent needs from a base, so a real base can replace the simulated one.

A real robot implements :class:`BaseDriver` over its locomotion driver and odometry; the simulator's
implementation is ``sim.base_driver.SimulatedBaseDriver``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol


@dataclass(frozen=True)
class BaseReading:
    """One reading of the base: pose estimate in the map frame (x east, y north, theta CCW) and velocity."""

    x_m: float
    y_m: float
    theta_rad: float
    v_mps: float
    w_radps: float
    battery_pct: float


class BaseDriver(Protocol):
    """Locomotion and odometry of a differential-drive base."""

    def command_velocity(self, v_mps: float, w_radps: float) -> None:
        """Send a velocity command (the driver clamps it to the base's limits)."""

    def read(self) -> BaseReading:
        """The latest pose estimate and velocity."""

    def close(self) -> None:
        """Stop the base and release the hardware."""
