"""The four descent events of thesis §3.3.1-3.3.4, as vectorised models and Monte Carlo samplers.

Frames and signs
----------------
* Horizontal positions and velocities are NED: ``north``, ``east`` in metres (m/s), relative to the
  failure point (the cell where the descent starts). Headings are NED angles in radians: 0 = north,
  pi/2 = east.
* Vertical speed is positive *downwards* (``vy0_mps > 0`` means already descending), as in casex.
* The samplers return impacts in the *air* (wind) frame; :func:`app.riskmap.kernels.apply_wind`
  moves them to the ground frame (§3.3.5). The fly-away is built directly in the ground frame.

Ballistic model
---------------
The ballistic descent is la Cour-Harbo's closed-form approximation [33] of the quadratic-drag ODE
``m dv/dt = m g - c |v| v`` (3.3), split as (3.4)-(3.5): the same model as casex 1.2.3's
``BallisticDescent2ndOrderDragApproximation`` (vectorised over all inputs here, written with
``log1p``/``expm1``/``asinh`` so that a vanishing drag tends to the drag-free parabola, and extended
to initial horizontal speeds below the vertical one, which casex rejects). It differs from the exact
ODE by up to ~9 % in distance (see ``data/casex/SOURCE.md``); :func:`ballistic_descent_ode`
integrates the exact ODE for comparison.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.riskmap.aircraft import Aircraft, Normal

FloatArray = NDArray[np.float64]

GRAVITY_MPS2 = 9.81
AIR_DENSITY_KGPM3 = 1.225
# Highest altitude above ground the descent models support. They hold the air density at its
# sea-level value; in the ISA atmosphere it is 18 % lower at 2000 m, so the terminal velocity is
# ~10 % higher there, the order of the closed form's own error against the exact ODE (~9 %). The
# closed form itself stays finite at any altitude.
MAX_ALTITUDE_M = 2000.0

__all__ = [
    "AIR_DENSITY_KGPM3",
    "GRAVITY_MPS2",
    "MAX_ALTITUDE_M",
    "BallisticImpact",
    "BallisticState",
    "ImpactSamples",
    "SamplingSettings",
    "ballistic_descent",
    "ballistic_descent_ode",
    "ballistic_state_at",
    "drag_constant_kgpm",
    "glide_descent",
    "parachute_terminal_velocity_mps",
    "sample_ballistic",
    "sample_flyaway",
    "sample_glide",
    "sample_parachute",
    "terminal_velocity_mps",
]


def drag_constant_kgpm(
    frontal_area_m2: ArrayLike, drag_coefficient: ArrayLike, air_density_kgpm3: float = AIR_DENSITY_KGPM3
) -> FloatArray:
    """The constant c of (3.3): ``c = 0.5 rho Cd A`` [kg/m].

    Examples
    --------
    >>> round(float(drag_constant_kgpm(0.02, 0.7)), 9)
    0.008575
    """
    return np.asarray(0.5 * air_density_kgpm3 * np.asarray(drag_coefficient) * np.asarray(frontal_area_m2))


def terminal_velocity_mps(mass_kg: ArrayLike, c_kgpm: ArrayLike, g_mps2: float = GRAVITY_MPS2) -> FloatArray:
    """Terminal velocity of (3.5): ``sqrt(m g / c)``.

    Examples
    --------
    >>> round(float(terminal_velocity_mps(1.38, drag_constant_kgpm(0.02, 0.7))), 2)
    39.73
    """
    return np.asarray(np.sqrt(np.asarray(mass_kg) * g_mps2 / np.asarray(c_kgpm)))


def parachute_terminal_velocity_mps(
    mass_kg: ArrayLike,
    drag_coefficient: ArrayLike,
    area_m2: ArrayLike,
    air_density_kgpm3: float = AIR_DENSITY_KGPM3,
    g_mps2: float = GRAVITY_MPS2,
) -> FloatArray:
    """Descent speed under a deployed parachute (§3.3.3): ``sqrt(2 m g / (rho Cd A))``.

    Examples
    --------
    >>> round(float(parachute_terminal_velocity_mps(3.75, 1.3, 1.0)), 2)
    6.8
    """
    return np.asarray(
        np.sqrt(
            2.0
            * np.asarray(mass_kg)
            * g_mps2
            / (air_density_kgpm3 * np.asarray(drag_coefficient) * np.asarray(area_m2))
        )
    )


@dataclass(frozen=True)
class BallisticImpact:
    """Impact of a ballistic descent (arrays broadcast from the inputs).

    Attributes
    ----------
    distance_m : horizontal distance from the failure point to the impact, along the heading.
    velocity_x_mps : horizontal impact speed (air-relative).
    velocity_y_mps : vertical impact speed, positive downwards.
    time_s : drop time.
    """

    distance_m: FloatArray
    velocity_x_mps: FloatArray
    velocity_y_mps: FloatArray
    time_s: FloatArray

    @property
    def velocity_mps(self) -> FloatArray:
        """Impact speed."""
        return np.asarray(np.hypot(self.velocity_x_mps, self.velocity_y_mps))

    @property
    def angle_rad(self) -> FloatArray:
        """Impact angle from the horizontal (radians; casex returns the same, in radians)."""
        return np.asarray(np.arctan2(self.velocity_y_mps, self.velocity_x_mps))


@dataclass(frozen=True)
class BallisticState:
    """State of a ballistic descent at a given time (horizontal distance, drop height, velocities)."""

    distance_m: FloatArray
    drop_m: FloatArray
    velocity_x_mps: FloatArray
    velocity_y_mps: FloatArray


class _Closed:
    """Pieces of la Cour-Harbo's closed form for given m, c, g (all arrays broadcast)."""

    def __init__(self, m: FloatArray, c: FloatArray, g: float) -> None:
        self.m = m
        self.c = c
        self.g = g
        self.mc = m / c  # m / c [m]
        self.gam = np.sqrt(m * g / c)  # terminal velocity, "Gamma"

    # vertical, descending branch: vy = Gam tanh(g t / Gam + Hd)
    def Hd(self, vy: FloatArray) -> FloatArray:
        return np.asarray(np.arctanh(vy / self.gam))

    def Gd(self, vy: FloatArray) -> FloatArray:
        return np.asarray(-0.5 * np.log1p(-((vy / self.gam) ** 2)))

    def Gu(self, vy: FloatArray) -> FloatArray:
        return np.asarray(-0.5 * np.log1p((vy / self.gam) ** 2))

    def t_top(self, vy_up: FloatArray) -> FloatArray:
        return np.asarray(-self.gam / self.g * np.arctan(vy_up / self.gam))

    def t_cross(self, tt: FloatArray, vx: FloatArray, hd: FloatArray) -> FloatArray:
        g, gam = self.g, self.gam
        num = self.m * (g * tt - gam * hd + vx * (1.0 + (hd - g / gam * tt) ** 2))
        den = self.m * g + vx * self.c * (g * tt - gam * hd)
        return np.asarray(num / den)

    def t_drop(self, y: FloatArray, hd: FloatArray, gd: FloatArray) -> FloatArray:
        # Gam/g (arccosh(exp(c y / m + Gd)) - Hd), with arccosh(e^z) for z >= 0 written as
        # z + log1p(sqrt(-expm1(-2 z))): finite for every z (exp(2 z) overflowed beyond z ~ 355)
        # and without cancellation near z = 0, where it tends to sqrt(2 z)
        z = np.maximum(y / self.mc + gd, 0.0)
        return np.asarray(self.gam / self.g * (_arccosh_exp(z) - hd))

    def vy_up(self, t: FloatArray, hu: FloatArray) -> FloatArray:
        return np.asarray(self.gam * np.tan(self.g * t / self.gam + hu))

    def vy_down(self, t: FloatArray, hd: FloatArray) -> FloatArray:
        return np.asarray(self.gam * np.tanh(self.g * t / self.gam + hd))

    def vx_before(self, t: FloatArray, vx: FloatArray) -> FloatArray:
        return np.asarray(vx / (1.0 + t * vx / self.mc))

    def vx_after(self, t: FloatArray, vx: FloatArray, hd: FloatArray, gd: FloatArray) -> FloatArray:
        # vx e^Gd / cosh(u), through log cosh so that a long fall gives 0 without overflowing cosh
        return np.asarray(vx * np.exp(gd - _log_cosh(self.g * t / self.gam + hd)))

    def x_before(self, t: FloatArray, vx: FloatArray) -> FloatArray:
        return np.asarray(self.mc * np.log1p(vx * t / self.mc))

    def x_after(
        self, t: FloatArray, vx: FloatArray, vy: FloatArray, hd: FloatArray, gd: FloatArray
    ) -> FloatArray:
        u = self.g * t / self.gam + hd
        return np.asarray(
            # arctan(sinh(u)) = 2 arctan(tanh(u / 2)) (the Gudermannian), finite for large u
            vx
            * np.exp(gd)
            * self.gam
            / self.g
            * (2.0 * np.arctan(np.tanh(0.5 * u)) - np.arcsin(vy / self.gam))
        )

    def y_up(self, t: FloatArray, hu: FloatArray, gu: FloatArray) -> FloatArray:
        return np.asarray(-self.mc * (np.log(np.cos(self.g * t / self.gam + hu)) - gu))

    def y_down(self, t: FloatArray, hd: FloatArray, gd: FloatArray) -> FloatArray:
        return np.asarray(self.mc * (_log_cosh(self.g * t / self.gam + hd) - gd))


def _arccosh_exp(z: FloatArray) -> FloatArray:
    """``arccosh(exp(z))`` for ``z >= 0``, finite for every finite z (log-sum-exp form)."""
    return np.asarray(z + np.log1p(np.sqrt(-np.expm1(-2.0 * z))))


def _log_cosh(u: FloatArray) -> FloatArray:
    a = np.abs(u)
    return np.asarray(a + np.log1p(np.exp(-2.0 * a)) - math.log(2.0))


@dataclass(frozen=True)
class _Phases:
    cf: _Closed
    vx0: FloatArray
    vy_m: FloatArray  # initial downward speed, >= 0
    hd0: FloatArray
    gd0: FloatArray
    t_top: FloatArray
    t_c: FloatArray
    x1: FloatArray
    vx_top: FloatArray
    y_top: FloatArray  # height gained before the top, <= 0
    vix_c: FloatArray
    viy_c: FloatArray
    hdc: FloatArray
    gdc: FloatArray


def _phases(m: FloatArray, c: FloatArray, g: float, vx0: FloatArray, vy0: FloatArray) -> _Phases:
    cf = _Closed(m, c, g)
    # the closed form needs |vy0| below the terminal velocity (casex thresholds the same way)
    vy0 = np.minimum(vy0, 0.999 * cf.gam)
    vy_m = np.where(vy0 < 0.0, 0.0, vy0)
    vy_n = np.where(vy0 >= 0.0, 0.0, vy0)
    hd0 = cf.Hd(vy_m)
    gd0 = cf.Gd(vy_m)
    t_top = cf.t_top(vy_n)
    x1 = cf.x_before(t_top, vx0)
    t_c = cf.t_cross(t_top, vx0, hd0)
    # casex: the continued-fraction approximation of t_c can fail (negative) -> never cross
    t_c = np.where(t_c < 0.0, np.inf, t_c)
    # extension: when the vertical speed already exceeds the horizontal one, the crossing is now
    t_c = np.where((vx0 <= vy_m) & (vy_n == 0.0), 0.0, t_c)
    y_top = cf.Gu(vy_n) * cf.mc
    vx_top = cf.vx_before(t_top, vx0)
    t_c_fin = np.where(np.isfinite(t_c), t_c, 0.0)
    vix_c = cf.vx_before(t_c_fin, vx0)
    viy_c = np.minimum(0.999 * cf.gam, cf.vy_down(t_c_fin - t_top, hd0))
    viy_c = np.maximum(viy_c, 0.0)
    return _Phases(
        cf, vx0, vy_m, hd0, gd0, t_top, t_c, x1, vx_top, y_top, vix_c, viy_c, cf.Hd(viy_c), cf.Gd(viy_c)
    )


def _bcast(*arrays: ArrayLike) -> list[FloatArray]:
    return [
        np.asarray(a, dtype=np.float64) for a in np.broadcast_arrays(*[np.asarray(a, float) for a in arrays])
    ]


def ballistic_descent(
    mass_kg: ArrayLike,
    c_kgpm: ArrayLike,
    altitude_m: ArrayLike,
    vx0_mps: ArrayLike,
    vy0_mps: ArrayLike = 0.0,
    g_mps2: float = GRAVITY_MPS2,
) -> BallisticImpact:
    """Impact of a ballistic descent, closed form of la Cour-Harbo (3.3)-(3.5).

    Parameters
    ----------
    mass_kg, c_kgpm : array_like
        Mass and drag constant ``c = 0.5 rho Cd A`` (> 0).
    altitude_m : array_like
        Height above ground at the failure (> 0).
    vx0_mps : array_like
        Initial horizontal speed (>= 0).
    vy0_mps : array_like
        Initial vertical speed, positive downwards (negative = climbing).

    Returns
    -------
    BallisticImpact
        Distance, velocities and drop time, broadcast over the inputs.

    Examples
    --------
    >>> imp = ballistic_descent(1.38, drag_constant_kgpm(0.02, 0.7), 50.0, 10.0)
    >>> round(float(imp.distance_m), 2), round(float(imp.time_s), 3)
    (29.5, 3.36)
    >>> float(ballistic_descent(1.0, 0.01, 20.0, 0.0).distance_m)  # hover: straight down
    0.0
    """
    m, c, h, vx0, vy0 = _bcast(mass_kg, c_kgpm, altitude_m, vx0_mps, vy0_mps)
    p = _phases(m, c, g_mps2, vx0, vy0)
    cf = p.cf
    t_d = cf.t_drop(h - p.y_top, p.hd0, p.gd0)
    t_i = p.t_top + t_d
    x2 = cf.x_before(np.minimum(t_i, p.t_c) - p.t_top, p.vx_top)
    after = t_i > p.t_c
    dt_after = np.where(after, t_i - np.where(np.isfinite(p.t_c), p.t_c, 0.0), 0.0)
    x3 = cf.x_after(dt_after, p.vix_c, p.viy_c, p.hdc, p.gdc)
    v_tx = np.where(after, cf.vx_after(dt_after, p.vix_c, p.hdc, p.gdc), cf.vx_before(t_i, vx0))
    v_ty = cf.vy_down(t_i - p.t_top, p.hd0)
    return BallisticImpact(np.asarray(p.x1 + x2 + x3), np.asarray(v_tx), np.asarray(v_ty), np.asarray(t_i))


def ballistic_state_at(
    time_s: ArrayLike,
    mass_kg: ArrayLike,
    c_kgpm: ArrayLike,
    vx0_mps: ArrayLike,
    vy0_mps: ArrayLike = 0.0,
    g_mps2: float = GRAVITY_MPS2,
) -> BallisticState:
    """State of the closed-form ballistic descent at ``time_s`` after the failure (no ground).

    ``drop_m`` is the height lost since the failure (negative while climbing). At the drop time
    returned by :func:`ballistic_descent`, ``drop_m`` equals the altitude and the velocities equal
    the impact velocities.

    Examples
    --------
    >>> s = ballistic_state_at(0.0, 1.0, 0.01, 12.0, 0.5)
    >>> [round(float(v), 9) + 0.0 for v in (s.distance_m, s.drop_m, s.velocity_x_mps, s.velocity_y_mps)]
    [0.0, 0.0, 12.0, 0.5]
    """
    t, m, c, vx0, vy0 = _bcast(time_s, mass_kg, c_kgpm, vx0_mps, vy0_mps)
    p = _phases(m, c, g_mps2, vx0, vy0)
    cf = p.cf
    climbing = t < p.t_top
    # horizontal
    x_clb = cf.x_before(np.minimum(t, p.t_top), vx0)
    x_mid = cf.x_before(np.clip(np.minimum(t, p.t_c) - p.t_top, 0.0, None), p.vx_top)
    t_c_fin = np.where(np.isfinite(p.t_c), p.t_c, 0.0)
    after = t > p.t_c
    dt_after = np.where(after, t - t_c_fin, 0.0)
    x_aft = cf.x_after(dt_after, p.vix_c, p.viy_c, p.hdc, p.gdc)
    x = np.where(climbing, cf.x_before(t, vx0), x_clb + x_mid + x_aft)
    vx = np.where(after, cf.vx_after(dt_after, p.vix_c, p.hdc, p.gdc), cf.vx_before(t, vx0))
    # vertical
    vy_n = np.where(vy0 >= 0.0, 0.0, np.maximum(vy0, -0.999 * cf.gam))
    hu = np.arctan2(vy_n, cf.gam)
    gu = cf.Gu(vy_n)
    t_up = np.minimum(t, p.t_top)
    y_clb = cf.y_up(t_up, hu, gu)
    vy_clb = cf.vy_up(t_up, hu)
    t_dn = np.clip(t - p.t_top, 0.0, None)
    y_dn = p.y_top + cf.y_down(t_dn, p.hd0, p.gd0)
    vy_dn = cf.vy_down(t_dn, p.hd0)
    y = np.where(climbing, y_clb, y_dn)
    vy = np.where(climbing, vy_clb, vy_dn)
    return BallisticState(np.asarray(x), np.asarray(y), np.asarray(vx), np.asarray(vy))


def ballistic_descent_ode(
    mass_kg: float,
    c_kgpm: float,
    altitude_m: float,
    vx0_mps: float,
    vy0_mps: float = 0.0,
    g_mps2: float = GRAVITY_MPS2,
) -> BallisticImpact:
    """Impact of the *exact* quadratic-drag ODE ``m dv/dt = m g - c |v| v`` (3.3), by RK45.

    A scalar reference (slow); ``c_kgpm = 0`` gives the drag-free parabola.

    Examples
    --------
    >>> imp = ballistic_descent_ode(1.0, 0.0, 19.62, 3.0)
    >>> round(float(imp.time_s), 6), round(float(imp.distance_m), 6)
    (2.0, 6.0)
    """
    from scipy.integrate import solve_ivp

    def rhs(_t: float, s: FloatArray) -> list[float]:
        vx, vy = s[2], s[3]
        sp = math.hypot(vx, vy)
        return [vx, vy, -c_kgpm / mass_kg * sp * vx, g_mps2 - c_kgpm / mass_kg * sp * vy]

    def hit(_t: float, s: FloatArray) -> float:
        return float(s[1] - altitude_m)

    hit.terminal = True  # type: ignore[attr-defined]
    t_max = 10.0 * (math.sqrt(2.0 * altitude_m / g_mps2) + altitude_m / max(1e-9, abs(vy0_mps)) + 10.0)
    sol = solve_ivp(
        rhs, (0.0, t_max), [0.0, 0.0, vx0_mps, vy0_mps], events=hit, rtol=1e-10, atol=1e-10, method="RK45"
    )
    te = float(sol.t_events[0][0])
    se = sol.y_events[0][0]
    return BallisticImpact(np.asarray(se[0]), np.asarray(se[2]), np.asarray(se[3]), np.asarray(te))


@dataclass(frozen=True)
class GlideImpact:
    """Impact of an uncontrolled glide (3.6)."""

    distance_m: FloatArray
    angle_rad: FloatArray
    time_s: FloatArray
    velocity_mps: FloatArray


def glide_descent(altitude_m: ArrayLike, glide_ratio: ArrayLike, glide_speed_mps: ArrayLike) -> GlideImpact:
    """Uncontrolled glide (3.6): distance ``gamma h``, angle ``atan(1/gamma)``, speed = glide speed.

    The drop time is the glide path length over the glide speed, ``h sqrt(1 + gamma^2) / v``.

    Examples
    --------
    >>> g = glide_descent(50.0, 12.0, 16.0)
    >>> float(g.distance_m), round(float(g.angle_rad), 4)
    (600.0, 0.0831)
    """
    h, gr, v = _bcast(altitude_m, glide_ratio, glide_speed_mps)
    return GlideImpact(
        np.asarray(gr * h),  # (3.6)
        np.asarray(np.arctan2(1.0, gr)),
        np.asarray(h * np.sqrt(1.0 + gr**2) / v),
        np.asarray(v),
    )


# --------------------------------------------------------------------------------------------------
# Monte Carlo samplers (§3.3, uncertain initial conditions)
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ImpactSamples:
    """Monte Carlo impacts of one descent event, one entry per sample.

    Attributes
    ----------
    north_m, east_m : impact point relative to the failure point (air frame until
        :func:`~app.riskmap.kernels.apply_wind` moves it to the ground frame).
    drop_time_s : time from the failure to the impact.
    v_north_mps, v_east_mps : horizontal impact velocity, air-relative until wind is applied.
    v_down_mps : vertical impact speed (positive downwards).
    wind_adds_velocity : whether the wind adds to the impact velocity (ballistic, parachute) or
        only drifts the impact point (glide, whose impact speed is the glide speed).
    in_ground_frame : ``True`` once the wind is applied (or for the fly-away, built in that frame).
    """

    north_m: FloatArray
    east_m: FloatArray
    drop_time_s: FloatArray
    v_north_mps: FloatArray
    v_east_mps: FloatArray
    v_down_mps: FloatArray
    wind_adds_velocity: bool
    in_ground_frame: bool = False

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.north_m.size)

    def speed_mps(self) -> FloatArray:
        """Impact speed of each sample."""
        return np.asarray(np.sqrt(self.v_north_mps**2 + self.v_east_mps**2 + self.v_down_mps**2))

    def angle_rad(self) -> FloatArray:
        """Impact angle from the horizontal of each sample."""
        return np.asarray(np.arctan2(self.v_down_mps, np.hypot(self.v_north_mps, self.v_east_mps)))

    def energy_j(self, mass_kg: float) -> FloatArray:
        """Kinetic energy at impact (3.15): ``0.5 m v^2``."""
        return np.asarray(0.5 * mass_kg * (self.v_north_mps**2 + self.v_east_mps**2 + self.v_down_mps**2))


@dataclass(frozen=True)
class SamplingSettings:
    """Physical constants and sampling bounds shared by the samplers.

    ``min_drag_coefficient`` and ``min_glide_ratio`` truncate the normal distributions of Table 3.2
    from below (some, e.g. the Bebop's parachute N(0.3, 0.2), reach non-physical values);
    ``min_altitude_m`` does the same for the altitude. Every normal is also truncated at +/- 3 std.
    """

    g_mps2: float = GRAVITY_MPS2
    air_density_kgpm3: float = AIR_DENSITY_KGPM3
    min_drag_coefficient: float = 0.05
    min_glide_ratio: float = 0.1
    min_altitude_m: float = 1.0
    flyaway_normal_std_m: float = 500.0


def _headings(rng: np.random.Generator, n: int) -> FloatArray:
    return rng.uniform(0.0, 2.0 * math.pi, n)  # flight direction U(0, 2 pi), §3.3


def _horizontal_speed(aircraft: Aircraft, rng: np.random.Generator, n: int) -> FloatArray:
    return aircraft.horizontal_speed_mps.sample(rng, n, low=0.0)


def sample_ballistic(
    aircraft: Aircraft, altitude_m: Normal, n: int, rng: np.random.Generator, s: SamplingSettings
) -> ImpactSamples:
    """Ballistic descent (§3.3.1) over uncertain altitude, speeds, drag coefficient and heading.

    Examples
    --------
    >>> import numpy as np
    >>> from app.riskmap.aircraft import get_aircraft
    >>> smp = sample_ballistic(get_aircraft("phantom4"), Normal(50, 5), 1000, np.random.default_rng(0),
    ...                        SamplingSettings())
    >>> smp.n, bool(np.all(smp.v_down_mps > 0))
    (1000, True)
    """
    h = altitude_m.sample(rng, n, low=s.min_altitude_m)
    vx = _horizontal_speed(aircraft, rng, n)
    vy = aircraft.vertical_speed_mps.sample(rng, n)
    cd = aircraft.ballistic_drag_coefficient.sample(rng, n, low=s.min_drag_coefficient)
    psi = _headings(rng, n)
    c = drag_constant_kgpm(aircraft.frontal_area_m2, cd, s.air_density_kgpm3)
    imp = ballistic_descent(aircraft.mass_kg, c, h, vx, vy, s.g_mps2)
    cn, se = np.cos(psi), np.sin(psi)
    return ImpactSamples(
        north_m=imp.distance_m * cn,
        east_m=imp.distance_m * se,
        drop_time_s=imp.time_s,
        v_north_mps=imp.velocity_x_mps * cn,
        v_east_mps=imp.velocity_x_mps * se,
        v_down_mps=imp.velocity_y_mps,
        wind_adds_velocity=True,
    )


def sample_glide(
    aircraft: Aircraft, altitude_m: Normal, n: int, rng: np.random.Generator, s: SamplingSettings
) -> ImpactSamples:
    """Uncontrolled glide (§3.3.2, (3.6)) over uncertain altitude, glide ratio and heading."""
    h = altitude_m.sample(rng, n, low=s.min_altitude_m)
    gr = aircraft.glide_ratio.sample(rng, n, low=s.min_glide_ratio)
    psi = _headings(rng, n)
    g = glide_descent(h, gr, aircraft.glide_speed_mps)
    vh = g.velocity_mps * np.cos(g.angle_rad)
    cn, se = np.cos(psi), np.sin(psi)
    return ImpactSamples(
        north_m=g.distance_m * cn,
        east_m=g.distance_m * se,
        drop_time_s=g.time_s,
        v_north_mps=vh * cn,
        v_east_mps=vh * se,
        v_down_mps=g.velocity_mps * np.sin(g.angle_rad),
        wind_adds_velocity=False,
    )


def sample_parachute(
    aircraft: Aircraft, altitude_m: Normal, n: int, rng: np.random.Generator, s: SamplingSettings
) -> ImpactSamples:
    """Parachute descent (§3.3.3).

    Ballistic fall (closed form) during the deployment time, then a vertical descent at the
    parachute's terminal velocity ``sqrt(2 m g / (rho Cd A))`` with no air-relative horizontal speed,
    so that the impact's horizontal velocity is the wind's (added by ``apply_wind``). If the
    aircraft hits the ground before the parachute opens, the impact is the ballistic one.

    Raises
    ------
    ValueError
        If the aircraft has no parachute.
    """
    if aircraft.parachute is None:
        raise ValueError(f"aircraft {aircraft.id!r} has no parachute")
    par = aircraft.parachute
    h = altitude_m.sample(rng, n, low=s.min_altitude_m)
    vx = _horizontal_speed(aircraft, rng, n)
    vy = aircraft.vertical_speed_mps.sample(rng, n)
    cd = aircraft.ballistic_drag_coefficient.sample(rng, n, low=s.min_drag_coefficient)
    cd_par = par.drag_coefficient.sample(rng, n, low=s.min_drag_coefficient)
    psi = _headings(rng, n)
    c = drag_constant_kgpm(aircraft.frontal_area_m2, cd, s.air_density_kgpm3)
    bal = ballistic_descent(aircraft.mass_kg, c, h, vx, vy, s.g_mps2)
    st = ballistic_state_at(par.deployment_time_s, aircraft.mass_kg, c, vx, vy, s.g_mps2)
    v_par = parachute_terminal_velocity_mps(
        aircraft.mass_kg, cd_par, par.area_m2, s.air_density_kgpm3, s.g_mps2
    )
    opened = bal.time_s > par.deployment_time_s
    remaining_m = np.maximum(h - st.drop_m, 0.0)
    dist = np.where(opened, st.distance_m, bal.distance_m)
    t = np.where(opened, par.deployment_time_s + remaining_m / v_par, bal.time_s)
    v_h = np.where(opened, 0.0, bal.velocity_x_mps)
    v_d = np.where(opened, v_par, bal.velocity_y_mps)
    cn, se = np.cos(psi), np.sin(psi)
    return ImpactSamples(
        north_m=dist * cn,
        east_m=dist * se,
        drop_time_s=np.asarray(t),
        v_north_mps=v_h * cn,
        v_east_mps=v_h * se,
        v_down_mps=np.asarray(v_d),
        wind_adds_velocity=True,
    )


def sample_flyaway(
    aircraft: Aircraft,
    altitude_m: Normal,
    wind_north_mps: FloatArray,
    wind_east_mps: FloatArray,
    rng: np.random.Generator,
    s: SamplingSettings,
) -> ImpactSamples:
    """Fly-away (§3.3.4), built directly in the ground (NED) frame; one sample per wind sample.

    Two equally likely contributions:

    * the aircraft flies straight in a uniform direction at its (sampled) airspeed, drifting with
      the wind, for a time whose density decreases linearly from 0 to the endurance: the impact
      probability decreases linearly with the travelled distance, and the wind changes the range;
    * it climbs or spirals in place: distance from the failure point half-normal with std
      ``s.flyaway_normal_std_m`` in a uniform direction.

    Either way the flight ends in an uncontrolled glide (3.6) in the flight direction, drifting
    with the wind during the glide; impact speed = glide speed, angle ``atan(1/gamma)``.
    """
    n = int(wind_north_mps.size)
    h = altitude_m.sample(rng, n, low=s.min_altitude_m)
    gr = aircraft.glide_ratio.sample(rng, n, low=s.min_glide_ratio)
    v_air = _horizontal_speed(aircraft, rng, n)
    psi = _headings(rng, n)
    cn, se = np.cos(psi), np.sin(psi)
    linear = rng.random(n) < 0.5
    # density 2 (1 - u) on [0, 1]: inverse CDF 1 - sqrt(1 - U)
    t_fly = aircraft.max_flight_time_s * (1.0 - np.sqrt(1.0 - rng.random(n)))
    r_norm = np.abs(rng.normal(0.0, s.flyaway_normal_std_m, n))
    n_end = np.where(linear, t_fly * (v_air * cn + wind_north_mps), r_norm * cn)
    e_end = np.where(linear, t_fly * (v_air * se + wind_east_mps), r_norm * se)
    g = glide_descent(h, gr, aircraft.glide_speed_mps)
    vh = g.velocity_mps * np.cos(g.angle_rad)
    return ImpactSamples(
        north_m=np.asarray(n_end + g.distance_m * cn + wind_north_mps * g.time_s),
        east_m=np.asarray(e_end + g.distance_m * se + wind_east_mps * g.time_s),
        drop_time_s=np.asarray(np.where(linear, t_fly, 0.0) + g.time_s),
        v_north_mps=vh * cn,
        v_east_mps=vh * se,
        v_down_mps=g.velocity_mps * np.sin(g.angle_rad),
        wind_adds_velocity=False,
        in_ground_frame=True,
    )
