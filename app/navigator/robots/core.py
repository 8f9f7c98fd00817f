"""The navigation manager's bookkeeping, per robot (pure: no Zenoh, no files, no clocks of its own).

The navigator process (:mod:`app.navigator.robots.service`) feeds a :class:`NavigatorCore` with what
arrives on the
bus (:class:`~protocol.RobotScan`, :class:`~protocol.RobotControl`, :class:`~protocol.NavGoal`) and calls
:meth:`NavigatorCore.tick` at the loop rate (default 5 Hz; thesis §7.4 needs >= 2 Hz). Each tick runs one
pass of the dynamic trajectory planner of Ch. 7 (Alg. 9: keep / repair / replan,
:mod:`app.navigation.crowd`) for every robot with a goal and a fresh scan, and returns what to publish:

* a :class:`~protocol.RobotPath` whenever the path the robot should follow *changes* (a repair, a replan,
  a shortcut, a new goal; not when it is only the executed part that fell off the front), and again every
  ``republish_s`` so an agent that (re)joins gets it; ``status`` is ``active``, ``reached`` (the robot is
  in the goal region), ``no_path`` (the planner failed: the valid part of the last path, possibly empty, is
  sent so the robot stops where it becomes invalid) or ``cancelled`` (a stop);
* :class:`~protocol.Event` payloads (``source_kind`` "cloud") on a new goal, the first path, a loss of the
  path (``nav.no_path``), its recovery, replans (at most one event per ``replan_event_every_s``, with the
  count), goal reached, cancellation and an unknown map.

Frames: the robot's map frame (x right/east, y up/north, metres), as :mod:`protocol.robot`.

Randomness (repair samples, OMPL seeds) comes from the ``rng`` given to :class:`NavigatorCore`.
"""

from __future__ import annotations

import math
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from app.navigation.crowd.baseline import ReplanEveryLoop
from app.navigation.crowd.courier import CourierParams, courier_plan
from app.navigation.crowd.occupancy import SearchSpace, StaticMap
from app.navigation.crowd.planner import DynamicPlanner, DynamicPlannerParams, LoopAction, LoopResult
from app.navigation.exceptions import InvalidParameter
from protocol import Event, NavGoal, Pose, RobotControl, RobotPath, RobotScan, Severity

__all__ = [
    "NavigatorCore",
    "NavigatorParams",
    "PlannerLike",
    "RobotNav",
    "TickOutput",
    "default_planner_factory",
    "paths_equivalent",
    "scan_points_xy_m",
]

FloatArray = NDArray[np.float64]


class PlannerLike(Protocol):
    """What the core needs of a loop planner (:class:`~app.navigation.crowd.planner.DynamicPlanner`)."""

    def step(self, scan_points_xy_m: NDArray[Any] | None, people: NDArray[Any] | None,
             robot_pose: NDArray[Any] | tuple[float, ...], now_s: float) -> LoopResult: ...


PlannerFactory = Callable[[StaticMap, tuple[float, float], str, DynamicPlannerParams, np.random.Generator],
                          PlannerLike]


@dataclass(frozen=True)
class NavigatorParams:
    """Parameters of the navigation manager.

    Attributes
    ----------
    loop_rate_hz : float
        Rate of :meth:`NavigatorCore.tick` (>= 2 Hz, §7.4); also the planner's ``loop_rate_hz``.
    scan_timeout_s : float
        A robot whose latest scan is older than this is not planned for (its world is unknown): nothing is
        published for it until a fresh scan arrives.
    republish_s : float
        An unchanged active path is re-sent at this period.
    replan_event_every_s : float
        At most one ``nav.replanned`` event per robot per this period.
    planner : DynamicPlannerParams
        Parameters of the dynamic planner (``loop_rate_hz`` is overridden by ``loop_rate_hz`` above).
    """

    loop_rate_hz: float = 5.0
    scan_timeout_s: float = 2.0
    republish_s: float = 1.0
    replan_event_every_s: float = 5.0
    planner: DynamicPlannerParams = field(default_factory=DynamicPlannerParams)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.loop_rate_hz) and self.loop_rate_hz >= 2.0):
            raise InvalidParameter("loop_rate_hz", f"must be >= 2 Hz (thesis §7.4), got {self.loop_rate_hz}")
        for name in ("scan_timeout_s", "republish_s", "replan_event_every_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise InvalidParameter(name, f"must be > 0, got {v}")

    def planner_params(self) -> DynamicPlannerParams:
        """The dynamic planner's parameters at this loop rate."""
        kw = {k: getattr(self.planner, k) for k in self.planner.__dataclass_fields__}
        kw["loop_rate_hz"] = self.loop_rate_hz
        return DynamicPlannerParams(**kw)


def scan_points_xy_m(scan: RobotScan) -> FloatArray:
    """End points ``(M, 2)`` of the scan's returns in the map frame (``None`` ranges are no return).

    Beam ``i`` has bearing ``angle_min + i * increment`` in the robot frame; the robot pose turns it into
    the map frame.

    Examples
    --------
    >>> s = RobotScan(robot_id="r", t_unix_s=0.0, pose=Pose(x_m=1.0, y_m=2.0, theta_rad=math.pi / 2),
    ...               angle_min_rad=0.0, angle_increment_rad=math.pi / 2, range_max_m=5.0,
    ...               ranges_m=[1.0, None, 2.0])
    >>> np.round(scan_points_xy_m(s), 6).tolist()
    [[1.0, 3.0], [1.0, 0.0]]
    >>> scan_points_xy_m(s.model_copy(update={"ranges_m": []})).shape
    (0, 2)
    """
    r = np.array([np.nan if v is None else v for v in scan.ranges_m], dtype=np.float64)
    if r.size == 0:
        return np.zeros((0, 2))
    a = scan.angle_min_rad + scan.angle_increment_rad * np.arange(r.size) + scan.pose.theta_rad
    ok = np.isfinite(r) & (r > 0.0) & (r <= scan.range_max_m)
    return np.stack([scan.pose.x_m + r[ok] * np.cos(a[ok]), scan.pose.y_m + r[ok] * np.sin(a[ok])], axis=1)


def paths_equivalent(old_xy_m: NDArray[Any], new_xy_m: NDArray[Any], tol_m: float = 1e-6) -> bool:
    """True if ``new`` is ``old`` with only its executed front removed: ``new[1:]`` (``new[0]`` is the
    robot) equals a contiguous run of ``old``'s states and ends where ``old`` ends.

    Examples
    --------
    >>> old = np.array([[0.0, 0], [1, 0], [2, 0], [3, 0]])
    >>> paths_equivalent(old, np.array([[1.2, 0.1], [2, 0], [3, 0]]))
    True
    >>> paths_equivalent(old, np.array([[1.2, 0.1], [2, 0.5], [3, 0]]))
    False
    >>> paths_equivalent(np.zeros((0, 2)), np.zeros((0, 2))), paths_equivalent(old, np.zeros((0, 2)))
    (True, False)
    """
    o = np.asarray(old_xy_m, dtype=np.float64).reshape(-1, 2)
    n = np.asarray(new_xy_m, dtype=np.float64).reshape(-1, 2)
    if len(n) == 0 or len(o) == 0:
        return len(n) == 0 and len(o) == 0
    tail = n[1:]
    if len(tail) == 0:
        return bool(np.hypot(*(n[0] - o[-1])) <= tol_m)
    if len(tail) > len(o):
        return False
    j = len(o) - len(tail)
    return bool(np.all(np.hypot(*(o[j:] - tail).T) <= tol_m))


def default_planner_factory(static_map: StaticMap, goal_xy_m: tuple[float, float], planner: str,
                            params: DynamicPlannerParams, rng: np.random.Generator) -> PlannerLike:
    """G's planners: ``dynamic`` (Alg. 9), ``from_scratch`` (Informed-RRT* every loop), ``courier`` (the
    dynamic loop whose first path is the Courier RRT* (9.1); see :class:`_CourierStart`)."""
    if planner == "from_scratch":
        return ReplanEveryLoop(static_map, goal_xy_m, params, rng)
    if planner == "courier":
        return _CourierStart(static_map, goal_xy_m, params, rng)
    return DynamicPlanner(static_map, goal_xy_m, params, rng)


class _CourierStart(DynamicPlanner):
    """The dynamic loop seeded by the Courier global path (§9.2.2): the first loop plans with RRT* on (9.1)
    in the sensed search space; later loops keep / repair it (Alg. 9), replanning with Informed-RRT*
    when chi >= chi_max."""

    courier_budget_s = 1.0  # Courier RRT* (9.1) time budget of the first path

    def __init__(self, static_map: StaticMap, goal_xy_m: tuple[float, float], params: DynamicPlannerParams,
                 rng: np.random.Generator) -> None:
        super().__init__(static_map, goal_xy_m, params, rng, name="courier_dynamic")
        self._seeded = False

    def _plan(self, space: SearchSpace, robot: FloatArray, start: FloatArray
              ) -> tuple[LoopAction, FloatArray, float, int]:
        if not self._seeded:
            self._seeded = True
            r = courier_plan(space, start, self.goal, time_budget_s=self.courier_budget_s,
                             params=CourierParams(), rng=self.rng)
            if r.ok:
                return LoopAction.REPLAN, r.waypoints_xy_m, math.nan, r.nodes
        return super()._plan(space, robot, start)


@dataclass
class RobotNav:
    """What the navigator knows of one robot."""

    robot_id: str
    map_id: str = ""
    static_map: StaticMap | None = None
    scan: RobotScan | None = None
    scan_rx_s: float = -math.inf
    control: RobotControl | None = None
    goal: NavGoal | None = None
    planner: PlannerLike | None = None
    path_id: str | None = None
    seq: int = -1
    published_xy_m: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    published_status: str | None = None
    published_s: float = -math.inf
    failing: bool = False
    has_path: bool = False
    replans: int = 0
    replans_reported: int = 0
    replan_event_s: float = -math.inf
    last: LoopResult | None = None
    loops: int = 0

    def public(self) -> dict[str, Any]:
        """JSON-ready state (for logs and the navigator's status)."""
        return {
            "robot_id": self.robot_id,
            "map_id": self.map_id,
            "goal": None if self.goal is None else self.goal.model_dump(mode="json"),
            "path_id": self.path_id,
            "seq": self.seq,
            "status": self.published_status,
            "waypoints": len(self.published_xy_m),
            "replans": self.replans,
            "loops": self.loops,
            "last_action": None if self.last is None else self.last.action.value,
            "last_loop_time_s": None if self.last is None else self.last.loop_time_s,
        }


@dataclass(frozen=True)
class TickOutput:
    """What one tick (or one input) asks the adapter to publish."""

    paths: list[RobotPath] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)

    def __add__(self, other: TickOutput) -> TickOutput:
        return TickOutput(self.paths + other.paths, self.events + other.events)


MapProvider = Callable[[str], StaticMap | None]


class NavigatorCore:
    """Per-robot goals, scans and planners; :meth:`tick` is one loop of every robot.

    Parameters
    ----------
    maps : callable
        ``maps(map_id)`` returns the static map (an ``OccupancyGrid``-shaped object) or None when unknown.
    params : NavigatorParams
    rng : numpy.random.Generator
    planner_factory : callable, optional
        Builds a loop planner; default :func:`default_planner_factory`.

    Examples
    --------
    >>> occ = np.zeros((40, 60), bool)
    >>> class G:
    ...     occupied = occ; free = ~occ; resolution_m = 0.1
    ...     class origin: x_m = 0.0; y_m = 0.0; theta_rad = 0.0
    >>> maps = lambda m: G() if m == "lab" else None
    >>> core = NavigatorCore(maps, NavigatorParams(), np.random.default_rng(0))
    >>> scan = RobotScan(robot_id="r1", t_unix_s=0.0, map_id="lab",
    ...                  pose=Pose(x_m=0.5, y_m=2.0, theta_rad=0.0), angle_min_rad=0.0,
    ...                  angle_increment_rad=0.1, range_max_m=5.0, ranges_m=[])
    >>> _ = core.on_scan(scan, now_s=0.0)
    >>> out = core.on_goal(NavGoal(robot_id="r1", action="goal", goal=Pose(x_m=5.0, y_m=2.0, theta_rad=0.0),
    ...                            issued_unix_s=0.0), now_s=0.0)
    >>> [e.name for e in out.events]
    ['nav.goal_accepted']
    >>> out = core.tick(0.2)
    >>> [(p.status, p.seq, len(p.waypoints_xy_m) > 10) for p in out.paths]
    [('active', 0, True)]
    >>> core.tick(0.4).paths  # nothing changed: nothing to send
    []
    >>> core.on_goal(NavGoal(robot_id="r1", action="stop", issued_unix_s=0.5), now_s=0.5).paths[0].status
    'cancelled'
    """

    def __init__(self, maps: MapProvider, params: NavigatorParams, rng: np.random.Generator, *,
                 planner_factory: PlannerFactory = default_planner_factory) -> None:
        self.maps = maps
        self.params = params
        self.rng = rng
        self.planner_factory = planner_factory
        self.robots: dict[str, RobotNav] = {}
        self._planner_params = params.planner_params()

    # ---- inputs ------------------------------------------------------------------------------------------
    def robot(self, robot_id: str) -> RobotNav:
        """The robot's record (created on first use)."""
        r = self.robots.get(robot_id)
        if r is None:
            r = self.robots[robot_id] = RobotNav(robot_id)
        return r

    def on_scan(self, scan: RobotScan, now_s: float) -> TickOutput:
        """Store the latest scan (``now_s`` is the receive time on the caller's clock); a new ``map_id`` loads
        the map and restarts the planner of an active goal."""
        r = self.robot(scan.robot_id)
        out = TickOutput()
        if scan.map_id != r.map_id or (r.static_map is None and scan.map_id):
            r.map_id = scan.map_id
            r.static_map = self.maps(scan.map_id) if scan.map_id else None
            r.planner = None
            if r.static_map is None and r.goal is not None:
                out = out + self._event(r, now_s, "nav.map_unknown", Severity.WARNING,
                                        f"robot {r.robot_id}: map '{scan.map_id}' is unknown here",
                                        map_id=scan.map_id)
        r.scan = scan
        r.scan_rx_s = now_s
        return out

    def on_control(self, control: RobotControl) -> None:
        """Store the robot's local-planner state."""
        self.robot(control.robot_id).control = control

    def on_goal(self, goal: NavGoal, now_s: float) -> TickOutput:
        """A new goal (the path is reset, Alg. 9 lines 2-3) or a stop (a ``cancelled`` path is sent)."""
        r = self.robot(goal.robot_id)
        if goal.action == "stop":
            if r.goal is None and r.published_status in (None, "cancelled"):
                return TickOutput()  # nothing to cancel: a repeated stop stays quiet
            old = r.goal
            self._clear(r)
            path = self._path(r, np.zeros((0, 2)), "cancelled", now_s, goal=old, new_id=r.path_id is None)
            return TickOutput([path]) + self._event(r, now_s, "nav.cancelled", Severity.INFO,
                                                    f"robot {r.robot_id}: navigation stopped")
        if goal.goal is None or not all(math.isfinite(v) for v in
                                        (goal.goal.x_m, goal.goal.y_m, goal.goal.theta_rad)):
            return self._event(r, now_s, "nav.goal_rejected", Severity.WARNING,
                               f"robot {r.robot_id}: goal without a finite pose")
        self._clear(r)
        r.goal = goal
        r.path_id = uuid.uuid4().hex[:12]
        r.seq = -1
        return self._event(r, now_s, "nav.goal_accepted", Severity.INFO,
                           f"robot {r.robot_id}: goal ({goal.goal.x_m:.2f}, {goal.goal.y_m:.2f}) m "
                           f"with planner {goal.planner}", planner=goal.planner,
                           x_m=goal.goal.x_m, y_m=goal.goal.y_m, path_id=r.path_id)

    # ---- the loop ------------------------------------------------------------------------------------------
    def tick(self, now_s: float) -> TickOutput:
        """One loop for every robot with a goal; ``now_s`` on the same clock as the ``on_scan`` times."""
        out = TickOutput()
        for r in list(self.robots.values()):
            out = out + self._tick_robot(r, now_s)
        return out

    def _tick_robot(self, r: RobotNav, now_s: float) -> TickOutput:
        if r.goal is None or r.goal.goal is None:
            return TickOutput()
        if r.scan is None or now_s - r.scan_rx_s > self.params.scan_timeout_s:
            return TickOutput()  # no fresh view of the world: planning on it would be guessing
        if r.static_map is None:
            if r.published_status != "no_path":
                path = self._path(r, np.zeros((0, 2)), "no_path", now_s)
                return TickOutput([path]) + self._event(
                    r, now_s, "nav.no_path", Severity.WARNING,
                    f"robot {r.robot_id}: no map '{r.map_id}' to plan on", reason="map_unknown")
            return TickOutput()
        g = r.goal.goal
        if r.planner is None:
            r.planner = self.planner_factory(r.static_map, (g.x_m, g.y_m), r.goal.planner,
                                             self._planner_params, self._child_rng())
        pose = (r.scan.pose.x_m, r.scan.pose.y_m, r.scan.pose.theta_rad)
        people = (np.array([[p.x_m, p.y_m] for p in r.scan.people], dtype=np.float64)
                  if r.scan.people else None)
        loop = r.planner.step(scan_points_xy_m(r.scan), people, pose, now_s)
        r.last = loop
        r.loops += 1
        out = TickOutput()
        if loop.action is LoopAction.GOAL_REACHED:
            goal = r.goal
            path = self._path(r, loop.path_xy_m, "reached", now_s, chi=None)
            self._clear(r)
            return TickOutput([path]) + self._event(r, now_s, "nav.goal_reached", Severity.INFO,
                                                    f"robot {r.robot_id}: goal reached",
                                                    x_m=goal.goal.x_m if goal.goal else None,
                                                    y_m=goal.goal.y_m if goal.goal else None)
        chi = None if math.isnan(loop.chi) else float(loop.chi)
        if loop.action is LoopAction.FAILED:
            partial = loop.path_or_partial_xy_m
            if not r.failing or not paths_equivalent(r.published_xy_m, partial):
                out = out + TickOutput([self._path(r, partial, "no_path", now_s, chi=chi)])
            if not r.failing:
                r.failing = True
                out = out + self._event(r, now_s, "nav.no_path", Severity.WARNING,
                                        f"robot {r.robot_id}: no valid path ({loop.result.message}); "
                                        f"{len(partial)} valid states kept, retrying every loop",
                                        reason=loop.result.status.value, partial_states=len(partial))
            return out
        replanned = loop.action is LoopAction.REPLAN
        if r.failing:
            r.failing = False
            out = out + self._event(r, now_s, "nav.path_recovered", Severity.INFO,
                                    f"robot {r.robot_id}: a valid path again ({loop.action.value})")
        elif not r.has_path:
            out = out + self._event(r, now_s, "nav.path_found", Severity.INFO,
                                    f"robot {r.robot_id}: path of {loop.result.length_m:.1f} m "
                                    f"({loop.result.solve_time_s * 1e3:.0f} ms)",
                                    length_m=loop.result.length_m, planner=loop.result.planner)
        elif replanned:
            r.replans += 1
        r.has_path = True
        changed = (r.published_status != "active"
                   or not paths_equivalent(r.published_xy_m, loop.path_xy_m))
        if changed or now_s - r.published_s >= self.params.republish_s:
            out = out + TickOutput([self._path(r, loop.path_xy_m, "active", now_s, chi=chi,
                                               replanned=replanned)])
        if r.replans > r.replans_reported and now_s - r.replan_event_s >= self.params.replan_event_every_s:
            n = r.replans - r.replans_reported
            r.replans_reported = r.replans
            r.replan_event_s = now_s
            out = out + self._event(r, now_s, "nav.replanned", Severity.INFO,
                                    f"robot {r.robot_id}: replanned from scratch {n} time(s) "
                                    f"(chi {chi if chi is not None else float('nan'):.2f})",
                                    count=n, total=r.replans)
        return out

    # ---- helpers -------------------------------------------------------------------------------------------
    def _child_rng(self) -> np.random.Generator:
        return np.random.default_rng(int(self.rng.integers(0, 2**63 - 1)))

    def _clear(self, r: RobotNav) -> None:
        r.goal = None
        r.planner = None
        r.failing = False
        r.has_path = False
        r.replans = r.replans_reported = 0
        r.replan_event_s = -math.inf

    def _path(self, r: RobotNav, xy: NDArray[Any], status: str, now_s: float, *, chi: float | None = None,
              replanned: bool = False, goal: NavGoal | None = None, new_id: bool = False) -> RobotPath:
        g = goal if goal is not None else r.goal
        if r.path_id is None or new_id:
            r.path_id = uuid.uuid4().hex[:12]
            r.seq = -1
        r.seq += 1
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        pose = (g.goal if g is not None and g.goal is not None else
                (r.scan.pose if r.scan is not None else Pose(x_m=0.0, y_m=0.0, theta_rad=0.0)))
        msg = RobotPath(robot_id=r.robot_id, path_id=r.path_id, seq=r.seq, t_unix_s=float(now_s), goal=pose,
                        waypoints_xy_m=[(float(x), float(y)) for x, y in pts],
                        status=status,  # type: ignore[arg-type]
                        planner=getattr(r.last.result, "planner", "") if r.last is not None else "",
                        invalid_ratio=chi, replanned=replanned)
        r.published_xy_m = pts.copy()
        r.published_status = status
        r.published_s = now_s
        return msg

    @staticmethod
    def _event(r: RobotNav, now_s: float, name: str, severity: Severity, message: str,
               **data: Any) -> TickOutput:
        return TickOutput(events=[Event(source_kind="cloud", source_id=r.robot_id, t_unix_s=float(now_s),
                                        name=name, severity=severity, message=message,
                                        data={"robot_id": r.robot_id, "path_id": r.path_id, **data})])
