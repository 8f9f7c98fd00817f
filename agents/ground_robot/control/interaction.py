"""Interaction-aware prediction of people for PF-MPEPC: people give way to a robot that keeps moving.

The constant-velocity prediction of a person walking head-on at the robot crosses every trajectory
the robot can drive in a corridor, standing still included, so PF-MPEPC brakes, the robot stops
face to face with the person, and a person who sees a standing robot in the middle of a corridor
has no side to step to (issue 11). People do react: they step aside from a robot that comes at
them and slow down while doing so. This module predicts that, per candidate equilibrium point:

1. the robot's *nominal* closed loop of each candidate: the control law (8.8)-(8.9) towards the
   candidate's equilibrium pose, saturated (8.29) and rate-limited (8.30), integrated without
   noise over the horizon (the particles of (8.23) spread around it);
2. each person, starting from the tracked position and velocity (the first step of the given
   constant-velocity prediction), keeps its walking velocity ``u0`` as the desired one and is
   pushed by the robot at its nominal position of the same step (a social-force style model of
   its own, after Helbing & Molnar 1995, not the simulator's):

   ``du/dt = (u0 - u) / tau + w_fov s(b) (c_push grad_b + c_side side e_lat)``,
   ``s(b) = A exp(-(b - r_sum) / B)``, ``b`` the semi-minor axis of the ellipse through the person
   with foci at the robot and at the robot's position ``dt_pred`` ahead at its nominal velocity
   (Helbing & Molnar 1995, eqs. 3-4: a moving robot pushes harder and from farther ahead),
   ``e_lat`` the person's right, ``side`` +1 when the person is on its right of the robot or
   within ``tie_m`` of the robot's line (people keep right), else -1, kept once the push exceeds
   ``commit_mps2``; ``w_fov`` = ``c_behind`` when the robot is outside the person's field of
   view; the sideways speed is capped at ``max_side_mps``, the backward one at ``max_back_mps``;
3. a sideways step that would put the person's centre on an obstacle cell of the costmaps
   (cost >= inscribed: the inflation uses the robot radius, about a person's) is not taken.

People slower than ``min_speed_mps`` are held where they stand (as before): whether they would
step aside is not known from their motion.

Pure: numpy only, no I/O, no randomness.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .costmap import INSCRIBED, Costmap
from .params import PeopleReaction, PFMPEPCParams
from .unicycle import control_law, limit_acceleration, polar_to_pose, pose_to_polar, saturate_velocity

__all__ = ["nominal_robot_xy", "nominal_robot_xy_fast", "react_people", "react_people_fast"]

FloatArray = NDArray[np.float64]


def nominal_robot_xy_fast(robot_pose: Any, robot_velocity: Any, candidates: Any, params: PFMPEPCParams,
                          steps: int | None = None) -> FloatArray:
    """:func:`nominal_robot_xy` as a compiled loop (same numbers; :func:`nominal_robot_xy` is its oracle).

    >>> c = [[2.0, 0.3, -0.2], [0.5, -1.0, 1.0]]
    >>> a = nominal_robot_xy_fast([0.0, 0.0, 0.1], [0.2, 0.1], c, PFMPEPCParams())
    >>> bool(np.allclose(a, nominal_robot_xy([0.0, 0.0, 0.1], [0.2, 0.1], c, PFMPEPCParams()), atol=1e-9))
    True
    """
    from ._kernel import nominal_kernel

    H = params.horizon_steps if steps is None else steps
    cand = np.ascontiguousarray(np.atleast_2d(np.asarray(candidates, dtype=float)))
    out = np.empty((cand.shape[0], H + 1, 2))
    p = params
    nominal_kernel(np.asarray(robot_pose, dtype=float), np.asarray(robot_velocity, dtype=float), cand,
                   p.gamma_per_s, p.k_per_s, p.h, p.v_max_mps, p.v_min_mps, p.w_max_radps, p.a_max_mps2,
                   p.dw_max_radps2, p.dt_s, out)
    return out


def nominal_robot_xy(robot_pose: Any, robot_velocity: Any, candidates: Any, params: PFMPEPCParams,
                     steps: int | None = None) -> FloatArray:
    """Noise-free closed loop of every candidate, map-frame positions ``(C, steps + 1, 2)``.

    ``steps`` defaults to the horizon ``H_p``; the control law (8.8)-(8.9) is applied to the
    candidate's equilibrium pose seen from the nominal state, (8.29)-(8.30) as in the prediction.

    >>> p = PFMPEPCParams()
    >>> xy = nominal_robot_xy([0.0, 0.0, 0.0], [0.4, 0.0], [[2.0, 0.0, 0.0], [0.0, 0.0, 0.0]], p)
    >>> xy.shape, bool(xy[0, -1, 0] > 1.0), round(float(xy[1, -1, 0]), 2)   # ahead; braking at 0.5 m/s^2
    ((2, 21, 2), True, 0.12)
    """
    H = params.horizon_steps if steps is None else steps
    cand = np.atleast_2d(np.asarray(candidates, dtype=float))
    pose = np.broadcast_to(np.asarray(robot_pose, dtype=float), (cand.shape[0], 3)).copy()
    target = polar_to_pose(pose, cand)
    vp = np.full(cand.shape[0], float(robot_velocity[0]))
    wp = np.full(cand.shape[0], float(robot_velocity[1]))
    out = np.empty((cand.shape[0], H + 1, 2))
    out[:, 0] = pose[:, :2]
    dt = params.dt_s
    for i in range(H):
        v, w = control_law(pose_to_polar(pose, target), params.gamma_per_s, params.k_per_s, params.h)
        v, w = saturate_velocity(v, w, params.v_max_mps, params.w_max_radps, params.v_min_mps)
        v, w = limit_acceleration(v, w, vp, wp, params.a_max_mps2, params.dw_max_radps2, dt)
        # exact arc of the unicycle over one step (the midpoint heading, as the motion model)
        rot = 0.5 * w * dt
        trans = v * dt * np.sinc(rot / math.pi)
        pose[:, 0] += trans * np.cos(pose[:, 2] + rot)
        pose[:, 1] += trans * np.sin(pose[:, 2] + rot)
        pose[:, 2] += 2.0 * rot
        out[:, i + 1] = pose[:, :2]
        vp, wp = v, w
    return out


def _blocked(costmaps: Sequence[Costmap], xy: FloatArray) -> NDArray[np.bool_]:
    b = np.zeros(xy.shape[:-1], dtype=bool)
    for cm in costmaps:
        b |= cm.cost_at(xy) >= INSCRIBED
    return b


def react_people(people_xy_m: Any, robot_xy_m: Any, dt_s: float, reaction: PeopleReaction,
                 robot_radius_m: float, people_radius_m: float,
                 costmaps: Sequence[Costmap] = ()) -> FloatArray:
    """People's positions ``(C, P, S, 2)`` predicted to react to each candidate's robot path.

    ``people_xy_m`` (P, S, 2) is the constant-velocity prediction (step 0 the tracked position,
    step 1 - step 0 the velocity times ``dt_s``); ``robot_xy_m`` (C, S_r, 2) the robot's nominal
    positions per candidate (the last one held past ``S_r``).

    Examples
    --------
    A person walking head-on at a robot that keeps coming steps aside, to its right on the
    robot's line (people keep right): here walking -x, its right is +y.

    >>> r = PeopleReaction()
    >>> person = np.array([[[4.0, 0.0]]]) + np.arange(21)[None, :, None] * np.array([-0.26, 0.0])
    >>> robot = (np.arange(21)[:, None] * np.array([0.08, 0.0]))[None]
    >>> out = react_people(person, robot, 0.2, r, 0.25, 0.25)
    >>> out.shape, bool(out[0, 0, -1, 1] > 0.4)
    ((1, 1, 21, 2), True)
    >>> react_people(np.zeros((0, 21, 2)), robot, 0.2, r, 0.25, 0.25).shape   # nobody
    (1, 0, 21, 2)
    """
    ppl = np.asarray(people_xy_m, dtype=float)
    rob = np.asarray(robot_xy_m, dtype=float)
    C, P, S = rob.shape[0], ppl.shape[0], ppl.shape[1]
    out = np.broadcast_to(ppl[None], (C, P, S, 2)).copy()
    if P == 0 or S < 2:
        return out
    u0 = (ppl[:, 1] - ppl[:, 0]) / dt_s  # (P, 2) tracked velocity
    speed = np.hypot(u0[:, 0], u0[:, 1])
    walking = speed >= reaction.min_speed_mps
    if not walking.any():
        return out
    e = np.where(walking[:, None], u0 / np.maximum(speed, 1e-9)[:, None], 0.0)  # walking direction
    right = np.stack([e[:, 1], -e[:, 0]], axis=-1)  # the person's right
    q = np.broadcast_to(ppl[None, :, 0], (C, P, 2)).copy()
    u = np.broadcast_to(u0[None], (C, P, 2)).copy()
    r_sum = robot_radius_m + people_radius_m
    A, B = reaction.strength_mps2, reaction.range_m
    side_fixed = np.zeros((C, P))  # the side chosen at the first push (+1 right, -1 left), kept
    for k in range(S - 1):
        kr = min(k, rob.shape[1] - 1)
        r = rob[:, kr]  # (C, 2)
        vr = (rob[:, min(kr + 1, rob.shape[1] - 1)] - rob[:, max(kr - 1, 0)]) / (dt_s * max(1, min(
            kr + 1, rob.shape[1] - 1) - max(kr - 1, 0)))  # the robot's nominal velocity (C, 2)
        rel = q - r[:, None, :]
        d = np.hypot(rel[..., 0], rel[..., 1])
        n = rel / np.maximum(d, 1e-9)[..., None]
        # the robot's repulsive potential A B exp(-(b - r_sum) / B) on the ellipse of semi-minor axis b
        # that the robot's step s = |v_r| dt_pred stretches ahead of it (Helbing & Molnar 1995, eqs. 3-4)
        sl = np.hypot(vr[:, 0], vr[:, 1]) * reaction.dt_pred_s  # (C,)
        ev = np.where(sl[:, None] > 1e-12, vr * reaction.dt_pred_s / np.maximum(sl, 1e-12)[:, None], 0.0)
        rel2 = rel - (sl[:, None] * ev)[:, None, :]
        d2 = np.maximum(np.hypot(rel2[..., 0], rel2[..., 1]), 1e-9)
        dd = np.maximum(d, 1e-9)
        b = np.maximum(0.5 * np.sqrt(np.maximum((dd + d2) ** 2 - sl[:, None] ** 2, 1e-18)), 1e-9)
        grad = ((dd + d2) / (4.0 * b))[..., None] * (rel / dd[..., None] + rel2 / d2[..., None])
        s = A * np.exp(-np.maximum(b - r_sum, 0.0) / B)
        in_view = -(n * e[None]).sum(-1) >= math.cos(reaction.fov_half_rad)
        s = np.where(in_view, s, reaction.c_behind * s)
        lat = (rel * right[None]).sum(-1)  # > 0: the person is on its right of the robot
        side = np.where(np.abs(lat) <= reaction.tie_m, 1.0, np.sign(lat))
        side = np.where(side_fixed != 0.0, side_fixed, side)
        side_fixed = np.where((side_fixed == 0.0) & (s > reaction.commit_mps2), side, side_fixed)
        acc = (u0[None] - u) / reaction.tau_s
        acc = acc + s[..., None] * (reaction.c_push * grad + reaction.c_side * side[..., None] * right[None])
        u_new = u + dt_s * acc
        # cap the sideways and the backward speed
        v_lat = (u_new * right[None]).sum(-1)
        v_lon = np.maximum((u_new * e[None]).sum(-1), -reaction.max_back_mps)
        v_lat = np.clip(v_lat, -reaction.max_side_mps, reaction.max_side_mps)
        u_new = v_lon[..., None] * e[None] + v_lat[..., None] * right[None]
        u_new = np.where(walking[None, :, None], u_new, 0.0)
        q_new = q + dt_s * u_new
        if costmaps:
            hit = _blocked(costmaps, q_new) & ~_blocked(costmaps, q)
            if hit.any():  # no sideways step into a wall: keep the forward part only
                fwd = v_lon[..., None] * e[None]
                q_new = np.where(hit[..., None], q + dt_s * fwd, q_new)
                u_new = np.where(hit[..., None], fwd, u_new)
        q, u = q_new, u_new
        out[:, :, k + 1] = np.where(walking[None, :, None], q, out[:, :, k + 1])
    return out


def react_people_fast(people_xy_m: Any, robot_xy_m: Any, dt_s: float, reaction: PeopleReaction,
                      robot_radius_m: float, people_radius_m: float,
                      costmaps: Sequence[Costmap] = ()) -> FloatArray:
    """:func:`react_people` as a compiled loop (same numbers); :func:`react_people` is its oracle.

    >>> person = np.array([[[4.0, 0.0]]]) + np.arange(21)[None, :, None] * np.array([-0.26, 0.0])
    >>> robot = (np.arange(21)[:, None] * np.array([0.08, 0.0]))[None]
    >>> a = react_people_fast(person, robot, 0.2, PeopleReaction(), 0.25, 0.25)
    >>> bool(np.allclose(a, react_people(person, robot, 0.2, PeopleReaction(), 0.25, 0.25)))
    True
    """
    from ._kernel import react_kernel

    ppl = np.ascontiguousarray(people_xy_m, dtype=float)
    rob = np.ascontiguousarray(robot_xy_m, dtype=float)
    C, P, S = rob.shape[0], ppl.shape[0], ppl.shape[1]
    out = np.empty((C, P, S, 2))
    if P == 0 or S < 2:
        out[:] = ppl[None]
        return out
    grids = [(cm.cost, cm.origin_xy_m[0], cm.origin_xy_m[1], cm.resolution_m) for cm in costmaps][:2]
    while len(grids) < 2:
        grids.append((np.zeros((0, 0)), 0.0, 0.0, 1.0))
    r = reaction
    react_kernel(ppl, rob, float(dt_s), r.strength_mps2, r.range_m, r.dt_pred_s, r.tau_s, r.c_push, r.c_side,
                 r.c_behind, math.cos(r.fov_half_rad), r.tie_m, r.commit_mps2, r.max_side_mps, r.max_back_mps,
                 r.min_speed_mps, robot_radius_m + people_radius_m,
                 np.ascontiguousarray(grids[0][0], dtype=float), grids[0][1], grids[0][2], grids[0][3],
                 np.ascontiguousarray(grids[1][0], dtype=float), grids[1][1], grids[1][2], grids[1][3],
                 INSCRIBED, out)
    return out
