"""Aircraft catalogue (thesis Table 3.2), event rates (Table 3.3) and the uncertain parameters.

Every quantity carries its unit in its name. Uncertain parameters are :class:`Normal` or
:class:`Uniform` distributions that sample with a passed-in ``numpy.random.Generator``.

Examples
--------
>>> from app.riskmap.aircraft import get_aircraft
>>> get_aircraft("phantom4").mass_kg
1.4
>>> get_aircraft("evo").parachute is None
True
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from enum import StrEnum
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.riskmap.exceptions import InvalidAircraft, UnknownAircraft

FloatArray = NDArray[np.float64]

__all__ = [
    "AIRCRAFT_CATALOGUE",
    "TABLE_3_3_EVENT_RATES",
    "Aircraft",
    "AircraftKind",
    "EventRates",
    "Normal",
    "Parachute",
    "Uniform",
    "aircraft_from_dict",
    "get_aircraft",
]


@dataclass(frozen=True)
class Normal:
    """Normal distribution N(mean, std), sampled truncated to ``[low, high]`` and to mean +/- 3 std.

    Truncation is by rejection (not clipping), so no probability piles up on the bounds. ``std = 0``
    gives the constant ``mean``.

    Examples
    --------
    >>> import numpy as np
    >>> Normal(2.0, 0.0).sample(np.random.default_rng(0), 3).tolist()
    [2.0, 2.0, 2.0]
    """

    mean: float
    std: float

    @property
    def low_bound(self) -> float:
        """Lower truncation bound of the sampled values (mean - 3 std)."""
        return self.mean - 3.0 * self.std

    def sample(
        self, rng: np.random.Generator, n: int, low: float = -math.inf, high: float = math.inf
    ) -> FloatArray:
        """Draw ``n`` samples truncated to ``[max(low, mean-3std), min(high, mean+3std)]``."""
        lo = max(low, self.mean - 3.0 * self.std)
        hi = min(high, self.mean + 3.0 * self.std)
        if lo > hi:
            raise ValueError(f"empty truncation interval [{lo}, {hi}] for N({self.mean}, {self.std})")
        if self.std == 0.0:
            return np.full(n, self.mean, dtype=np.float64)
        out = rng.normal(self.mean, self.std, n)
        bad = (out < lo) | (out > hi)
        while np.any(bad):
            k = int(bad.sum())
            out[bad] = rng.normal(self.mean, self.std, k)
            bad = (out < lo) | (out > hi)
        return out

    def expected(self) -> float:
        """Mean of the untruncated distribution."""
        return self.mean


@dataclass(frozen=True)
class Uniform:
    """Uniform distribution U(low, high).

    Examples
    --------
    >>> import numpy as np
    >>> bool(np.all(Uniform(0.0, 15.0).sample(np.random.default_rng(1), 100) <= 15.0))
    True
    """

    low: float
    high: float

    @property
    def low_bound(self) -> float:
        """Smallest value the distribution can give."""
        return self.low

    def sample(
        self, rng: np.random.Generator, n: int, low: float = -math.inf, high: float = math.inf
    ) -> FloatArray:
        """Draw ``n`` samples from U(max(low, self.low), min(high, self.high))."""
        lo = max(low, self.low)
        hi = min(high, self.high)
        if lo > hi:
            raise ValueError(f"empty interval [{lo}, {hi}] for U({self.low}, {self.high})")
        return rng.uniform(lo, hi, n)

    def expected(self) -> float:
        """Mean of the distribution."""
        return 0.5 * (self.low + self.high)


Distribution = Normal | Uniform


class AircraftKind(StrEnum):
    """Configuration of the aircraft (decides the horizontal-speed model, §3.3)."""

    FIXED_WING = "fixed_wing"
    MULTIROTOR = "multirotor"


@dataclass(frozen=True)
class EventRates:
    """Rates of the four descent events, per flight hour (Table 3.3).

    A rate of 0 disables the event (e.g. no parachute fitted).
    """

    ballistic_per_h: float = 1.0 / 200.0
    glide_per_h: float = 1.0 / 200.0
    parachute_per_h: float = 1.0 / 100.0
    flyaway_per_h: float = 1.0 / 250.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
                raise InvalidAircraft(f"event_rates.{f.name}", f"must be a finite rate >= 0, got {v!r}")

    def as_dict(self) -> dict[str, float]:
        """Rates keyed by event name (``ballistic``, ``glide``, ``parachute``, ``flyaway``)."""
        return {
            "ballistic": self.ballistic_per_h,
            "glide": self.glide_per_h,
            "parachute": self.parachute_per_h,
            "flyaway": self.flyaway_per_h,
        }


TABLE_3_3_EVENT_RATES = EventRates()


@dataclass(frozen=True)
class Parachute:
    """Parachute of an aircraft (Table 3.2, last three rows)."""

    drag_coefficient: Normal
    area_m2: float
    deployment_time_s: float


@dataclass(frozen=True)
class Aircraft:
    """One aircraft with the parameters of Table 3.2.

    Parameters
    ----------
    id : str
        Stable identifier (lower-case, e.g. ``"phantom4"``).
    name : str
        Display name.
    kind : AircraftKind
        Fixed wing or multirotor.
    mass_kg : float
        Take-off mass.
    frontal_area_m2 : float
        Frontal area in ballistic descent.
    radius_m : float
        r_uav of (3.10): half the maximum diameter (multirotor) or the semi-wing span (fixed wing).
    max_flight_time_s : float
        Endurance (bounds the fly-away range, §3.3.4).
    ballistic_drag_coefficient : Normal
        Drag coefficient in ballistic descent.
    horizontal_speed_mps : Normal or Uniform
        Initial horizontal airspeed: N(cruise, .) for fixed wing, U(0, vmax) for multirotors.
    vertical_speed_mps : Normal
        Initial vertical speed, positive downwards.
    glide_speed_mps : float
        Speed of the uncontrolled glide (also the impact speed of glide and fly-away).
    glide_ratio : Normal
        gamma of (3.6): horizontal over vertical travelled distance.
    parachute : Parachute or None
        ``None`` if the aircraft carries no parachute (its parachute rate must then be 0).
    event_rates : EventRates
        Rates of the four events (Table 3.3).
    """

    id: str
    name: str
    kind: AircraftKind
    mass_kg: float
    frontal_area_m2: float
    radius_m: float
    max_flight_time_s: float
    ballistic_drag_coefficient: Normal
    horizontal_speed_mps: Normal | Uniform
    vertical_speed_mps: Normal
    glide_speed_mps: float
    glide_ratio: Normal
    parachute: Parachute | None
    event_rates: EventRates = field(default_factory=EventRates)

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not self.id.strip():
            raise InvalidAircraft("id", "must be a non-empty string")
        if not isinstance(self.kind, AircraftKind):
            raise InvalidAircraft("kind", f"must be an AircraftKind, got {self.kind!r}")
        for name in ("mass_kg", "frontal_area_m2", "radius_m", "max_flight_time_s", "glide_speed_mps"):
            _positive(name, getattr(self, name))
        _dist("ballistic_drag_coefficient", self.ballistic_drag_coefficient, positive_mean=True)
        _dist("horizontal_speed_mps", self.horizontal_speed_mps, positive_mean=False)
        hs = self.horizontal_speed_mps
        if hs.low_bound < 0.0 and isinstance(hs, Uniform):
            raise InvalidAircraft("horizontal_speed_mps.low", "a speed cannot be negative")
        if isinstance(hs, Normal) and hs.mean <= 0.0:
            raise InvalidAircraft("horizontal_speed_mps.mean", "must be > 0")
        _dist("vertical_speed_mps", self.vertical_speed_mps, positive_mean=False)
        _dist("glide_ratio", self.glide_ratio, positive_mean=True)
        if self.parachute is not None:
            p = self.parachute
            if not isinstance(p, Parachute):
                raise InvalidAircraft("parachute", f"must be a Parachute or None, got {p!r}")
            _dist("parachute.drag_coefficient", p.drag_coefficient, positive_mean=True)
            _positive("parachute.area_m2", p.area_m2)
            _finite("parachute.deployment_time_s", p.deployment_time_s)
            if p.deployment_time_s < 0.0:
                raise InvalidAircraft("parachute.deployment_time_s", "must be >= 0")
        if not isinstance(self.event_rates, EventRates):
            raise InvalidAircraft("event_rates", "must be an EventRates")
        if self.parachute is None and self.event_rates.parachute_per_h > 0.0:
            raise InvalidAircraft(
                "event_rates.parachute_per_h", "must be 0 for an aircraft without parachute"
            )

    def with_changes(self, **changes: Any) -> Aircraft:
        """A copy with some fields replaced (validated again)."""
        return replace(self, **changes)


def _finite(name: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise InvalidAircraft(name, f"must be a finite number, got {v!r}")
    return float(v)


def _positive(name: str, v: object) -> None:
    if _finite(name, v) <= 0.0:
        raise InvalidAircraft(name, f"must be > 0, got {v!r}")


def _dist(name: str, d: object, positive_mean: bool) -> None:
    if isinstance(d, Normal):
        _finite(f"{name}.mean", d.mean)
        _finite(f"{name}.std", d.std)
        if d.std < 0.0:
            raise InvalidAircraft(f"{name}.std", f"must be >= 0, got {d.std!r}")
        if positive_mean and d.mean <= 0.0:
            raise InvalidAircraft(f"{name}.mean", f"must be > 0, got {d.mean!r}")
    elif isinstance(d, Uniform):
        _finite(f"{name}.low", d.low)
        _finite(f"{name}.high", d.high)
        if d.high < d.low:
            raise InvalidAircraft(f"{name}.high", f"must be >= low ({d.low!r}), got {d.high!r}")
        if positive_mean and d.high <= 0.0:
            raise InvalidAircraft(f"{name}.high", f"must be > 0, got {d.high!r}")
    else:
        raise InvalidAircraft(name, f"must be Normal or Uniform, got {d!r}")


def _mr(
    id_: str,
    name: str,
    mass_kg: float,
    area_m2: float,
    radius_m: float,
    flight_min: float,
    vmax_mps: float,
    glide_speed_mps: float,
    par_cd: float | None,
    par_area_m2: float = 0.5,
    event_rates: EventRates = TABLE_3_3_EVENT_RATES,
) -> Aircraft:
    return Aircraft(
        id=id_,
        name=name,
        kind=AircraftKind.MULTIROTOR,
        mass_kg=mass_kg,
        frontal_area_m2=area_m2,
        radius_m=radius_m,
        max_flight_time_s=flight_min * 60.0,
        ballistic_drag_coefficient=Normal(0.7, 0.2),
        horizontal_speed_mps=Uniform(0.0, vmax_mps),
        vertical_speed_mps=Normal(0.0, 1.0),
        glide_speed_mps=glide_speed_mps,
        glide_ratio=Normal(2.7, 0.8),
        parachute=None if par_cd is None else Parachute(Normal(par_cd, 0.2), par_area_m2, 2.0),
        event_rates=event_rates,
    )


def _fw(
    id_: str,
    name: str,
    mass_kg: float,
    area_m2: float,
    radius_m: float,
    flight_min: float,
    cruise_mps: float,
    glide_speed_mps: float,
    par_area_m2: float,
) -> Aircraft:
    return Aircraft(
        id=id_,
        name=name,
        kind=AircraftKind.FIXED_WING,
        mass_kg=mass_kg,
        frontal_area_m2=area_m2,
        radius_m=radius_m,
        max_flight_time_s=flight_min * 60.0,
        ballistic_drag_coefficient=Normal(0.9, 0.2),
        horizontal_speed_mps=Normal(cruise_mps, 2.5),
        vertical_speed_mps=Normal(0.0, 1.0),
        glide_speed_mps=glide_speed_mps,
        glide_ratio=Normal(12.0, 2.0),
        parachute=Parachute(Normal(1.3, 0.2), par_area_m2, 2.0),
    )


# Table 3.2, column by column. The EVO carries no parachute; §3.4.4 moves its parachute rate into
# the ballistic one: P_bal = 3/200 per hour.
_CATALOGUE = (
    _fw("talon", "Heliscope Talon", 3.75, 0.1, 0.88, 75.0, 18.0, 16.0, 1.0),
    _mr("phantom4", "DJI Phantom 4", 1.4, 0.02, 0.2, 20.0, 15.0, 7.5, 0.9),
    _mr("inspire", "DJI Inspire 2", 4.25, 0.04, 0.4, 25.0, 20.0, 10.0, 1.3, par_area_m2=1.0),
    _fw("disco", "Parrot Disco", 0.75, 0.07, 0.575, 45.0, 15.0, 12.0, 0.5),
    _mr("mavic", "DJI Mavic", 0.7, 0.02, 0.2, 20.0, 15.0, 7.5, 0.5),
    _mr("bebop", "Parrot Bebop", 0.5, 0.02, 0.25, 25.0, 15.0, 7.5, 0.3),
    _mr(
        "evo",
        "ADPM EVO",
        0.3,
        0.01,
        0.115,
        10.0,
        9.7,
        4.85,
        None,
        event_rates=EventRates(3.0 / 200.0, 1.0 / 200.0, 0.0, 1.0 / 250.0),
    ),
)

AIRCRAFT_CATALOGUE: Mapping[str, Aircraft] = MappingProxyType({a.id: a for a in _CATALOGUE})
"""The seven aircraft of Table 3.2 by id: talon, phantom4, inspire, disco, mavic, bebop, evo."""


def get_aircraft(aircraft_id: str) -> Aircraft:
    """The catalogue aircraft with this id (Table 3.2).

    Raises
    ------
    UnknownAircraft
        If no catalogue aircraft has this id.

    Examples
    --------
    >>> get_aircraft("talon").kind.value
    'fixed_wing'
    """
    try:
        return AIRCRAFT_CATALOGUE[aircraft_id]
    except KeyError:
        raise UnknownAircraft(
            "id", f"unknown aircraft {aircraft_id!r}; known: {', '.join(AIRCRAFT_CATALOGUE)}"
        ) from None


def _parse_dist(name: str, v: object) -> Normal | Uniform:
    if isinstance(v, Normal | Uniform):
        return v
    if isinstance(v, Mapping):
        keys = set(v)
        try:
            if keys == {"mean", "std"}:
                return Normal(float(v["mean"]), float(v["std"]))
            if keys == {"low", "high"}:
                return Uniform(float(v["low"]), float(v["high"]))
        except (TypeError, ValueError):
            raise InvalidAircraft(name, f"distribution values must be numbers, got {dict(v)!r}") from None
    if isinstance(v, int | float) and not isinstance(v, bool):
        return Normal(float(v), 0.0)
    raise InvalidAircraft(name, "must be a number, {mean, std} or {low, high}")


def aircraft_from_dict(data: Mapping[str, Any]) -> Aircraft:
    """Build and validate a user-defined aircraft from a JSON-like mapping.

    Distribution fields accept ``{"mean": .., "std": ..}``, ``{"low": .., "high": ..}`` or a plain
    number (a constant). ``parachute`` may be omitted or ``null``; ``event_rates`` defaults to
    Table 3.3 (with the parachute rate set to 0 when there is no parachute).

    Raises
    ------
    InvalidAircraft
        Naming the first failing field.

    Examples
    --------
    >>> a = aircraft_from_dict({"id": "x", "name": "X", "kind": "multirotor", "mass_kg": 1.0,
    ...     "frontal_area_m2": 0.02, "radius_m": 0.2, "max_flight_time_s": 900,
    ...     "ballistic_drag_coefficient": {"mean": 0.7, "std": 0.2},
    ...     "horizontal_speed_mps": {"low": 0, "high": 12}, "vertical_speed_mps": {"mean": 0, "std": 1},
    ...     "glide_speed_mps": 7.0, "glide_ratio": {"mean": 2.7, "std": 0.8}})
    >>> a.event_rates.parachute_per_h
    0.0
    """
    required = (
        "id",
        "name",
        "kind",
        "mass_kg",
        "frontal_area_m2",
        "radius_m",
        "max_flight_time_s",
        "ballistic_drag_coefficient",
        "horizontal_speed_mps",
        "vertical_speed_mps",
        "glide_speed_mps",
        "glide_ratio",
    )
    for key in required:
        if key not in data:
            raise InvalidAircraft(key, "is required")
    unknown = set(data) - {*required, "parachute", "event_rates"}
    if unknown:
        raise InvalidAircraft(sorted(unknown)[0], "unknown field")
    try:
        kind = AircraftKind(data["kind"])
    except ValueError:
        raise InvalidAircraft("kind", f"must be one of {[k.value for k in AircraftKind]}") from None
    parachute: Parachute | None = None
    p = data.get("parachute")
    if p is not None:
        if not isinstance(p, Mapping):
            raise InvalidAircraft("parachute", "must be an object or null")
        for key in ("drag_coefficient", "area_m2", "deployment_time_s"):
            if key not in p:
                raise InvalidAircraft(f"parachute.{key}", "is required")
        cd = _parse_dist("parachute.drag_coefficient", p["drag_coefficient"])
        if not isinstance(cd, Normal):
            raise InvalidAircraft("parachute.drag_coefficient", "must be {mean, std} or a number")
        parachute = Parachute(cd, p["area_m2"], p["deployment_time_s"])
    rates_in = data.get("event_rates")
    if rates_in is None:
        rates = EventRates() if parachute is not None else replace(EventRates(), parachute_per_h=0.0)
    elif isinstance(rates_in, Mapping):
        allowed = {f.name for f in fields(EventRates)}
        bad = sorted(set(rates_in) - allowed)
        if bad:
            raise InvalidAircraft(f"event_rates.{bad[0]}", "unknown field")
        rates = EventRates(**{k: rates_in[k] for k in rates_in})
    else:
        raise InvalidAircraft("event_rates", "must be an object")
    dists: dict[str, Any] = {}
    for key in ("ballistic_drag_coefficient", "horizontal_speed_mps", "vertical_speed_mps", "glide_ratio"):
        dists[key] = _parse_dist(key, data[key])
    for key in ("vertical_speed_mps", "glide_ratio", "ballistic_drag_coefficient"):
        if not isinstance(dists[key], Normal):
            raise InvalidAircraft(key, "must be {mean, std} or a number")
    return Aircraft(
        id=data["id"],
        name=data["name"],
        kind=kind,
        mass_kg=data["mass_kg"],
        frontal_area_m2=data["frontal_area_m2"],
        radius_m=data["radius_m"],
        max_flight_time_s=data["max_flight_time_s"],
        glide_speed_mps=data["glide_speed_mps"],
        parachute=parachute,
        event_rates=rates,
        **dists,
    )
