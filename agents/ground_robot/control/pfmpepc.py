"""PF-MPEPC: Particle Filter Model Predictive Equilibrium Point Control (thesis Ch. 8), vectorised.

One cycle searches the equilibrium point ``x~ = (rho, alpha, beta)`` (a target pose relative to
the robot, in the bounds of §8.6) that minimises the cost (8.28) of the closed loop predicted over
the horizon ``H_p`` (8.18)-(8.20). For every candidate the prediction runs the two particle
filters of §8.4.3 over M particles:

1. *Particle motion model* (8.23): each state particle is moved by the sampled odometry motion
   model [195] under the control ``u_{k-1}``; its weights stay uniform (it samples, it does not
   weigh).
2. *Particle control predictor* (8.24)-(8.27): each equilibrium-point particle (kept as a
   map-frame target pose) is observed from its state particle with a disturbance
   ``v ~ N(0, Sigma)``, weighed by the likelihood (8.26) against the set-point (the candidate's
   target seen from the same state particle), normalised, and SIR-resampled (systematic) when
   ``n_eff = 1 / sum w^2 < N_T`` (8.27, with the square the printed formula drops).
   The control of the next step is the control law (8.8)-(8.9) applied to the weighted mean of
   the equilibrium-point particles, saturated (8.29, curvature kept) and rate-limited (8.30).

The cost (8.28) sums over the horizon, as expectations over the state particles,
``lambda_1 |p - p_goal|^2 + lambda_2 w^2 + lambda_3 (dv/dt^2 + dw/dt^2) + lambda_4 c_obs(p)^2``,
with ``c_obs`` in costmap units 0..254 (§8.6), which is why lambda_4 = 0.7 still dominates near
obstacles. Predicted people add the same inflation profile around each person.

Optimiser. The thesis used NLopt with a budget of 300 trajectories (§8.5-8.6). Here the budget is
spent by a two-round cross-entropy search: round 1 evaluates the warm start (last cycle's
equilibrium pose), the local goal clipped into the bounds, a stop candidate and uniform samples
in the bounds; round 2 samples a Gaussian fitted to the elite of round 1 (clipped to the bounds).
Reasons: the cost is stochastic and piecewise constant (costmap cells, resampling), so gradients
(NLopt's gradient-based or finite-difference scipy methods) are meaningless, while a batch of
candidates evaluates in one vectorised pass over candidates x particles x steps; common random
numbers (every candidate sees the same noise draws) make the ranking of candidates depend on the
candidates, not on the noise; the budget is fixed, so the cycle time is predictable.

Everything is pure: numpy only, randomness from the ``rng`` argument, no I/O.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .contract import LocalPlanProblem, LocalPlanResult, PlanStatus
from .costmap import INSCRIBED, Costmap, inflation_cost, rolling_costmap
from .params import CostmapParams, PFMPEPCParams
from .unicycle import (
    control_law,
    limit_acceleration,
    polar_to_pose,
    pose_to_polar,
    sample_odometry_motion,
    saturate_velocity,
    wrap_angle,
)

__all__ = [
    "ObstacleField",
    "Prediction",
    "PredictionNoise",
    "draw_prediction_noise",
    "field_for_candidates",
    "obstacle_field_for",
    "pfmpepc_plan",
    "predict",
    "predict_numpy",
    "sample_candidates",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PredictionNoise:
    """The random draws of one prediction, shared by all candidates (common random numbers).

    ``motion`` (H, M, 3) standard normals for (rot1, trans, rot2) of (8.23); ``ep`` (H, M, 3)
    standard normals for the disturbance of (8.24); ``resample_u`` (H,) uniforms in [0, 1) for
    systematic resampling.
    """

    motion: FloatArray
    ep: FloatArray
    resample_u: FloatArray


def draw_prediction_noise(rng: np.random.Generator, params: PFMPEPCParams) -> PredictionNoise:
    """Draw the noise of one cycle, in a fixed order (motion, ep, resample_u).

    >>> n = draw_prediction_noise(np.random.default_rng(0), PFMPEPCParams(horizon_steps=3, n_particles=4))
    >>> n.motion.shape, n.ep.shape, n.resample_u.shape
    ((3, 4, 3), (3, 4, 3), (3,))
    """
    H, M = params.horizon_steps, params.n_particles
    motion = rng.standard_normal((H, M, 3))
    ep = rng.standard_normal((H, M, 3))
    u = rng.random(H)
    return PredictionNoise(motion=motion, ep=ep, resample_u=u)


@dataclass(frozen=True)
class ObstacleField:
    """What c_obs of (8.28) is made of: costmaps (max of them) and predicted people.

    ``people_xy_m`` is (P, S, 2) at prediction steps 0..S-1 (last held), or None; or (C, P, S, 2),
    one prediction per candidate (people reacting to each candidate's robot path,
    :func:`field_for_candidates`), in which case :meth:`cost` takes points ``(C, ..., 2)``.
    """

    costmaps: tuple[Costmap, ...]
    people_xy_m: FloatArray | None
    people_radius_m: float
    costmap_params: CostmapParams

    def cost(self, xy_m: FloatArray, step: int) -> FloatArray:
        """Obstacle cost (0..254) at map-frame points ``(..., 2)`` at prediction step ``step``."""
        c = np.zeros(xy_m.shape[:-1])
        for cm in self.costmaps:
            c = np.maximum(c, cm.cost_at(xy_m))
        ppl_all = self.people_xy_m
        if ppl_all is not None and ppl_all.shape[-3] > 0:
            s = min(step, ppl_all.shape[-2] - 1)
            ppl = ppl_all[..., s, :]  # (P, 2) or (C, P, 2)
            if ppl.ndim == 3:  # per candidate: points (C, ..., 2)
                ppl = ppl.reshape((ppl.shape[0],) + (1,) * (xy_m.ndim - 2) + ppl.shape[1:])
            d = np.hypot(xy_m[..., None, 0] - ppl[..., 0], xy_m[..., None, 1] - ppl[..., 1]).min(axis=-1)
            d = np.maximum(d - self.people_radius_m, 0.0)
            c = np.maximum(c, np.where(d <= 0.0, INSCRIBED, inflation_cost(d, self.costmap_params)))
        return c


def obstacle_field_for(problem: LocalPlanProblem, params: PFMPEPCParams) -> ObstacleField:
    """The obstacle field of a problem: a rolling costmap of the scan around the robot (+ given costmap)."""
    cparams = CostmapParams(robot_radius_m=params.robot_radius_m)
    # the robot cannot leave a disc of radius v_max * T_h during the horizon
    size_m = 2.0 * (params.v_max_mps * params.horizon_s + cparams.inflation_radius_m) + 0.5
    maps: list[Costmap] = []
    if problem.obstacle_points_xy_m.shape[0] > 0:
        maps.append(rolling_costmap(problem.robot_pose[:2], size_m, cparams,
                                    obstacle_points_xy_m=problem.obstacle_points_xy_m))
    if problem.costmap is not None:
        maps.append(problem.costmap)
    ppl = problem.people_xy_m
    if ppl is not None and ppl.ndim == 2:
        ppl = ppl[:, None, :]
    return ObstacleField(tuple(maps), ppl, problem.people_radius_m, cparams)


def field_for_candidates(robot_pose: Any, robot_velocity: Any, candidates: Any, field: ObstacleField,
                         params: PFMPEPCParams) -> ObstacleField:
    """The field with people predicted per candidate to give way to its robot path (``params.people_react``).

    Unchanged when there is nobody, no reaction model, or people without a motion (one step).
    """
    ppl = field.people_xy_m
    if (params.people_react is None or ppl is None or ppl.ndim != 3 or ppl.shape[0] == 0
            or ppl.shape[1] < 2):
        return field
    from .interaction import nominal_robot_xy_fast, react_people_fast

    rob = nominal_robot_xy_fast(robot_pose, robot_velocity, candidates, params, steps=params.horizon_steps)
    per_cand = react_people_fast(ppl, rob, params.dt_s, params.people_react, params.robot_radius_m,
                            field.people_radius_m, field.costmaps)
    return replace(field, people_xy_m=per_cand)


@dataclass(frozen=True)
class Prediction:
    """Result of predicting C candidates: ``cost`` (C,) of (8.28), ``command`` (C, 2) the first
    control, ``mean_xyth`` (C, H+1, 3) mean state-particle poses, ``collision_prob`` (C,) the
    largest share of particles in collision (cost >= inscribed) over the horizon,
    ``first_collision_step`` (C,) the first step (1..H) at which at least half of the particles
    collide (H + 1: never), ``terms`` (C, 4) the four sums of (8.28) before weighting."""

    cost: FloatArray
    command: FloatArray
    mean_xyth: FloatArray
    collision_prob: FloatArray
    first_collision_step: NDArray[np.int64]
    terms: FloatArray
    particles_xyth: FloatArray | None = None


def _mean_about_first(vals: FloatArray, w: FloatArray, angular: bool) -> FloatArray:
    """Weighted mean of particles (axis 1) as ``x_0 + sum w (x - x_0)``; angles wrapped about x_0."""
    ref = vals[:, :1]
    dev = wrap_angle(vals - ref) if angular else vals - ref
    out = ref[:, 0] + (w * dev).sum(axis=1)
    return np.asarray(wrap_angle(out) if angular else out)


def predict(
    robot_pose: Any,
    robot_velocity: Any,
    goal_pose: Any,
    candidates: Any,
    field: ObstacleField,
    params: PFMPEPCParams,
    noise: PredictionNoise,
    *,
    keep_particles: bool = False,
    backend: str = "numba",
) -> Prediction:
    """Predict the closed loop of every candidate equilibrium point and its cost (8.28).

    ``candidates`` (C, 3) are ``(rho_m, alpha_rad, beta_rad)`` relative to ``robot_pose``.
    ``backend`` "numba" (compiled loop, default) or "numpy" (arrays over candidates x particles,
    looping over steps); both compute the same numbers.

    >>> p = PFMPEPCParams(horizon_steps=5, n_particles=3)
    >>> f = ObstacleField((), None, 0.25, CostmapParams())
    >>> n = draw_prediction_noise(np.random.default_rng(1), p)
    >>> pr = predict([0, 0, 0], [0, 0], [1, 0, 0], [[1.0, 0, 0], [0.0, 0, 0]], f, p, n)
    >>> bool(pr.cost[0] < pr.cost[1])        # moving to the goal beats standing still
    True
    """
    if backend not in ("numba", "numpy"):
        raise ValueError(f"unknown backend {backend!r}")
    if backend == "numpy":
        return predict_numpy(robot_pose, robot_velocity, goal_pose, candidates, field, params, noise,
                             keep_particles=keep_particles)
    return _predict_numba(robot_pose, robot_velocity, goal_pose, candidates, field, params, noise,
                          keep_particles=keep_particles)


_EMPTY_GRID = np.zeros((0, 0))


def _predict_numba(
    robot_pose: Any,
    robot_velocity: Any,
    goal_pose: Any,
    candidates: Any,
    field: ObstacleField,
    params: PFMPEPCParams,
    noise: PredictionNoise,
    *,
    keep_particles: bool,
) -> Prediction:
    from ._kernel import predict_kernel

    field = field_for_candidates(robot_pose, robot_velocity, candidates, field, params)
    H, M = params.horizon_steps, params.n_particles
    cand = np.ascontiguousarray(np.atleast_2d(np.asarray(candidates, dtype=float)))
    C = cand.shape[0]
    if len(field.costmaps) > 2:
        raise ValueError("at most two costmaps (scan + static) are supported")
    grids = [(cm.cost, cm.origin_xy_m[0], cm.origin_xy_m[1], cm.resolution_m) for cm in field.costmaps]
    while len(grids) < 2:
        grids.append((_EMPTY_GRID, 0.0, 0.0, 1.0))
    people = field.people_xy_m if field.people_xy_m is not None else np.zeros((0, 1, 2))
    if people.ndim == 3:  # one prediction shared by every candidate
        people = people[None]
    terms = np.zeros((C, 4))
    command = np.zeros((C, 2))
    mean_xyth = np.zeros((C, H + 1, 3))
    coll = np.zeros(C)
    first = np.zeros(C, dtype=np.int64)
    parts = np.zeros((C, H + 1, M, 3)) if keep_particles else np.zeros((0, 1, 1, 3))
    mn = params.motion_noise
    cp = field.costmap_params
    predict_kernel(
        np.asarray(robot_pose, dtype=float), np.asarray(robot_velocity, dtype=float),
        np.asarray(goal_pose, dtype=float)[:2].copy(), cand,
        np.ascontiguousarray(noise.motion), np.ascontiguousarray(noise.ep), np.asarray(noise.resample_u),
        np.ascontiguousarray(grids[0][0], dtype=float), grids[0][1], grids[0][2], grids[0][3],
        np.ascontiguousarray(grids[1][0], dtype=float), grids[1][1], grids[1][2], grids[1][3],
        np.ascontiguousarray(people, dtype=float), float(field.people_radius_m),
        cp.robot_radius_m, cp.decay_per_m, cp.inflation_radius_m,
        params.gamma_per_s, params.k_per_s, params.h,
        params.v_max_mps, params.v_min_mps, params.w_max_radps, params.a_max_mps2, params.dw_max_radps2,
        params.dt_s,
        mn.a1_rot_from_rot, mn.a2_rot_from_trans, mn.a3_trans_from_trans, mn.a4_trans_from_rot,
        np.asarray(params.ep_noise_std, dtype=float), 1.0 / (2.0 * params.likelihood_sigma**2),
        params.resample_threshold_fraction * M, params.collision_cost,
        terms, command, mean_xyth, coll, first, parts,
    )
    cost = terms @ _lambdas(params)  # (8.28)
    return Prediction(cost=cost, command=command, mean_xyth=mean_xyth, collision_prob=coll,
                      first_collision_step=first, terms=terms,
                      particles_xyth=parts if keep_particles else None)


def _lambdas(params: PFMPEPCParams) -> FloatArray:
    return np.array([params.lambda_position, params.lambda_angular_velocity,
                     params.lambda_acceleration, params.lambda_obstacle])


def predict_numpy(
    robot_pose: Any,
    robot_velocity: Any,
    goal_pose: Any,
    candidates: Any,
    field: ObstacleField,
    params: PFMPEPCParams,
    noise: PredictionNoise,
    *,
    keep_particles: bool = False,
) -> Prediction:
    """The numpy path of :func:`predict`: arrays over candidates x particles, a loop over steps."""
    field = field_for_candidates(robot_pose, robot_velocity, candidates, field, params)
    H, M, dt = params.horizon_steps, params.n_particles, params.dt_s
    cand = np.atleast_2d(np.asarray(candidates, dtype=float))
    C = cand.shape[0]
    pose0 = np.asarray(robot_pose, dtype=float)
    goal_xy = np.asarray(goal_pose, dtype=float)[:2]
    target = polar_to_pose(pose0, cand)  # (C, 3) map-frame equilibrium pose
    X = np.broadcast_to(pose0, (C, M, 3)).copy()
    Tp = np.broadcast_to(target[:, None, :], (C, M, 3)).copy()  # EP particles (map frame)
    ep = np.broadcast_to(cand[:, None, :], (C, M, 3)).copy()  # EP particles (polar, per particle)
    w = np.full((C, M), 1.0 / M)
    v_prev = np.full(C, float(robot_velocity[0]))
    w_prev = np.full(C, float(robot_velocity[1]))
    ep_std = np.asarray(params.ep_noise_std, dtype=float)
    mn = params.motion_noise
    n_thresh = params.resample_threshold_fraction * M
    inv2s2 = 1.0 / (2.0 * params.likelihood_sigma**2)
    ar = np.arange(M)
    terms = np.zeros((C, 4))
    mean_xyth = np.empty((C, H + 1, 3))
    mean_xyth[:, 0, :] = pose0
    coll = np.zeros(C)
    first = np.full(C, H + 1, dtype=np.int64)
    command = np.empty((C, 2))
    parts = np.empty((C, H + 1, M, 3)) if keep_particles else None
    if parts is not None:
        parts[:, 0] = X
    for i in range(H):
        # control from the equilibrium-point particles: law (8.8)-(8.9) on their weighted mean
        ep_mean = np.stack(
            [_mean_about_first(ep[..., 0], w, False), _mean_about_first(ep[..., 1], w, True),
             _mean_about_first(ep[..., 2], w, True)],
            axis=-1,
        )
        v, om = control_law(ep_mean, params.gamma_per_s, params.k_per_s, params.h)
        v, om = saturate_velocity(v, om, params.v_max_mps, params.w_max_radps, params.v_min_mps)  # (8.29)
        v, om = limit_acceleration(  # (8.30)
            v, om, v_prev, w_prev, params.a_max_mps2, params.dw_max_radps2, dt
        )
        if i == 0:
            command[:, 0], command[:, 1] = v, om
        terms[:, 1] += om * om
        terms[:, 2] += ((v - v_prev) / dt) ** 2 + ((om - w_prev) / dt) ** 2
        v_prev, w_prev = v, om
        # first filter: particle motion model (8.23)
        X = sample_odometry_motion(
            X, v[:, None], om[:, None], dt, noise.motion[i][None, :, :],
            mn.a1_rot_from_rot, mn.a2_rot_from_trans, mn.a3_trans_from_trans, mn.a4_trans_from_rot,
        )
        # second filter: particle control predictor (8.24)-(8.27)
        obs = pose_to_polar(X, Tp) + ep_std * noise.ep[i][None, :, :]  # (8.24)
        obs[..., 1:] = wrap_angle(obs[..., 1:])
        setpoint = pose_to_polar(X, target[:, None, :])
        d = obs - setpoint
        d[..., 1:] = wrap_angle(d[..., 1:])
        lik = np.exp(-(d * d).sum(axis=-1) * inv2s2)  # (8.26)
        w = w * lik  # (8.25)
        tot = np.cumsum(w, axis=1)[:, -1]
        bad = ~(tot > 0.0)
        w = np.where(bad[:, None], 1.0 / M, w / np.where(bad, 1.0, tot)[:, None])
        n_eff = 1.0 / np.cumsum(w * w, axis=1)[:, -1]  # (8.27)
        ep = obs
        Tp = polar_to_pose(X, ep)
        res = n_eff < n_thresh
        if res.any():
            cw = np.cumsum(w[res], axis=1)
            cw[:, -1] = 1.0
            pos = (noise.resample_u[i] + ar) / M
            idx = np.minimum((cw[:, None, :] <= pos[None, :, None]).sum(axis=-1), M - 1)
            rows = np.nonzero(res)[0][:, None]
            Tp[res] = Tp[rows, idx]
            ep[res] = ep[rows, idx]
            w[res] = 1.0 / M
        # cost terms at the predicted state x(k+i+1|k), expectations over the state particles
        dxy = X[..., :2] - goal_xy
        terms[:, 0] += (dxy * dxy).sum(axis=-1).mean(axis=1)
        c_obs = field.cost(X[..., :2], i + 1)
        terms[:, 3] += (c_obs * c_obs).mean(axis=1)
        share = (c_obs >= params.collision_cost).mean(axis=1)
        coll = np.maximum(coll, share)
        first = np.where((first == H + 1) & (share >= 0.5), i + 1, first)
        mean_xyth[:, i + 1, :2] = X[..., :2].mean(axis=1)
        mean_xyth[:, i + 1, 2] = wrap_angle(X[:, 0, 2] + wrap_angle(X[..., 2] - X[:, :1, 2]).mean(axis=1))
        if parts is not None:
            parts[:, i + 1] = X
    cost = terms @ _lambdas(params)  # (8.28)
    return Prediction(cost=cost, command=command, mean_xyth=mean_xyth, collision_prob=coll,
                      first_collision_step=first, terms=terms, particles_xyth=parts)


def _clip_to_bounds(c: FloatArray, params: PFMPEPCParams) -> FloatArray:
    lo = np.array([params.rho_bounds_m[0], params.alpha_bounds_rad[0], params.beta_bounds_rad[0]])
    hi = np.array([params.rho_bounds_m[1], params.alpha_bounds_rad[1], params.beta_bounds_rad[1]])
    return np.clip(c, lo, hi)


def sample_candidates(
    rng: np.random.Generator,
    n: int,
    params: PFMPEPCParams,
    seeds: FloatArray,
) -> FloatArray:
    """Round-1 candidates: ``seeds`` (clipped to the §8.6 bounds) then uniform samples, ``n`` in all.

    >>> c = sample_candidates(np.random.default_rng(0), 5, PFMPEPCParams(), np.zeros((1, 3)))
    >>> c.shape, c[0].tolist()
    ((5, 3), [0.0, 0.0, 0.0])
    """
    lo = np.array([params.rho_bounds_m[0], params.alpha_bounds_rad[0], params.beta_bounds_rad[0]])
    hi = np.array([params.rho_bounds_m[1], params.alpha_bounds_rad[1], params.beta_bounds_rad[1]])
    seeds = _clip_to_bounds(np.asarray(seeds, dtype=float).reshape(-1, 3), params)[:n]
    uni = lo + (hi - lo) * rng.random((n - seeds.shape[0], 3))
    return np.concatenate([seeds, uni], axis=0)


def refine_candidates(
    rng: np.random.Generator, n: int, elite: FloatArray, params: PFMPEPCParams
) -> FloatArray:
    """Round-2 candidates: Gaussian fitted to the elite (std floored at 2 % of the bounds), clipped."""
    lo = np.array([params.rho_bounds_m[0], params.alpha_bounds_rad[0], params.beta_bounds_rad[0]])
    hi = np.array([params.rho_bounds_m[1], params.alpha_bounds_rad[1], params.beta_bounds_rad[1]])
    mu = elite.mean(axis=0)
    sd = np.maximum(elite.std(axis=0), 0.02 * (hi - lo))
    return _clip_to_bounds(mu + sd * rng.standard_normal((n, 3)), params)


def round_sizes(params: PFMPEPCParams) -> tuple[int, int, int]:
    """``(n_round1, n_round2, n_elite)`` of the cross-entropy search for the candidate budget."""
    n2 = round(params.refine_fraction * params.n_candidates)
    n1 = params.n_candidates - n2
    n_elite = max(2, round(params.elite_fraction * n1))
    return n1, n2, n_elite


def seed_candidates(problem: LocalPlanProblem, warm_start_pose: Any | None) -> FloatArray:
    """Deterministic round-1 seeds: warm start (map-frame pose -> polar), the local goal, stop."""
    seeds = []
    if warm_start_pose is not None:
        seeds.append(pose_to_polar(problem.robot_pose, warm_start_pose))
    seeds.append(pose_to_polar(problem.robot_pose, problem.goal_pose))
    seeds.append(np.zeros(3))
    return np.asarray(seeds, dtype=float)


def choose_candidate(costs: FloatArray, collision_prob: FloatArray, first_collision_step: NDArray[np.int64],
                     params: PFMPEPCParams) -> tuple[int, str]:
    """Index of the equilibrium point to drive and how it was chosen: ``"best"`` (lowest J among the
    candidates less likely than not to collide), ``"evade"`` (all likely collide: the latest first
    collision, if at least ``params.evade_min_s`` ahead; ties by J) or ``"blocked"`` (lowest J; brake).

    >>> p = PFMPEPCParams()
    >>> choose_candidate(np.array([1.0, 2.0]), np.array([0.9, 0.0]), np.array([3, 21]), p)
    (1, 'best')
    >>> choose_candidate(np.array([1.0, 2.0, 3.0]), np.array([0.9, 0.6, 0.7]), np.array([3, 9, 9]), p)
    (1, 'evade')
    >>> choose_candidate(np.array([1.0, 2.0]), np.array([0.9, 0.6]), np.array([2, 4]), p)  # 0.8 s < 1 s
    (0, 'blocked')
    """
    safe = collision_prob < 0.5
    if safe.any():
        return int(np.argmin(np.where(safe, costs, np.inf))), "best"
    latest = int(first_collision_step.max())
    if params.evade_min_s is not None and latest * params.dt_s >= params.evade_min_s - 1e-9:
        return int(np.argmin(np.where(first_collision_step == latest, costs, np.inf))), "evade"
    return int(np.argmin(costs)), "blocked"


def _brake(v: float, w: float, params: PFMPEPCParams) -> tuple[float, float]:
    return limit_acceleration(0.0, 0.0, v, w, params.a_max_mps2, params.dw_max_radps2, params.dt_s)


def pfmpepc_plan(
    problem: LocalPlanProblem,
    params: PFMPEPCParams,
    rng: np.random.Generator,
    *,
    warm_start_pose: Any | None = None,
    time_budget_s: float | None = None,
    backend: str = "numba",
) -> LocalPlanResult:
    """One PF-MPEPC cycle: the command, the chosen equilibrium point, its predicted trajectory, J.

    ``warm_start_pose`` is last cycle's ``result.extras["equilibrium_pose_map"]`` (or None).
    ``time_budget_s`` (the deadline of the cycle, from the call): when round 1 of the search
    already used it, round 2 is skipped and the best of round 1 is returned
    (``extras["rounds"] == 1``). None (default) keeps the result a pure function of the inputs.
    ``backend`` selects the prediction path of :func:`predict` (same numbers either way).

    The acceleration limit of the command is taken over one prediction step ``dt_s``, which is
    the control period in both presets (T_h / H_p = 1 / f_c).

    Examples
    --------
    >>> prob = LocalPlanProblem((0.0, 0.0, 0.0), (0.0, 0.0), (2.0, 0.0, 0.0))
    >>> r = pfmpepc_plan(prob, PFMPEPCParams(n_candidates=60, n_particles=10), np.random.default_rng(0))
    >>> r.status.value, r.command[0] > 0.0, abs(r.command[1]) <= 0.5
    ('ok', True, True)
    >>> at_goal = LocalPlanProblem((2.0, 0.0, 0.0), (0.0, 0.0), (2.0, 0.0, 0.0))   # degenerate
    >>> pfmpepc_plan(at_goal, PFMPEPCParams(), np.random.default_rng(0)).status.value
    'goal_reached'
    """
    v0, w0 = float(problem.robot_velocity[0]), float(problem.robot_velocity[1])
    pose0 = np.asarray(problem.robot_pose, dtype=float)
    dist_goal = math.hypot(problem.goal_pose[0] - pose0[0], problem.goal_pose[1] - pose0[1])
    if dist_goal <= params.goal_tolerance_m:
        return LocalPlanResult(PlanStatus.GOAL_REACHED, _brake(v0, w0, params), None,
                               pose0[None, :].copy(), 0.0)
    t_start = time.perf_counter() if time_budget_s is not None else 0.0
    field = obstacle_field_for(problem, params)
    shift = 0.0
    if params.keep_right is not None:  # pass a person walking head-on on the right (issue 11)
        from .convention import keep_right_goal

        goal, shift = keep_right_goal(pose0, problem.goal_pose, field.people_xy_m, params.dt_s,
                                      params.keep_right, field.costmaps)
        if shift != 0.0:
            problem = replace(problem, goal_pose=goal)
    noise = draw_prediction_noise(rng, params)
    n1, n2, n_elite = round_sizes(params)
    cand1 = sample_candidates(rng, n1, params, seed_candidates(problem, warm_start_pose))
    args = (pose0, (v0, w0), problem.goal_pose)
    pred1 = predict(*args, cand1, field, params, noise, backend=backend)
    order = np.argsort(pred1.cost, kind="stable")
    cands, costs, colls, cmds = cand1, pred1.cost, pred1.collision_prob, pred1.command
    firsts = pred1.first_collision_step
    out_of_time = time_budget_s is not None and time.perf_counter() - t_start >= time_budget_s
    rounds = 1
    if n2 > 0 and not out_of_time:
        rounds = 2
        cand2 = refine_candidates(rng, n2, cand1[order[:n_elite]], params)
        pred2 = predict(*args, cand2, field, params, noise, backend=backend)
        cands = np.concatenate([cand1, cand2])
        costs = np.concatenate([pred1.cost, pred2.cost])
        colls = np.concatenate([pred1.collision_prob, pred2.collision_prob])
        firsts = np.concatenate([pred1.first_collision_step, pred2.first_collision_step])
        cmds = np.concatenate([pred1.command, pred2.command])
    best, mode = choose_candidate(costs, colls, firsts, params)
    best_pred = predict(*args, cands[best : best + 1], field, params, noise, keep_particles=True,
                        backend=backend)
    parts = best_pred.particles_xyth
    assert parts is not None
    xy = parts[0, :, :, :2]  # (H+1, M, 2)
    dev = xy - xy.mean(axis=1, keepdims=True)
    cov = np.einsum("smi,smj->sij", dev, dev) / max(params.n_particles - 1, 1)
    ep = tuple(float(x) for x in cands[best])
    ep_pose = polar_to_pose(pose0, cands[best])
    status = PlanStatus.OK
    command = (float(cmds[best, 0]), float(cmds[best, 1]))
    if mode == "blocked":  # every equilibrium point more likely than not collides soon: brake
        status, command = PlanStatus.BLOCKED, _brake(v0, w0, params)
    return LocalPlanResult(
        status=status,
        command=command,
        equilibrium_point=(ep[0], ep[1], ep[2]),
        trajectory=best_pred.mean_xyth[0],
        cost=float(costs[best]),
        trajectory_cov=cov,
        n_evaluated=int(cands.shape[0]),
        extras={
            "equilibrium_pose_map": tuple(float(x) for x in ep_pose),
            "collision_prob": float(colls[best]),
            "first_collision_s": float(firsts[best] * params.dt_s) if firsts[best] <= params.horizon_steps
            else math.inf,
            "choice": mode,
            "cost_terms": tuple(float(x) for x in best_pred.terms[0]),
            "rounds": rounds,
            "keep_right_shift_m": shift,
        },
    )
