"""riskRRT^X: risk-aware sampling planner and re-planner (thesis §4.4.1, Algs. 4-8, Eqs. 4.16-4.17).

The tree is rooted at the goal; every node keeps its cost-to-goal ``C_m`` (the time integral of the
risk, (4.16)), a parent, and (unlike RRT*) its neighbour set N(v) — every node within the ball
radius ``r_ball`` — with the edge costs. Samples that fall in forbidden cells, and new nodes that
find no valid parent, are kept in the invalid set I instead of being discarded (Alg. 4 lines 6-8,
22-28).

* :meth:`RiskRRTX.offline` grows the tree with ``n`` samples (Alg. 4): Sample, Nearest, Saturate to
  the range δ, findParent among the nodes within r_ball (Alg. 5), rewireNeighbors (Alg. 6) and the
  epsilon-consistent rewiring cascade reduceInconsistency (Alg. 7), a priority queue ordered by cost:
  a neighbour whose cost drops by more than ε is queued and propagates the drop to its own neighbours.
* :meth:`RiskRRTX.online` repairs the tree after a map change without new samples (Alg. 8):
  updateCosts on every stored edge, the nodes of I that became valid are connected to their
  neighbours, the vehicle position x_bot is inserted, then every node is revisited and takes its best
  parent among its neighbours. Alg. 8 does this with one BFS pass; here the pass is ordered by cost
  (the priority queue of Alg. 7, i.e. Dijkstra on the neighbour graph), so each node is settled once,
  with its final parent, and the tree is exactly the minimum-risk tree of the neighbour graph
  (epsilon-consistent with ε > 0). Nodes whose cell became forbidden leave the tree (their edges cost
  ``inf``) and count in I.

Differences from RRT^X [150] kept from the thesis: the number of nodes is fixed by the offline phase
(no sampling online) and the ball radius is a constant (30 m in Table 4.6), so cullNeighbors has
nothing to cull.

All loops run in numba; a plain reference for the tree costs is the shortest path on the stored
neighbour graph (scipy.sparse.csgraph.dijkstra), used by the tests.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import numpy.typing as npt
from numba import njit

from app.navigation.risk_integral import (
    SECONDS_PER_HOUR,
    GridGeometry,
    _risk_m,
    path_time_integrated_risk,
)
from app.navigation.rrtx_spatial import bucket_insert, checked_risk_map, near_nodes, nearest_node, tree_setup

__all__ = ["RiskRRTX", "RiskRRTXParams", "TreePath"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

PENDING = 0  # in the invalid set I, no neighbour set yet
MEMBER = 1  # in the graph G, neighbour set stored
GOAL = 0  # index of the root


@dataclass(frozen=True)
class RiskRRTXParams:
    """Settings of riskRRT^X (defaults of Table 4.6).

    Parameters
    ----------
    max_range_m : float
        Planner range δ: a new node is at most this far from its nearest node (Alg. 4 line 12).
    ball_radius_m : float
        Neighbourhood radius r_ball of findParent / getNeighbors.
    epsilon_casualties : float
        ε of the epsilon-consistent cascade, in the cost unit (expected casualties): a cost drop
        smaller than ε is not propagated. 0 keeps the tree exactly consistent.
    """

    max_range_m: float = 30.0
    ball_radius_m: float = 30.0
    epsilon_casualties: float = 0.0

    def __post_init__(self) -> None:
        if self.max_range_m <= 0 or self.ball_radius_m <= 0:
            raise ValueError("max_range_m and ball_radius_m must be positive")
        if self.epsilon_casualties < 0:
            raise ValueError("epsilon_casualties must be >= 0")


@dataclass(frozen=True)
class TreePath:
    """A branch of the tree, from a position to the goal.

    Attributes
    ----------
    waypoints_xy_m : (k, 2) float array
        ENU metres, first row the query position, last row the goal; empty if unreachable.
    cost_casualties : float
        Tree cost of the first node, ∫ r dt (4.16) in expected casualties; ``inf`` if unreachable.
    length_m : float
        Length of the polyline.
    n_nodes : int
        Nodes of the tree with a finite cost when the path was extracted.
    """

    waypoints_xy_m: FloatArray
    cost_casualties: float
    length_m: float
    n_nodes: int


# --------------------------------------------------------------------------- compiled kernels


@njit(cache=True)
def _cell_ok(
    risk: FloatArray, ox: float, oy: float, cell: float, x: float, y: float
) -> bool:  # pragma: no cover - compiled
    j = math.floor((x - ox) / cell)
    i = math.floor((y - oy) / cell)
    if i < 0 or j < 0 or i >= risk.shape[0] or j >= risk.shape[1]:
        return False
    return bool(math.isfinite(risk[i, j]))


@njit(cache=True)
def _cascade(
    heap: list[tuple[float, int]], lmc: FloatArray, g: FloatArray, parent: IntArray, adj_head: IntArray,
    e_to: IntArray, e_next: IntArray, e_w: FloatArray, eps: float,
) -> None:  # pragma: no cover - compiled
    """reduceInconsistency (Alg. 7) with rewireNeighbors (Alg. 6): pop the cheapest queued node, make
    it the parent of every neighbour it improves, queue those improved by more than ε."""
    while len(heap) > 0:
        key, v = heapq.heappop(heap)
        if key != lmc[v] or g[v] == lmc[v]:
            continue  # stale queue entry
        g[v] = lmc[v]
        e = adj_head[v]
        while e != -1:
            w = e_w[e]
            if w < math.inf:
                u = e_to[e]
                cand = lmc[v] + w  # (4.16)
                if cand < lmc[u]:
                    lmc[u] = cand
                    parent[u] = v
                    if g[u] - lmc[u] > eps:
                        heapq.heappush(heap, (cand, u))
            e = e_next[e]


@njit(cache=True)
def _insert(
    x: float, y: float, risk: FloatArray, gox: float, goy: float, cell: float,
    xy: FloatArray, status: IntArray, lmc: FloatArray, g: FloatArray, parent: IntArray, counts: IntArray,
    head: IntArray, nxt: IntArray, box: float, boy: float, bm: float, nbx: int, nby: int,
    adj_head: IntArray, e_to: IntArray, e_next: IntArray, e_w: FloatArray,
    r_ball: float, eps: float, buf: IntArray,
) -> int:  # pragma: no cover - compiled
    """findParent + getNeighbors + rewireNeighbors + reduceInconsistency for a valid state (x, y).

    Returns the new node index, or -2 when the edge pool is too small (nothing changed)."""
    k = near_nodes(x, y, r_ball, xy, status, MEMBER, head, nxt, box, boy, bm, nbx, nby, buf)
    if counts[1] + 2 * k > e_to.shape[0]:
        return -2
    v = counts[0]
    counts[0] += 1
    xy[v, 0] = x
    xy[v, 1] = y
    best = -1
    best_c = math.inf
    ws = np.empty(k)
    for a in range(k):
        u = buf[a]
        w = _risk_m(risk, gox, goy, cell, xy[u, 0], xy[u, 1], x, y)
        ws[a] = w
        c = lmc[u] + w
        if c < best_c:
            best_c = c
            best = u
    lmc[v] = math.inf
    g[v] = math.inf
    parent[v] = -1
    bucket_insert(v, xy, head, nxt, box, boy, bm, nbx, nby)
    if best < 0:
        status[v] = PENDING  # Alg. 4 lines 23-24: no parent, goes to I with infinite cost
        return int(v)
    status[v] = MEMBER
    adj_head[v] = -1
    for a in range(k):
        u = buf[a]
        e = counts[1]
        counts[1] += 2
        e_to[e] = u
        e_w[e] = ws[a]
        e_next[e] = adj_head[v]
        adj_head[v] = e
        e_to[e + 1] = v
        e_w[e + 1] = ws[a]
        e_next[e + 1] = adj_head[u]
        adj_head[u] = e + 1
    lmc[v] = best_c
    parent[v] = best
    heap = [(best_c, v)]
    _cascade(heap, lmc, g, parent, adj_head, e_to, e_next, e_w, eps)
    return int(v)


@njit(cache=True)
def _offline_loop(
    k0: int, samples: FloatArray, risk: FloatArray, gox: float, goy: float, cell: float,
    xy: FloatArray, status: IntArray, lmc: FloatArray, g: FloatArray, parent: IntArray, counts: IntArray,
    head: IntArray, nxt: IntArray, box: float, boy: float, bm: float, nbx: int, nby: int,
    adj_head: IntArray, e_to: IntArray, e_next: IntArray, e_w: FloatArray,
    delta: float, r_ball: float, eps: float, buf: IntArray,
) -> int:  # pragma: no cover - compiled
    """Alg. 4 main loop from sample ``k0``; returns the index of the first sample not processed."""
    for k in range(k0, samples.shape[0]):
        xr = samples[k, 0]
        yr = samples[k, 1]
        if not _cell_ok(risk, gox, goy, cell, xr, yr):  # Alg. 4 lines 6-8
            v = counts[0]
            counts[0] += 1
            xy[v, 0] = xr
            xy[v, 1] = yr
            status[v] = PENDING
            lmc[v] = math.inf
            g[v] = math.inf
            parent[v] = -1
            bucket_insert(v, xy, head, nxt, box, boy, bm, nbx, nby)
            continue
        nn = nearest_node(xr, yr, xy, status, MEMBER, head, nxt, box, boy, bm, nbx, nby)
        dx = xr - xy[nn, 0]
        dy = yr - xy[nn, 1]
        d = math.hypot(dx, dy)
        if d > delta:  # Saturate (line 12)
            xr = xy[nn, 0] + dx * delta / d
            yr = xy[nn, 1] + dy * delta / d
        if not _cell_ok(risk, gox, goy, cell, xr, yr):  # lines 27-28
            v = counts[0]
            counts[0] += 1
            xy[v, 0] = xr
            xy[v, 1] = yr
            status[v] = PENDING
            lmc[v] = math.inf
            g[v] = math.inf
            parent[v] = -1
            bucket_insert(v, xy, head, nxt, box, boy, bm, nbx, nby)
            continue
        r = _insert(xr, yr, risk, gox, goy, cell, xy, status, lmc, g, parent, counts, head, nxt, box, boy,
                    bm, nbx, nby, adj_head, e_to, e_next, e_w, r_ball, eps, buf)
        if r == -2:
            return int(k)
    return int(samples.shape[0])


@njit(cache=True)
def _update_costs(
    risk: FloatArray, gox: float, goy: float, cell: float, xy: FloatArray, e_to: IntArray, e_w: FloatArray,
    n_edges: int,
) -> None:  # pragma: no cover - compiled
    """updateCosts (Alg. 8 line 2): recompute every stored edge cost on the new map."""
    for e in range(0, n_edges, 2):
        u = e_to[e]
        v = e_to[e + 1]
        w = _risk_m(risk, gox, goy, cell, xy[v, 0], xy[v, 1], xy[u, 0], xy[u, 1])
        e_w[e] = w
        e_w[e + 1] = w


@njit(cache=True)
def _connect_pending(
    risk: FloatArray, gox: float, goy: float, cell: float,
    xy: FloatArray, status: IntArray, lmc: FloatArray, g: FloatArray, parent: IntArray, counts: IntArray,
    head: IntArray, nxt: IntArray, box: float, boy: float, bm: float, nbx: int, nby: int,
    adj_head: IntArray, e_to: IntArray, e_next: IntArray, e_w: FloatArray, r_ball: float, buf: IntArray,
) -> int:  # pragma: no cover - compiled
    """Alg. 8 lines 3-10: nodes of I whose cell is valid join G with their neighbour set.

    Returns the number of nodes that joined, or -2 if the edge pool is too small (the nodes that
    joined before stay joined; call again after growing the pool)."""
    joined = 0
    for v in range(counts[0]):
        if status[v] != PENDING or not _cell_ok(risk, gox, goy, cell, xy[v, 0], xy[v, 1]):
            continue
        k = near_nodes(xy[v, 0], xy[v, 1], r_ball, xy, status, MEMBER, head, nxt, box, boy, bm, nbx, nby, buf)
        if counts[1] + 2 * k > e_to.shape[0]:
            return -2
        status[v] = MEMBER
        adj_head[v] = -1
        for a in range(k):
            u = buf[a]
            w = _risk_m(risk, gox, goy, cell, xy[u, 0], xy[u, 1], xy[v, 0], xy[v, 1])
            e = counts[1]
            counts[1] += 2
            e_to[e] = u
            e_w[e] = w
            e_next[e] = adj_head[v]
            adj_head[v] = e
            e_to[e + 1] = v
            e_w[e + 1] = w
            e_next[e + 1] = adj_head[u]
            adj_head[u] = e + 1
        joined += 1
    return joined


@njit(cache=True)
def _sweep(
    n_nodes: int, lmc: FloatArray, g: FloatArray, parent: IntArray, adj_head: IntArray, e_to: IntArray,
    e_next: IntArray, e_w: FloatArray, eps: float,
) -> None:  # pragma: no cover - compiled
    """Alg. 8 lines 15-18: revisit every node in cost order (updateParent / updateChildren)."""
    for v in range(n_nodes):
        lmc[v] = math.inf
        g[v] = math.inf
        parent[v] = -1
    lmc[GOAL] = 0.0
    heap = [(0.0, GOAL)]
    _cascade(heap, lmc, g, parent, adj_head, e_to, e_next, e_w, eps)


# --------------------------------------------------------------------------- public planner


class RiskRRTX:
    """riskRRT^X tree over a risk map, rooted at the goal (thesis §4.4, Algs. 4-8).

    Parameters
    ----------
    risk_per_h : (rows, cols) float array
        Risk map, casualties per flight hour, >= 0; non-finite cells are forbidden (see
        :mod:`app.navigation.risk_integral` for the frame). A negative value raises ValueError (a
        negative edge cost would let the cascade hang a node under its own descendant and loop).
    geometry : GridGeometry
        Placement of the grid in the local ENU frame.
    goal_xy_m : (2,) array-like
        Root of the tree, ENU metres; must lie in a valid cell.
    speed_mps : float
        Cruise ground speed, converts ∫ r ds into ∫ r dt (4.16).
    rng : numpy.random.Generator
        Source of the samples; the samples are drawn in one block per :meth:`offline` call, so the
        first ``n`` samples of a seed are a prefix of the first ``m > n`` (nested sample sets).
    params : RiskRRTXParams, optional

    Examples
    --------
    >>> import numpy as np
    >>> risk = np.full((20, 20), 1e-6)
    >>> t = RiskRRTX(risk, GridGeometry(0.0, 0.0, 5.0), (90.0, 90.0), 10.0, np.random.default_rng(0))
    >>> t.offline(300)
    >>> p = t.plan_from((5.0, 5.0))
    >>> bool(np.allclose(p.waypoints_xy_m[-1], (90.0, 90.0))), p.cost_casualties > 0
    (True, True)
    >>> t.plan_from((90.0, 90.0)).length_m  # degenerate: already at the goal
    0.0
    """

    def __init__(
        self,
        risk_per_h: FloatArray,
        geometry: GridGeometry,
        goal_xy_m: npt.ArrayLike,
        speed_mps: float,
        rng: np.random.Generator,
        params: RiskRRTXParams | None = None,
    ) -> None:
        self.params = params if params is not None else RiskRRTXParams()
        t = tree_setup(risk_per_h, geometry.cell_m, speed_mps, self.params.ball_radius_m, SECONDS_PER_HOUR)
        self.geometry = geometry
        self.speed_mps = float(speed_mps)
        self._rng = rng
        self._risk, self._width_m, self._height_m = t.risk, t.width_m, t.height_m
        self._scale = t.scale  # (risk x m) -> casualties
        self._eps = self.params.epsilon_casualties * self._scale
        self._bm, self._nbx, self._nby, self._head = t.bucket_m, t.nbx, t.nby, t.head
        self._alloc_nodes(1024)
        self._alloc_edges(16 * 1024)
        goal = np.asarray(goal_xy_m, dtype=np.float64)
        if not self._valid_point(goal):
            raise ValueError(f"goal {goal.tolist()} lies in a forbidden cell or outside the map")
        self._xy[GOAL] = goal
        self._status[GOAL] = MEMBER
        self._lmc[GOAL] = 0.0
        self._g[GOAL] = 0.0
        self._parent[GOAL] = -1
        self._adj_head[GOAL] = -1
        self._counts[0] = 1
        bucket_insert(GOAL, self._xy, self._head, self._nxt, geometry.origin_x_m, geometry.origin_y_m,
                      self._bm, self._nbx, self._nby)

    # ------------------------------------------------------------------ storage
    def _alloc_nodes(self, cap: int) -> None:
        self._xy = np.zeros((cap, 2))
        self._status = np.full(cap, -1, dtype=np.int64)
        self._lmc = np.full(cap, np.inf)
        self._g = np.full(cap, np.inf)
        self._parent = np.full(cap, -1, dtype=np.int64)
        self._nxt = np.full(cap, -1, dtype=np.int64)
        self._adj_head = np.full(cap, -1, dtype=np.int64)
        self._buf = np.zeros(cap, dtype=np.int64)
        self._counts = np.zeros(2, dtype=np.int64)

    def _grow_nodes(self, needed: int) -> None:
        cap = self._xy.shape[0]
        if needed <= cap:
            return
        new_cap = max(needed, 2 * cap)

        def grow(a: Any, fill: float) -> Any:
            out = np.full((new_cap, *a.shape[1:]), fill, dtype=a.dtype)
            out[:cap] = a
            return out

        self._xy = grow(self._xy, 0.0)
        self._status = grow(self._status, -1)
        self._lmc = grow(self._lmc, np.inf)
        self._g = grow(self._g, np.inf)
        self._parent = grow(self._parent, -1)
        self._nxt = grow(self._nxt, -1)
        self._adj_head = grow(self._adj_head, -1)
        self._buf = np.zeros(new_cap, dtype=np.int64)

    def _alloc_edges(self, cap: int) -> None:
        self._e_to = np.full(cap, -1, dtype=np.int64)
        self._e_next = np.full(cap, -1, dtype=np.int64)
        self._e_w = np.full(cap, np.inf)

    def _grow_edges(self) -> None:
        cap = self._e_to.shape[0]
        n = int(self._counts[1])
        e_to, e_next, e_w = self._e_to, self._e_next, self._e_w
        self._alloc_edges(2 * cap)
        self._e_to[:n] = e_to[:n]
        self._e_next[:n] = e_next[:n]
        self._e_w[:n] = e_w[:n]

    def _valid_point(self, p: FloatArray) -> bool:
        g = self.geometry
        return bool(_cell_ok(self._risk, g.origin_x_m, g.origin_y_m, g.cell_m, float(p[0]), float(p[1])))

    def _kernel_state(self) -> tuple[Any, ...]:
        g = self.geometry
        return (
            self._risk, g.origin_x_m, g.origin_y_m, g.cell_m,
            self._xy, self._status, self._lmc, self._g, self._parent, self._counts,
            self._head, self._nxt, g.origin_x_m, g.origin_y_m, self._bm, self._nbx, self._nby,
            self._adj_head, self._e_to, self._e_next, self._e_w,
        )

    # ------------------------------------------------------------------ public API
    @property
    def n_nodes(self) -> int:
        """Nodes in the tree with a finite cost (the "Nodes" column of Table 4.6)."""
        n = int(self._counts[0])
        return int(np.count_nonzero((self._status[:n] == MEMBER) & np.isfinite(self._lmc[:n])))

    @property
    def n_invalid(self) -> int:
        """Size of the invalid set I: stored states outside the tree (forbidden or unreachable)."""
        return int(self._counts[0]) - self.n_nodes

    def nodes_xy_m(self) -> FloatArray:
        """ENU positions of all stored states (tree and I), copy."""
        return np.array(self._xy[: int(self._counts[0])])

    def node_costs_casualties(self) -> FloatArray:
        """Cost-to-goal of every stored state (``inf`` for I), copy."""
        return np.array(self._lmc[: int(self._counts[0])]) / self._scale

    def parents(self) -> IntArray:
        """Parent index of every stored state (-1 for the goal and for I), copy."""
        return np.array(self._parent[: int(self._counts[0])])

    def neighbour_edges(self) -> tuple[IntArray, IntArray, FloatArray]:
        """Stored neighbour graph as undirected pairs ``(u, v, cost_casualties)`` (test oracle input)."""
        n = int(self._counts[1])
        return (
            np.array(self._e_to[1:n:2]),
            np.array(self._e_to[0:n:2]),
            np.array(self._e_w[0:n:2]) / self._scale,
        )

    def offline(self, n_samples: int) -> None:
        """Grow the tree with ``n_samples`` uniform samples over the map (Alg. 4).

        Can be called again to add samples (anytime); ``n_samples = 0`` does nothing.
        """
        if n_samples < 0:
            raise ValueError("n_samples must be >= 0")
        g = self.geometry
        u = self._rng.random((n_samples, 2))
        samples = np.empty((n_samples, 2))
        samples[:, 0] = g.origin_x_m + u[:, 0] * self._width_m
        samples[:, 1] = g.origin_y_m + u[:, 1] * self._height_m
        self._grow_nodes(int(self._counts[0]) + n_samples + 8)
        k = 0
        while k < n_samples:
            k = int(cast(Any, _offline_loop)(k, samples, *self._kernel_state(), self.params.max_range_m,
                                  self.params.ball_radius_m, self._eps, self._buf))
            if k < n_samples:
                self._grow_edges()

    def _insert_state(self, p: FloatArray) -> int:
        self._grow_nodes(int(self._counts[0]) + 2)
        while True:
            v = int(cast(Any, _insert)(float(p[0]), float(p[1]), *self._kernel_state(),
                                       self.params.ball_radius_m, self._eps, self._buf))
            if v != -2:
                return v
            self._grow_edges()

    def _find_node(self, p: FloatArray) -> int:
        n = int(self._counts[0])
        d = np.hypot(self._xy[:n, 0] - p[0], self._xy[:n, 1] - p[1])
        d[self._status[:n] != MEMBER] = np.inf
        k = int(np.argmin(d))
        return k if d[k] <= 1e-9 else -1

    def plan_from(self, position_xy_m: npt.ArrayLike) -> TreePath:
        """Branch from ``position_xy_m`` to the goal (Alg. 8 lines 11-14: x_bot joins G if new).

        Raises
        ------
        ValueError
            If the position lies in a forbidden cell or outside the map.
        """
        p = np.asarray(position_xy_m, dtype=np.float64)
        if not self._valid_point(p):
            raise ValueError(f"position {p.tolist()} lies in a forbidden cell or outside the map")
        v = self._find_node(p)
        if v < 0:
            v = self._insert_state(p)
        return self._branch(v)

    def _branch(self, v: int) -> TreePath:
        if not math.isfinite(self._lmc[v]):
            return TreePath(np.zeros((0, 2)), math.inf, 0.0, self.n_nodes)
        idx = [v]
        while idx[-1] != GOAL:
            idx.append(int(self._parent[idx[-1]]))
            if len(idx) > self._counts[0]:  # pragma: no cover - defensive, a cycle is a bug
                raise RuntimeError("parent pointers form a cycle")
        w = np.array(self._xy[idx])
        length = float(np.sum(np.hypot(*np.diff(w, axis=0).T))) if len(idx) > 1 else 0.0
        return TreePath(w, float(self._lmc[v]) / self._scale, length, self.n_nodes)

    def online(self, current_position_xy_m: npt.ArrayLike, new_risk_per_h: FloatArray) -> TreePath:
        """Repair the tree on a new risk map without sampling (Alg. 8) and return the branch from x_bot.

        Raises
        ------
        ValueError
            If the map shape changed or holds a negative value, or the goal or the position lies in a
            forbidden cell.
        """
        risk = checked_risk_map(new_risk_per_h)
        if risk.shape != self._risk.shape:
            raise ValueError(f"risk map shape changed: {risk.shape} vs {self._risk.shape}")
        self._risk = risk
        if not self._valid_point(self._xy[GOAL]):
            raise ValueError("the goal lies in a forbidden cell of the new map")
        p = np.asarray(current_position_xy_m, dtype=np.float64)
        if not self._valid_point(p):
            raise ValueError(f"position {p.tolist()} lies in a forbidden cell of the new map")
        g = self.geometry
        _update_costs(risk, g.origin_x_m, g.origin_y_m, g.cell_m, self._xy, self._e_to, self._e_w,
                      int(self._counts[1]))
        while cast(Any, _connect_pending)(*self._kernel_state(), self.params.ball_radius_m, self._buf) == -2:
            self._grow_edges()
        v = self._find_node(p)
        if v < 0:
            v = self._insert_state(p)
        _sweep(int(self._counts[0]), self._lmc, self._g, self._parent, self._adj_head, self._e_to,
               self._e_next, self._e_w, self._eps)
        return self._branch(v)

    def path_cost_casualties(self, path: TreePath) -> float:
        """Independent recomputation of ∫ r dt along ``path`` on the current map (4.16)."""
        if path.waypoints_xy_m.shape[0] == 0:
            return math.inf
        return path_time_integrated_risk(self._risk, self.geometry, path.waypoints_xy_m, self.speed_mps)
