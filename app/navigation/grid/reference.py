"""Independent solvers of the same graph, kept as test oracles and bench baselines: the plain pure-Python
heapq search and the graph as a scipy.sparse matrix for ``scipy.sparse.csgraph``.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from app.navigation.exceptions import NoPathFound
from app.navigation.grid.search import _DC, _DD, _DR, SQRT2, EdgeWeights, SearchOutcome

__all__ = ["build_csgraph", "reference_search"]


FloatArray = NDArray[np.float64]


def reference_search(
    rc: FloatArray,
    start: tuple[int, int],
    goal: tuple[int, int],
    *,
    weights: EdgeWeights = EdgeWeights(),
    k: float = 0.75,
    rcmin: float | None = None,
) -> SearchOutcome:
    """Plain pure-Python heapq version of :func:`grid_search` (lazy deletion). Same results, slow.

    >>> reference_search(np.full((3, 3), 0.5), (0, 0), (2, 2), k=1.0).cells.tolist()
    [[0, 0], [1, 1], [2, 2]]
    """
    n_rows, n_cols = len(rc), len(rc[0])
    R = [[float(x) for x in row] for row in np.asarray(rc)]
    if rcmin is None:
        rcmin = min((x for row in R for x in row if x < 1.0), default=1.0)
    a, b, gm = weights.alpha, weights.beta, weights.gamma
    gr, gc = goal
    rg = R[gr][gc]

    def h(r: int, c: int) -> float:
        if (r, c) == goal:
            return 0.0
        D = math.hypot(r - gr, c - gc)
        return a * (0.5 * (R[r][c] + rg) + (D - 1.0) * rcmin) + b * D  # (4.9)

    moves = [(-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0)]
    moves += [(-1, -1, SQRT2), (-1, 1, SQRT2), (1, -1, SQRT2), (1, 1, SQRT2)]
    gcost: dict[tuple[int, int], float] = {start: 0.0}
    parent: dict[tuple[int, int], tuple[int, int]] = {start: start}
    closed: set[tuple[int, int]] = set()
    openq: list[tuple[float, float, tuple[int, int]]] = [(k * h(*start), R[start[0]][start[1]], start)]
    expanded = 0
    while openq:
        _, _, u = heapq.heappop(openq)
        if u in closed:
            continue
        closed.add(u)
        expanded += 1
        if u == goal:
            path = [u]
            while path[-1] != start:
                path.append(parent[path[-1]])
            return SearchOutcome(np.array(path[::-1], dtype=np.int64), gcost[goal], expanded)
        ur, uc = u
        ru = R[ur][uc]
        for dr, dc, d in moves:
            vr, vc = ur + dr, uc + dc
            if not (0 <= vr < n_rows and 0 <= vc < n_cols) or (vr, vc) in closed:
                continue
            rv = R[vr][vc]
            if rv >= 1.0:
                continue
            if dr and dc and (R[ur][vc] >= 1.0 or R[vr][uc] >= 1.0):
                continue
            gv = gcost[u] + a * 0.5 * (ru + rv) * d + b * d + gm * rv
            if gv < gcost.get((vr, vc), math.inf):
                gcost[(vr, vc)] = gv
                parent[(vr, vc)] = u
                heapq.heappush(openq, (gv + k * h(vr, vc), rv, (vr, vc)))
    raise NoPathFound(f"goal {goal} unreachable from {start}")


def build_csgraph(rc: FloatArray, weights: EdgeWeights = EdgeWeights()) -> sparse.csr_matrix:
    """The directed 8-connected graph with the generic edge cost, as a CSR matrix (node = row * n_cols + col).

    >>> build_csgraph(np.full((2, 2), 0.5)).nnz
    12
    """
    n_rows, n_cols = rc.shape
    free = rc < 1.0
    rows_l, cols_l, w_l = [], [], []
    idx = np.arange(n_rows * n_cols).reshape(n_rows, n_cols)
    for dr, dc, d in zip(_DR, _DC, _DD, strict=True):
        r0, r1 = max(0, -dr), n_rows - max(0, dr)
        c0, c1 = max(0, -dc), n_cols - max(0, dc)
        u = (slice(r0, r1), slice(c0, c1))
        v = (slice(r0 + dr, r1 + dr), slice(c0 + dc, c1 + dc))
        ok = free[u] & free[v]
        if dr and dc:
            ok &= free[(slice(r0, r1), slice(c0 + dc, c1 + dc))]
            ok &= free[(slice(r0 + dr, r1 + dr), slice(c0, c1))]
        ru, rv = rc[u][ok], rc[v][ok]
        rows_l.append(idx[u][ok])
        cols_l.append(idx[v][ok])
        w_l.append(weights.alpha * 0.5 * (ru + rv) * d + weights.beta * d + weights.gamma * rv)
    N = n_rows * n_cols
    return sparse.csr_matrix(
        (np.concatenate(w_l), (np.concatenate(rows_l), np.concatenate(cols_l))), shape=(N, N)
    )
