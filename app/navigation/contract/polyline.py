"""Exact traversal of a polyline (cell coordinates) through the grid: the piece inside each cell.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["polyline_pieces"]


FloatArray = NDArray[np.float64]


IntArray = NDArray[np.int64]


def polyline_pieces(points_cells: NDArray[Any]) -> tuple[IntArray, FloatArray]:
    """Cut a polyline (cell coordinates) at cell borders.

    Returns ``(cells (M, 2) int, lengths (M,) in cells)``: the piece of the polyline inside each cell, in
    order. Pieces of zero length (a line through a cell corner) are dropped. Exact, vectorised per segment.

    >>> cells, lengths = polyline_pieces(np.array([[0.0, 0.0], [0.0, 2.0]]))
    >>> cells.tolist(), lengths.tolist()
    ([[0, 0], [0, 1], [0, 2]], [0.5, 1.0, 0.5])
    >>> polyline_pieces(np.array([[1.0, 1.0]]))[0].shape
    (0, 2)
    """
    P = np.asarray(points_cells, dtype=np.float64).reshape(-1, 2)
    all_cells: list[IntArray] = []
    all_len: list[FloatArray] = []
    for i in range(len(P) - 1):
        p0, p1 = P[i], P[i + 1]
        d = p1 - p0
        seg_len = float(math.hypot(d[0], d[1]))
        if seg_len == 0.0:
            continue
        ts = [np.array([0.0, 1.0])]
        for ax in (0, 1):
            if d[ax] != 0.0:
                lo, hi = sorted((p0[ax], p1[ax]))
                ks = np.arange(math.ceil(lo - 0.5), math.floor(hi - 0.5) + 1, dtype=np.float64) + 0.5
                ks = ks[(ks > lo) & (ks < hi)]
                ts.append((ks - p0[ax]) / d[ax])
        t = np.unique(np.concatenate(ts))
        dt = np.diff(t)
        keep = dt * seg_len > 1e-12
        tm = 0.5 * (t[:-1] + t[1:])[keep]
        mid = p0[None, :] + tm[:, None] * d[None, :]
        all_cells.append(np.floor(mid + 0.5).astype(np.int64))
        all_len.append(dt[keep] * seg_len)
    if not all_cells:
        return np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.float64)
    return np.concatenate(all_cells), np.concatenate(all_len)
