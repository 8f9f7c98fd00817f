"""Wind acting on the simulated multicopter: a steady wind plus optional gusts, as a pure function of time.

Convention
----------
The wind is given the meteorological way: ``speed_mps`` and ``from_deg``, the direction the wind
blows *from*, in degrees clockwise from true north (a wind "from 270" is a westerly: the air moves
towards the east). :meth:`Wind.velocity_enu_mps` returns the velocity of the air itself in the
vehicle's local ENU frame (east, north; there is no vertical wind), which is what drifts the vehicle.

Gusts
-----
Gusts change the wind speed along the mean wind direction (the direction stays ``from_deg``), by
at most ``gust_mps`` either way:

* deterministic (``gust_components`` empty): ``gust_mps * sin(2 pi t / gust_period_s)``;
* random (:meth:`Wind.gusty`): a sum of sinusoids whose frequencies (around ``1 / gust_period_s``)
  and phases are drawn once from the caller's ``np.random.Generator``, normalised so the peak never
  exceeds ``gust_mps``. The wind is then still a pure function of time: the same seed gives the
  same gusts, and nothing random happens while stepping.

The wind speed never goes negative: a gust stronger than the mean wind is clipped at calm (the
direction never reverses).

Example
-------
>>> w = Wind(speed_mps=10.0, from_deg=270.0)          # westerly: air moves east
>>> [round(v, 9) + 0.0 for v in w.velocity_enu_mps(0.0)]
[10.0, 0.0]
>>> Wind().velocity_enu_mps(12.3)                      # calm (the degenerate case)
(0.0, 0.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["CALM", "Wind"]


@dataclass(frozen=True)
class Wind:
    """Steady wind plus gusts (see the module docstring for the conventions).

    Attributes
    ----------
    speed_mps : float
        Mean wind speed (>= 0).
    from_deg : float
        Meteorological direction the wind blows FROM, degrees clockwise from north.
    gust_mps : float
        Gust amplitude (>= 0): the speed varies within ``speed_mps ± gust_mps`` (clipped at 0).
    gust_period_s : float
        Period of the deterministic gust, central period of the random one.
    gust_components : tuple of (relative amplitude, frequency Hz, phase rad)
        Random gust components (from :meth:`gusty`); empty = the deterministic sinusoid.
    """

    speed_mps: float = 0.0
    from_deg: float = 0.0
    gust_mps: float = 0.0
    gust_period_s: float = 8.0
    gust_components: tuple[tuple[float, float, float], ...] = ()

    def __post_init__(self) -> None:
        for name in ("speed_mps", "from_deg", "gust_mps", "gust_period_s"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)}")
        if self.speed_mps < 0 or self.gust_mps < 0:
            raise ValueError(f"wind and gust speeds must be >= 0, got {self.speed_mps}, {self.gust_mps}")
        if not self.gust_period_s > 0:
            raise ValueError(f"gust_period_s must be > 0, got {self.gust_period_s}")

    @classmethod
    def gusty(cls, speed_mps: float, from_deg: float, gust_mps: float, rng: np.random.Generator, *,
              gust_period_s: float = 8.0, n_components: int = 5) -> Wind:
        """A wind with random gusts drawn once from ``rng`` (reproducible with a seeded generator).

        >>> a = Wind.gusty(5.0, 90.0, 2.0, np.random.default_rng(1))
        >>> b = Wind.gusty(5.0, 90.0, 2.0, np.random.default_rng(1))
        >>> a == b, all(abs(a.gust_at(t)) <= 2.0 for t in range(100))
        (True, True)
        """
        if n_components < 1:
            raise ValueError(f"n_components must be >= 1, got {n_components}")
        amps = rng.uniform(0.5, 1.0, n_components)
        amps = amps / amps.sum()  # sum of amplitudes 1: the peak never exceeds gust_mps
        freqs = rng.uniform(0.5, 2.0, n_components) / gust_period_s
        phases = rng.uniform(0.0, 2.0 * math.pi, n_components)
        comps = tuple((float(a), float(f), float(p)) for a, f, p in zip(amps, freqs, phases, strict=True))
        return cls(speed_mps, from_deg, gust_mps, gust_period_s, comps)

    def gust_at(self, time_s: float) -> float:
        """Gust speed (m/s, signed, along the mean wind) at ``time_s``.

        >>> round(Wind(5.0, 0.0, 2.0, gust_period_s=8.0).gust_at(2.0), 9)
        2.0
        """
        if self.gust_mps == 0.0:
            return 0.0
        if not self.gust_components:
            return self.gust_mps * math.sin(2.0 * math.pi * time_s / self.gust_period_s)
        return self.gust_mps * sum(a * math.sin(2.0 * math.pi * f * time_s + p)
                                   for a, f, p in self.gust_components)

    def speed_at(self, time_s: float) -> float:
        """Wind speed (m/s, >= 0) at ``time_s``."""
        return max(0.0, self.speed_mps + self.gust_at(time_s))

    def velocity_enu_mps(self, time_s: float) -> tuple[float, float]:
        """Velocity of the air (east, north; m/s) at ``time_s``: it moves TOWARDS ``from_deg + 180``."""
        speed = self.speed_at(time_s)
        if speed == 0.0:
            return 0.0, 0.0
        towards = math.radians(self.from_deg + 180.0)
        return speed * math.sin(towards), speed * math.cos(towards)

    @property
    def gust_variance_m2ps2(self) -> float:
        """Variance of the gust speed over time (sum of a²/2 over the sinusoids)."""
        if not self.gust_components:
            return 0.5 * self.gust_mps ** 2
        return 0.5 * sum((self.gust_mps * a) ** 2 for a, _, _ in self.gust_components)


CALM = Wind()
