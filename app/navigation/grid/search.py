"""The compiled best-first search on the 8-connected grid graph (Alg. 1 with the generic edge cost and the
heuristic (4.9) of :mod:`app.navigation.grid`): a binary heap with decrease-key, ties in ``f`` to the
lower ``r_c``, a deadline checked between chunks of expansions.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray

from app.navigation.exceptions import NoPathFound, PlannerTimedOut

__all__ = ["SQRT2", "EdgeWeights", "SearchOutcome", "grid_search"]


FloatArray = NDArray[np.float64]


IntArray = NDArray[np.int64]


SQRT2 = math.sqrt(2.0)


_DR = np.array([-1, 1, 0, 0, -1, -1, 1, 1], dtype=np.int64)


_DC = np.array([0, 0, -1, 1, -1, 1, -1, 1], dtype=np.int64)


_DD = np.array([1.0, 1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2, SQRT2])


# status codes of the kernel
_FOUND, _EXHAUSTED, _BUDGET = 0, 1, 2


@dataclass(frozen=True)
class EdgeWeights:
    """Coefficients of the generic edge cost (module docstring). riskA* = ``EdgeWeights(1, 0, 0)``."""

    alpha: float = 1.0
    beta: float = 0.0
    gamma: float = 0.0


@dataclass(frozen=True, eq=False)
class SearchOutcome:
    """A found path: ``cells`` (K, 2) start..goal, ``cost`` in cell units, ``expanded`` nodes."""

    cells: IntArray
    cost: float
    expanded: int


@nb.njit(cache=True)
def _sift_up(hf: Any, ht: Any, hn: Any, pos: Any, i: int, f: float, t: float, node: int) -> None:
    """Place (f, t, node) at heap slot i or above. Keys live in the heap arrays (cache-friendly)."""
    while i > 0:
        p = (i - 1) >> 1
        pf = hf[p]
        if f < pf or (f == pf and t < ht[p]):
            hf[i] = pf
            ht[i] = ht[p]
            q = hn[p]
            hn[i] = q
            pos[q] = i
            i = p
        else:
            break
    hf[i] = f
    ht[i] = t
    hn[i] = node
    pos[node] = i


@nb.njit(cache=True)
def _sift_down(hf: Any, ht: Any, hn: Any, pos: Any, size: int) -> None:
    """Re-insert the entry at slot ``size`` (the old last one) from the root downwards."""
    f = hf[size]
    t = ht[size]
    node = hn[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        best = left
        bf = hf[left]
        bt = ht[left]
        right = left + 1
        if right < size:
            rf = hf[right]
            if rf < bf or (rf == bf and ht[right] < bt):
                best = right
                bf = rf
                bt = ht[right]
        if bf < f or (bf == f and bt < t):
            hf[i] = bf
            ht[i] = bt
            q = hn[best]
            hn[i] = q
            pos[q] = i
            i = best
        else:
            break
    hf[i] = f
    ht[i] = t
    hn[i] = node
    pos[node] = i


@nb.njit(cache=True)
def _heuristic(
    n: int, goal: int, stride: int, rc: Any, alpha: float, beta: float, rcmin: float
) -> float:
    if n == goal:
        return 0.0
    dr = float(n // stride - goal // stride)
    dc = float(n % stride - goal % stride)
    D = math.sqrt(dr * dr + dc * dc)
    return float(alpha * (0.5 * (rc[n] + rc[goal]) + (D - 1.0) * rcmin) + beta * D)  # (4.9)


@nb.njit(cache=True)
def _search_kernel(
    rc: Any,
    stride: int,
    goal: int,
    alpha: float,
    beta: float,
    gamma: float,
    k: float,
    rcmin: float,
    g: Any,
    parent: Any,
    flag: Any,
    hf: Any,
    ht: Any,
    hn: Any,
    pos: Any,
    size_arr: Any,
    max_expand: int,
) -> tuple[int, int]:
    """Run up to ``max_expand`` expansions on the padded grid (border cells forbidden, so no bounds
    checks). State lives in the arrays, so the search resumes where it stopped. Returns (code, n)."""
    size = size_arr[0]
    expanded = 0
    s2 = math.sqrt(2.0)
    off = (-stride, stride, -1, 1, -stride - 1, -stride + 1, stride - 1, stride + 1)
    # orthogonal cells a diagonal move must not cut: (row move, col move) offsets
    ca = (0, 0, 0, 0, -stride, -stride, stride, stride)
    cb = (0, 0, 0, 0, -1, 1, -1, 1)
    while size > 0:
        if expanded >= max_expand:
            size_arr[0] = size
            return 2, expanded
        u = hn[0]
        size -= 1
        if size > 0:
            _sift_down(hf, ht, hn, pos, size)
        flag[u] = 2  # closed (Alg. 1, l. 9)
        expanded += 1
        if u == goal:
            size_arr[0] = size
            return 0, expanded
        ru = rc[u]
        gu = g[u]
        for m in range(8):
            v = u + off[m]
            fv = flag[v]
            if fv == 2:
                continue
            rv = rc[v]
            if rv >= 1.0:
                continue
            if m >= 4:
                # corner rule: both orthogonal neighbours passable
                if rc[u + ca[m]] >= 1.0 or rc[u + cb[m]] >= 1.0:
                    continue
                d = s2
            else:
                d = 1.0
            gv = gu + (alpha * 0.5 * (ru + rv) * d + beta * d + gamma * rv)  # (4.6), (4.7)
            if fv == 0:
                g[v] = gv
                parent[v] = u
                flag[v] = 1
                f = gv + k * _heuristic(v, goal, stride, rc, alpha, beta, rcmin)  # (4.3)
                _sift_up(hf, ht, hn, pos, size, f, rv, v)
                size += 1
            elif gv < g[v]:
                i = pos[v]
                f = hf[i] - g[v] + gv
                g[v] = gv
                parent[v] = u
                _sift_up(hf, ht, hn, pos, i, f, rv, v)
    size_arr[0] = 0
    return 1, expanded


@nb.njit(cache=True)
def _trace(parent: Any, start: int, goal: int) -> Any:
    n = 1
    v = goal
    while v != start:
        v = parent[v]
        n += 1
    out = np.empty(n, dtype=np.int64)
    v = goal
    for i in range(n - 1, -1, -1):
        out[i] = v
        if i > 0:
            v = parent[v]
    return out


def grid_search(
    rc: FloatArray,
    start: tuple[int, int],
    goal: tuple[int, int],
    *,
    weights: EdgeWeights = EdgeWeights(),
    k: float = 0.75,
    rcmin: float | None = None,
    deadline_s: float = math.inf,
    chunk: int = 65536,
) -> SearchOutcome:
    """Best-first search on the 8-connected grid (Alg. 1 with the generic edge cost), compiled with numba.

    Parameters
    ----------
    rc
        2-D risk-cost grid, ``>= 1`` forbidden. Start and goal must be passable and inside (the caller
        checks; see :func:`app.navigation.contract.check_endpoints`).
    start, goal
        ``(row, col)`` cells.
    weights, k
        Edge-cost coefficients and heuristic weight k of (4.3). k = 0 is Dijkstra.
    rcmin
        ``r_c_min`` of (4.9); default the minimum over passable cells (admissible and consistent).
    deadline_s
        Time budget; checked every ``chunk`` expansions.

    Raises
    ------
    NoPathFound, PlannerTimedOut

    Examples
    --------
    >>> out = grid_search(np.full((3, 3), 0.5), (0, 0), (2, 2), k=1.0)
    >>> out.cells.tolist(), round(out.cost, 6)
    ([[0, 0], [1, 1], [2, 2]], 1.414214)
    >>> grid_search(np.full((1, 1), 0.5), (0, 0), (0, 0)).cost
    0.0
    """
    t0 = time.perf_counter()
    n_rows, n_cols = int(rc.shape[0]), int(rc.shape[1])
    stride = n_cols + 2
    pad = np.ones((n_rows + 2, stride), dtype=np.float64)
    pad[1:-1, 1:-1] = rc
    rcf = pad.ravel()
    N = rcf.size
    s = (start[0] + 1) * stride + start[1] + 1
    gl = (goal[0] + 1) * stride + goal[1] + 1
    if rcmin is None:
        free = rc[rc < 1.0]
        rcmin = float(free.min()) if free.size else 1.0
    g = np.empty(N, dtype=np.float64)
    parent = np.empty(N, dtype=np.int64)
    flag = np.zeros(N, dtype=np.int8)
    hf = np.empty(N, dtype=np.float64)
    ht = np.empty(N, dtype=np.float64)
    hn = np.empty(N, dtype=np.int64)
    pos = np.empty(N, dtype=np.int64)
    g[s] = 0.0
    parent[s] = s
    flag[s] = 1
    hf[0] = k * float(_heuristic(s, gl, stride, rcf, weights.alpha, weights.beta, rcmin))
    ht[0] = rcf[s]
    hn[0] = s
    pos[s] = 0
    size = np.array([1], dtype=np.int64)
    expanded = 0
    while True:
        code, n = _search_kernel(
            rcf, stride, gl, weights.alpha, weights.beta, weights.gamma, float(k), rcmin,
            g, parent, flag, hf, ht, hn, pos, size, int(chunk),
        )
        expanded += int(n)
        if code == _FOUND:
            idx = _trace(parent, s, gl)
            cells = np.stack([idx // stride - 1, idx % stride - 1], axis=1)
            return SearchOutcome(cells, float(g[gl]), expanded)
        if code == _EXHAUSTED:
            raise NoPathFound(f"goal {goal} unreachable from {start} ({expanded} nodes expanded)")
        elapsed = time.perf_counter() - t0
        if elapsed > deadline_s:
            raise PlannerTimedOut(deadline_s, elapsed)
