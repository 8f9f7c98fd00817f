"""Differential-drive base: unicycle kinematics, acceleration limits, odometry drift.

Frames and units
----------------
All poses are in the *map frame*, ENU-like: ``x_m`` to the right/east, ``y_m`` up/north, ``theta_rad``
counter-clockwise from the +x axis, wrapped to ``(-pi, pi]``. Linear velocity ``v_mps`` is along the robot's
heading, angular velocity ``w_radps`` is CCW positive.

Model
-----
The base is a unicycle (thesis §8.2): ``x' = v cos(theta)``, ``y' = v sin(theta)``, ``theta' = w``.
A command sets a *target* velocity (clamped to the limits); during :meth:`DiffDriveBase.step` each of
``v`` and ``w`` moves toward its target at the maximum acceleration, so over one step the velocity is
piecewise linear in time (at most one break per component). The pose is integrated *exactly* for that
velocity profile: closed-form circular arcs on the constant-velocity pieces, an 8-point Gauss-Legendre
rule (exact to ~1e-12 for the short pieces here) on the accelerating pieces.

Odometry follows the sampled odometry motion model of Thrun, Burgard & Fox, *Probabilistic Robotics*
(2005), Table 5.6 ``sample_motion_model_odometry`` (the thesis' [195], used in (8.23)): each step's true
relative motion is decomposed into ``(rot1, trans, rot2)``, each part is perturbed with zero-mean
Gaussian noise of variance

    var(rot1)  = a1 rot1**2 + a2 trans**2
    var(trans) = a3 trans**2 + a4 (rot1**2 + rot2**2)
    var(rot2)  = a1 rot2**2 + a2 trans**2

(the ROS AMCL convention: the alphas scale *variances*), and the noisy motion is composed onto the
odometry pose. The same sampler, vectorised over particles, is :func:`sample_motion_model_odometry`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "DiffDriveBase",
    "DiffDriveLimits",
    "Pose2D",
    "integrate_unicycle",
    "odometry_deltas",
    "sample_motion_model_odometry",
    "wrap_angle",
]

FloatArray = NDArray[np.float64]

# Gauss-Legendre nodes/weights on [-1, 1], 8 points (exact for polynomials of degree <= 15).
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)


def wrap_angle(angle_rad: float) -> float:
    """Wrap an angle to ``(-pi, pi]``.

    Examples
    --------
    >>> round(wrap_angle(3 * math.pi / 2), 6) == round(-math.pi / 2, 6)
    True
    >>> wrap_angle(0.0)
    0.0
    """
    a = math.fmod(angle_rad + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def _wrap_array(a: FloatArray) -> FloatArray:
    out: FloatArray = np.mod(a + np.pi, 2.0 * np.pi) - np.pi
    return out


@dataclass(frozen=True)
class DiffDriveLimits:
    """Velocity and acceleration limits of the base (thesis §9.2: v <= 0.4 m/s, w <= 0.5 rad/s)."""

    v_max_mps: float = 0.4
    w_max_radps: float = 0.5
    a_max_mps2: float = 0.5
    alpha_max_radps2: float = 1.5


@dataclass(frozen=True)
class Pose2D:
    """A planar pose in the map frame (ENU-like: x right/east, y up/north, theta CCW from +x)."""

    x_m: float
    y_m: float
    theta_rad: float

    def __post_init__(self) -> None:
        # store plain floats (callers often pass ints or numpy scalars)
        for name in ("x_m", "y_m", "theta_rad"):
            object.__setattr__(self, name, float(getattr(self, name)))

    def as_array(self) -> FloatArray:
        """Return ``[x_m, y_m, theta_rad]`` as a float array."""
        return np.array([self.x_m, self.y_m, self.theta_rad], dtype=float)

    @staticmethod
    def from_array(a: FloatArray | tuple[float, float, float]) -> Pose2D:
        """Build a pose from ``[x_m, y_m, theta_rad]`` (theta is wrapped to ``(-pi, pi]``)."""
        return Pose2D(float(a[0]), float(a[1]), wrap_angle(float(a[2])))


def _arc(x: float, y: float, th: float, v: float, w: float, t: float) -> tuple[float, float, float]:
    """Exact unicycle motion at constant (v, w) for time t (circular arc, or straight if w ~ 0)."""
    dth = w * t
    if abs(dth) < 1e-9:
        # second-order series of the arc: avoids 0/0, error O(dth^2 * v t)
        mid = th + 0.5 * dth
        return x + v * t * math.cos(mid), y + v * t * math.sin(mid), th + dth
    r = v / w
    return (x + r * (math.sin(th + dth) - math.sin(th)),
            y - r * (math.cos(th + dth) - math.cos(th)),
            th + dth)


def _ramp(x: float, y: float, th: float, v0: float, av: float, w0: float, aw: float,
          t: float) -> tuple[float, float, float]:
    """Unicycle motion with v(s) = v0 + av s, w(s) = w0 + aw s for s in [0, t] (Gauss-Legendre)."""
    s = 0.5 * t * (_GL_X + 1.0)
    theta_s = th + w0 * s + 0.5 * aw * s * s
    v_s = v0 + av * s
    half = 0.5 * t
    dx = half * float(np.dot(_GL_W, v_s * np.cos(theta_s)))
    dy = half * float(np.dot(_GL_W, v_s * np.sin(theta_s)))
    return x + dx, y + dy, th + w0 * t + 0.5 * aw * t * t


def _approach(cur: float, target: float, a_max: float, dt: float) -> tuple[float, float, bool]:
    """Signed acceleration, ramp duration (capped at dt) and whether ``target`` is reached within dt."""
    diff = target - cur
    if diff == 0.0 or a_max <= 0.0 or math.isinf(a_max):
        return 0.0, 0.0, diff == 0.0
    t_reach = abs(diff) / a_max
    return math.copysign(a_max, diff), min(t_reach, dt), t_reach <= dt


def integrate_unicycle(pose: Pose2D, v_mps: float, w_radps: float, v_target_mps: float,
                       w_target_radps: float, limits: DiffDriveLimits,
                       dt_s: float) -> tuple[Pose2D, float, float]:
    """Advance a unicycle by ``dt_s`` with acceleration-limited velocities, integrated exactly.

    ``v`` and ``w`` each move linearly toward their targets at ``a_max_mps2`` / ``alpha_max_radps2``
    and then stay there; the pose follows that piecewise-linear velocity profile exactly
    (arcs on constant pieces, Gauss-Legendre on ramps). Infinite accelerations jump to the target.

    Parameters
    ----------
    pose : Pose2D
        Start pose (map frame).
    v_mps, w_radps : float
        Current velocity.
    v_target_mps, w_target_radps : float
        Target velocity (assumed already clamped to the velocity limits).
    limits : DiffDriveLimits
        Acceleration limits used.
    dt_s : float
        Step, >= 0.

    Returns
    -------
    (Pose2D, float, float)
        New pose, new ``v_mps``, new ``w_radps``.

    Examples
    --------
    >>> p, v, w = integrate_unicycle(Pose2D(0, 0, 0), 0.4, 0.0, 0.4, 0.0, DiffDriveLimits(), 1.0)
    >>> round(p.x_m, 9), v
    (0.4, 0.4)
    >>> integrate_unicycle(Pose2D(1, 2, 0), 0.0, 0.0, 0.0, 0.0, DiffDriveLimits(), 0.0)[0]
    Pose2D(x_m=1.0, y_m=2.0, theta_rad=0.0)
    """
    if dt_s < 0.0:
        raise ValueError(f"dt_s must be >= 0, got {dt_s}")
    if math.isinf(limits.a_max_mps2):
        v_mps = v_target_mps
    if math.isinf(limits.alpha_max_radps2):
        w_radps = w_target_radps
    av, tv, v_reached = _approach(v_mps, v_target_mps, limits.a_max_mps2, dt_s)
    aw, tw, w_reached = _approach(w_radps, w_target_radps, limits.alpha_max_radps2, dt_s)
    # breakpoints where either component stops accelerating
    breaks = sorted({0.0, tv, tw, dt_s})
    x, y, th = pose.x_m, pose.y_m, pose.theta_rad
    v, w = v_mps, w_radps
    for t0, t1 in itertools.pairwise(breaks):
        seg = t1 - t0
        if seg <= 0.0:
            continue
        a_v = av if t0 < tv else 0.0
        a_w = aw if t0 < tw else 0.0
        if a_v == 0.0 and a_w == 0.0:
            x, y, th = _arc(x, y, th, v, w, seg)
        else:
            x, y, th = _ramp(x, y, th, v, a_v, w, a_w, seg)
        v += a_v * seg
        w += a_w * seg
    # land exactly on the target when reached (no round-off creep)
    if v_reached:
        v = v_target_mps
    if w_reached:
        w = w_target_radps
    return Pose2D(x, y, wrap_angle(th)), v, w


def odometry_deltas(p0: FloatArray, p1: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Decompose relative motion(s) p0 -> p1 into ``(rot1_rad, trans_m, rot2_rad)`` (Thrun Table 5.6).

    Vectorised over leading dimensions (arrays of shape ``(..., 3)``). Backward motion is represented
    with a *negative* ``trans_m`` and ``|rot1| <= pi/2`` (as ROS AMCL does), and for translations below
    1 mm ``rot1`` is 0 so a turn in place is all ``rot2``.

    Examples
    --------
    >>> r1, t, r2 = odometry_deltas(np.array([0., 0, 0]), np.array([-1., 0, 0]))
    >>> float(r1), float(t), float(r2)
    (0.0, -1.0, 0.0)
    """
    p0 = np.asarray(p0, dtype=float)
    p1 = np.asarray(p1, dtype=float)
    dx = p1[..., 0] - p0[..., 0]
    dy = p1[..., 1] - p0[..., 1]
    trans = np.hypot(dx, dy)
    rot1 = np.where(trans < 1e-3, 0.0, _wrap_array(np.arctan2(dy, dx) - p0[..., 2]))
    back = np.abs(rot1) > 0.5 * np.pi
    rot1 = np.where(back, _wrap_array(rot1 + np.pi), rot1)
    trans = np.where(back, -trans, trans)
    rot2 = _wrap_array(p1[..., 2] - p0[..., 2] - rot1)
    return rot1, trans, rot2


def sample_motion_model_odometry(particles: FloatArray, odom_prev: FloatArray, odom_new: FloatArray,
                                 alphas: tuple[float, float, float, float],
                                 rng: np.random.Generator) -> FloatArray:
    """Sample successor poses given an odometry reading (Thrun et al. Table 5.6; thesis (8.23)).

    Parameters
    ----------
    particles : ndarray, shape (N, 3)
        Poses ``[x_m, y_m, theta_rad]`` before the motion.
    odom_prev, odom_new : ndarray, shape (3,)
        Two consecutive odometry poses; only their relative motion is used.
    alphas : (a1, a2, a3, a4)
        Noise coefficients scaling the *variances* (see module docstring); units rad²/rad², rad²/m²,
        m²/m², m²/rad².
    rng : numpy.random.Generator
        Source of randomness.

    Returns
    -------
    ndarray, shape (N, 3)
        Sampled poses, theta wrapped to ``(-pi, pi]``.

    Examples
    --------
    >>> out = sample_motion_model_odometry(np.zeros((2, 3)), np.zeros(3), np.array([1., 0, 0]),
    ...                                    (0, 0, 0, 0), np.random.default_rng(0))
    >>> out[:, 0].tolist()
    [1.0, 1.0]
    >>> sample_motion_model_odometry(np.zeros((0, 3)), np.zeros(3), np.zeros(3), (0, 0, 0, 0),
    ...                              np.random.default_rng(0)).shape
    (0, 3)
    """
    parts = np.atleast_2d(np.asarray(particles, dtype=float))
    n = parts.shape[0]
    rot1, trans, rot2 = (float(d) for d in odometry_deltas(np.asarray(odom_prev), np.asarray(odom_new)))
    a1, a2, a3, a4 = alphas
    sd_r1 = math.sqrt(max(a1 * rot1 * rot1 + a2 * trans * trans, 0.0))
    sd_t = math.sqrt(max(a3 * trans * trans + a4 * (rot1 * rot1 + rot2 * rot2), 0.0))
    sd_r2 = math.sqrt(max(a1 * rot2 * rot2 + a2 * trans * trans, 0.0))
    noise = rng.standard_normal((n, 3)) if n else np.zeros((0, 3))
    r1_hat = rot1 - sd_r1 * noise[:, 0]
    t_hat = trans - sd_t * noise[:, 1]
    r2_hat = rot2 - sd_r2 * noise[:, 2]
    out = np.empty_like(parts)
    heading = parts[:, 2] + r1_hat
    out[:, 0] = parts[:, 0] + t_hat * np.cos(heading)
    out[:, 1] = parts[:, 1] + t_hat * np.sin(heading)
    out[:, 2] = _wrap_array(heading + r2_hat)
    return out


class DiffDriveBase:
    """Simulated differential-drive base: true pose, velocity state, drifting odometry.

    Parameters
    ----------
    pose : Pose2D
        Initial true pose; the odometry pose starts equal to it.
    limits : DiffDriveLimits
        Velocity and acceleration limits.
    odom_noise : (a1, a2, a3, a4)
        Odometry noise coefficients of the sampled odometry model (module docstring); zeros give exact
        odometry.
    rng : numpy.random.Generator, optional
        Randomness for the odometry noise; ``np.random.default_rng(0)`` if None (deterministic).

    Examples
    --------
    >>> b = DiffDriveBase(Pose2D(0.0, 0.0, 0.0))
    >>> b.command(0.4, 0.0)
    >>> for _ in range(20):
    ...     b.step(0.1)
    >>> round(b.velocity[0], 6), round(b.pose.x_m, 6)   # 0.8 s ramp (0.16 m), then 1.2 s at 0.4 m/s
    (0.4, 0.64)
    """

    def __init__(self, pose: Pose2D, limits: DiffDriveLimits = DiffDriveLimits(),
                 odom_noise: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
                 rng: np.random.Generator | None = None) -> None:
        self._limits = limits
        if len(odom_noise) != 4 or any(float(a) < 0.0 for a in odom_noise):
            raise ValueError(f"odom_noise must be four non-negative numbers, got {odom_noise}")
        a1, a2, a3, a4 = (float(a) for a in odom_noise)
        self._odom_noise = (a1, a2, a3, a4)
        self._rng = rng if rng is not None else np.random.default_rng(0)
        self._pose = Pose2D(pose.x_m, pose.y_m, wrap_angle(pose.theta_rad))
        self._odom = self._pose
        self._v = 0.0
        self._w = 0.0
        self._v_target = 0.0
        self._w_target = 0.0

    @property
    def limits(self) -> DiffDriveLimits:
        """The limits the base enforces."""
        return self._limits

    def command(self, v_mps: float, w_radps: float) -> None:
        """Set the target velocity; it is clamped to ``[-v_max, v_max]`` and ``[-w_max, w_max]``."""
        if not (math.isfinite(v_mps) and math.isfinite(w_radps)):
            raise ValueError(f"velocity command must be finite, got ({v_mps}, {w_radps})")
        lim = self._limits
        self._v_target = min(max(float(v_mps), -lim.v_max_mps), lim.v_max_mps)
        self._w_target = min(max(float(w_radps), -lim.w_max_radps), lim.w_max_radps)

    @property
    def target_velocity(self) -> tuple[float, float]:
        """The clamped commanded ``(v_mps, w_radps)``."""
        return self._v_target, self._w_target

    def step(self, dt_s: float) -> None:
        """Advance by ``dt_s``: accelerate toward the target, integrate the exact path, update odometry."""
        prev = self._pose
        self._pose, self._v, self._w = integrate_unicycle(
            prev, self._v, self._w, self._v_target, self._w_target, self._limits, dt_s)
        p0 = prev.as_array()
        p1 = self._pose.as_array()
        if any(self._odom_noise):
            new = sample_motion_model_odometry(self._odom.as_array()[None, :], p0, p1,
                                               self._odom_noise, self._rng)[0]
        else:
            # noiseless: compose the exact relative motion onto the odometry frame
            rot1, trans, rot2 = (float(d) for d in odometry_deltas(p0, p1))
            o = self._odom
            h = o.theta_rad + rot1
            new = np.array([o.x_m + trans * math.cos(h), o.y_m + trans * math.sin(h), h + rot2])
        self._odom = Pose2D.from_array(new)

    @property
    def pose(self) -> Pose2D:
        """True pose (map frame)."""
        return self._pose

    @property
    def odom_pose(self) -> Pose2D:
        """Odometry estimate (starts at the initial / teleported pose, then drifts with ``odom_noise``)."""
        return self._odom

    @property
    def velocity(self) -> tuple[float, float]:
        """Current ``(v_mps, w_radps)``."""
        return self._v, self._w

    def set_pose(self, pose: Pose2D) -> None:
        """Teleport: set the true pose and the odometry pose to ``pose``; velocities are kept."""
        self._pose = Pose2D(pose.x_m, pose.y_m, wrap_angle(pose.theta_rad))
        self._odom = self._pose

    def stop(self) -> None:
        """Zero the target and the current velocity at once (emergency stop, tests)."""
        self._v = self._w = self._v_target = self._w_target = 0.0
