"""The 8-connected grid graph of Ch. 4: edge costs, corner rule, compiled best-first search, line costs.

Everything works in *cell units* (one cell side = 1); multiply by ``cell_size_m`` for metres.

Graph
-----
Nodes are cells with ``r_c < 1``; a cell with ``r_c >= 1`` is forbidden. Each node links to its 8
neighbours; a diagonal move needs both orthogonal neighbours passable (no corner cutting).

Generic edge cost (one kernel serves riskA*, A* and RA*)::

    c(u, v) = alpha * (r_c(u) + r_c(v)) / 2 * dist(u, v) + beta * dist(u, v) + gamma * r_c(v)

riskA* is ``alpha=1, beta=0, gamma=0`` (trapezoidal cost (4.7)); A* on length ``alpha=0, beta=1``; RA*
adds the risk of the entered cell as a separate term ``gamma > 0`` ([74]).

Heuristic, for ``n != goal`` (``D`` = Euclidean distance to the goal, ``dist_min = 1``)::

    h(n) = alpha * ((r_c(n) + r_c(goal)) / 2 + (D - 1) * r_c_min) + beta * D      # (4.9)

It is consistent (checked edge by edge), so with ``k <= 1`` the search returns an optimal path without
re-opening closed nodes. ``f = g + k * h`` (4.3); ties in ``f`` go to the lower ``r_c`` (Alg. 1, l. 6-7).
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from app.navigation.exceptions import NoPathFound, PlannerTimedOut

__all__ = [
    "SQRT2",
    "EdgeWeights",
    "SearchOutcome",
    "build_csgraph",
    "grid_search",
    "parse_movingai_map",
    "parse_movingai_scen",
    "path_cost",
    "path_is_valid",
    "polyline_cost",
    "reference_search",
    "segment_cost",
]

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


# ---------------------------------------------------------------------------------------------------------
# compiled kernel: best-first search with an indexed binary heap (decrease-key), resumable in chunks
# ---------------------------------------------------------------------------------------------------------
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


# ---------------------------------------------------------------------------------------------------------
# the plain reference (test oracle and bench baseline): same algorithm, pure Python + heapq
# ---------------------------------------------------------------------------------------------------------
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


# ---------------------------------------------------------------------------------------------------------
# the same graph for scipy.sparse.csgraph (independent solver)
# ---------------------------------------------------------------------------------------------------------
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


# ---------------------------------------------------------------------------------------------------------
# costs and validity of cell paths and polylines
# ---------------------------------------------------------------------------------------------------------
def path_cost(rc: FloatArray, cells: NDArray[Any]) -> float:
    """Trapezoidal cost (4.6)-(4.7) of an 8-connected cell path, cell units; inf if a cell is forbidden.

    >>> path_cost(np.full((2, 2), 0.5), np.array([[0, 0], [1, 1]]))
    0.7071067811865476
    >>> path_cost(np.full((2, 2), 0.5), np.zeros((1, 2), dtype=int))
    0.0
    """
    C = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    r = rc[C[:, 0], C[:, 1]]
    if np.any(r >= 1.0):
        return math.inf
    if len(C) < 2:
        return 0.0
    d = np.hypot(*np.diff(C, axis=0).T.astype(np.float64))
    return float((0.5 * (r[:-1] + r[1:]) * d).sum())


def path_is_valid(rc: FloatArray, cells: NDArray[Any]) -> bool:
    """True iff the cell path is inside, passable, 8-connected step by step and never cuts a corner."""
    C = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if len(C) == 0:
        return False
    n_rows, n_cols = rc.shape
    if np.any(C < 0) or np.any(C[:, 0] >= n_rows) or np.any(C[:, 1] >= n_cols):
        return False
    if np.any(rc[C[:, 0], C[:, 1]] >= 1.0):
        return False
    D = np.diff(C, axis=0)
    if np.any(np.abs(D) > 1) or np.any(np.all(D == 0, axis=1)):
        return False
    diag = np.all(D != 0, axis=1)
    a = C[:-1][diag]
    b = C[1:][diag]
    return bool(np.all(rc[a[:, 0], b[:, 1]] < 1.0) and np.all(rc[b[:, 0], a[:, 1]] < 1.0))


@nb.njit(cache=True)
def _segment_cost_kernel(rc: Any, r0: float, c0: float, r1: float, c1: float) -> float:
    """Exact integral of the cell field r_c along a straight segment (cell units); inf if it touches a
    forbidden cell, leaves the map, or passes through a corner with a forbidden orthogonal cell."""
    n_rows, n_cols = rc.shape
    i = math.floor(r0 + 0.5)
    j = math.floor(c0 + 0.5)
    if i < 0 or i >= n_rows or j < 0 or j >= n_cols or rc[i, j] >= 1.0:
        return math.inf
    dr = r1 - r0
    dc = c1 - c0
    L = math.sqrt(dr * dr + dc * dc)
    if L == 0.0:
        return 0.0
    inf = math.inf
    if dr > 0:
        si, tmr, tdr = 1, (i + 0.5 - r0) / dr, 1.0 / dr
    elif dr < 0:
        si, tmr, tdr = -1, (i - 0.5 - r0) / dr, -1.0 / dr
    else:
        si, tmr, tdr = 0, inf, inf
    if dc > 0:
        sj, tmc, tdc = 1, (j + 0.5 - c0) / dc, 1.0 / dc
    elif dc < 0:
        sj, tmc, tdc = -1, (j - 0.5 - c0) / dc, -1.0 / dc
    else:
        sj, tmc, tdc = 0, inf, inf
    eps = 1e-12
    t = 0.0
    cost = 0.0
    while True:
        tn = min(tmr, tmc)
        if tn >= 1.0 - eps:
            cost += rc[i, j] * (1.0 - t) * L
            return float(cost)
        cost += rc[i, j] * (tn - t) * L
        t = tn
        if abs(tmr - tmc) <= eps:  # through a corner: both orthogonal cells must be passable
            if not (0 <= i + si < n_rows and 0 <= j + sj < n_cols):
                return inf
            if rc[i + si, j] >= 1.0 or rc[i, j + sj] >= 1.0:
                return inf
            i += si
            j += sj
            tmr += tdr
            tmc += tdc
        elif tmr < tmc:
            i += si
            tmr += tdr
        else:
            j += sj
            tmc += tdc
        if i < 0 or i >= n_rows or j < 0 or j >= n_cols or rc[i, j] >= 1.0:
            return inf


def segment_cost(rc: FloatArray, p0: NDArray[Any], p1: NDArray[Any]) -> float:
    """Cost (integral of r_c ds, cell units) of the straight segment p0 -> p1 (cell coordinates); inf if
    it is not flyable. Equal to (4.7) on a grid move.

    >>> segment_cost(np.full((1, 3), 0.5), np.array([0.0, 0.0]), np.array([0.0, 2.0]))
    1.0
    """
    rcc = np.ascontiguousarray(rc, dtype=np.float64)
    return float(_segment_cost_kernel(rcc, float(p0[0]), float(p0[1]), float(p1[0]), float(p1[1])))


def polyline_cost(rc: FloatArray, points: NDArray[Any]) -> float:
    """Sum of :func:`segment_cost` over a polyline (cell coordinates); inf if any piece is not flyable."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    rcc = np.ascontiguousarray(rc, dtype=np.float64)
    total = 0.0
    for a, b in itertools.pairwise(P):
        total += float(_segment_cost_kernel(rcc, a[0], a[1], b[0], b[1]))
    return total


# ---------------------------------------------------------------------------------------------------------
# Moving AI benchmark text formats (parsing only; the caller reads the files)
# ---------------------------------------------------------------------------------------------------------
def parse_movingai_map(text: str) -> NDArray[np.bool_]:
    """Passable mask (rows from the top) of a Moving AI ``.map`` text: ``.``, ``G``, ``S`` are passable.

    Handles CRLF line ends (street maps).

    >>> parse_movingai_map("type octile\\r\\nheight 1\\r\\nwidth 3\\r\\nmap\\r\\n.@G\\r\\n").tolist()
    [[True, False, True]]
    """
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    header: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].strip() != "map":
        parts = lines[i].split()
        if len(parts) == 2:
            header[parts[0]] = parts[1]
        i += 1
    h, w = int(header["height"]), int(header["width"])
    rows = lines[i + 1 : i + 1 + h]
    grid = np.array([[ch in ".GS" for ch in row[:w]] for row in rows], dtype=bool)
    if grid.shape != (h, w):
        raise ValueError(f"map body has shape {grid.shape}, header says {(h, w)}")
    return grid


def parse_movingai_scen(text: str) -> tuple[IntArray, IntArray, IntArray, FloatArray]:
    """Scenarios of a ``.scen`` text: ``(bucket (S,), start (S, 2) row/col, goal (S, 2), optimal (S,))``.

    In the file x is the column and y the row from the top, 0-based.

    >>> b, s, g, L = parse_movingai_scen("version 1\\n0\\tm.map\\t3\\t1\\t0\\t0\\t2\\t0\\t2.00000000\\n")
    >>> b.tolist(), s.tolist(), g.tolist(), L.tolist()
    ([0], [[0, 0]], [[0, 2]], [2.0])
    """
    rows = [ln.split("\t") for ln in text.replace("\r", "").split("\n")[1:] if ln.strip()]
    arr = [[float(x) for x in (r[0], r[4], r[5], r[6], r[7], r[8])] for r in rows]
    A = np.array(arr, dtype=np.float64).reshape(-1, 6)
    bucket = A[:, 0].astype(np.int64)
    start = np.stack([A[:, 2], A[:, 1]], axis=1).astype(np.int64)
    goal = np.stack([A[:, 4], A[:, 3]], axis=1).astype(np.int64)
    return bucket, start, goal, A[:, 5]
