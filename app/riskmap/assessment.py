"""Risk assessment (thesis §3.3.6-3.3.8): P_impact, P_fatality, P_casualty per event, and merging.

The top-level pure function is :func:`assess_risk`: layers + aircraft + mission + parameters +
``rng`` -> :class:`RiskResult` (per-event casualty maps in casualties per flight hour and the merged
risk-based map, -1 where flight is forbidden). The same seed gives the same map.

Layers follow the grid convention of :mod:`app.riskmap.kernels`: axis 0 = rows from north to
south, axis 1 = columns from west to east, square cells of ``cell_size_m``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.navigation.frame import FORBIDDEN
from app.riskmap.aircraft import Aircraft, Normal
from app.riskmap.correlate import FFTCorrelator, correlate_direct
from app.riskmap.descent import (
    AIR_DENSITY_KGPM3,
    GRAVITY_MPS2,
    MAX_ALTITUDE_M,
    ImpactSamples,
    SamplingSettings,
    sample_ballistic,
    sample_flyaway,
    sample_glide,
    sample_parachute,
)
from app.riskmap.exceptions import InvalidMission, InvalidRiskParams, LayerShapeError
from app.riskmap.kernels import ImpactKernel, apply_wind, build_kernel, sample_wind

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
ProgressCallback = Callable[[float, str], None]

EVENTS: tuple[str, ...] = ("ballistic", "glide", "parachute", "flyaway")
"""The four descent events (§3.3.1-3.3.4), in this order everywhere."""

ELOS_PER_H = 1e-6
"""Equivalent level of safety of [39, 74]: 1e-6 casualties per flight hour."""

__all__ = [
    "ELOS_PER_H",
    "EVENTS",
    "EventRisk",
    "EventStats",
    "MissionProfile",
    "ProgressCallback",
    "RiskLayers",
    "RiskParams",
    "RiskResult",
    "TotalStats",
    "assess_risk",
    "event_kernel",
    "forbidden_mask",
    "lethal_area_m2",
    "merge_event_maps",
    "p_fatality",
]


# --------------------------------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RiskLayers:
    """The layers of §3.2 on one grid (rows north to south, columns west to east).

    Parameters
    ----------
    population_per_m2 : 2-D array
        Population density D [people/m2], >= 0.
    obstacle_height_m : 2-D array
        Maximum obstacle height O per cell [m].
    sheltering : 2-D array
        Sheltering factor S in [0, 10] (Table 3.1).
    no_fly : 2-D array
        F of (3.1): 0 where flight is allowed, -1 where it is forbidden.
    coverage : 2-D array
        Network coverage C in [0, 10].
    cell_size_m : float
        Edge of the square cells.

    Raises
    ------
    LayerShapeError
        If a layer is not 2-D, has another shape than the population layer, is not finite, or
        holds values outside its range.
    """

    population_per_m2: FloatArray
    obstacle_height_m: FloatArray
    sheltering: FloatArray
    no_fly: FloatArray
    coverage: FloatArray
    cell_size_m: float

    def __post_init__(self) -> None:
        if not (isinstance(self.cell_size_m, int | float) and math.isfinite(self.cell_size_m)):
            raise LayerShapeError("cell_size_m", f"must be a finite number, got {self.cell_size_m!r}")
        if self.cell_size_m <= 0:
            raise LayerShapeError("cell_size_m", f"must be > 0, got {self.cell_size_m!r}")
        shape = None
        for f in fields(self):
            if f.name == "cell_size_m":
                continue
            a = np.asarray(getattr(self, f.name), dtype=np.float64)
            object.__setattr__(self, f.name, a)
            if a.ndim != 2 or a.size == 0:
                raise LayerShapeError(f.name, f"must be a non-empty 2-D array, got shape {a.shape}")
            if shape is None:
                shape = a.shape
            elif a.shape != shape:
                raise LayerShapeError(f.name, f"shape {a.shape} differs from population_per_m2 {shape}")
            if not np.all(np.isfinite(a)):
                raise LayerShapeError(f.name, "holds non-finite values")
        if np.any(self.population_per_m2 < 0):
            raise LayerShapeError("population_per_m2", "must be >= 0")
        for name in ("sheltering", "coverage"):
            a = getattr(self, name)
            if np.any((a < 0) | (a > 10)):
                raise LayerShapeError(name, "must be in [0, 10]")
        if np.any((self.no_fly != 0) & (self.no_fly != -1)):
            raise LayerShapeError("no_fly", "must hold only 0 (allowed) and -1 (forbidden)")

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape (rows, columns)."""
        s = self.population_per_m2.shape
        return (int(s[0]), int(s[1]))

    @classmethod
    def uniform(
        cls,
        shape: tuple[int, int],
        cell_size_m: float,
        population_per_m2: float = 0.0,
        sheltering: float = 2.5,
        coverage: float = 10.0,
    ) -> RiskLayers:
        """Layers with constant values, no obstacles and no no-fly zone (for tests and demos).

        Examples
        --------
        >>> RiskLayers.uniform((2, 3), 10.0, 0.01).shape
        (2, 3)
        """
        return cls(
            population_per_m2=np.full(shape, population_per_m2, dtype=np.float64),
            obstacle_height_m=np.zeros(shape),
            sheltering=np.full(shape, sheltering, dtype=np.float64),
            no_fly=np.zeros(shape),
            coverage=np.full(shape, coverage, dtype=np.float64),
            cell_size_m=cell_size_m,
        )


_THESIS_ALTITUDE_M = Normal(50.0, 5.0)
_THESIS_WIND_SPEED_MPS = Normal(5.0, 1.0)
_THESIS_WIND_DIRECTION_RAD = Normal(-0.52, 0.0)


@dataclass(frozen=True)
class MissionProfile:
    """Flight conditions of the mission (§3.4: altitude N(50, 5) m, wind N(5, 1) m/s at -0.52 rad).

    Parameters
    ----------
    altitude_m : Normal
        Flight altitude above ground.
    wind_speed_mps : Normal
        Wind speed.
    wind_direction_rad : Normal
        NED direction the wind blows *towards* (0 = towards north, pi/2 = towards east).
    required_coverage : float
        c* of (3.16): cells with coverage below it are forbidden.
    obstacle_altitude_m : float or None
        h of (3.16): cells with obstacles at least this high are forbidden; ``None`` = the mean
        flight altitude.
    """

    altitude_m: Normal = _THESIS_ALTITUDE_M
    wind_speed_mps: Normal = _THESIS_WIND_SPEED_MPS
    wind_direction_rad: Normal = _THESIS_WIND_DIRECTION_RAD
    required_coverage: float = 4.0
    obstacle_altitude_m: float | None = None

    def __post_init__(self) -> None:
        for name in ("altitude_m", "wind_speed_mps", "wind_direction_rad"):
            d = getattr(self, name)
            if not isinstance(d, Normal):
                raise InvalidMission(name, f"must be a Normal, got {d!r}")
            for part in ("mean", "std"):
                v = getattr(d, part)
                if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                    raise InvalidMission(f"{name}.{part}", f"must be a finite number, got {v!r}")
            if d.std < 0:
                raise InvalidMission(f"{name}.std", "must be >= 0")
        if self.altitude_m.mean <= 0:
            raise InvalidMission("altitude_m.mean", "must be > 0")
        if self.altitude_m.mean > MAX_ALTITUDE_M:
            raise InvalidMission(
                "altitude_m.mean",
                f"must be <= {MAX_ALTITUDE_M:g} m, the highest altitude the descent models support "
                f"(sea-level air density), got {self.altitude_m.mean:g}",
            )
        if self.altitude_m.mean + 3.0 * self.altitude_m.std > MAX_ALTITUDE_M:
            raise InvalidMission(
                "altitude_m.std",
                f"mean + 3 std must be <= {MAX_ALTITUDE_M:g} m, the highest altitude the descent models "
                f"support (sea-level air density), got {self.altitude_m.mean + 3.0 * self.altitude_m.std:g}",
            )
        if self.wind_speed_mps.mean < 0:
            raise InvalidMission("wind_speed_mps.mean", "must be >= 0")
        if not (math.isfinite(self.required_coverage) and 0 <= self.required_coverage <= 10):
            raise InvalidMission("required_coverage", "must be in [0, 10]")
        h = self.obstacle_altitude_m
        if h is not None and not (math.isfinite(h) and h > 0):
            raise InvalidMission("obstacle_altitude_m", "must be > 0 or None")

    @property
    def flight_altitude_m(self) -> float:
        """h of (3.16)."""
        return self.altitude_m.mean if self.obstacle_altitude_m is None else float(self.obstacle_altitude_m)


@dataclass(frozen=True)
class RiskParams:
    """Parameters of the assessment.

    Parameters
    ----------
    person_radius_m, person_height_m : float
        r_p, h_p of (3.10).
    alpha_j, beta_j : float
        alpha, beta of (3.12): energy for 50 % fatality at S = 6 (the thesis gives no value) and
        the fatality threshold (34 J, RCC 321).
    n_samples : int
        Monte Carlo samples per event.
    g_mps2, air_density_kgpm3 : float
        Physical constants.
    min_drag_coefficient, min_glide_ratio, min_altitude_m : float
        Lower truncation of the sampled normals (see :class:`~app.riskmap.descent.SamplingSettings`).
    flyaway_normal_std_m : float
        Std of the climb/spiral distance of the fly-away (§3.3.4; the thesis gives no value).
    max_kernel_radius_m : float or None
        Kernel half-size cap; ``None`` = the map's extent (every cell sees the whole map).
    method : "fft" or "direct"
        Correlation method: FFT (default) or the plain per-cell summation (reference).
    fft_workers : int or None
        Threads for scipy.fft.
    events : tuple of str
        Events to assess (subset of :data:`EVENTS`).
    elos_per_h : float
        Equivalent level of safety for the statistics.
    """

    person_radius_m: float = 0.25
    person_height_m: float = 1.75
    alpha_j: float = 1e6
    beta_j: float = 34.0
    n_samples: int = 200_000
    g_mps2: float = GRAVITY_MPS2
    air_density_kgpm3: float = AIR_DENSITY_KGPM3
    min_drag_coefficient: float = 0.05
    min_glide_ratio: float = 0.1
    min_altitude_m: float = 1.0
    flyaway_normal_std_m: float = 500.0
    max_kernel_radius_m: float | None = None
    method: Literal["fft", "direct"] = "fft"
    fft_workers: int | None = None
    events: tuple[str, ...] = EVENTS
    elos_per_h: float = ELOS_PER_H

    def __post_init__(self) -> None:
        for name in (
            "person_radius_m",
            "person_height_m",
            "alpha_j",
            "beta_j",
            "g_mps2",
            "air_density_kgpm3",
            "min_drag_coefficient",
            "min_glide_ratio",
            "min_altitude_m",
            "flyaway_normal_std_m",
            "elos_per_h",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise InvalidRiskParams(name, f"must be a finite number > 0, got {v!r}")
        if self.alpha_j <= self.beta_j:
            raise InvalidRiskParams("alpha_j", "must be greater than beta_j")
        if isinstance(self.n_samples, bool) or not isinstance(self.n_samples, int) or self.n_samples < 1:
            raise InvalidRiskParams("n_samples", f"must be an int >= 1, got {self.n_samples!r}")
        r = self.max_kernel_radius_m
        if r is not None and not (math.isfinite(r) and r >= 0):
            raise InvalidRiskParams("max_kernel_radius_m", "must be >= 0 or None")
        if self.method not in ("fft", "direct"):
            raise InvalidRiskParams("method", f"must be 'fft' or 'direct', got {self.method!r}")
        if self.fft_workers is not None and (not isinstance(self.fft_workers, int) or self.fft_workers < 1):
            raise InvalidRiskParams("fft_workers", "must be an int >= 1 or None")
        bad = [e for e in self.events if e not in EVENTS]
        if bad or len(set(self.events)) != len(self.events):
            raise InvalidRiskParams("events", f"must be distinct names among {EVENTS}, got {self.events!r}")

    def sampling(self) -> SamplingSettings:
        """The sampler settings these parameters imply."""
        return SamplingSettings(
            g_mps2=self.g_mps2,
            air_density_kgpm3=self.air_density_kgpm3,
            min_drag_coefficient=self.min_drag_coefficient,
            min_glide_ratio=self.min_glide_ratio,
            min_altitude_m=self.min_altitude_m,
            flyaway_normal_std_m=self.flyaway_normal_std_m,
        )


# --------------------------------------------------------------------------------------------------
# Equations
# --------------------------------------------------------------------------------------------------


def lethal_area_m2(
    impact_angle_rad: ArrayLike,
    uav_radius_m: float,
    person_radius_m: float = 0.25,
    person_height_m: float = 1.75,
) -> FloatArray:
    """Area exposed to the crash (3.10): the man-cylinder projected normal to the velocity.

    ``A = pi (r_p + r_uav)^2 sin(theta) + 2 (r_p + r_uav)(h_p + r_uav) cos(theta)``.

    Examples
    --------
    >>> round(float(lethal_area_m2(math.pi / 2, 0.25)), 4)  # vertical impact: a disc
    0.7854
    >>> float(lethal_area_m2(0.0, 0.25))  # horizontal impact: a rectangle
    2.0
    """
    th = np.asarray(impact_angle_rad, dtype=np.float64)
    r = person_radius_m + uav_radius_m
    return np.asarray(math.pi * r**2 * np.sin(th) + 2.0 * r * (person_height_m + uav_radius_m) * np.cos(th))


def p_fatality(
    energy_j: ArrayLike, sheltering: ArrayLike, alpha_j: float = 1e6, beta_j: float = 34.0
) -> FloatArray:
    """Probability of fatality (3.12) from the impact energy and the sheltering factor.

    ``P = (1 - k) / (1 - 2k + sqrt(alpha/beta) (beta/E)^(3/S))``, ``k = min(1, (beta/E)^(3/S))``;
    0 when ``E <= beta``; ``S = 0`` gives 1 above beta.

    Examples
    --------
    >>> round(float(p_fatality(1e6, 6.0)), 12)
    0.5
    >>> float(p_fatality(34.0, 2.5))
    0.0
    """
    e, s = np.broadcast_arrays(
        np.asarray(energy_j, dtype=np.float64), np.asarray(sheltering, dtype=np.float64)
    )
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ratio = beta_j / np.where(e > 0, e, np.nan)
        t = np.where(s > 0, ratio ** (3.0 / np.where(s > 0, s, 1.0)), 0.0)  # (beta/E)^(3/S)
        k = np.minimum(1.0, t)
        p = (1.0 - k) / (1.0 - 2.0 * k + math.sqrt(alpha_j / beta_j) * t)  # (3.12)
    return np.asarray(np.where(e > beta_j, p, 0.0))


def forbidden_mask(layers: RiskLayers, mission: MissionProfile) -> BoolArray:
    """Cells where flight is forbidden (3.16): F = -1, O >= h, or C < c*.

    Examples
    --------
    >>> L = RiskLayers.uniform((1, 2), 10.0)
    >>> forbidden_mask(L, MissionProfile()).tolist()
    [[False, False]]
    """
    return np.asarray(
        (layers.no_fly == -1)
        | (layers.obstacle_height_m >= mission.flight_altitude_m)
        | (layers.coverage < mission.required_coverage)
    )


def merge_event_maps(event_maps_per_h: Mapping[str, FloatArray], forbidden: BoolArray) -> FloatArray:
    """The risk-based map (3.16)-(3.17): :data:`~app.navigation.frame.FORBIDDEN` (-1) where forbidden,
    else the sum of the event risks.

    Examples
    --------
    >>> import numpy as np
    >>> merge_event_maps({"a": np.array([[1e-7, 2e-7]]), "b": np.array([[1e-7, 1e-7]])},
    ...                  np.array([[False, True]])).tolist()
    [[2e-07, -1.0]]
    """
    shape = forbidden.shape
    total = np.zeros(shape)
    for arr in event_maps_per_h.values():
        total = total + arr  # (3.17)
    return np.asarray(np.where(forbidden, FORBIDDEN, total))  # (3.16)


# --------------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EventStats:
    """Statistics of one event map over the allowed cells (like Table 3.4)."""

    min_per_h: float
    max_per_h: float
    mean_per_h: float
    kernel_lost_mass: float
    expected_energy_j: float
    expected_lethal_area_m2: float
    mean_drop_time_s: float
    n_samples: int
    kernel_shape: tuple[int, int]


@dataclass(frozen=True)
class TotalStats:
    """Statistics of the merged map over the allowed cells."""

    min_per_h: float
    max_per_h: float
    mean_per_h: float
    forbidden_cells: int
    cells_above_elos: int
    area_above_elos_m2: float
    elos_per_h: float


@dataclass(frozen=True)
class EventRisk:
    """Everything computed for one descent event.

    ``p_casualty_per_h = rate_per_h * p_impact * p_fatality`` (3.2), per cell, before merging.
    """

    event: str
    rate_per_h: float
    kernel: ImpactKernel
    p_impact: FloatArray
    expected_sheltering: FloatArray
    p_fatality: FloatArray
    p_casualty_per_h: FloatArray
    stats: EventStats


@dataclass(frozen=True)
class RiskResult:
    """Result of :func:`assess_risk`.

    Attributes
    ----------
    events : per-event results, for the events assessed (an event whose rate is 0, such as the
        EVO's parachute, is listed in ``skipped_events`` instead).
    total_per_h : the merged risk-based map R of (3.16), -1 where forbidden.
    forbidden : the mask of (3.16).
    stats : statistics of ``total_per_h`` over the allowed cells.
    skipped_events : events not assessed, with the reason.
    """

    events: Mapping[str, EventRisk]
    total_per_h: FloatArray
    forbidden: BoolArray
    stats: TotalStats
    skipped_events: Mapping[str, str] = field(default_factory=dict)


# --------------------------------------------------------------------------------------------------
# Assessment
# --------------------------------------------------------------------------------------------------


def _max_radius_cells(shape: tuple[int, int], cell_size_m: float, params: RiskParams) -> tuple[int, int]:
    rr, rc = shape[0] - 1, shape[1] - 1
    if params.max_kernel_radius_m is not None:
        cap = math.floor(params.max_kernel_radius_m / cell_size_m)
        rr, rc = min(rr, cap), min(rc, cap)
    return (rr, rc)


def _event_samples(
    event: str, aircraft: Aircraft, mission: MissionProfile, params: RiskParams, rng: np.random.Generator
) -> ImpactSamples:
    n = params.n_samples
    s = params.sampling()
    if event == "flyaway":
        wn, we = sample_wind(mission.wind_speed_mps, mission.wind_direction_rad, n, rng)
        return sample_flyaway(aircraft, mission.altitude_m, wn, we, rng, s)
    sampler = {"ballistic": sample_ballistic, "glide": sample_glide, "parachute": sample_parachute}[event]
    air = sampler(aircraft, mission.altitude_m, n, rng, s)
    wn, we = sample_wind(mission.wind_speed_mps, mission.wind_direction_rad, n, rng)
    return apply_wind(air, wn, we)  # (3.7)


def event_kernel(
    event: str,
    aircraft: Aircraft,
    mission: MissionProfile,
    params: RiskParams,
    cell_size_m: float,
    max_radius_cells: tuple[int, int],
    rng: np.random.Generator,
) -> ImpactKernel:
    """Monte Carlo impact kernel of one event on a grid of ``cell_size_m`` (§3.3.1-3.3.5).

    Examples
    --------
    >>> import numpy as np
    >>> from app.riskmap.aircraft import get_aircraft
    >>> k = event_kernel("glide", get_aircraft("mavic"), MissionProfile(), RiskParams(n_samples=2000),
    ...                  10.0, (50, 50), np.random.default_rng(0))
    >>> abs(float(k.pdf.sum()) + k.lost_mass - 1.0) < 1e-12
    True
    """
    if event not in EVENTS:
        raise InvalidRiskParams("event", f"must be one of {EVENTS}, got {event!r}")
    smp = _event_samples(event, aircraft, mission, params, rng)
    a_exp = lethal_area_m2(smp.angle_rad(), aircraft.radius_m, params.person_radius_m, params.person_height_m)
    return build_kernel(smp, cell_size_m, aircraft.mass_kg, a_exp, max_radius_cells)


def _clean(a: FloatArray) -> FloatArray:
    """Clip FFT round-off: negative values and values 1e-12 below the map's maximum become 0."""
    a = np.maximum(a, 0.0)
    top = float(a.max(initial=0.0))
    if top > 0:
        a[a < 1e-12 * top] = 0.0
    return a


def _stats_of(values: FloatArray, allowed: BoolArray) -> tuple[float, float, float]:
    if not allowed.any():
        return (math.nan, math.nan, math.nan)
    v = values[allowed]
    return (float(v.min()), float(v.max()), float(v.mean()))


def assess_risk(
    layers: RiskLayers,
    aircraft: Aircraft,
    mission: MissionProfile,
    params: RiskParams,
    rng: np.random.Generator,
    progress: ProgressCallback | None = None,
) -> RiskResult:
    """Risk-based map of one aircraft and mission over the layers (§3.3, (3.2), (3.10)-(3.17)).

    For each event e with a non-zero rate: the Monte Carlo impact kernel (PDF, PDF x A_exp, E[E]),
    ``P_impact = sum_u PDF(u) A_exp(u) D(x+u)`` (3.11), ``E[S] = sum_u PDF(u) S(x+u)`` (3.13)
    (normalised by the kernel mass on the map), ``P_fatality(E[E], E[S])`` (3.12) and
    ``P_casualty^e = P_event^e P_impact P_fatality`` (3.2); then the merging (3.16)-(3.17).
    Impacts off the map meet no population.

    Parameters
    ----------
    layers : RiskLayers
    aircraft : Aircraft
    mission : MissionProfile
    params : RiskParams
    rng : numpy.random.Generator
        The only source of randomness; the same seed gives the same map.
    progress : callable(fraction, phase) or None
        Called with a fraction in [0, 1] and a phase name (``"<event>: monte carlo"``,
        ``"<event>: correlation"``, ``"merging"``, ``"done"``).

    Examples
    --------
    >>> import numpy as np
    >>> from app.riskmap.aircraft import get_aircraft
    >>> res = assess_risk(RiskLayers.uniform((20, 20), 10.0, 0.0), get_aircraft("phantom4"),
    ...                   MissionProfile(), RiskParams(n_samples=2000), np.random.default_rng(0))
    >>> float(res.total_per_h.max())  # nobody on the ground: no risk
    0.0
    """
    if not isinstance(layers, RiskLayers):
        raise TypeError("layers must be a RiskLayers")
    shape = layers.shape
    cs = float(layers.cell_size_m)
    rates = aircraft.event_rates.as_dict()
    todo = [e for e in params.events if rates[e] > 0.0]
    skipped = {e: "event rate is 0" for e in params.events if rates[e] <= 0.0}
    n_steps = 2 * len(todo) + 1
    step = 0

    def report(phase: str) -> None:
        if progress is not None:
            progress(min(1.0, step / n_steps), phase)

    on_map = np.ones(shape)
    correlator = None
    if params.method == "fft":
        correlator = FFTCorrelator(
            {"population": layers.population_per_m2, "sheltering": layers.sheltering, "on_map": on_map},
            workers=params.fft_workers,
        )
    forbidden = forbidden_mask(layers, mission)
    allowed = ~forbidden
    max_r = _max_radius_cells(shape, cs, params)
    results: dict[str, EventRisk] = {}
    for event in todo:
        report(f"{event}: monte carlo")
        kernel = event_kernel(event, aircraft, mission, params, cs, max_r, rng)
        step += 1
        report(f"{event}: correlation")
        if correlator is not None:
            p_imp = correlator.correlate(kernel.lethal_pdf_m2, ["population"])[0]
            s_sum, mass = correlator.correlate(kernel.pdf, ["sheltering", "on_map"])
        else:
            p_imp = correlate_direct(kernel.lethal_pdf_m2, layers.population_per_m2)  # (3.11)
            s_sum = correlate_direct(kernel.pdf, layers.sheltering)
            mass = correlate_direct(kernel.pdf, on_map)
        p_imp = _clean(p_imp)  # (3.11)
        with np.errstate(divide="ignore", invalid="ignore"):
            e_s = np.where(mass > 1e-12, s_sum / mass, layers.sheltering)  # (3.13)
        e_s = np.clip(e_s, 0.0, 10.0)
        p_fat = p_fatality(kernel.expected_energy_j, e_s, params.alpha_j, params.beta_j)  # (3.12), (3.14)
        p_cas = rates[event] * p_imp * p_fat  # (3.2)
        mn, mx, av = _stats_of(p_cas, allowed)
        results[event] = EventRisk(
            event=event,
            rate_per_h=rates[event],
            kernel=kernel,
            p_impact=p_imp,
            expected_sheltering=e_s,
            p_fatality=p_fat,
            p_casualty_per_h=p_cas,
            stats=EventStats(
                min_per_h=mn,
                max_per_h=mx,
                mean_per_h=av,
                kernel_lost_mass=kernel.lost_mass,
                expected_energy_j=kernel.expected_energy_j,
                expected_lethal_area_m2=kernel.expected_lethal_area_m2,
                mean_drop_time_s=kernel.mean_drop_time_s,
                n_samples=kernel.n_samples,
                kernel_shape=(int(kernel.pdf.shape[0]), int(kernel.pdf.shape[1])),
            ),
        )
        step += 1
    report("merging")
    total = merge_event_maps({e: r.p_casualty_per_h for e, r in results.items()}, forbidden)
    mn, mx, av = _stats_of(total, allowed)
    above = int(np.count_nonzero(allowed & (total > params.elos_per_h)))
    stats = TotalStats(
        min_per_h=mn,
        max_per_h=mx,
        mean_per_h=av,
        forbidden_cells=int(np.count_nonzero(forbidden)),
        cells_above_elos=above,
        area_above_elos_m2=above * cs * cs,
        elos_per_h=params.elos_per_h,
    )
    step = n_steps
    report("done")
    return RiskResult(
        events=results, total_per_h=total, forbidden=forbidden, stats=stats, skipped_events=skipped
    )
