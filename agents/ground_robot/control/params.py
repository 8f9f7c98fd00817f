"""Parameters of the ground-robot local planners (PF-MPEPC, thesis Ch. 8 / Table 9.1; VFH+ [202]).

All parameters live in frozen dataclasses; every field carries its unit in its name. Defaults are
the Courier tuning of Table 9.1 (gamma=0.2, h=0.5, z=0.7, lambda_1..4 = 3.0, 0.1, 0.5, 0.7,
T_h = 4 s, f_c = 5 Hz, H_p = 20). :meth:`PFMPEPCParams.chapter8` gives the set-up of the
experiment of §8.6 (10 Hz, 40 steps over 4 s, lambda_1..4 = 2.0, 2.5, 0.9, 0.7).

Values the thesis does not give (odometry noise, equilibrium-point disturbance, likelihood width,
acceleration limits, costmap decay) are chosen here, documented per field, and can be overridden.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

__all__ = ["CostmapParams", "KeepRight", "MotionNoise", "PFMPEPCParams", "PeopleReaction", "VFHParams"]


@dataclass(frozen=True)
class MotionNoise:
    """Sampled odometry motion model noise (Thrun, Burgard, Fox [195], Table 5.6, variance form).

    ``var(rot1) = a1*rot1**2 + a2*trans**2``, ``var(trans) = a3*trans**2 + a4*(rot1**2 + rot2**2)``,
    ``var(rot2) = a1*rot2**2 + a2*trans**2``. Dimensionless ratios (rad^2/rad^2, rad^2/m^2,
    m^2/m^2, m^2/rad^2). Rotation is noisier than translation, as in Fig. 8.3.
    """

    a1_rot_from_rot: float = 0.05
    a2_rot_from_trans: float = 0.01
    a3_trans_from_trans: float = 0.01
    a4_trans_from_rot: float = 0.005


@dataclass(frozen=True)
class CostmapParams:
    """ROS-style costmap values (§8.6): 0 free ... 252 decaying, 253 inscribed, 254 lethal.

    A cell at distance ``d`` (m) from the nearest obstacle has cost 254 when it holds the
    obstacle, 253 when ``d <= robot_radius_m`` (the robot centre there means collision), and
    ``252 * exp(-decay_per_m * (d - robot_radius_m))`` beyond, cut to 0 past
    ``inflation_radius_m`` (costmap_2d's inflation layer).
    """

    resolution_m: float = 0.05
    robot_radius_m: float = 0.20
    inflation_radius_m: float = 0.80
    decay_per_m: float = 6.0
    occupied_threshold: int = 65
    """Occupancy-grid value (0..100, -1 unknown) from which a cell counts as an obstacle."""
    unknown_is_obstacle: bool = False


@dataclass(frozen=True)
class PeopleReaction:
    """How predicted people react to the robot (:mod:`.interaction`; not in the thesis, issue 11).

    A person walking at least ``min_speed_mps`` keeps its tracked velocity as the desired one
    (relaxation ``tau_s``) and is pushed, times ``c_push``, by the robot's repulsive potential
    ``strength_mps2 * range_m * exp(-(b - radii) / range_m)`` on the ellipse that the robot's nominal
    velocity times ``dt_pred_s`` stretches ahead of it (Helbing & Molnar 1995, eqs. 3-4), and
    sideways, times ``c_side`` of the same magnitude, away from the robot's side (its right when
    within ``tie_m`` of the robot's line; the side is kept once the push exceeds ``commit_mps2``);
    ``c_behind`` outside ``fov_half_rad`` of its walking direction; sideways speed at most
    ``max_side_mps``, backwards at most ``max_back_mps``.
    Defaults: Helbing & Molnar's V0 / sigma = 2.1 / 0.3 m, tau, prediction time, field of view and c.
    """

    strength_mps2: float = 7.0
    range_m: float = 0.3
    dt_pred_s: float = 2.0
    tau_s: float = 0.5
    c_push: float = 1.0
    c_side: float = 0.5
    c_behind: float = 0.5
    fov_half_rad: float = math.radians(100.0)
    tie_m: float = 0.05
    commit_mps2: float = 0.2
    max_side_mps: float = 0.6
    max_back_mps: float = 0.6
    min_speed_mps: float = 0.3


@dataclass(frozen=True)
class KeepRight:
    """Keep right of a person walking head-on (:mod:`.convention`; not in the thesis, issue 11).

    A person counts when walking at least ``min_speed_mps`` within ``oncoming_rad`` of head-on along
    the path, ahead of the robot within ``range_m`` and within ``band_m`` of the path's line. The
    local goal moves across the path so the robot passes ``pass_m`` (centre to centre) to the
    person's side, right first, at most ``max_shift_m``, onto a point of cost at most ``max_cost``
    (searched in steps of ``step_m``); a side leaving less than ``min_pass_m`` is not taken.
    """

    range_m: float = 6.0
    band_m: float = 1.2
    oncoming_rad: float = math.radians(45.0)
    min_speed_mps: float = 0.3
    pass_m: float = 0.8
    min_pass_m: float = 0.3
    max_shift_m: float = 0.8
    max_cost: float = 60.0
    step_m: float = 0.05


@dataclass(frozen=True)
class PFMPEPCParams:
    """PF-MPEPC parameters. Defaults: Table 9.1 (Courier). See :meth:`chapter8` for §8.6.

    The control law (8.8)-(8.9) uses ``gamma``, ``k`` (the thesis' ``z`` in Table 9.1) and ``h``.
    """

    # control law (8.8)-(8.9), Table 9.1
    gamma_per_s: float = 0.2
    h: float = 0.5
    k_per_s: float = 0.7
    # cost (8.28), Table 9.1
    lambda_position: float = 3.0
    lambda_angular_velocity: float = 0.1
    lambda_acceleration: float = 0.5
    lambda_obstacle: float = 0.7
    # horizon, Table 9.1: T_h = 4 s, f_c = 5 Hz, H_p = 20 -> step T_h / H_p = 0.2 s
    horizon_s: float = 4.0
    horizon_steps: int = 20
    control_rate_hz: float = 5.0
    # limits (8.29)-(8.30), §8.6 for velocities; accelerations are not given in the thesis
    v_max_mps: float = 0.4
    v_min_mps: float = 0.0
    """No reversing by default: the lidar looks forward (270 deg)."""
    w_max_radps: float = 0.5
    a_max_mps2: float = 0.5
    dw_max_radps2: float = 1.0
    # search space of the equilibrium point, §8.6
    rho_bounds_m: tuple[float, float] = (0.0, 2.0)
    alpha_bounds_rad: tuple[float, float] = (-math.pi / 2, math.pi / 2)
    beta_bounds_rad: tuple[float, float] = (-math.pi / 2, math.pi / 2)
    # optimiser: 300 trajectories per cycle (§8.6)
    n_candidates: int = 300
    elite_fraction: float = 0.1
    refine_fraction: float = 0.4
    """Share of the candidates spent in the second (cross-entropy) round around the elite."""
    # particle filters (8.23)-(8.27)
    n_particles: int = 50
    motion_noise: MotionNoise = field(default_factory=MotionNoise)
    ep_noise_std: tuple[float, float, float] = (0.02, 0.01, 0.01)
    """Std of the disturbance v ~ N(0, Sigma) of (8.24) on (rho [m], alpha [rad], beta [rad])."""
    likelihood_sigma: float = 0.05
    """sigma of (8.26), on the vector (rho [m], alpha [rad], beta [rad])."""
    resample_threshold_fraction: float = 0.5
    """N_T of (8.27) as a fraction of the number of particles."""
    # robot and goal
    robot_radius_m: float = 0.20
    goal_tolerance_m: float = 0.10
    collision_cost: float = 253.0
    """Costmap value from which a predicted position counts as a collision (inscribed)."""
    evade_min_s: float | None = 1.0
    """When every candidate is likely to collide within the horizon (people walking at the robot, whose
    constant-velocity prediction crosses every trajectory, standing still included), the candidate whose
    first likely collision comes latest is driven if that is at least this far ahead (ties: lowest J),
    instead of braking; the next cycle predicts again. None: always brake (blocked). Not in the thesis,
    which leaves this case to the recovery behaviours."""
    people_react: PeopleReaction | None = None
    """Predict that walking people give way to each candidate's robot path (:mod:`.interaction`);
    None: the given (constant-velocity) prediction as it is, for every candidate."""
    keep_right: KeepRight | None = None
    """Move the local goal to pass a person walking head-on on the robot's right (:mod:`.convention`);
    None: the goal as given."""

    def __post_init__(self) -> None:
        if self.horizon_steps < 1 or self.n_particles < 1 or self.n_candidates < 2:
            raise ValueError("horizon_steps, n_particles >= 1 and n_candidates >= 2 required")
        if min(self.gamma_per_s, self.h, self.k_per_s) <= 0.0:
            raise ValueError("gamma, h, k must be > 0 (8.6)-(8.9)")
        if self.v_max_mps <= 0.0 or self.w_max_radps <= 0.0:
            raise ValueError("velocity limits must be > 0")
        if self.a_max_mps2 <= 0.0 or self.dw_max_radps2 <= 0.0:
            raise ValueError("acceleration limits must be > 0")
        if self.likelihood_sigma <= 0.0:
            raise ValueError("likelihood_sigma must be > 0")
        if self.evade_min_s is not None and not self.evade_min_s > 0.0:
            raise ValueError("evade_min_s must be > 0 or None")

    @property
    def dt_s(self) -> float:
        """Prediction step T_h / H_p (s)."""
        return self.horizon_s / self.horizon_steps

    @classmethod
    def chapter8(cls, **overrides: object) -> PFMPEPCParams:
        """The §8.6 experiment: T = 4 s at 10 Hz (40 poses), lambda = 2.0, 2.5, 0.9, 0.7.

        >>> PFMPEPCParams.chapter8().horizon_steps, PFMPEPCParams.chapter8().dt_s
        (40, 0.1)
        """
        base = cls(
            lambda_position=2.0,
            lambda_angular_velocity=2.5,
            lambda_acceleration=0.9,
            lambda_obstacle=0.7,
            horizon_s=4.0,
            horizon_steps=40,
            control_rate_hz=10.0,
        )
        return replace(base, **overrides)  # type: ignore[arg-type]


@dataclass(frozen=True)
class VFHParams:
    """VFH+ parameters (Ulrich & Borenstein 1998 [202]); names follow the paper's symbols."""

    sector_deg: float = 5.0
    """alpha, angular resolution of the polar histogram (72 sectors)."""
    window_radius_m: float = 2.5
    """Radius of the active window (d_max); magnitude a - b d^2 vanishes there."""
    robot_radius_m: float = 0.20
    safety_m: float = 0.05
    """d_s; the enlargement radius is r_{r+s} = robot_radius + safety."""
    magnitude_b: float = 0.5
    """b of m = c^2 (a - b d^2) in 1/m^2; a follows from a - b d_max^2 = 1 as in [202]."""
    tau_low: float = 1.5
    tau_high: float = 3.0
    """With b = 0.5 one cell nearer than 1.5 m is enough to block its sectors."""
    wide_valley_sectors: int = 16
    """s_max: an opening of more than s_max sectors is a wide valley."""
    mu_target: float = 5.0
    mu_heading: float = 2.0
    mu_previous: float = 2.0
    v_max_mps: float = 0.4
    v_min_mps: float = 0.0
    w_max_radps: float = 0.5
    a_max_mps2: float = 0.5
    dw_max_radps2: float = 1.0
    dt_s: float = 0.1
    heading_gain_per_s: float = 1.5
    """Angular velocity = gain * (chosen direction - heading), saturated."""
    goal_slowdown_per_s: float = 0.5
    """v <= goal_slowdown * distance to the goal."""
    goal_tolerance_m: float = 0.10
    histogram_cell_m: float = 0.05
    """Scan endpoints are binned into cells of this size (certainty value = hit count, capped)."""
    certainty_max: int = 1
    preview_steps: int = 20
    """Length of the constant-command trajectory returned for the dashboard."""

    def __post_init__(self) -> None:
        if not 0.0 < self.sector_deg <= 45.0 or 360.0 % self.sector_deg > 1e-9:
            raise ValueError("sector_deg must divide 360 and be in (0, 45]")
        if self.tau_low > self.tau_high:
            raise ValueError("tau_low must be <= tau_high")

    @property
    def n_sectors(self) -> int:
        """Number of sectors of the polar histogram."""
        return round(360.0 / self.sector_deg)
