"""VFH+ local planner (Ulrich & Borenstein 1998, [202] in the thesis): the second local planner.

Same contract as PF-MPEPC: a :class:`~.contract.LocalPlanProblem` in, a
:class:`~.contract.LocalPlanResult` out. The hysteresis of the binary histogram and the
previously chosen direction are the only state; they come in as ``state`` and go out in
``result.extras["state"]`` (pure function, no hidden memory).

Steps of one cycle (paper sections in brackets):

1. Histogram grid: scan endpoints (map frame) binned in cells of ``histogram_cell_m`` inside the
   active window of radius ``d_max`` around the robot; certainty ``c`` = hits, capped.
2. Primary polar histogram [2.1]: each cell adds ``m = c^2 (a - b d^2)`` to every sector within
   the enlargement angle ``gamma = asin(r_{r+s} / d)`` of its direction (``r_{r+s}`` = robot
   radius + safety), with ``a - b d_max^2 = 1`` as in the paper and ``b`` = ``magnitude_b``.
3. Binary polar histogram [2.2]: blocked above ``tau_high``, free below ``tau_low``, else as in
   the previous cycle (hysteresis).
4. Masked polar histogram [2.3]: with the turning radius ``r = v / w_max`` at the current speed,
   cells that block the left/right trajectory circles (distance to the circle centre
   ``< r + r_{r+s}``) limit the reachable directions ``[phi_r, phi_l]``.
5. Openings and candidate directions [2.4]: a narrow opening (``<= s_max`` sectors) gives its
   centre; a wide one gives the two directions ``s_max / 2`` from its borders and the target
   direction if it lies inside. Cost ``g = mu1 D(c, target) + mu2 D(c, heading) + mu3 D(c, previous)``.
6. Velocities: ``w`` proportional to the heading error of the chosen direction, ``v`` reduced by
   the obstacle density in that direction, the heading error and the distance to the goal;
   saturated and rate-limited like PF-MPEPC.

A gap narrower than ``2 r_{r+s}`` is closed by the enlargement of its edges, so VFH+ refuses it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .contract import LocalPlanProblem, LocalPlanResult, PlanStatus
from .params import VFHParams
from .unicycle import limit_acceleration, unicycle_step, wrap_angle

__all__ = ["VFHHistograms", "VFHState", "polar_histograms", "vfh_plan"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class VFHState:
    """Memory between cycles: the binary histogram (hysteresis) and the last chosen direction (map frame)."""

    binary: NDArray[np.bool_] | None = None
    previous_direction_rad: float | None = None


@dataclass(frozen=True)
class VFHHistograms:
    """Histograms of one cycle, sectors indexed in the robot frame: sector ``k`` is centred on
    ``-pi + (k + 0.5) * alpha`` (radians, 0 = straight ahead, counter-clockwise positive)."""

    primary: FloatArray
    binary: NDArray[np.bool_]
    masked: NDArray[np.bool_]
    phi_right_rad: float
    phi_left_rad: float


def _sector_centres(n: int) -> FloatArray:
    out: FloatArray = -math.pi + (np.arange(n, dtype=np.float64) + 0.5) * (2.0 * math.pi / n)
    return out


def _cells(problem: LocalPlanProblem, params: VFHParams) -> tuple[FloatArray, FloatArray]:
    """Robot-frame cell centres (K, 2) within the active window and their certainty (K,)."""
    pts = problem.obstacle_points_xy_m
    x0, y0, th = problem.robot_pose
    if pts.shape[0] == 0:
        return np.empty((0, 2)), np.empty(0)
    cell = params.histogram_cell_m
    ij = np.floor(pts / cell).astype(np.int64)
    uniq, counts = np.unique(ij, axis=0, return_counts=True)
    centres = (uniq + 0.5) * cell - np.array([x0, y0])
    c, s = math.cos(th), math.sin(th)
    local = np.column_stack([c * centres[:, 0] + s * centres[:, 1], -s * centres[:, 0] + c * centres[:, 1]])
    d = np.hypot(local[:, 0], local[:, 1])
    keep = d <= params.window_radius_m
    return local[keep], np.minimum(counts[keep], params.certainty_max).astype(float)


def polar_histograms(
    problem: LocalPlanProblem, params: VFHParams, state: VFHState | None = None
) -> VFHHistograms:
    """Primary, binary and masked polar histograms of VFH+ (steps 1-4 of the module docstring).

    >>> h = polar_histograms(LocalPlanProblem((0, 0, 0), (0, 0), (1, 0, 0)), VFHParams())
    >>> int(h.primary.size), bool(h.masked.any())      # degenerate: no obstacle, all free
    (72, False)
    """
    n = params.n_sectors
    local, cert = _cells(problem, params)
    centres = _sector_centres(n)
    r_rs = params.robot_radius_m + params.safety_m
    primary = np.zeros(n)
    phi_r, phi_l = -math.pi, math.pi
    if local.shape[0]:
        d = np.hypot(local[:, 0], local[:, 1])
        beta = np.arctan2(local[:, 1], local[:, 0])
        b = params.magnitude_b
        a = 1.0 + b * params.window_radius_m**2  # a - b d_max^2 = 1 [202]
        mag = cert**2 * (a - b * d**2)
        gamma = np.arcsin(np.minimum(1.0, r_rs / np.maximum(d, 1e-9)))  # enlargement angle
        diff = np.abs(wrap_angle(centres[None, :] - beta[:, None]))  # (K, n)
        primary = (mag[:, None] * (diff <= gamma[:, None])).sum(axis=0)
        # masking by the trajectory circles at the current speed [2.3]
        v = max(float(problem.robot_velocity[0]), 0.0)
        r = v / params.w_max_radps
        d_right = np.hypot(local[:, 0], local[:, 1] + r)
        d_left = np.hypot(local[:, 0], local[:, 1] - r)
        blocked_r = (beta < 0.0) & (d_right < r + r_rs)
        blocked_l = (beta > 0.0) & (d_left < r + r_rs)
        if blocked_r.any():
            phi_r = float(beta[blocked_r].max())
        if blocked_l.any():
            phi_l = float(beta[blocked_l].min())
    prev = state.binary if state is not None and state.binary is not None else np.zeros(n, dtype=bool)
    binary = np.where(primary > params.tau_high, True, np.where(primary < params.tau_low, False, prev))
    reachable = (centres >= phi_r) & (centres <= phi_l)
    masked = binary | ~reachable
    return VFHHistograms(primary, binary.astype(bool), masked, phi_r, phi_l)


def _openings(masked: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Free runs ``(k_right, k_left)`` (inclusive, k_left may exceed n for a run through the back)."""
    n = masked.size
    free = ~masked
    if free.all():
        return [(0, n - 1)]
    if not free.any():
        return []
    start = int(np.argmax(masked))  # start scanning at a blocked sector: runs never wrap mid-scan
    runs: list[tuple[int, int]] = []
    k = 0
    while k < n:
        j = (start + k) % n
        if free[j]:
            m = k
            while m + 1 < n and free[(start + m + 1) % n]:
                m += 1
            runs.append((j, j + (m - k)))
            k = m + 1
        else:
            k += 1
    return runs


def _brake(v: float, w: float, params: VFHParams) -> tuple[float, float]:
    return limit_acceleration(0.0, 0.0, v, w, params.a_max_mps2, params.dw_max_radps2, params.dt_s)


def vfh_plan(problem: LocalPlanProblem, params: VFHParams, state: VFHState | None = None) -> LocalPlanResult:
    """One VFH+ cycle. The next state is ``result.extras["state"]``.

    Examples
    --------
    >>> r = vfh_plan(LocalPlanProblem((0.0, 0.0, 0.0), (0.0, 0.0), (2.0, 0.0, 0.0)), VFHParams())
    >>> r.status.value, round(r.command[0], 3), r.command[1]
    ('ok', 0.05, 0.0)
    >>> vfh_plan(LocalPlanProblem((2.0, 0.0, 0.0), (0.0, 0.0), (2.0, 0.0, 0.0)), VFHParams()).status.value
    'goal_reached'
    """
    n = params.n_sectors
    alpha = 2.0 * math.pi / n
    x0, y0, th = (float(v) for v in problem.robot_pose)
    v0, w0 = (float(v) for v in problem.robot_velocity)
    gx, gy = float(problem.goal_pose[0]), float(problem.goal_pose[1])
    d_goal = math.hypot(gx - x0, gy - y0)
    pose0 = np.array([x0, y0, th])
    if d_goal <= params.goal_tolerance_m:
        return LocalPlanResult(PlanStatus.GOAL_REACHED, _brake(v0, w0, params), None, pose0[None, :], 0.0,
                               extras={"state": state or VFHState()})
    hist = polar_histograms(problem, params, state)
    target = wrap_angle(math.atan2(gy - y0, gx - x0) - th)  # robot frame
    prev_dir = 0.0
    if state is not None and state.previous_direction_rad is not None:
        prev_dir = float(wrap_angle(state.previous_direction_rad - th))
    centres = _sector_centres(n)
    k_t = int(np.floor((target + math.pi) / alpha)) % n
    s_max = params.wide_valley_sectors
    cands: list[float] = []
    for k_r, k_l in _openings(hist.masked):
        width = k_l - k_r + 1
        if width >= n:  # no obstacle in any direction
            cands.append(float(target))
            continue
        if width <= s_max:
            cands.append(float(centres[0] + 0.5 * (k_r + k_l) * alpha))
        else:
            cands.append(float(centres[0] + (k_r + 0.5 * s_max) * alpha))
            cands.append(float(centres[0] + (k_l - 0.5 * s_max) * alpha))
            kt = k_t if k_t >= k_r else k_t + n
            if k_r + 0.5 * s_max <= kt <= k_l - 0.5 * s_max:
                cands.append(float(target))
    new_state_binary = hist.binary
    if not cands:
        return LocalPlanResult(PlanStatus.BLOCKED, _brake(v0, w0, params), None, pose0[None, :], math.inf,
                               extras={"state": VFHState(new_state_binary, None), "histograms": hist})
    c_arr = wrap_angle(np.asarray(cands))
    cost = (params.mu_target * np.abs(wrap_angle(c_arr - target)) + params.mu_heading * np.abs(c_arr)
            + params.mu_previous * np.abs(wrap_angle(c_arr - prev_dir))) / alpha
    best = int(np.argmin(cost))
    direction = float(c_arr[best])
    # velocities: turn toward the direction, slow down for heading error, obstacles and the goal
    w = float(np.clip(params.heading_gain_per_s * direction, -params.w_max_radps, params.w_max_radps))
    k_c = int(np.floor((direction + math.pi) / alpha)) % n
    density = min(float(hist.primary[k_c]) / params.tau_high, 1.0)
    v = params.v_max_mps * max(math.cos(direction), 0.0) ** 2 * (1.0 - density)
    v = min(v, params.goal_slowdown_per_s * d_goal)
    v = max(v, params.v_min_mps)
    v, w = limit_acceleration(v, w, v0, w0, params.a_max_mps2, params.dw_max_radps2, params.dt_s)
    traj = [pose0]
    for _ in range(params.preview_steps):
        traj.append(unicycle_step(traj[-1], v, w, params.dt_s))
    return LocalPlanResult(
        status=PlanStatus.OK,
        command=(float(v), float(w)),
        equilibrium_point=None,
        trajectory=np.asarray(traj),
        cost=float(cost[best]),
        n_evaluated=len(cands),
        extras={"state": VFHState(new_state_binary, float(wrap_angle(direction + th))),
                "direction_map_rad": float(wrap_angle(direction + th)), "histograms": hist},
    )
