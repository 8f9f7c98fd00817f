"""Plain reference implementation of one PF-MPEPC cycle: Python loops and ``math``, no arrays.

This is the test oracle and the bench baseline of :mod:`.pfmpepc`. It follows Ch. 8 in the most
literal way (each polar coordinate from ``atan2``/``hypot``, each map-frame pose from ``cos``/
``sin``, per-candidate, per-step, per-particle loops) and consumes the same random draws
(:class:`~.pfmpepc.PredictionNoise`, then the same ``rng`` calls for the candidates), so that for
the same inputs and the same ``rng`` stream it gives the same costs, command and equilibrium point
as :func:`~.pfmpepc.pfmpepc_plan`, to rounding. The costmap grid itself is built by
:mod:`.costmap` (tested on its own against brute-force distances); here it is only read cell by
cell.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .contract import LocalPlanProblem, LocalPlanResult, PlanStatus
from .convention import keep_right_goal
from .costmap import Costmap
from .params import PFMPEPCParams
from .pfmpepc import ObstacleField, PredictionNoise, field_for_candidates, obstacle_field_for, round_sizes

__all__ = ["ReferencePrediction", "reference_plan", "reference_predict"]


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _polar(rx: float, ry: float, rt: float, tx: float, ty: float, tt: float) -> tuple[float, float, float]:
    dx, dy = tx - rx, ty - ry
    rho = math.hypot(dx, dy)
    b = math.atan2(dy, dx) if rho > 0.0 else rt  # on the target: bearing = heading
    return rho, _wrap(b - rt), _wrap(tt - b)  # (8.2)-(8.4)


def _pose(rx: float, ry: float, rt: float, rho: float, al: float, be: float) -> tuple[float, float, float]:
    b = rt + al
    return rx + rho * math.cos(b), ry + rho * math.sin(b), _wrap(b + be)


def _sin_over_x(x: float) -> float:
    return 1.0 if x == 0.0 else math.sin(x) / x


def _grid(cm: Costmap, x: float, y: float) -> float:
    col = math.floor((x - cm.origin_xy_m[0]) / cm.resolution_m)
    row = math.floor((y - cm.origin_xy_m[1]) / cm.resolution_m)
    rows, cols = cm.shape
    if 0 <= row < rows and 0 <= col < cols:
        return float(cm.cost[row, col])
    return 0.0


def _obstacle_cost(field: ObstacleField, x: float, y: float, step: int, cand: int = 0) -> float:
    c = 0.0
    for cm in field.costmaps:
        c = max(c, _grid(cm, x, y))
    ppl = field.people_xy_m
    if ppl is not None and ppl.ndim == 4:  # one prediction per candidate
        ppl = ppl[cand]
    if ppl is not None and ppl.shape[0] > 0:
        s = min(step, ppl.shape[1] - 1)
        d = min(math.hypot(x - float(p[s, 0]), y - float(p[s, 1])) for p in ppl)
        d = max(d - field.people_radius_m, 0.0)
        cp = field.costmap_params
        if d <= cp.robot_radius_m:
            cpv = 253.0
        elif d > cp.inflation_radius_m:
            cpv = 0.0
        else:
            cpv = 252.0 * math.exp(-cp.decay_per_m * (d - cp.robot_radius_m))
        c = max(c, cpv)
    return c


@dataclass(frozen=True)
class ReferencePrediction:
    """Per candidate: J (8.28), first command, the four unweighted sums, collision share, the first step
    with a likely collision (H + 1: none), resamplings."""

    cost: list[float]
    command: list[tuple[float, float]]
    terms: list[tuple[float, float, float, float]]
    collision_prob: list[float]
    first_collision_step: list[int]
    n_resampled: list[int]
    mean_xy: list[list[tuple[float, float]]]


def reference_predict(
    robot_pose: Sequence[float],
    robot_velocity: Sequence[float],
    goal_pose: Sequence[float],
    candidates: Any,
    field: ObstacleField,
    params: PFMPEPCParams,
    noise: PredictionNoise,
) -> ReferencePrediction:
    """Loop implementation of :func:`~.pfmpepc.predict` (same inputs, same draws)."""
    H, M, dt = params.horizon_steps, params.n_particles, params.dt_s
    mn = params.motion_noise
    rx0, ry0, rt0 = (float(v) for v in robot_pose)
    gx, gy = float(goal_pose[0]), float(goal_pose[1])
    lam = (params.lambda_position, params.lambda_angular_velocity,
           params.lambda_acceleration, params.lambda_obstacle)
    out_cost: list[float] = []
    out_cmd: list[tuple[float, float]] = []
    out_terms: list[tuple[float, float, float, float]] = []
    out_coll: list[float] = []
    out_first: list[int] = []
    out_res: list[int] = []
    out_mean: list[list[tuple[float, float]]] = []
    field = field_for_candidates(robot_pose, robot_velocity, candidates, field, params)
    for ci, cand in enumerate(np.asarray(candidates, dtype=float).reshape(-1, 3).tolist()):
        tx, ty, tt = _pose(rx0, ry0, rt0, cand[0], cand[1], cand[2])
        xs = [[rx0, ry0, rt0] for _ in range(M)]
        tps = [[tx, ty, tt] for _ in range(M)]
        eps = [list(cand) for _ in range(M)]
        ws = [1.0 / M] * M
        vp, wp = float(robot_velocity[0]), float(robot_velocity[1])
        terms = [0.0, 0.0, 0.0, 0.0]
        coll = 0.0
        first = H + 1
        n_res = 0
        cmd = (0.0, 0.0)
        mean_xy = [(rx0, ry0)]
        for i in range(H):
            # control from the weighted mean of the equilibrium-point particles (8.8)-(8.9)
            r0, a0, b0 = eps[0]
            rho = r0 + sum(ws[m] * (eps[m][0] - r0) for m in range(M))
            al = _wrap(a0 + sum(ws[m] * _wrap(eps[m][1] - a0) for m in range(M)))
            be = _wrap(b0 + sum(ws[m] * _wrap(eps[m][2] - b0) for m in range(M)))
            v = params.gamma_per_s * rho * math.cos(al)
            om = params.k_per_s * al + params.gamma_per_s * math.cos(al) * _sin_over_x(al) * (
                al - params.h * be)
            # (8.29): one factor for v and w
            s_v = params.v_max_mps / v if v > params.v_max_mps else 1.0
            if params.v_min_mps < 0.0 and v < params.v_min_mps:
                s_v = params.v_min_mps / v
            s_w = params.w_max_radps / abs(om) if abs(om) > params.w_max_radps else 1.0
            s = min(s_v, s_w)
            v, om = v * s, om * s
            if params.v_min_mps >= 0.0:
                v = min(max(v, params.v_min_mps), params.v_max_mps)
            # (8.30)
            v = min(max(v, vp - params.a_max_mps2 * dt), vp + params.a_max_mps2 * dt)
            om = min(max(om, wp - params.dw_max_radps2 * dt), wp + params.dw_max_radps2 * dt)
            if i == 0:
                cmd = (v, om)
            terms[1] += om * om
            terms[2] += ((v - vp) / dt) ** 2 + ((om - wp) / dt) ** 2
            vp, wp = v, om
            pos = 0.0
            obs = 0.0
            ncoll = 0
            sx = sy = 0.0
            for m in range(M):
                # (8.23) sampled odometry motion model [195]
                rot = 0.5 * om * dt
                trans = v * dt * _sin_over_x(rot)
                sd_rot = math.sqrt(mn.a1_rot_from_rot * rot**2 + mn.a2_rot_from_trans * trans**2)
                sd_tr = math.sqrt(mn.a3_trans_from_trans * trans**2 + mn.a4_trans_from_rot * 2.0 * rot**2)
                z = noise.motion[i, m]
                r1 = rot + sd_rot * float(z[0])
                tr = trans + sd_tr * float(z[1])
                r2 = rot + sd_rot * float(z[2])
                x, y, th = xs[m]
                x, y, th = x + tr * math.cos(th + r1), y + tr * math.sin(th + r1), _wrap(th + r1 + r2)
                xs[m] = [x, y, th]
                # (8.24) observe the EP particle from the new state, with disturbance
                e = noise.ep[i, m]
                o_r, o_a, o_b = _polar(x, y, th, *tps[m])
                o_r += params.ep_noise_std[0] * float(e[0])
                o_a = _wrap(o_a + params.ep_noise_std[1] * float(e[1]))
                o_b = _wrap(o_b + params.ep_noise_std[2] * float(e[2]))
                # (8.25)-(8.26) likelihood against the set-point seen from the same state
                s_r, s_a, s_b = _polar(x, y, th, tx, ty, tt)
                d2 = (o_r - s_r) ** 2 + _wrap(o_a - s_a) ** 2 + _wrap(o_b - s_b) ** 2
                ws[m] *= math.exp(-d2 / (2.0 * params.likelihood_sigma**2))
                eps[m] = [o_r, o_a, o_b]
                tps[m] = list(_pose(x, y, th, o_r, o_a, o_b))
                # cost terms at x(k+i+1|k)
                pos += (x - gx) ** 2 + (y - gy) ** 2
                c = _obstacle_cost(field, x, y, i + 1, ci)
                obs += c * c
                ncoll += c >= params.collision_cost
                sx += x
                sy += y
            tot = 0.0
            for m in range(M):
                tot += ws[m]
            ws = [wm / tot for wm in ws] if tot > 0.0 else [1.0 / M] * M
            s2 = 0.0
            for m in range(M):
                s2 += ws[m] * ws[m]
            if 1.0 / s2 < params.resample_threshold_fraction * M:  # (8.27), SIR (systematic)
                n_res += 1
                cum, acc = [], 0.0
                for m in range(M):
                    acc += ws[m]
                    cum.append(acc)
                cum[-1] = 1.0
                new_tp, new_ep, k = [], [], 0
                for j in range(M):
                    pj = (float(noise.resample_u[i]) + j) / M
                    while k < M - 1 and cum[k] <= pj:
                        k += 1
                    new_tp.append(list(tps[k]))
                    new_ep.append(list(eps[k]))
                tps, eps, ws = new_tp, new_ep, [1.0 / M] * M
            terms[0] += pos / M
            terms[3] += obs / M
            coll = max(coll, ncoll / M)
            if first == H + 1 and ncoll / M >= 0.5:
                first = i + 1
            mean_xy.append((sx / M, sy / M))
        out_cost.append(sum(lt * t for lt, t in zip(lam, terms, strict=True)))  # (8.28)
        out_cmd.append(cmd)
        out_terms.append((terms[0], terms[1], terms[2], terms[3]))
        out_coll.append(coll)
        out_first.append(first)
        out_res.append(n_res)
        out_mean.append(mean_xy)
    return ReferencePrediction(out_cost, out_cmd, out_terms, out_coll, out_first, out_res, out_mean)


def reference_plan(
    problem: LocalPlanProblem,
    params: PFMPEPCParams,
    rng: np.random.Generator,
    *,
    warm_start_pose: Any | None = None,
) -> LocalPlanResult:
    """Loop implementation of :func:`~.pfmpepc.pfmpepc_plan` (same rng calls, same order).

    The returned trajectory carries the mean positions only (its heading column is NaN).
    """
    v0, w0 = float(problem.robot_velocity[0]), float(problem.robot_velocity[1])
    rx, ry, rt = (float(v) for v in problem.robot_pose)
    gx, gy, gt = (float(v) for v in problem.goal_pose)
    dt = params.dt_s

    def brake() -> tuple[float, float]:
        return (min(max(0.0, v0 - params.a_max_mps2 * dt), v0 + params.a_max_mps2 * dt),
                min(max(0.0, w0 - params.dw_max_radps2 * dt), w0 + params.dw_max_radps2 * dt))

    if math.hypot(gx - rx, gy - ry) <= params.goal_tolerance_m:
        return LocalPlanResult(PlanStatus.GOAL_REACHED, brake(), None, np.array([[rx, ry, rt]]), 0.0)
    field = obstacle_field_for(problem, params)
    if params.keep_right is not None:  # the same convention as pfmpepc_plan (a pure function)
        goal, shift = keep_right_goal((rx, ry, rt), problem.goal_pose, field.people_xy_m, dt,
                                      params.keep_right, field.costmaps)
        if shift != 0.0:
            problem = replace(problem, goal_pose=goal)
            gx, gy, gt = goal
    H, M = params.horizon_steps, params.n_particles
    noise = PredictionNoise(motion=rng.standard_normal((H, M, 3)), ep=rng.standard_normal((H, M, 3)),
                            resample_u=rng.random(H))
    lo = (params.rho_bounds_m[0], params.alpha_bounds_rad[0], params.beta_bounds_rad[0])
    hi = (params.rho_bounds_m[1], params.alpha_bounds_rad[1], params.beta_bounds_rad[1])

    def clip(c: Sequence[float]) -> list[float]:
        return [min(max(c[j], lo[j]), hi[j]) for j in range(3)]

    n1, n2, n_elite = round_sizes(params)
    seeds = []
    if warm_start_pose is not None:
        seeds.append(clip(_polar(rx, ry, rt, *(float(v) for v in warm_start_pose))))
    seeds.append(clip(_polar(rx, ry, rt, gx, gy, gt)))
    seeds.append([0.0, 0.0, 0.0])
    seeds = seeds[:n1]
    uni = rng.random((n1 - len(seeds), 3))
    cands = seeds + [[lo[j] + (hi[j] - lo[j]) * float(u[j]) for j in range(3)] for u in uni]
    pred = reference_predict(problem.robot_pose, (v0, w0), problem.goal_pose, cands, field, params, noise)
    costs, cmds, colls = list(pred.cost), list(pred.command), list(pred.collision_prob)
    firsts = list(pred.first_collision_step)
    if n2 > 0:
        order = sorted(range(n1), key=lambda j: costs[j])[:n_elite]
        elite = [cands[j] for j in order]
        mu = [sum(e[j] for e in elite) / len(elite) for j in range(3)]
        sd = [max(math.sqrt(sum((e[j] - mu[j]) ** 2 for e in elite) / len(elite)), 0.02 * (hi[j] - lo[j]))
              for j in range(3)]
        z = rng.standard_normal((n2, 3))
        cand2 = [clip([mu[j] + sd[j] * float(zz[j]) for j in range(3)]) for zz in z]
        pred2 = reference_predict(problem.robot_pose, (v0, w0), problem.goal_pose, cand2, field, params,
                                  noise)
        cands += cand2
        costs += pred2.cost
        cmds += pred2.command
        colls += pred2.collision_prob
        firsts += pred2.first_collision_step
    everyone = range(len(costs))
    safe = [j for j in everyone if colls[j] < 0.5]
    latest = max(firsts)
    status = PlanStatus.OK
    if safe:  # the lowest J of the candidates not likely to collide
        best = min(safe, key=lambda j: costs[j])
    elif params.evade_min_s is not None and latest * dt >= params.evade_min_s - 1e-9:  # the latest collision
        best = min((j for j in everyone if firsts[j] == latest), key=lambda j: costs[j])
    else:
        best, status = min(everyone, key=lambda j: costs[j]), PlanStatus.BLOCKED
    command = brake() if status is PlanStatus.BLOCKED else cmds[best]
    bp = reference_predict(problem.robot_pose, (v0, w0), problem.goal_pose, [cands[best]], field, params,
                           noise)
    traj = np.array([[x, y, math.nan] for x, y in bp.mean_xy[0]])
    c = cands[best]
    return LocalPlanResult(status=status, command=command, equilibrium_point=(c[0], c[1], c[2]),
                           trajectory=traj, cost=costs[best], n_evaluated=len(cands),
                           extras={"equilibrium_pose_map": _pose(rx, ry, rt, c[0], c[1], c[2])})
