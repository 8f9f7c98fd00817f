"""Unicycle kinematics in polar coordinates and the kinematic control law (thesis §8.2-8.3).

Frames: poses are ``(x_m, y_m, theta_rad)`` in the map frame (ENU-like planar frame: x east,
y north, theta counter-clockwise from +x, origin at the map origin). A target pose seen from the
robot is described by the polar error ``(rho_m, alpha_rad, beta_rad)`` of (8.1)-(8.4):

* ``rho``   distance robot -> target (8.2),
* ``alpha`` bearing of the target in the robot frame, ``atan2(dy, dx) - theta`` (8.3),
* ``beta``  ``-theta - alpha`` measured in the target frame (8.4), i.e. the target heading minus
  the bearing of the line robot -> target; ``theta_target = theta + alpha + beta``.

At ``rho = 0`` the bearing is undefined; it is taken as the robot heading (``alpha = 0``).

The kinematics (8.5) are, with this definition (derived from the Cartesian unicycle; the third
row of (8.5) is garbled in the thesis text and (8.10) carries the opposite sign for ``beta_dot``):

    rho_dot = -v cos(alpha),  alpha_dot = v sin(alpha)/rho - w,  beta_dot = -v sin(alpha)/rho

and the control law (8.8)-(8.9) (Aicardi et al. [1], used by Park & Kuipers' MPEPC)

    v = gamma rho cos(alpha),   w = k alpha + gamma cos(alpha) sin(alpha)/alpha (alpha - h beta)

makes the Lyapunov function (8.6) decrease: dV/dt = -lambda gamma rho^2 cos^2(alpha) - k alpha^2.
Saturation scales v and w by the same factor (curvature preserved), which multiplies dV/dt by a
positive number and so keeps V decreasing.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "closed_loop_polar_rates",
    "control_law",
    "limit_acceleration",
    "polar_kinematics",
    "polar_to_pose",
    "pose_to_polar",
    "sample_odometry_motion",
    "saturate_velocity",
    "unicycle_step",
    "wrap_angle",
]

FloatArray = NDArray[np.float64]


def wrap_angle(angle_rad: Any) -> Any:
    """Wrap angles to ``[-pi, pi)``.

    >>> float(wrap_angle(3 * np.pi / 2))
    -1.5707963267948966
    """
    return (np.asarray(angle_rad) + np.pi) % (2.0 * np.pi) - np.pi


def pose_to_polar(robot_pose: Any, target_pose: Any) -> FloatArray:
    """Polar error ``(rho_m, alpha_rad, beta_rad)`` of a target pose seen from a robot pose.

    Implements (8.2)-(8.4). Both inputs broadcast over leading axes, last axis ``(x, y, theta)``.

    >>> pose_to_polar([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]).round(6).tolist()
    [1.0, 0.0, 0.0]
    >>> pose_to_polar([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]).tolist()   # degenerate: on the target
    [0.0, 0.0, 0.0]
    """
    r = np.asarray(robot_pose, dtype=float)
    t = np.asarray(target_pose, dtype=float)
    dx = t[..., 0] - r[..., 0]
    dy = t[..., 1] - r[..., 1]
    rho = np.hypot(dx, dy)  # (8.2)
    # on the target the bearing is undefined: take the robot heading (alpha = 0)
    bearing = np.where(rho > 0.0, np.arctan2(dy, dx), r[..., 2])
    alpha = wrap_angle(bearing - r[..., 2])  # (8.3)
    beta = wrap_angle(t[..., 2] - bearing)  # (8.4): -theta - alpha in the target frame
    return np.stack(np.broadcast_arrays(rho, alpha, beta), axis=-1)


def polar_to_pose(robot_pose: Any, polar: Any) -> FloatArray:
    """Map-frame target pose of a polar error ``(rho, alpha, beta)`` seen from ``robot_pose``.

    Inverse of :func:`pose_to_polar` (for ``rho > 0``).

    >>> polar_to_pose([1.0, 2.0, 0.0], [1.0, np.pi / 2, 0.0]).round(6).tolist()
    [1.0, 3.0, 1.570796]
    """
    r = np.asarray(robot_pose, dtype=float)
    p = np.asarray(polar, dtype=float)
    bearing = r[..., 2] + p[..., 1]
    x = r[..., 0] + p[..., 0] * np.cos(bearing)
    y = r[..., 1] + p[..., 0] * np.sin(bearing)
    th = wrap_angle(bearing + p[..., 2])
    return np.stack(np.broadcast_arrays(x, y, th), axis=-1)


def polar_kinematics(polar: Any, v_mps: Any, w_radps: Any) -> FloatArray:
    """Time derivative of the polar error under velocities ``(v, w)`` (8.5), for ``rho > 0``.

    >>> polar_kinematics([1.0, 0.0, 0.0], 0.5, 0.0).tolist()
    [-0.5, 0.0, -0.0]
    """
    p = np.asarray(polar, dtype=float)
    rho, alpha = p[..., 0], p[..., 1]
    v = np.asarray(v_mps, dtype=float)
    w = np.asarray(w_radps, dtype=float)
    rho_dot = -v * np.cos(alpha)
    alpha_dot = v * np.sin(alpha) / rho - w
    beta_dot = -v * np.sin(alpha) / rho
    return np.stack(np.broadcast_arrays(rho_dot, alpha_dot, beta_dot), axis=-1)


def _sin_over_x(x: Any) -> Any:
    """sin(x)/x, 1 at x = 0."""
    xa = np.asarray(x, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(xa == 0.0, 1.0, np.sin(xa) / np.where(xa == 0.0, 1.0, xa))


def control_law(polar: Any, gamma_per_s: float, k_per_s: float, h: float) -> tuple[Any, Any]:
    """Velocities ``(v_mps, w_radps)`` of the kinematic control law (8.8)-(8.9), unsaturated.

    >>> v, w = control_law([2.0, 0.0, 0.0], 0.2, 0.7, 0.5)
    >>> float(v), float(w)
    (0.4, 0.0)
    >>> [float(x) for x in control_law([0.0, 0.0, 0.0], 0.2, 0.7, 0.5)]   # at the equilibrium point: stop
    [0.0, 0.0]
    """
    p = np.asarray(polar, dtype=float)
    rho, alpha, beta = p[..., 0], p[..., 1], p[..., 2]
    ca = np.cos(alpha)
    v = gamma_per_s * rho * ca  # (8.8)
    w = k_per_s * alpha + gamma_per_s * ca * _sin_over_x(alpha) * (alpha - h * beta)  # (8.9)
    return v, w


def saturate_velocity(
    v_mps: Any, w_radps: Any, v_max_mps: float, w_max_radps: float, v_min_mps: float | None = None
) -> tuple[Any, Any]:
    """Scale ``(v, w)`` by one factor so that ``v_min <= v <= v_max`` and ``|w| <= w_max`` (8.29).

    The common factor keeps the path curvature ``w / v``; ``v_min`` defaults to ``-v_max``.
    If ``v_min >= 0`` a negative ``v`` is set to 0 (rotation in place) instead.

    >>> saturate_velocity(0.8, 0.5, 0.4, 0.5)
    (0.4, 0.25)
    """
    v = np.asarray(v_mps, dtype=float)
    w = np.asarray(w_radps, dtype=float)
    vmin = -v_max_mps if v_min_mps is None else v_min_mps
    with np.errstate(divide="ignore", invalid="ignore"):
        s_v = np.where(v > v_max_mps, v_max_mps / v, 1.0)
        if vmin < 0.0:
            s_v = np.where(v < vmin, vmin / v, s_v)
        s_w = np.where(np.abs(w) > w_max_radps, w_max_radps / np.abs(w), 1.0)
    s = np.minimum(s_v, s_w)
    v_out = v * s
    w_out = w * s
    if vmin >= 0.0:
        v_out = np.clip(v_out, vmin, v_max_mps)
    if v_out.ndim == 0:
        return float(v_out), float(w_out)
    return v_out, w_out


def limit_acceleration(
    v_mps: Any,
    w_radps: Any,
    v_prev_mps: Any,
    w_prev_radps: Any,
    a_max_mps2: float,
    dw_max_radps2: float,
    dt_s: float,
) -> tuple[Any, Any]:
    """Clip the change of ``(v, w)`` over one step to the acceleration limits (8.30).

    >>> limit_acceleration(0.4, 0.0, 0.0, 0.0, 0.5, 1.0, 0.1)
    (0.05, 0.0)
    """
    dv = a_max_mps2 * dt_s
    dw = dw_max_radps2 * dt_s
    v = np.clip(v_mps, np.asarray(v_prev_mps) - dv, np.asarray(v_prev_mps) + dv)
    w = np.clip(w_radps, np.asarray(w_prev_radps) - dw, np.asarray(w_prev_radps) + dw)
    if np.ndim(v) == 0 and np.ndim(w) == 0:
        return float(v), float(w)
    return v, w


def closed_loop_polar_rates(polar: Any, gamma_per_s: float, k_per_s: float, h: float) -> FloatArray:
    """Closed-loop rates (8.10) of the polar error under the unsaturated law (8.8)-(8.9).

    >>> closed_loop_polar_rates([1.0, 0.0, 0.0], 0.2, 0.7, 0.5).tolist()
    [-0.2, 0.0, -0.0]
    """
    p = np.asarray(polar, dtype=float)
    rho, alpha, beta = p[..., 0], p[..., 1], p[..., 2]
    sc = np.sin(alpha) * np.cos(alpha)
    rho_dot = -gamma_per_s * rho * np.cos(alpha) ** 2
    alpha_dot = -k_per_s * alpha + gamma_per_s * h * beta * np.cos(alpha) * _sin_over_x(alpha)
    beta_dot = -gamma_per_s * sc
    return np.stack(np.broadcast_arrays(rho_dot, alpha_dot, beta_dot), axis=-1)


def unicycle_step(pose: Any, v_mps: Any, w_radps: Any, dt_s: float) -> FloatArray:
    """Exact unicycle integration over ``dt_s`` at constant ``(v, w)`` (arc of a circle).

    >>> unicycle_step([0.0, 0.0, 0.0], 1.0, 0.0, 2.0).tolist()
    [2.0, 0.0, 0.0]
    """
    p = np.asarray(pose, dtype=float)
    v = np.asarray(v_mps, dtype=float)
    w = np.asarray(w_radps, dtype=float)
    half = 0.5 * w * dt_s
    chord = v * dt_s * _sin_over_x(half)  # 2 v/w sin(w dt/2)
    heading = p[..., 2] + half
    x = p[..., 0] + chord * np.cos(heading)
    y = p[..., 1] + chord * np.sin(heading)
    th = wrap_angle(p[..., 2] + w * dt_s)
    return np.stack(np.broadcast_arrays(x, y, th), axis=-1)


def sample_odometry_motion(
    pose: Any,
    v_mps: Any,
    w_radps: Any,
    dt_s: float,
    std_normals: Any,
    a1: float,
    a2: float,
    a3: float,
    a4: float,
) -> FloatArray:
    """Sampled odometry motion model (Thrun et al. [195], Table 5.6), the first filter (8.23).

    The ideal arc of :func:`unicycle_step` is split into ``rot1 = w dt/2``, ``trans`` = chord,
    ``rot2 = w dt/2``; each is perturbed by zero-mean Gaussian noise of variance
    ``a1 rot^2 + a2 trans^2`` (rotations) and ``a3 trans^2 + a4 (rot1^2 + rot2^2)``
    (translation). ``std_normals[..., 0:3]`` are the standard normal draws for
    ``(rot1, trans, rot2)``, so the caller controls the random stream.

    >>> sample_odometry_motion([0, 0, 0], 1.0, 0.0, 1.0, [0.0, 0.0, 0.0], 0.1, 0.1, 0.1, 0.1).tolist()
    [1.0, 0.0, 0.0]
    """
    p = np.asarray(pose, dtype=float)
    z = np.asarray(std_normals, dtype=float)
    v = np.asarray(v_mps, dtype=float)
    w = np.asarray(w_radps, dtype=float)
    rot = 0.5 * w * dt_s
    trans = v * dt_s * _sin_over_x(rot)
    rot2_sq = rot * rot
    trans_sq = trans * trans
    sd_rot = np.sqrt(a1 * rot2_sq + a2 * trans_sq)
    sd_trans = np.sqrt(a3 * trans_sq + a4 * 2.0 * rot2_sq)
    r1 = rot + sd_rot * z[..., 0]
    tr = trans + sd_trans * z[..., 1]
    r2 = rot + sd_rot * z[..., 2]
    heading = p[..., 2] + r1
    x = p[..., 0] + tr * np.cos(heading)
    y = p[..., 1] + tr * np.sin(heading)
    th = wrap_angle(p[..., 2] + r1 + r2)
    return np.stack(np.broadcast_arrays(x, y, th), axis=-1)
