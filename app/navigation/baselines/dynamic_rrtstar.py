"""Dynamic RRT*: keep the tree, prune the branches a map change invalidates, regrow (thesis §4.4.2, [62]).

The baseline of Table 4.6 (Ferguson, Kalra and Stentz, "Replanning with RRTs", ICRA 2006, with RRT*
rewiring). The tree is rooted at the goal and minimises the time-integrated risk (4.16) with the
compiled line integral of :mod:`app.navigation.risk_integral`.

* :meth:`DynamicRRTStar.offline` is RRT* [97]: Sample, Nearest, Saturate to δ, choose the best parent
  within ``ball_radius_m``, rewire the neighbours through the new node, push the cost drop down the
  rewired subtree. Samples in forbidden cells are discarded (no invalid set).
* :meth:`DynamicRRTStar.online` walks the tree from the root on the new map: every edge cost is
  recomputed (costs change, connections do not: no rewiring, §4.4.2), a node whose cell or edge to
  its parent became forbidden is pruned with its whole subtree, then ``regrow_samples`` new samples
  are added by the RRT* step (so the tree grows, as the "Nodes" column of Table 4.6 shows).

Frame and units as in :mod:`app.navigation.risk_integral`; costs are expected casualties.

Tree invariant: every node stores the cost of the edge to its parent (``edge``) and its cost is
``cost[parent] + edge``, recomputed down a rewired subtree from the stored edges (never shifted by a
difference, which rounds: a child could end up an ulp cheaper than its parent across a zero-risk edge,
and the rewiring test would then hang an ancestor under its own descendant, a cycle). With edge costs
>= 0 a descendant never costs less than its ancestors, so rewiring cannot create a cycle; the risk map
must therefore hold no negative value (checked).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit

from app.navigation.risk_integral import SECONDS_PER_HOUR, GridGeometry, _risk_m, path_time_integrated_risk
from app.navigation.riskrrtx import TreePath, _cell_ok
from app.navigation.rrtx_spatial import bucket_insert, checked_risk_map, near_nodes, nearest_node, tree_setup

__all__ = ["DynamicRRTStar", "DynamicRRTStarParams"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

REMOVED = -1
MEMBER = 1
GOAL = 0


@dataclass(frozen=True)
class DynamicRRTStarParams:
    """Settings of dynamic RRT* (Table 4.6: range 30 m).

    Parameters
    ----------
    max_range_m : float
        Planner range δ (saturation).
    ball_radius_m : float
        Radius of choose-parent and rewire.
    regrow_samples : int
        New samples drawn by :meth:`DynamicRRTStar.online` after pruning.
    """

    max_range_m: float = 30.0
    ball_radius_m: float = 30.0
    regrow_samples: int = 4000

    def __post_init__(self) -> None:
        if self.max_range_m <= 0 or self.ball_radius_m <= 0:
            raise ValueError("max_range_m and ball_radius_m must be positive")
        if self.regrow_samples < 0:
            raise ValueError("regrow_samples must be >= 0")


@njit(cache=True)
def _detach(
    v: int, parent: IntArray, first_child: IntArray, next_sib: IntArray, prev_sib: IntArray
) -> None:  # pragma: no cover - compiled
    p = parent[v]
    if p < 0:
        return
    if prev_sib[v] >= 0:
        next_sib[prev_sib[v]] = next_sib[v]
    else:
        first_child[p] = next_sib[v]
    if next_sib[v] >= 0:
        prev_sib[next_sib[v]] = prev_sib[v]
    parent[v] = -1
    next_sib[v] = -1
    prev_sib[v] = -1


@njit(cache=True)
def _attach(v: int, p: int, parent: IntArray, first_child: IntArray, next_sib: IntArray,
            prev_sib: IntArray) -> None:  # pragma: no cover - compiled
    parent[v] = p
    prev_sib[v] = -1
    next_sib[v] = first_child[p]
    if first_child[p] >= 0:
        prev_sib[first_child[p]] = v
    first_child[p] = v


@njit(cache=True)
def _propagate(v: int, cost: FloatArray, edge: FloatArray, first_child: IntArray, next_sib: IntArray,
               stack: IntArray) -> bool:  # pragma: no cover - compiled
    """Recompute ``cost[c] = cost[parent] + edge[c]`` (4.16) for every descendant of ``v`` (v excluded).

    The costs are rebuilt from the stored edge costs, so they stay the sums along the tree (no drift) and
    a child never costs less than its parent. Returns False, with the tree left as it is, if the subtree
    holds more nodes than ``stack`` (only possible with a cycle, i.e. a corrupted tree).
    """
    cap = stack.shape[0]
    stack[0] = v
    top = 1
    while top > 0:
        top -= 1
        u = stack[top]
        c = first_child[u]
        while c >= 0:
            if top >= cap:
                return False
            cost[c] = cost[u] + edge[c]
            stack[top] = c
            top += 1
            c = next_sib[c]
    return True


@njit(cache=True)
def _extend(
    x: float, y: float, saturate: bool, risk: FloatArray, gox: float, goy: float, cell: float,
    xy: FloatArray, status: IntArray, cost: FloatArray, edge: FloatArray, parent: IntArray,
    first_child: IntArray, next_sib: IntArray, prev_sib: IntArray, counts: IntArray, head: IntArray,
    nxt: IntArray, box: float, boy: float, bm: float, nbx: int, nby: int, delta: float, r_ball: float,
    buf: IntArray, stack: IntArray,
) -> int:  # pragma: no cover - compiled
    """One RRT* step towards (x, y); returns the new node, -1 if nothing was added, -2 if the tree is
    corrupted (a cycle met while propagating a rewiring)."""
    if not _cell_ok(risk, gox, goy, cell, x, y):
        return -1
    if saturate:
        nn = nearest_node(x, y, xy, status, MEMBER, head, nxt, box, boy, bm, nbx, nby)
        if nn < 0:
            return -1
        dx = x - xy[nn, 0]
        dy = y - xy[nn, 1]
        d = math.hypot(dx, dy)
        if d > delta:
            x = xy[nn, 0] + dx * delta / d
            y = xy[nn, 1] + dy * delta / d
            if not _cell_ok(risk, gox, goy, cell, x, y):
                return -1
    k = near_nodes(x, y, r_ball, xy, status, MEMBER, head, nxt, box, boy, bm, nbx, nby, buf)
    ws = np.empty(k)
    best = -1
    best_c = math.inf
    best_w = math.inf
    for a in range(k):
        u = buf[a]
        w = _risk_m(risk, gox, goy, cell, xy[u, 0], xy[u, 1], x, y)
        ws[a] = w
        if cost[u] + w < best_c:
            best_c = cost[u] + w
            best_w = w
            best = u
    if best < 0:
        return -1
    v = int(counts[0])
    counts[0] += 1
    xy[v, 0] = x
    xy[v, 1] = y
    status[v] = MEMBER
    cost[v] = best_c
    edge[v] = best_w
    first_child[v] = -1
    _attach(v, best, parent, first_child, next_sib, prev_sib)
    bucket_insert(v, xy, head, nxt, box, boy, bm, nbx, nby)
    for a in range(k):  # rewire
        u = buf[a]
        w = ws[a]
        if u == best or w == math.inf:
            continue
        if u == GOAL:  # the root keeps no parent
            continue
        # v descends from every ancestor u' of best and cost[v] >= cost[u'] (edges >= 0, costs rebuilt
        # from the edges), so c < cost[u] never holds for an ancestor: no cycle
        c = best_c + w
        if c < cost[u]:
            _detach(u, parent, first_child, next_sib, prev_sib)
            _attach(u, v, parent, first_child, next_sib, prev_sib)
            cost[u] = c
            edge[u] = w
            if not _propagate(u, cost, edge, first_child, next_sib, stack):
                return -2
    return v


@njit(cache=True)
def _grow(
    samples: FloatArray, risk: FloatArray, gox: float, goy: float, cell: float,
    xy: FloatArray, status: IntArray, cost: FloatArray, edge: FloatArray, parent: IntArray,
    first_child: IntArray, next_sib: IntArray, prev_sib: IntArray, counts: IntArray, head: IntArray,
    nxt: IntArray, box: float, boy: float, bm: float, nbx: int, nby: int, delta: float, r_ball: float,
    buf: IntArray, stack: IntArray,
) -> bool:  # pragma: no cover - compiled
    """RRT* steps towards every sample; False if the tree was found corrupted (stops there)."""
    for k in range(samples.shape[0]):
        r = _extend(samples[k, 0], samples[k, 1], True, risk, gox, goy, cell, xy, status, cost, edge,
                    parent, first_child, next_sib, prev_sib, counts, head, nxt, box, boy, bm, nbx, nby,
                    delta, r_ball, buf, stack)
        if r == -2:
            return False
    return True


@njit(cache=True)
def _reprice_and_prune(
    risk: FloatArray, gox: float, goy: float, cell: float, xy: FloatArray, status: IntArray,
    cost: FloatArray, edge: FloatArray, parent: IntArray, first_child: IntArray, next_sib: IntArray,
    prev_sib: IntArray, queue: IntArray,
) -> int:  # pragma: no cover - compiled
    """BFS from the root: new edge costs down the tree; prune invalid nodes with their subtrees.

    Returns the number of pruned nodes, -1 if the tree holds more nodes than ``queue`` (a cycle)."""
    cap = queue.shape[0]
    pruned = 0
    qh = 0
    qt = 0
    queue[qt] = GOAL
    qt += 1
    while qh < qt:
        v = queue[qh]
        qh += 1
        c = first_child[v]
        while c >= 0:
            if qt >= cap:
                return -1
            nx = next_sib[c]
            if status[v] == REMOVED:
                status[c] = REMOVED
            else:
                w = _risk_m(risk, gox, goy, cell, xy[v, 0], xy[v, 1], xy[c, 0], xy[c, 1])
                if w == math.inf:
                    status[c] = REMOVED
                else:
                    edge[c] = w
                    cost[c] = cost[v] + w
            if status[c] == REMOVED:
                cost[c] = math.inf
                pruned += 1
                if status[v] != REMOVED:
                    _detach(c, parent, first_child, next_sib, prev_sib)  # cut the branch off the tree
            queue[qt] = c
            qt += 1
            c = nx
    return pruned


class DynamicRRTStar:
    """Dynamic RRT* rooted at the goal (baseline of Table 4.6, [62]).

    Parameters
    ----------
    risk_per_h, geometry, goal_xy_m, speed_mps, rng
        As for :class:`app.navigation.riskrrtx.RiskRRTX`.
    params : DynamicRRTStarParams, optional

    Examples
    --------
    >>> import numpy as np
    >>> t = DynamicRRTStar(np.full((20, 20), 1e-6), GridGeometry(0.0, 0.0, 5.0), (90.0, 90.0), 10.0,
    ...                    np.random.default_rng(0))
    >>> t.offline(300)
    >>> t.plan_from((5.0, 5.0)).cost_casualties > 0
    True
    """

    _xy: FloatArray
    _status: IntArray
    _cost: FloatArray
    _edge: FloatArray
    _parent: IntArray
    _first_child: IntArray
    _next_sib: IntArray
    _prev_sib: IntArray
    _nxt: IntArray

    def __init__(
        self,
        risk_per_h: FloatArray,
        geometry: GridGeometry,
        goal_xy_m: npt.ArrayLike,
        speed_mps: float,
        rng: np.random.Generator,
        params: DynamicRRTStarParams | None = None,
    ) -> None:
        self.params = params if params is not None else DynamicRRTStarParams()
        t = tree_setup(risk_per_h, geometry.cell_m, speed_mps, self.params.ball_radius_m, SECONDS_PER_HOUR)
        self.geometry = geometry
        self.speed_mps = float(speed_mps)
        self._rng = rng
        self._risk, self._width_m, self._height_m, self._scale = t.risk, t.width_m, t.height_m, t.scale
        self._bm, self._nbx, self._nby, self._head = t.bucket_m, t.nbx, t.nby, t.head
        self._counts = np.zeros(1, dtype=np.int64)
        self._alloc(1024)
        goal = np.asarray(goal_xy_m, dtype=np.float64)
        g = geometry
        if not _cell_ok(self._risk, g.origin_x_m, g.origin_y_m, g.cell_m, float(goal[0]), float(goal[1])):
            raise ValueError(f"goal {goal.tolist()} lies in a forbidden cell or outside the map")
        self._xy[GOAL] = goal
        self._status[GOAL] = MEMBER
        self._cost[GOAL] = 0.0
        self._edge[GOAL] = 0.0
        self._counts[0] = 1
        bucket_insert(GOAL, self._xy, self._head, self._nxt, geometry.origin_x_m, geometry.origin_y_m,
                      self._bm, self._nbx, self._nby)

    def _alloc(self, cap: int) -> None:
        n = int(self._counts[0])
        old = None if n == 0 else (self._xy, self._status, self._cost, self._edge, self._parent,
                                   self._first_child, self._next_sib, self._prev_sib, self._nxt)
        self._xy = np.zeros((cap, 2))
        self._status = np.full(cap, REMOVED, dtype=np.int64)
        self._cost = np.full(cap, np.inf)
        self._edge = np.full(cap, np.inf)
        self._parent = np.full(cap, -1, dtype=np.int64)
        self._first_child = np.full(cap, -1, dtype=np.int64)
        self._next_sib = np.full(cap, -1, dtype=np.int64)
        self._prev_sib = np.full(cap, -1, dtype=np.int64)
        self._nxt = np.full(cap, -1, dtype=np.int64)
        self._buf = np.zeros(cap, dtype=np.int64)
        self._stack = np.zeros(cap, dtype=np.int64)
        if old is not None:
            new_arrays = (self._xy, self._status, self._cost, self._edge, self._parent, self._first_child,
                          self._next_sib, self._prev_sib, self._nxt)
            for new, o in zip(new_arrays, old, strict=True):
                new[:n] = o[:n]

    def _ensure(self, extra: int) -> None:
        need = int(self._counts[0]) + extra + 2
        if need > self._xy.shape[0]:
            self._alloc(max(need, 2 * self._xy.shape[0]))

    def _state(self) -> tuple[Any, ...]:
        g = self.geometry
        return (self._risk, g.origin_x_m, g.origin_y_m, g.cell_m, self._xy, self._status, self._cost,
                self._edge, self._parent, self._first_child, self._next_sib, self._prev_sib, self._counts,
                self._head, self._nxt, g.origin_x_m, g.origin_y_m, self._bm, self._nbx, self._nby,
                self.params.max_range_m, self.params.ball_radius_m, self._buf, self._stack)

    def _samples(self, n: int) -> FloatArray:
        u = self._rng.random((n, 2))
        s = np.empty((n, 2))
        s[:, 0] = self.geometry.origin_x_m + u[:, 0] * self._width_m
        s[:, 1] = self.geometry.origin_y_m + u[:, 1] * self._height_m
        return s

    @property
    def n_nodes(self) -> int:
        """Nodes in the tree."""
        n = int(self._counts[0])
        return int(np.count_nonzero(self._status[:n] == MEMBER))

    def nodes_xy_m(self) -> FloatArray:
        """ENU positions of the tree's nodes, copy."""
        n = int(self._counts[0])
        return np.array(self._xy[:n][self._status[:n] == MEMBER])

    def offline(self, n_samples: int) -> None:
        """RRT* with ``n_samples`` uniform samples."""
        if n_samples < 0:
            raise ValueError("n_samples must be >= 0")
        self._ensure(n_samples)
        self._grow(self._samples(n_samples))

    def _grow(self, samples: FloatArray) -> None:
        if not _grow(samples, *self._state()):  # pragma: no cover - defensive, a cycle is a bug
            raise RuntimeError("dynamic RRT*: the tree holds a cycle")

    def plan_from(self, position_xy_m: npt.ArrayLike) -> TreePath:
        """Branch from ``position_xy_m`` (joined to the tree by one RRT* step without saturation)."""
        p = np.asarray(position_xy_m, dtype=np.float64)
        g = self.geometry
        if not _cell_ok(self._risk, g.origin_x_m, g.origin_y_m, g.cell_m, p[0], p[1]):
            raise ValueError(f"position {p.tolist()} lies in a forbidden cell or outside the map")
        n = int(self._counts[0])
        d = np.hypot(self._xy[:n, 0] - p[0], self._xy[:n, 1] - p[1])
        d[self._status[:n] != MEMBER] = np.inf
        v = int(np.argmin(d))
        if d[v] > 1e-9:
            self._ensure(1)
            v = int(_extend(float(p[0]), float(p[1]), False, *self._state()))
            if v == -2:  # pragma: no cover - defensive
                raise RuntimeError("dynamic RRT*: the tree holds a cycle")
        if v < 0 or not math.isfinite(self._cost[v]):
            return TreePath(np.zeros((0, 2)), math.inf, 0.0, self.n_nodes)
        idx = [v]
        while idx[-1] != GOAL:
            idx.append(int(self._parent[idx[-1]]))
            if idx[-1] < 0 or len(idx) > n + 1:  # pragma: no cover - defensive, a cycle is a bug
                raise RuntimeError("dynamic RRT*: the branch does not reach the goal")
        w = np.array(self._xy[idx])
        length = float(np.sum(np.hypot(*np.diff(w, axis=0).T))) if len(idx) > 1 else 0.0
        return TreePath(w, float(self._cost[v]) / self._scale, length, self.n_nodes)

    def online(self, current_position_xy_m: npt.ArrayLike, new_risk_per_h: FloatArray) -> TreePath:
        """New map: reprice the tree, prune the invalid branches, regrow, return the branch from x_bot."""
        risk = checked_risk_map(new_risk_per_h)
        if risk.shape != self._risk.shape:
            raise ValueError(f"risk map shape changed: {risk.shape} vs {self._risk.shape}")
        g = self.geometry
        if not _cell_ok(risk, g.origin_x_m, g.origin_y_m, g.cell_m, self._xy[GOAL, 0], self._xy[GOAL, 1]):
            raise ValueError("the goal lies in a forbidden cell of the new map")
        self._risk = risk
        if _reprice_and_prune(risk, g.origin_x_m, g.origin_y_m, g.cell_m, self._xy, self._status, self._cost,
                              self._edge, self._parent, self._first_child, self._next_sib, self._prev_sib,
                              self._stack) < 0:  # pragma: no cover - defensive, a cycle is a bug
            raise RuntimeError("dynamic RRT*: the tree holds a cycle")
        self._ensure(self.params.regrow_samples)
        self._grow(self._samples(self.params.regrow_samples))
        return self.plan_from(current_position_xy_m)

    def path_cost_casualties(self, path: TreePath) -> float:
        """Independent recomputation of ∫ r dt along ``path`` on the current map (4.16)."""
        if path.waypoints_xy_m.shape[0] == 0:
            return math.inf
        return path_time_integrated_risk(self._risk, self.geometry, path.waypoints_xy_m, self.speed_mps)
