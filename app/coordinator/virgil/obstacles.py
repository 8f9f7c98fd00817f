"""The obstacle panel of the guide device (thesis §9.3.1, "assistance panel"): the nearest obstacles around
the robot from its lidar scan, per sector, and whether any is too close. Pure.

Bearings are relative to the robot heading, CCW positive (0 ahead, +pi/2 left); clearances are from the
robot's disc (range from the centre minus ``robot_radius_m``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["SECTORS", "ObstacleReading", "obstacle_panel"]

#: sector name -> (from, to) bearing in radians, relative to the heading
SECTORS: dict[str, tuple[float, float]] = {
    "front": (-math.pi / 4, math.pi / 4),
    "left": (math.pi / 4, 3 * math.pi / 4),
    "right": (-3 * math.pi / 4, -math.pi / 4),
    "back": (3 * math.pi / 4, 5 * math.pi / 4),
}


@dataclass(frozen=True)
class ObstacleReading:
    """The nearest return of one sector (None fields: nothing seen there)."""

    sector: str
    clearance_m: float | None
    bearing_rad: float | None
    too_close: bool


def _in(bearing: float, lo: float, hi: float) -> bool:
    b = (bearing - lo) % (2 * math.pi)
    return b < (hi - lo)


def obstacle_panel(ranges_m: Sequence[float | None], angle_min_rad: float, angle_increment_rad: float,
                   robot_radius_m: float = 0.25, warn_clearance_m: float = 0.5) -> list[ObstacleReading]:
    """The nearest obstacle per sector of a scan (REP 117 ranges; ``None``/``inf`` = no return).

    >>> [(r.sector, r.clearance_m, r.too_close) for r in obstacle_panel([1.0, 0.6, None], -0.1, 0.1)]
    ... # doctest: +NORMALIZE_WHITESPACE
    [('front', 0.35, True), ('left', None, False), ('right', None, False), ('back', None, False)]
    >>> obstacle_panel([], 0.0, 0.1)[0].clearance_m is None
    True
    """
    best: dict[str, tuple[float, float]] = {}
    for k, r in enumerate(ranges_m):
        if r is None or not math.isfinite(r) or r <= 0.0:
            continue
        b = math.remainder(angle_min_rad + k * angle_increment_rad, 2 * math.pi)
        for name, (lo, hi) in SECTORS.items():
            if _in(b, lo, hi):
                if name not in best or r < best[name][0]:
                    best[name] = (float(r), b)
                break
    out = []
    for name in SECTORS:
        if name in best:
            c = round(best[name][0] - robot_radius_m, 3)
            out.append(ObstacleReading(name, c, round(best[name][1], 4), c < warn_clearance_m))
        else:
            out.append(ObstacleReading(name, None, None, False))
    return out
