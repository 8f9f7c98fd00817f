"""Path post-processing of Alg. 9 lines 15-17: ``LocalShortcut``, ``Smoother`` (spline), ``Interpolate``.

All functions take and return map-frame polylines ``(N, 2)`` in metres and never make a valid path
invalid: every candidate is checked on the :class:`SearchSpace` (robot radius as tolerance) and rejected
(or locally undone) if it is not valid.

* :func:`local_shortcut` (Fig. 7.6): from each kept state, jump to the farthest later state within a
  window that a straight, valid edge reaches; the states in between are erased (a straight edge is never
  longer than the polyline it replaces, so the cost only decreases). Deterministic, so a valid path
  keeps its homotopy (it cannot jump across an obstacle): no indecision between symmetric sides.
* :func:`smooth_corners`: a quadratic B-spline (Bézier) rounding of each corner: the corner ``P_k``
  becomes the arc from ``P_k - d u_in`` to ``P_k + d u_out`` with control point ``P_k`` (C1, tangent to
  both edges). Where the rounded path is not valid, ``d`` of the corners concerned is halved, down to 0
  (the original, valid corner): smoothing keeps the clearance the robot needs.
* :func:`interpolate` puts a state every ``step_m`` (0.10 m in the thesis) of arc length, goal last.
  Resampling at fixed arc length drops the polyline's own vertices, so each chord that spans a vertex
  cuts that corner; the shortcut and the rounding leave vertices on the very edge of the inflated
  obstacles (the farthest valid jump grazes them), so such a chord can cross a blocked cell. Given the
  search space, every invalid chord gets the vertices it skipped put back: the pieces are then parts of
  the polyline's own (valid) edges, and spacing stays ``<= step_m``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.navigation.crowd.occupancy import SearchSpace

__all__ = ["interpolate", "local_shortcut", "postprocess", "smooth_corners"]

FloatArray = NDArray[np.float64]


def _dedupe(p: FloatArray) -> FloatArray:
    if len(p) < 2:
        return p
    keep = np.ones(len(p), dtype=bool)
    keep[1:] = np.hypot(*np.diff(p, axis=0).T) > 1e-9
    return p[keep]


def local_shortcut(space: SearchSpace, path_xy_m: NDArray[Any], window_m: float = 4.0) -> FloatArray:
    """Erase states that a valid line-of-sight edge can skip (Fig. 7.6), looking ``window_m`` ahead.

    Examples
    --------
    >>> occ = np.zeros((30, 30), bool)
    >>> class G:
    ...     occupied = occ; free = ~occ; resolution_m = 0.1
    ...     class origin: x_m = 0.0; y_m = 0.0; theta_rad = 0.0
    >>> s = SearchSpace.from_map(G(), 0.1)
    >>> local_shortcut(s, np.array([[0.5, 0.5], [1.5, 1.0], [2.5, 0.5]])).tolist()
    [[0.5, 0.5], [2.5, 0.5]]
    >>> local_shortcut(s, np.zeros((0, 2))).shape
    (0, 2)
    """
    p = _dedupe(np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2))
    n = len(p)
    if n < 3:
        return p.copy()
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    out = [0]
    i = 0
    while i < n - 1:
        j_hi = int(np.searchsorted(s, s[i] + window_m, side="right"))
        j_hi = min(max(j_hi, i + 2), n)
        cand = np.arange(i + 1, j_hi)
        ok = space.segments_valid(np.repeat(p[i : i + 1], len(cand), axis=0), p[cand])
        good = cand[ok]
        j = int(good.max()) if len(good) else i + 1  # the next state is kept even if its edge is invalid
        out.append(j)
        i = j
    return p[out]


def _round(p: FloatArray, d: FloatArray, seg_step_m: float) -> tuple[FloatArray, NDArray[np.int64]]:
    """Dense samples of the corner-rounded polyline and, for each sample, the corner it belongs to (-1)."""
    pts: list[FloatArray] = [p[:1]]
    owner: list[NDArray[np.int64]] = [np.array([-1])]
    n = len(p)
    prev_end = p[0]
    for k in range(1, n):
        if k < n - 1 and d[k] > 0.0:
            u_in = p[k] - p[k - 1]
            u_in /= np.hypot(*u_in)
            u_out = p[k + 1] - p[k]
            u_out /= np.hypot(*u_out)
            a = p[k] - d[k] * u_in
            b = p[k] + d[k] * u_out
        else:
            a = b = p[k]
        # straight piece prev_end -> a
        L = float(np.hypot(*(a - prev_end)))
        m = max(1, math.ceil(L / seg_step_m))
        t = np.linspace(0.0, 1.0, m + 1)[1:, None]
        pts.append(prev_end + t * (a - prev_end))
        owner.append(np.full(m, -1))
        if k < n - 1 and d[k] > 0.0:  # quadratic Bezier a -> b, control p[k]
            arc = 2.0 * d[k]
            m = max(2, math.ceil(arc / seg_step_m))
            t = np.linspace(0.0, 1.0, m + 1)[1:, None]
            q = (1 - t) ** 2 * a + 2 * (1 - t) * t * p[k] + t**2 * b
            pts.append(q)
            owner.append(np.full(m, k))
        prev_end = b
    q = np.concatenate(pts)
    o = np.concatenate(owner)
    keep = np.ones(len(q), dtype=bool)
    keep[1:] = np.hypot(*np.diff(q, axis=0).T) > 1e-9
    return q[keep], o[keep]


def smooth_corners(space: SearchSpace, path_xy_m: NDArray[Any], corner_m: float = 0.5,
                   seg_step_m: float = 0.05, max_halvings: int = 4) -> FloatArray:
    """Round every corner with a quadratic B-spline of reach ``<= corner_m`` while the path stays valid.

    Returns a dense polyline (samples every ``<= seg_step_m``). If the input polyline is valid, so is the
    output (corners that cannot be rounded validly are left sharp).

    Examples
    --------
    >>> occ = np.zeros((30, 30), bool)
    >>> class G:
    ...     occupied = occ; free = ~occ; resolution_m = 0.1
    ...     class origin: x_m = 0.0; y_m = 0.0; theta_rad = 0.0
    >>> s = SearchSpace.from_map(G(), 0.1)
    >>> q = smooth_corners(s, np.array([[0.5, 0.5], [2.0, 0.5], [2.0, 2.5]]))
    >>> bool(np.allclose(q[0], [0.5, 0.5]) and np.allclose(q[-1], [2.0, 2.5])), bool(s.path_valid(q))
    (True, True)
    """
    p = _dedupe(np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2))
    n = len(p)
    if n < 3:
        return p.copy()
    seg = np.hypot(*np.diff(p, axis=0).T)
    d = np.zeros(n)
    d[1:-1] = np.minimum(corner_m, 0.5 * np.minimum(seg[:-1], seg[1:]))
    for it in range(max_halvings + 1):
        q, owner = _round(p, d, seg_step_m)
        ok_e = space.segments_valid(q[:-1], q[1:])
        if ok_e.all():
            return q
        bad = np.unique(np.concatenate([owner[:-1][~ok_e], owner[1:][~ok_e]]))
        bad = bad[bad >= 0]
        if len(bad) == 0:  # a straight piece is invalid: the input itself was not valid
            return q
        d[bad] = 0.0 if it == max_halvings - 1 else 0.5 * d[bad]
    q, _ = _round(p, np.zeros(n), seg_step_m)
    return q


def interpolate(path_xy_m: NDArray[Any], step_m: float = 0.10,
                space: SearchSpace | None = None) -> FloatArray:
    """Resample a polyline with one state every ``step_m`` of arc length; first and last states kept.

    With ``space``, a chord between two consecutive samples that is not valid there (it cuts a corner of
    the polyline across a blocked cell) is replaced by the polyline itself: the vertices it skipped are
    inserted. A valid polyline thus gives a valid resampled one, with states ``<= step_m`` apart.

    Examples
    --------
    >>> interpolate(np.array([[0.0, 0.0], [0.35, 0.0]]), 0.1)[:, 0].round(2).tolist()
    [0.0, 0.1, 0.2, 0.3, 0.35]
    >>> interpolate(np.zeros((0, 2))).shape
    (0, 2)
    >>> occ = np.zeros((30, 30), bool); occ[15:, 15:] = True
    >>> class G:
    ...     occupied = occ; free = ~occ; resolution_m = 0.1
    ...     class origin: x_m = 0.0; y_m = 0.0; theta_rad = 0.0
    >>> s = SearchSpace.from_map(G(), 0.1)
    >>> corner = np.array([[1.395, 2.745], [1.395, 1.395], [2.795, 1.395]])  # hugs the inflated block
    >>> bool(s.path_valid(corner)), bool(s.path_valid(interpolate(corner, 0.1)))
    (True, False)
    >>> q = interpolate(corner, 0.1, s)
    >>> bool(s.path_valid(q)), bool((abs(q - [1.395, 1.395]).sum(axis=1) < 1e-12).any())
    (True, True)
    """
    p = _dedupe(np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2))
    if len(p) < 2:
        return p.copy()
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    total = float(s[-1])
    t = np.arange(0.0, total, step_m)
    if total - t[-1] < 1e-6:
        t = t[:-1]
    t = np.concatenate([t, [total]])
    q = np.stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])], axis=1)
    if space is None:
        return q
    bad = np.nonzero(~space.segments_valid(q[:-1], q[1:]))[0]
    if len(bad) == 0:
        return q
    pieces: list[FloatArray] = []
    last = 0  # q[:last] already placed
    for k in bad.tolist():
        lo = int(np.searchsorted(s, t[k], side="right"))  # vertices strictly between t[k] and t[k+1]
        hi = int(np.searchsorted(s, t[k + 1], side="left"))
        pieces.append(q[last : k + 1])
        pieces.append(p[lo:hi])
        last = k + 1
    pieces.append(q[last:])
    return _dedupe(np.concatenate(pieces))


def postprocess(space: SearchSpace, path_xy_m: NDArray[Any], *, step_m: float = 0.10,
                window_m: float = 4.0, corner_m: float = 0.5) -> FloatArray:
    """``Interpolate(Smoother(LocalShortcut(path)))`` (Alg. 9 lines 15-17); validity re-checked at the end.

    The resampling is validity-preserving (:func:`interpolate` with the space), so a valid input gives a
    valid output. Each stage is still checked: if the smoothed path does not come out valid, the
    shortcut one is used, then the input itself (an invalid input gives an invalid output; the caller
    must check, as :meth:`~app.navigation.crowd.planner.DynamicPlanner.step` does).
    """
    p = np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2)
    sc = local_shortcut(space, p, window_m)
    sm = smooth_corners(space, sc, corner_m)
    out = interpolate(sm, step_m, space)
    for fallback in (sc, p):
        if len(out) == 0 or space.path_valid(out):
            break
        out = interpolate(fallback, step_m, space)
    return out
