"""Compiled helpers shared by riskRRT^X and dynamic RRT*: a uniform bucket grid over the map.

Nodes live in flat arrays (``xy[n, 2]`` in ENU metres, ``status[n]``); the bucket grid chains node
indices per square bucket of side ``bucket_m`` through ``head[bucket]`` and ``nxt[node]``. The grid
is incremental (insertion is O(1)), which a scipy ``cKDTree`` is not; queries filter on ``status``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numba import njit

__all__ = ["TreeSetup", "bucket_insert", "bucket_of", "checked_risk_map", "near_nodes", "nearest_node",
           "tree_setup"]

IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]


def checked_risk_map(risk_per_h: npt.ArrayLike) -> FloatArray:
    """The risk map of a tree planner as a contiguous 2-D float64 array, checked.

    Non-finite cells (``inf``, NaN) are forbidden. A negative value is refused: it would make an edge
    cost negative, and then rewiring can hang a node under its own descendant (a cycle in the tree,
    which the compiled kernels loop on forever or overrun their buffers with).

    Raises
    ------
    ValueError
        If the map is not 2-D or holds a negative value (e.g. the contract grid's -1 for forbidden:
        convert it to ``inf`` first).
    """
    risk = np.ascontiguousarray(risk_per_h, dtype=np.float64)
    if risk.ndim != 2:
        raise ValueError(f"risk map must be 2-D, got shape {risk.shape}")
    if np.any(risk < 0):
        raise ValueError("risk map holds negative values; mark forbidden cells with inf, not -1")
    return risk


@dataclass(frozen=True, eq=False)
class TreeSetup:
    """What both tree planners derive from their inputs: the checked risk map, the map extent (m), the
    divisor ``speed x seconds_per_hour`` that turns the (risk/h x m) line integral into casualties, and the
    empty bucket grid (side ``bucket_m``, ``nbx x nby`` buckets, ``head`` all -1)."""

    risk: FloatArray
    width_m: float
    height_m: float
    scale: float
    bucket_m: float
    nbx: int
    nby: int
    head: IntArray


def tree_setup(risk_per_h: npt.ArrayLike, cell_m: float, speed_mps: float, ball_radius_m: float,
               seconds_per_hour: float) -> TreeSetup:
    """Check the inputs of a tree planner and lay out its bucket grid (buckets of the ball radius, at
    least one cell).

    >>> t = tree_setup(np.zeros((4, 6)), 10.0, 5.0, 25.0, 3600.0)
    >>> t.width_m, t.height_m, t.scale, t.nbx, t.nby, t.head.tolist()
    (60.0, 40.0, 18000.0, 3, 2, [-1, -1, -1, -1, -1, -1])
    """
    if speed_mps <= 0:
        raise ValueError(f"speed_mps must be positive, got {speed_mps}")
    risk = checked_risk_map(risk_per_h)
    rows, cols = risk.shape
    width, height = cols * cell_m, rows * cell_m
    bm = max(ball_radius_m, cell_m)
    nbx, nby = max(1, math.ceil(width / bm)), max(1, math.ceil(height / bm))
    return TreeSetup(risk, width, height, float(speed_mps) * seconds_per_hour, bm, nbx, nby,
                     np.full(nbx * nby, -1, dtype=np.int64))


@njit(cache=True)
def bucket_of(
    x: float, y: float, ox: float, oy: float, bucket_m: float, nbx: int, nby: int
) -> tuple[int, int]:  # pragma: no cover - compiled
    """Bucket column and row of a point, clamped into the grid."""
    bx = math.floor((x - ox) / bucket_m)
    by = math.floor((y - oy) / bucket_m)
    bx = min(max(bx, 0), nbx - 1)
    by = min(max(by, 0), nby - 1)
    return bx, by


@njit(cache=True)
def bucket_insert(
    v: int, xy: FloatArray, head: IntArray, nxt: IntArray, ox: float, oy: float, bucket_m: float, nbx: int,
    nby: int,
) -> None:  # pragma: no cover - compiled
    """Chain node ``v`` into its bucket."""
    bx, by = bucket_of(xy[v, 0], xy[v, 1], ox, oy, bucket_m, nbx, nby)
    b = by * nbx + bx
    nxt[v] = head[b]
    head[b] = v


@njit(cache=True)
def near_nodes(
    qx: float, qy: float, radius_m: float, xy: FloatArray, status: IntArray, wanted: int, head: IntArray,
    nxt: IntArray, ox: float, oy: float, bucket_m: float, nbx: int, nby: int, out: IntArray,
) -> int:  # pragma: no cover - compiled
    """Write into ``out`` the nodes with ``status == wanted`` within ``radius_m``; return their count.

    ``wanted < 0`` accepts every status >= 0. ``out`` must be large enough (the caller sizes it to the
    node count).
    """
    bx, by = bucket_of(qx, qy, ox, oy, bucket_m, nbx, nby)
    reach = math.ceil(radius_m / bucket_m)
    r2 = radius_m * radius_m
    count = 0
    for cy in range(max(by - reach, 0), min(by + reach, nby - 1) + 1):
        for cx in range(max(bx - reach, 0), min(bx + reach, nbx - 1) + 1):
            v = head[cy * nbx + cx]
            while v != -1:
                s = status[v]
                if (wanted < 0 and s >= 0) or s == wanted:
                    dx = xy[v, 0] - qx
                    dy = xy[v, 1] - qy
                    if dx * dx + dy * dy <= r2:
                        out[count] = v
                        count += 1
                v = nxt[v]
    return count


@njit(cache=True)
def nearest_node(
    qx: float, qy: float, xy: FloatArray, status: IntArray, wanted: int, head: IntArray, nxt: IntArray,
    ox: float, oy: float, bucket_m: float, nbx: int, nby: int,
) -> int:  # pragma: no cover - compiled
    """Index of the nearest node with ``status == wanted`` (ring search over buckets), -1 if none."""
    bx, by = bucket_of(qx, qy, ox, oy, bucket_m, nbx, nby)
    best = -1
    best_d2 = math.inf
    max_ring = max(nbx, nby)
    for ring in range(max_ring + 1):
        for cy in range(by - ring, by + ring + 1):
            if cy < 0 or cy >= nby:
                continue
            full_row = cy == by - ring or cy == by + ring
            step = 1 if full_row else 2 * ring
            cx = bx - ring
            while cx <= bx + ring:
                if 0 <= cx < nbx:
                    v = head[cy * nbx + cx]
                    while v != -1:
                        if status[v] == wanted:
                            dx = xy[v, 0] - qx
                            dy = xy[v, 1] - qy
                            d2 = dx * dx + dy * dy
                            if d2 < best_d2:
                                best_d2 = d2
                                best = v
                        v = nxt[v]
                if step == 0:
                    break
                cx += step
        # every node of ring + 1 is at least ring * bucket_m away from the query
        if best >= 0 and math.sqrt(best_d2) <= ring * bucket_m:
            break
    return best
