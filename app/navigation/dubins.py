"""Dubins curves and path smoothing (§4.3.3, Eqs. (4.12)-(4.15)).

Shortest path between two poses ``(x_m, y_m, heading_rad)`` (local ENU, heading counter-clockwise from
east) for a vehicle with minimum turn radius ``rho``: one of the six words LSL, LSR, RSL, RSR, RLR, LRL
(4.15). Closed forms after Shkel & Lumelsky (2001), in the normalised frame where the start is at the
origin and the goal at distance ``d = D / rho`` on the x axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.navigation.contract import FloatArray, PlanningProblem, risk_cost_grid
from app.navigation.exceptions import InvalidParameter
from app.navigation.grid import polyline_cost

__all__ = ["WORDS", "DubinsPath", "DubinsSmoothing", "dubins_shortest", "dubins_word", "smooth_path"]

WORDS = ("LSL", "LSR", "RSL", "RSR", "RLR", "LRL")  # (4.15)
_TWO_PI = 2.0 * math.pi


def _mod2pi(a: float) -> float:
    return a - _TWO_PI * math.floor(a / _TWO_PI)


@dataclass(frozen=True)
class DubinsPath:
    """One Dubins path: start pose, radius, word and the three normalised segment lengths (t, p, q)."""

    start: tuple[float, float, float]
    radius_m: float
    word: str
    segments: tuple[float, float, float]

    @property
    def length_m(self) -> float:
        """Total length, metres."""
        return self.radius_m * sum(self.segments)

    def sample(self, step_m: float) -> FloatArray:
        """Poses ``(x_m, y_m, heading_rad)`` every ``step_m`` along the path, ends included (4.12)-(4.14).

        >>> p = dubins_shortest((0.0, 0.0, 0.0), (4.0, 0.0, 0.0), 1.0)
        >>> p.sample(1.0)[:, 0].round(6).tolist()
        [0.0, 1.0, 2.0, 3.0, 4.0]
        """
        L = self.length_m
        n = max(2, math.ceil(L / step_m) + 1)
        s_all = np.linspace(0.0, L, n) / self.radius_m
        x0, y0, th0 = self.start
        out = np.empty((n, 3))
        # poses at the segment joints
        joints = [(0.0, 0.0, th0)]
        for kind, seg in zip(self.word, self.segments, strict=True):
            x, y, th = joints[-1]
            joints.append(_advance(kind, x, y, th, seg))
        bounds = np.cumsum((0.0, *self.segments))
        for i, s in enumerate(s_all):
            j = int(min(np.searchsorted(bounds, s, side="right") - 1, 2))
            x, y, th = joints[j]
            x, y, th = _advance(self.word[j], x, y, th, float(s - bounds[j]))
            out[i] = (x0 + self.radius_m * x, y0 + self.radius_m * y, _mod2pi(th))
        return out


def _advance(kind: str, x: float, y: float, th: float, s: float) -> tuple[float, float, float]:
    """Move a unit-radius Dubins car by arc length s with primitive L (u=1), S (u=0) or R (u=-1)."""
    if kind == "L":
        return x + math.sin(th + s) - math.sin(th), y - math.cos(th + s) + math.cos(th), th + s
    if kind == "R":
        return x - math.sin(th - s) + math.sin(th), y + math.cos(th - s) - math.cos(th), th - s
    return x + s * math.cos(th), y + s * math.sin(th), th


def dubins_word(
    word: str, q0: tuple[float, float, float], q1: tuple[float, float, float], radius_m: float
) -> DubinsPath | None:
    """The path of one word from q0 to q1, or None if that word has no solution.

    >>> dubins_word("LSL", (0.0, 0.0, 0.0), (5.0, 0.0, 0.0), 1.0).length_m
    5.0
    """
    if not radius_m > 0:
        raise InvalidParameter("radius_m", f"must be > 0, got {radius_m}")
    dx, dy = q1[0] - q0[0], q1[1] - q0[1]
    d = math.hypot(dx, dy) / radius_m
    theta = _mod2pi(math.atan2(dy, dx)) if d > 0 else 0.0
    a = _mod2pi(q0[2] - theta)
    b = _mod2pi(q1[2] - theta)
    sa, sb, ca, cb = math.sin(a), math.sin(b), math.cos(a), math.cos(b)
    cab = math.cos(a - b)
    seg: tuple[float, float, float] | None = None
    if word == "LSL":
        p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb)
        if p2 >= 0:
            t1 = math.atan2(cb - ca, d + sa - sb)
            seg = (_mod2pi(t1 - a), math.sqrt(p2), _mod2pi(b - t1))
    elif word == "RSR":
        p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa)
        if p2 >= 0:
            t1 = math.atan2(ca - cb, d - sa + sb)
            seg = (_mod2pi(a - t1), math.sqrt(p2), _mod2pi(t1 - b))
    elif word == "LSR":
        p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb)
        if p2 >= 0:
            p = math.sqrt(p2)
            t2 = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
            seg = (_mod2pi(t2 - a), p, _mod2pi(t2 - b))
    elif word == "RSL":
        p2 = -2.0 + d * d + 2.0 * cab - 2.0 * d * (sa + sb)
        if p2 >= 0:
            p = math.sqrt(p2)
            t2 = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
            seg = (_mod2pi(a - t2), p, _mod2pi(b - t2))
    elif word == "RLR":
        c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0
        if abs(c) <= 1.0:
            p = _mod2pi(_TWO_PI - math.acos(c))
            t = _mod2pi(a - math.atan2(ca - cb, d - sa + sb) + p / 2.0)
            seg = (t, p, _mod2pi(a - b - t + p))
    elif word == "LRL":
        c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0
        if abs(c) <= 1.0:
            p = _mod2pi(_TWO_PI - math.acos(c))
            t = _mod2pi(-a - math.atan2(ca - cb, d + sa - sb) + p / 2.0)
            seg = (t, p, _mod2pi(b - a - t + p))
    else:
        raise InvalidParameter("word", f"must be one of {WORDS}, got {word!r}")
    if seg is None:
        return None
    return DubinsPath((float(q0[0]), float(q0[1]), float(q0[2])), float(radius_m), word, seg)


def dubins_shortest(
    q0: tuple[float, float, float], q1: tuple[float, float, float], radius_m: float
) -> DubinsPath:
    """Shortest of the six words (§4.3.3).

    >>> round(dubins_shortest((0.0, 0.0, 0.0), (0.0, 0.0, math.pi), 1.0).length_m, 6)  # U-turn in place
    7.330383
    """
    best: DubinsPath | None = None
    for w in WORDS:
        p = dubins_word(w, q0, q1, radius_m)
        if p is not None and (best is None or p.length_m < best.length_m):
            best = p
    if best is None:  # pragma: no cover - LSL or RSR always exist
        raise InvalidParameter("q1", "no Dubins path")
    return best


@dataclass(frozen=True, eq=False)
class DubinsSmoothing:
    """A smoothed path: sampled poses (M, 3) local ENU ``(x_m, y_m, heading_rad)``, the pieces, its
    length and whether it stays out of forbidden cells (``clear``)."""

    poses: FloatArray
    pieces: tuple[DubinsPath, ...]
    length_m: float
    clear: bool


def smooth_path(
    problem: PlanningProblem,
    waypoints_local_m: NDArray[Any],
    radius_m: float | None = None,
    step_m: float | None = None,
) -> DubinsSmoothing:
    """Join the waypoints with shortest Dubins paths (§4.3.3) and check the result against the map.

    Heading at an inner waypoint: the bisector of the incoming and outgoing legs; at the ends the
    problem's ``start_heading_rad`` / ``goal_heading_rad`` if given, else the first / last leg. The
    check walks the sampled poses (step default a quarter cell) cell by cell: ``clear`` is False if any
    chord touches a forbidden cell or leaves the map.

    Examples
    --------
    >>> p = PlanningProblem(np.zeros((10, 10)), 1.0, (5, 0), (5, 9))
    >>> s = smooth_path(p, np.array([[0.5, 4.5], [9.5, 4.5]]), radius_m=2.0)
    >>> round(s.length_m, 6), s.clear
    (9.0, True)
    >>> smooth_path(p, np.array([[0.5, 4.5]]), radius_m=2.0).length_m
    0.0
    """
    rho = problem.turn_radius_m if radius_m is None else radius_m
    if rho is None or not rho > 0:
        raise InvalidParameter("radius_m", f"a turn radius > 0 is needed, got {rho}")
    step = problem.cell_size_m / 4.0 if step_m is None else step_m
    W = np.asarray(waypoints_local_m, dtype=np.float64).reshape(-1, 2)
    if len(W) < 2:
        poses = np.zeros((len(W), 3))
        poses[:, :2] = W
        return DubinsSmoothing(poses, (), 0.0, True)
    legs = np.diff(W, axis=0)
    leg_h = np.arctan2(legs[:, 1], legs[:, 0])
    head = np.empty(len(W))
    head[0] = leg_h[0] if problem.start_heading_rad is None else problem.start_heading_rad
    head[-1] = leg_h[-1] if problem.goal_heading_rad is None else problem.goal_heading_rad
    for i in range(1, len(W) - 1):
        a, b = leg_h[i - 1], leg_h[i]
        head[i] = a + 0.5 * math.atan2(math.sin(b - a), math.cos(b - a))
    pieces = tuple(
        dubins_shortest((W[i, 0], W[i, 1], head[i]), (W[i + 1, 0], W[i + 1, 1], head[i + 1]), rho)
        for i in range(len(W) - 1)
    )
    samples = [pieces[0].sample(step)] + [pc.sample(step)[1:] for pc in pieces[1:]]
    poses = np.concatenate(samples)
    cells = problem.frame.local_xy_to_cells(poses[:, :2])
    rc = risk_cost_grid(problem)
    clear = bool(np.isfinite(polyline_cost(rc, cells)))
    return DubinsSmoothing(poses, pieces, float(sum(pc.length_m for pc in pieces)), clear)
