"""The dynamic trajectory planner of thesis Ch. 7 (Alg. 9-11): keep, repair or replan, every loop.

One :meth:`DynamicPlanner.step` call is one pass of Alg. 9's loop body:

1. ``UpdateSearchSpace`` (line 5): static map + the latest scan end points + people, robot radius as
   tolerance (:class:`~app.navigation.crowd.occupancy.SearchSpace`).
2. ``Check`` (line 6): validity of every state and edge of the path handed out last loop, and the invalid
   ratio chi (7.4), :func:`invalid_ratio`, over the part not yet executed (from the state nearest to the
   robot, ``sigma(s_k)``) divided by all states and edges of the path.
3. chi = 0 (7.5): keep. chi >= chi_max (7.6), or no path: ``InformedRRT*`` from the robot to the goal
   (lines 8-10). 0 < chi < chi_max (7.7): ``RepairStates`` / ``RepairEdges`` (Alg. 10, 11): every run
   of invalid states (or an invalid edge between valid states) is cut out and reconnected through new
   states sampled within ``r_max`` (:func:`repair_path`); if a run cannot be repaired the loop replans
   ("in case of a failure, a new path must be computed").
4. ``LocalShortcut``, ``Smoother``, ``Interpolate`` (lines 15-17, :mod:`.postprocess`), states every
   0.10 m. The path handed out always starts at the robot (or at the nearest valid state when a person
   stands within the tolerance of the robot) and is valid in this loop's search space (hence in the
   static map too): the resampling keeps validity, and a final check turns a path that is not valid
   into a failed loop (the valid prefix of last loop's path is handed out, the next loop replans).

The loop rate is the caller's: it calls :meth:`step` every ``1 / loop_rate_hz`` seconds and the planner
spends at most ``replan_budget_fraction`` of that period optimising a from-scratch path (it keeps growing
the tree up to ``replan_max_time_s`` only while no path at all has been found).

Pure: no I/O, no globals; randomness (repair samples, OMPL seed) from the ``rng`` given.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import label

from app.navigation.crowd.informed import informed_rrtstar
from app.navigation.crowd.occupancy import SearchSpace, StaticMap
from app.navigation.crowd.postprocess import postprocess
from app.navigation.crowd.result import GroundPlanResult, ground_failure, ground_success
from app.navigation.exceptions import (
    GoalBlocked,
    InvalidParameter,
    NavigationError,
    NoPathFound,
    PlannerTimedOut,
    StartBlocked,
)

__all__ = [
    "DynamicPlanner",
    "DynamicPlannerParams",
    "LoopAction",
    "LoopResult",
    "check_path",
    "invalid_ratio",
    "repair_path",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class LoopAction(StrEnum):
    """What one loop did with the path (Fig. 7.4)."""

    KEEP = "keep"  # chi = 0 (7.5)
    REPAIR = "repair"  # 0 < chi < chi_max (7.7)
    REPLAN = "replan"  # chi >= chi_max (7.6), no path yet, or a repair failed
    GOAL_REACHED = "goal_reached"
    FAILED = "failed"


@dataclass(frozen=True)
class DynamicPlannerParams:
    """Parameters of the dynamic planner (the thesis tuned them experimentally and gives no values).

    Attributes
    ----------
    robot_radius_m : float
        Tolerance of the Check routine.
    person_radius_m : float
        Disc radius of each person given to :meth:`DynamicPlanner.step` without its own radius.
    chi_max : float
        Threshold of (7.6).
    loop_rate_hz : float
        The caller's loop rate; sets the replanning time budget.
    replan_budget_fraction : float
        Share of the loop period Informed-RRT* optimises a from-scratch path.
    replan_max_time_s : float
        Cap of a from-scratch solve while no solution exists yet, when the robot has no path to follow.
    hold_rate_while_following : bool
        While the last loop handed out a path, cap a from-scratch solve at one loop period instead: the loop
        keeps its rate, a loop that finds nothing hands out the valid part of the last path (the robot stops
        at its end if it must) and the next loop tries again. Only a robot with nothing to follow waits up to
        ``replan_max_time_s`` for a first path.
    replan_iterations : int, optional
        Count the from-scratch budget in Informed-RRT* iterations instead of time (the cap is then
        ``replan_max_iterations``): a loop's outcome no longer depends on how busy the machine is, which
        closed-loop tests and repeatable benchmarks need. None (default): the time budgets above.
    replan_max_iterations : int
        Cap, in iterations, of a from-scratch solve while no solution exists (with ``replan_iterations``).
    r_max_m : float
        Radius of ``NeighborSample`` (Alg. 10-11).
    repair_samples : int
        Candidate states drawn per invalid run and attempt.
    interp_step_m : float
        Spacing of the interpolated states (0.10 m, §7.4.1).
    goal_tolerance_m : float
        Radius of the goal region (``GoalReached``).
    shortcut_window_m, corner_m : float
        Look-ahead of ``LocalShortcut`` and reach of the spline corner rounding.
    range_m : float
        Steering range of Informed-RRT*.
    escape_radius_m : float
        How far from the robot a valid start is searched when the robot's own cell is blocked.
    sensing_range_m : float
        Sensed obstacles (scan points, people) farther than this from the robot are ignored: they are
        beyond the on-board laser (5.5 m on the thesis' robot) and will have moved when the robot gets
        there. ``inf`` keeps all.
    """

    robot_radius_m: float = 0.3
    person_radius_m: float = 0.25
    chi_max: float = 0.25
    loop_rate_hz: float = 10.0
    replan_budget_fraction: float = 0.5
    replan_max_time_s: float = 0.5
    hold_rate_while_following: bool = True
    replan_iterations: int | None = None
    replan_max_iterations: int = 40_000
    r_max_m: float = 1.0
    repair_samples: int = 48
    interp_step_m: float = 0.10
    goal_tolerance_m: float = 0.2
    shortcut_window_m: float = 4.0
    corner_m: float = 0.5
    range_m: float = 3.0
    escape_radius_m: float = 1.0
    sensing_range_m: float = 6.0

    def __post_init__(self) -> None:
        positive = ("person_radius_m", "sensing_range_m", "loop_rate_hz", "replan_max_time_s", "r_max_m",
                    "interp_step_m", "goal_tolerance_m", "shortcut_window_m", "range_m")
        for name in positive:
            v = getattr(self, name)
            if not (v > 0.0 and (math.isfinite(v) or name == "sensing_range_m")):
                raise InvalidParameter(name, f"must be > 0, got {v}")
        for name in ("robot_radius_m", "corner_m", "escape_radius_m"):
            v = getattr(self, name)
            if not (v >= 0.0 and math.isfinite(v)):
                raise InvalidParameter(name, f"must be >= 0, got {v}")
        if not 0.0 < self.chi_max <= 1.0:
            raise InvalidParameter("chi_max", f"must be in (0, 1], got {self.chi_max}")
        if not 0.0 < self.replan_budget_fraction <= 1.0:
            raise InvalidParameter("replan_budget_fraction",
                                   f"must be in (0, 1], got {self.replan_budget_fraction}")
        if self.repair_samples < 1:
            raise InvalidParameter("repair_samples", f"must be >= 1, got {self.repair_samples}")
        if self.replan_iterations is not None and self.replan_iterations < 1:
            raise InvalidParameter("replan_iterations", f"must be >= 1 or None, got {self.replan_iterations}")
        if self.replan_max_iterations < 1:
            raise InvalidParameter("replan_max_iterations", f"must be >= 1, got {self.replan_max_iterations}")

    @property
    def period_s(self) -> float:
        """Loop period ``1 / loop_rate_hz``."""
        return 1.0 / self.loop_rate_hz


@dataclass(frozen=True, eq=False)
class LoopResult:
    """Outcome of one loop.

    Attributes
    ----------
    action : LoopAction
    chi : float
        Invalid ratio (7.4) of last loop's path in this loop's search space (NaN when there was none).
    result : GroundPlanResult
        The path handed to the controller (``waypoints_xy_m``, states every 0.10 m) with status and
        metrics; on failure the path is empty and ``raise_for_status()`` raises the typed error.
    now_s : float
        The caller's time stamp of this loop.
    loop_time_s : float
        Wall time of the loop.
    space : SearchSpace
        This loop's search space (for checks and displays).
    """

    action: LoopAction
    chi: float
    result: GroundPlanResult
    now_s: float
    loop_time_s: float
    space: SearchSpace

    @property
    def path_xy_m(self) -> FloatArray:
        """The path (empty on failure)."""
        return self.result.waypoints_xy_m

    @property
    def path_or_partial_xy_m(self) -> FloatArray:
        """The path, or on failure the valid part of last loop's path from the robot (may be empty)."""
        if self.result.ok:
            return self.result.waypoints_xy_m
        part = self.result.extras.get("partial_path_xy_m")
        return np.zeros((0, 2)) if part is None else np.asarray(part, dtype=np.float64)


# ---------------------------------------------------------------------------------------------------------
# Check and chi (7.4)
# ---------------------------------------------------------------------------------------------------------
def check_path(space: SearchSpace, path_xy_m: NDArray[Any]) -> tuple[BoolArray, BoolArray]:
    """Validity of each state ``(N,)`` and each edge ``(N-1,)`` of a path (the ``Check`` routine)."""
    p = np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2)
    states = space.states_valid(p)
    edges = space.segments_valid(p[:-1], p[1:]) if len(p) > 1 else np.zeros(0, dtype=bool)
    return states, edges


def invalid_ratio(state_valid: NDArray[np.bool_], edge_valid: NDArray[np.bool_], k: int) -> float:
    """chi (7.4): invalid states and edges of the part not yet executed ``sigma([s_k, 1])`` over all
    states and edges of the path.

    State ``i`` belongs to the remaining part if ``i >= k``, edge ``i`` (from state i to i+1) if
    ``i >= k``.

    Examples
    --------
    >>> invalid_ratio(np.array([True, False, True, True]), np.array([False, True, True]), 0)
    0.2857142857142857
    >>> invalid_ratio(np.array([True, False, True, True]), np.array([False, True, True]), 2)
    0.0
    >>> invalid_ratio(np.zeros(0, bool), np.zeros(0, bool), 0)
    0.0
    """
    sv = np.asarray(state_valid, dtype=bool)
    ev = np.asarray(edge_valid, dtype=bool)
    total = sv.size + ev.size
    if total == 0:
        return 0.0
    k = max(int(k), 0)
    bad = int((~sv[k:]).sum()) + int((~ev[k:]).sum())  # (7.4)
    return bad / total


# ---------------------------------------------------------------------------------------------------------
# RepairStates / RepairEdges (Alg. 10-11)
# ---------------------------------------------------------------------------------------------------------
def _disc(rng: np.random.Generator, centre: FloatArray, r: float, n: int) -> FloatArray:
    rho = r * np.sqrt(rng.random(n))
    th = rng.uniform(0.0, 2.0 * math.pi, n)
    return centre[None, :] + np.stack([rho * np.cos(th), rho * np.sin(th)], axis=1)


def _reconnect(space: SearchSpace, a: FloatArray, b: FloatArray, centres: FloatArray, r_max: float,
               n: int, rng: np.random.Generator) -> FloatArray | None:
    """New states joining valid ``a`` to valid ``b`` (one state, else two), sampled within ``r_max`` of the
    invalid states ``centres``; the shortest valid connection, or None."""
    if bool(space.segments_valid(a[None], b[None])[0]):
        return np.zeros((0, 2))
    idx = rng.integers(0, len(centres), n)
    cand = np.concatenate([_disc(rng, centres[i], r_max, 1) for i in idx]) if len(centres) else _disc(
        rng, 0.5 * (a + b), r_max, n)
    cand = cand[space.states_valid(cand)]
    if len(cand) == 0:
        return None
    ok_a = space.segments_valid(np.repeat(a[None], len(cand), 0), cand)
    ok_b = space.segments_valid(cand, np.repeat(b[None], len(cand), 0))
    one = ok_a & ok_b
    if one.any():  # Fig. 7.5: one new state
        c = cand[one]
        cost = np.hypot(*(c - a).T) + np.hypot(*(c - b).T)
        return c[[int(np.argmin(cost))]]
    xa, xb = cand[ok_a], cand[ok_b]  # a sequence of invalid states: two new states
    if len(xa) == 0 or len(xb) == 0:
        return None
    P = np.repeat(xa, len(xb), axis=0)
    Q = np.tile(xb, (len(xa), 1))
    ok = space.segments_valid(P, Q)
    if not ok.any():
        return None
    cost = np.hypot(*(P - a).T) + np.hypot(*(Q - P).T) + np.hypot(*(b - Q).T)
    cost[~ok] = np.inf
    m = int(np.argmin(cost))
    return np.stack([P[m], Q[m]])


def repair_path(space: SearchSpace, path_xy_m: NDArray[Any], *, r_max_m: float, samples: int,
                rng: np.random.Generator, expand_m: tuple[float, ...] = (0.0, 0.5, 1.0, 2.0)
                ) -> FloatArray | None:
    """Repair a path whose first state is valid: each run of invalid states (``RepairStates``, Alg. 10)
    or invalid edge between valid states (``RepairEdges``, Alg. 11) is disconnected and reconnected
    through new states sampled within ``r_max_m`` (``NeighborSample``). The anchors of a run are moved
    outwards by ``expand_m`` metres of arc length when the nearest ones cannot be joined.

    Returns the repaired polyline (valid in ``space``) or None if a run could not be repaired or the last
    state (the goal) is invalid.
    """
    p = np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2)
    n = len(p)
    if n == 0:
        return None
    sv, ev = check_path(space, p)
    if not sv[0] or not sv[-1]:
        return None
    if sv.all() and ev.all():
        return p.copy()
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    out: list[FloatArray] = [p[:1]]
    i = 0  # last kept valid state (already in out)
    floor = 0  # anchors never move back past the end of the previous repair
    while i < n - 1:
        if ev[i] and sv[i + 1]:
            out.append(p[i + 1 : i + 2])
            i += 1
            continue
        b = i + 1
        while not sv[b]:
            b += 1
        centres = p[i + 1 : b] if b > i + 1 else p[i : b + 1]
        done = None
        for e in expand_m:
            a2 = max(int(np.searchsorted(s, s[i] - e, side="left")), floor)
            b2 = min(int(np.searchsorted(s, s[b] + e, side="right")) - 1, n - 1)
            b2 = max(b2, b)
            while not sv[b2]:  # the far anchor must be a valid state
                b2 += 1
            new = _reconnect(space, p[a2], p[b2], centres, r_max_m, samples, rng)
            if new is not None:
                done = (a2, b2, new)
                break
        if done is None:
            return None
        a2, b2, new = done
        # drop kept states after a2 (they are re-routed), then the new states, then b2
        del_count = i - a2
        if del_count > 0:
            out = _truncate(out, del_count)
        out.append(new)
        out.append(p[b2 : b2 + 1])
        i = floor = b2
    q = np.concatenate(out)
    return q if space.path_valid(q) else None


def _truncate(out: list[FloatArray], count: int) -> list[FloatArray]:
    q = np.concatenate(out)
    return [q[: len(q) - count]]


# ---------------------------------------------------------------------------------------------------------
# the loop
# ---------------------------------------------------------------------------------------------------------
class DynamicPlanner:
    """Alg. 9 as a loop body: keep / repair / replan, then shortcut, smooth, interpolate.

    Parameters
    ----------
    static_map : StaticMap
        The map (``sim.robot.maps.OccupancyGrid`` or any object of that shape); unknown is blocked.
    goal_xy_m : (2,)
        Goal, map frame metres.
    params : DynamicPlannerParams
    rng : numpy.random.Generator
        Repair samples and OMPL's seed.
    name : str
        Planner name in the results.

    Examples
    --------
    >>> occ = np.zeros((40, 60), bool); occ[10:30, 28:32] = True
    >>> class G:
    ...     occupied = occ; free = ~occ; resolution_m = 0.1
    ...     class origin: x_m = 0.0; y_m = 0.0; theta_rad = 0.0
    >>> pl = DynamicPlanner(G(), (5.5, 2.0), DynamicPlannerParams(), np.random.default_rng(0))
    >>> out = pl.step(np.zeros((0, 2)), None, (0.5, 2.0, 0.0), 0.0)
    >>> out.action.value, out.result.ok, bool(out.space.path_valid(out.path_xy_m))
    ('replan', True, True)
    >>> pl.step(np.zeros((0, 2)), None, (0.5, 2.0, 0.0), 0.1).action.value  # nothing changed: keep
    'keep'
    """

    def __init__(self, static_map: StaticMap | SearchSpace, goal_xy_m: NDArray[Any] | tuple[float, float],
                 params: DynamicPlannerParams, rng: np.random.Generator, *,
                 name: str = "dynamic_informed_rrtstar") -> None:
        self.params = params
        self.rng = rng
        self.name = name
        self.static = (static_map if isinstance(static_map, SearchSpace)
                       else SearchSpace.from_map(static_map, params.robot_radius_m))
        lab, _ = label(self.static.blocked_static_inflated == 0)
        self._components = lab
        self.goal = np.asarray(goal_xy_m, dtype=np.float64).reshape(2)
        self.path: FloatArray = np.zeros((0, 2))
        self._seed: int | None = int(rng.integers(1, 2**31 - 1))  # OMPL honours it once per process
        self.counts: dict[str, int] = {a.value: 0 for a in LoopAction}
        self._following = False  # whether the last loop handed out a path (complete or its valid part)

    # ---- public ---------------------------------------------------------------------------------------
    def set_goal(self, goal_xy_m: NDArray[Any] | tuple[float, float]) -> None:
        """New goal: the path is reset (Alg. 9 lines 2-3)."""
        self.goal = np.asarray(goal_xy_m, dtype=np.float64).reshape(2)
        self.path = np.zeros((0, 2))
        self._following = False

    def step(self, scan_points_xy_m: NDArray[Any] | None, people: NDArray[Any] | None,
             robot_pose: NDArray[Any] | tuple[float, ...], now_s: float) -> LoopResult:
        """One loop of Alg. 9.

        Parameters
        ----------
        scan_points_xy_m : (M, 2) or None
            End points of the latest scan, map frame.
        people : (P, 2) or (P, 3) or None
            Detected people ``[x_m, y_m]`` (radius ``params.person_radius_m``) or ``[x_m, y_m, radius_m]``.
        robot_pose : (x_m, y_m, theta_rad)
            Robot pose estimate, map frame.
        now_s : float
            The caller's clock (recorded in the result).
        """
        t0 = time.perf_counter()
        prm = self.params
        robot = np.asarray(robot_pose, dtype=np.float64).reshape(-1)[:2]
        space = self._update_search_space(scan_points_xy_m, people, robot)  # line 5
        if float(np.hypot(*(robot - self.goal))) <= prm.goal_tolerance_m:
            self.path = np.zeros((0, 2))
            res = ground_success(space, robot[None], planner=self.name, params=self._params(),
                                 solve_time_s=time.perf_counter() - t0, nodes=0, message="goal reached")
            return self._out(LoopAction.GOAL_REACHED, math.nan, res, now_s, t0, space)
        chi = math.nan
        nodes = 0
        try:
            start = self._valid_start(space, robot)
            if not bool(space.states_valid(self.goal[None])[0]):
                raise GoalBlocked(self._cell(self.goal))
            action, path, chi, nodes = self._plan(space, robot, start)
            path = postprocess(space, path, step_m=prm.interp_step_m, window_m=prm.shortcut_window_m,
                               corner_m=prm.corner_m)  # lines 15-17
            if not space.path_valid(path):  # the gate: nothing invalid in this loop's space is handed out
                raise NoPathFound(f"the {action.value} path is not valid in this loop's search space")
        except NavigationError as err:
            partial = self._valid_prefix(space, robot)
            self._following = len(partial) >= 2
            self.path = np.zeros((0, 2))
            res = ground_failure(err, planner=self.name, params=self._params(),
                                 solve_time_s=time.perf_counter() - t0, nodes=nodes,
                                 extras={"partial_path_xy_m": partial})
            return self._out(LoopAction.FAILED, chi, res, now_s, t0, space)
        self.path = path
        self._following = True
        res = ground_success(space, path, planner=self.name, params=self._params(),
                             solve_time_s=time.perf_counter() - t0, nodes=nodes,
                             extras={"action": action.value, "chi": chi,
                                     "escaped": bool(np.hypot(*(start - robot)) > 0.0)})
        return self._out(action, chi, res, now_s, t0, space)

    # ---- internals --------------------------------------------------------------------------------------
    def _params(self) -> dict[str, Any]:
        return {k: v for k, v in asdict(self.params).items() if isinstance(v, int | float | str | bool)}

    def _out(self, action: LoopAction, chi: float, res: GroundPlanResult, now_s: float, t0: float,
             space: SearchSpace) -> LoopResult:
        self.counts[action.value] += 1
        return LoopResult(action, chi, res, float(now_s), time.perf_counter() - t0, space)

    def _update_search_space(self, scan: NDArray[Any] | None, people: NDArray[Any] | None,
                             robot: FloatArray) -> SearchSpace:
        rng_m = self.params.sensing_range_m
        pts = np.zeros((0, 2)) if scan is None else np.asarray(scan, dtype=np.float64).reshape(-1, 2)
        pts = pts[np.hypot(*(pts - robot).T) <= rng_m]
        if people is None:
            return self.static.with_obstacles(pts)
        pp = np.asarray(people, dtype=np.float64)
        pp = pp.reshape(-1, pp.shape[-1]) if pp.size else np.zeros((0, 2))
        pp = pp[np.hypot(pp[:, 0] - robot[0], pp[:, 1] - robot[1]) <= rng_m]
        radius = pp[:, 2] if pp.shape[1] >= 3 else np.full(len(pp), self.params.person_radius_m)
        return self.static.with_obstacles(pts, pp[:, :2], radius)

    def _valid_start(self, space: SearchSpace, robot: FloatArray) -> FloatArray:
        """The robot position, or the nearest valid state within ``escape_radius_m`` (else StartBlocked)."""
        if bool(space.states_valid(robot[None])[0]):
            return robot
        r = self.params.escape_radius_m
        res = space.resolution_m
        k = math.ceil(r / res)
        g = np.arange(-k, k + 1) * res
        dx, dy = np.meshgrid(g, g)
        d = np.hypot(dx, dy).ravel()
        order = np.argsort(d, kind="stable")
        order = order[d[order] <= r]
        cand = robot[None] + np.stack([dx.ravel()[order], dy.ravel()[order]], axis=1)
        ok = space.states_valid(cand)
        if not ok.any():
            raise StartBlocked(self._cell(robot))
        out: FloatArray = cand[int(np.argmax(ok))]
        return out

    def _valid_prefix(self, space: SearchSpace, robot: FloatArray) -> FloatArray:
        """The part of last loop's path from the robot up to its first invalid state or edge."""
        old = self.path
        if len(old) < 2 or not bool(space.states_valid(robot[None])[0]):
            return np.zeros((0, 2))
        k = self._nearest_index(old, robot)
        rem = np.concatenate([robot[None], old[k + 1 :]])
        sv, ev = check_path(space, rem)
        bad = np.nonzero(~(sv[1:] & ev))[0]
        end = int(bad[0]) + 1 if len(bad) else len(rem)
        return rem[:end]

    def _cell(self, xy: FloatArray) -> tuple[int, int]:
        gx, gy = self.static.to_grid_cells(xy[None])
        return math.floor(gy[0]), math.floor(gx[0])

    def _component(self, labels: NDArray[np.int32], xy: FloatArray) -> int:
        gx, gy = self.static.to_grid_cells(xy[None])
        i, j = math.floor(gy[0]), math.floor(gx[0])
        rows, cols = self.static.shape
        if not (0 <= i < rows and 0 <= j < cols):
            return 0
        return int(labels[i, j])

    def _plan(self, space: SearchSpace, robot: FloatArray, start: FloatArray
              ) -> tuple[LoopAction, FloatArray, float, int]:
        prm = self.params
        old = self.path
        chi = math.nan
        if len(old) >= 2:
            sv, ev = check_path(space, old)  # line 6
            k = self._nearest_index(old, robot)
            chi = invalid_ratio(sv, ev, k)  # (7.4)
            remaining = np.concatenate([start[None], old[k + 1 :]]) if k + 1 < len(old) else np.stack(
                [start, old[-1]])
            if chi == 0.0:  # (7.5)
                if space.path_valid(remaining):
                    return LoopAction.KEEP, remaining, chi, 0
                repaired = repair_path(space, remaining, r_max_m=prm.r_max_m, samples=prm.repair_samples,
                                       rng=self.rng)
                if repaired is not None:
                    return LoopAction.KEEP, repaired, chi, 0
            elif chi < prm.chi_max:  # (7.7)
                repaired = repair_path(space, remaining, r_max_m=prm.r_max_m, samples=prm.repair_samples,
                                       rng=self.rng)
                if repaired is not None:
                    return LoopAction.REPAIR, repaired, chi, 0
        # (7.6), empty path, or a failed repair: Informed-RRT* from scratch (lines 8-10)
        cs, cg = self._component(self._components, start), self._component(self._components, self.goal)
        if cs == 0 or cg == 0 or cs != cg:
            raise NoPathFound("goal not connected to the robot in the static map")
        lab, _ = label(space.blocked == 0)  # ~ms: saves a full time-out when people cut the way off
        cs, cg = self._component(lab, start), self._component(lab, self.goal)
        if cs == 0 or cs != cg:
            raise NoPathFound("people or sensed obstacles cut the goal off from the robot")
        budget = prm.replan_budget_fraction * prm.period_s
        cap = prm.replan_max_time_s
        if prm.hold_rate_while_following and self._following:
            cap = min(cap, prm.period_s)
        r = informed_rrtstar(space, start, self.goal, time_budget_s=budget,
                             max_time_s=max(budget, cap), range_m=prm.range_m,
                             seed=self._seed, iterations=prm.replan_iterations,
                             max_iterations=prm.replan_max_iterations)
        self._seed = None
        if not r.exact:
            raise PlannerTimedOut(max(budget, cap), r.solve_time_s)
        return LoopAction.REPLAN, r.waypoints_xy_m, chi, r.n_vertices

    @staticmethod
    def _nearest_index(path: FloatArray, robot: FloatArray) -> int:
        """Index of ``sigma(s_k)``: the state nearest to the robot among the first 2 m + travelled part."""
        d0 = float(np.hypot(*(robot - path[0])))
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
        m = max(int(np.searchsorted(s, d0 + 2.0, side="right")), 1)
        return int(np.argmin(np.hypot(*(path[:m] - robot).T)))
