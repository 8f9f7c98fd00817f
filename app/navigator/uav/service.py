"""The plan service's domain logic: resolve a request against a stored risk map, run the planner, keep the
repair state, repair on a new map version, and turn results into public JSON (GeoJSON path, metrics, risk
profile). No web framework, no Celery, no database here: adapters (route, task, CLI) call these functions.

Frames: requests are WGS84; the stored map's :class:`~app.navigation.frame.GridFrame`
(:attr:`MapGeometry.frame <app.riskmap.geometry.MapGeometry.frame>`) converts them to cells (row 0 north).
Results go back to WGS84 through the same grid in the planning contract's local frame
(:attr:`MapGeometry.planning_frame <app.riskmap.geometry.MapGeometry.planning_frame>`, origin at the
south-west corner), given to the problem as ``to_wgs84``.
"""

from __future__ import annotations

import hashlib
import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from app.navigation import (
    GridPathState,
    InvalidParameter,
    NavigationError,
    PlannerRegistry,
    PlanningProblem,
    PlanResult,
    UnknownPlanner,
    borderland_repair,
    failure_result,
    risk_cost_grid,
)
from app.navigation.contract import ParamValue
from app.navigation.rrt_planners import replan_online
from app.navigator.uav.exceptions import (
    EndpointOutsideMap,
    ForbiddenEndpoint,
    NotRepairable,
    ParameterOutOfRange,
    PlanRequestInvalid,
    UnknownMapVersion,
    UnknownPlannerName,
)
from app.navigator.uav.maps import MapRepository, elos_of
from app.navigator.uav.requests import Avoid, LatLon, PlanCreate, RepairCreate
from app.riskmap.geometry import MapGeometry

__all__ = [
    "PlanOutcome",
    "PreparedRepair",
    "RepairOutcome",
    "RepairState",
    "ResolvedPlan",
    "avoid_mask",
    "execute_plan",
    "execute_repair",
    "load_map",
    "locate",
    "plan_seed",
    "prepare_repair",
    "resolve_plan",
    "result_public",
    "validate_planner",
]

#: how far (cells) the vehicle may be from the kept path for a Borderland repair
OFF_PATH_TOLERANCE_CELLS = 3.0


# --------------------------------------------------------------------------------------------- helpers
def plan_seed(plan_id: str) -> int:
    """Deterministic seed of a plan id (the same plan re-run by a redelivered task gives the same result).

    >>> plan_seed("abc") == plan_seed("abc"), 0 <= plan_seed("abc") < 2**32
    (True, True)
    """
    return int.from_bytes(hashlib.sha256(plan_id.encode()).digest()[:4], "big")


def locate_float(geometry: MapGeometry, pos: LatLon) -> tuple[float, float]:
    """Continuous ``(row, col)`` of a WGS84 position (cell centres at integers).

    >>> locate_float(MapGeometry(10, 10, 10.0, 45.0, 7.0), LatLon(lat_deg=45.0, lon_deg=7.0))
    (4.5, 4.5)
    """
    r, c = geometry.frame.wgs84_to_cell_float(pos.lat_deg, pos.lon_deg)
    return float(r), float(c)


def locate(geometry: MapGeometry, pos: LatLon, which: str) -> tuple[int, int]:
    """Cell ``(row, col)`` holding ``pos``; :class:`EndpointOutsideMap` naming ``which`` if none does.

    >>> g = MapGeometry(10, 10, 10.0, 45.0, 7.0)
    >>> locate(g, LatLon(lat_deg=45.0, lon_deg=7.0), "start")
    (5, 5)
    """
    r, c = geometry.frame.wgs84_to_cell(pos.lat_deg, pos.lon_deg)
    cell = (int(r), int(c))
    if not bool(geometry.frame.contains_cell(*cell)):
        raise EndpointOutsideMap(which, pos.lat_deg, pos.lon_deg, cell, geometry.shape)
    return cell


def avoid_mask(geometry: MapGeometry, avoid: list[Avoid]) -> NDArray[np.bool_]:
    """Cells (row 0 north) whose centre lies within ``radius_m`` of an :class:`Avoid` polyline.

    >>> g = MapGeometry(10, 10, 10.0, 45.0, 7.0)
    >>> lat, lon = g.cell_to_wgs84(5, 5)
    >>> int(avoid_mask(g, [Avoid(path=[(float(lat), float(lon))], radius_m=10.5)]).sum())  # centre + 4
    5
    >>> int(avoid_mask(g, []).sum())
    0
    """
    rows, cols = geometry.shape
    mask = np.zeros((rows, cols), dtype=bool)
    if not avoid:
        return mask
    rr, cc = np.mgrid[0:rows, 0:cols]
    centres = np.column_stack([rr.ravel(), cc.ravel()]).astype(np.float64)
    for a in avoid:
        pts = np.asarray(a.path, dtype=np.float64)
        r, c = geometry.frame.wgs84_to_cell_float(pts[:, 0], pts[:, 1])
        poly = np.column_stack([np.asarray(r, dtype=np.float64), np.asarray(c, dtype=np.float64)])
        radius = a.radius_m / geometry.cell_size_m
        if len(poly) == 1:
            poly = np.vstack([poly, poly])
        best = np.full(len(centres), np.inf)
        for p0, p1 in itertools.pairwise(poly):
            d = p1 - p0
            L2 = float(d @ d)
            t = np.zeros(len(centres)) if L2 == 0.0 else np.clip(((centres - p0) @ d) / L2, 0.0, 1.0)
            q = p0 + t[:, None] * d
            best = np.minimum(best, np.hypot(*(centres - q).T))
        mask |= (best <= radius).reshape(rows, cols)
    return mask


def _with_avoid(problem: PlanningProblem, geometry: MapGeometry, avoid: list[Avoid]) -> PlanningProblem:
    if not avoid:
        return problem
    risk = np.array(problem.risk_per_h, dtype=np.float64, copy=True)
    risk[avoid_mask(geometry, avoid)] = -1.0
    return replace(problem, risk_per_h=risk)


def _check_flyable(
    problem: PlanningProblem, rc: NDArray[np.float64], cell: tuple[int, int], which: str
) -> None:
    if rc[cell] >= 1.0:
        raise ForbiddenEndpoint(which, cell, float(problem.risk_per_h[cell]))


def load_map(repo: MapRepository, version_id: str, field: str = "map_version") -> Any:
    """The stored map or :class:`UnknownMapVersion` naming ``field``."""
    try:
        return repo.load(version_id)
    except (KeyError, FileNotFoundError):
        raise UnknownMapVersion(version_id, field) from None


def validate_planner(
    registry: PlannerRegistry, name: str, params: Mapping[str, Any]
) -> dict[str, ParamValue]:
    """Registry validation, with the failures renamed to request fields (``planner``, ``params.<name>``)."""
    try:
        return registry.validate(name, params)
    except UnknownPlanner:
        raise UnknownPlannerName(name, registry.names()) from None
    except InvalidParameter as e:
        raise ParameterOutOfRange(f"params.{e.name}", e.reason) from None


def _problem(stored: Any, start: tuple[int, int], goal: tuple[int, int], *, cruise_speed_mps: float,
             turn_radius_m: float | None, elos_per_h: float) -> PlanningProblem:
    geo: MapGeometry = stored.geometry
    return PlanningProblem(
        np.asarray(stored.total_per_h, dtype=np.float64), geo.cell_size_m, start, goal,
        cruise_speed_mps=cruise_speed_mps, turn_radius_m=turn_radius_m, elos_per_h=elos_per_h,
        map_version=str(stored.version_id), to_wgs84=geo.planning_frame.local_xy_to_wgs84,
    )


# --------------------------------------------------------------------------------------------- planning
@dataclass(frozen=True, eq=False)
class ResolvedPlan:
    """A request checked against its map and the registry: ready to run."""

    problem: PlanningProblem
    geometry: MapGeometry
    planner: str
    params: dict[str, ParamValue]
    randomised: bool
    seed: int
    altitude_m: float
    deadline_s: float


def resolve_plan(
    req: PlanCreate, repo: MapRepository, registry: PlannerRegistry, *, seed: int
) -> ResolvedPlan:
    """Check a request in the order a user fixes it: map version, planner, parameters, start, goal.

    Raises :class:`UnknownMapVersion`, :class:`UnknownPlannerName`, :class:`ParameterOutOfRange`,
    :class:`EndpointOutsideMap` or :class:`ForbiddenEndpoint` (``which`` = ``start`` / ``goal``).
    """
    stored = load_map(repo, req.map_version)
    params = validate_planner(registry, req.planner, req.params)
    geo: MapGeometry = stored.geometry
    start = locate(geo, req.start, "start")
    goal = locate(geo, req.goal, "goal")
    elos = req.elos_per_h if req.elos_per_h is not None else elos_of(stored)
    problem = _problem(stored, start, goal, cruise_speed_mps=req.cruise_speed_mps,
                       turn_radius_m=req.turn_radius_m, elos_per_h=elos)
    problem = _with_avoid(problem, geo, req.avoid)
    rc = risk_cost_grid(problem)
    _check_flyable(problem, rc, start, "start")
    _check_flyable(problem, rc, goal, "goal")
    seed_ = req.seed if req.seed is not None else seed
    return ResolvedPlan(problem, geo, req.planner, params, registry.info(req.planner).randomised, seed_,
                        req.altitude_m, req.deadline_s)


@dataclass(frozen=True, eq=False)
class RepairState:
    """What a later repair needs, kept between requests (persisted by :mod:`app.navigator.uav.files`).

    ``kind`` is ``"borderland"`` (``grid`` holds Borderland's :class:`GridPathState`) or ``"tree"``
    (``tree`` holds the riskRRT^X / dynamic RRT* tree). ``problem`` is the problem of the last plan or
    repair (its map, goal, aircraft data), ``waypoints_cells`` the path then flown.
    """

    kind: Literal["borderland", "tree"]
    planner: str
    params: dict[str, ParamValue]
    problem: PlanningProblem
    geometry: MapGeometry
    waypoints_cells: NDArray[np.float64]
    grid: GridPathState | None = None
    tree: Any = None
    seed: int = 0


@dataclass(frozen=True, eq=False)
class PlanOutcome:
    """A finished plan: the result and, if the planner keeps one, the repair state."""

    result: PlanResult
    state: RepairState | None


def _make_state(resolved: ResolvedPlan, registry: PlannerRegistry, result: PlanResult) -> RepairState | None:
    """The state a later repair needs, by the planner's registered repair capability
    (:attr:`~app.navigation.registry.PlannerInfo.repair`); None if it has none or the plan failed."""
    if not result.ok:
        return None
    planner, params, problem = resolved.planner, resolved.params, resolved.problem
    geometry, seed = resolved.geometry, resolved.seed
    repair = registry.info(planner).repair
    tree = result.extras.get("tree")
    if repair == "online" and tree is not None:
        return RepairState("tree", planner, params, problem, geometry, result.waypoints_cells,
                           tree=tree, seed=seed)
    if repair == "borderland" and result.grid_path is not None and len(result.grid_path):
        k_param = params.get("k")  # riskA*'s heuristic weight; A* and RA* have none: Borderland's default
        k = 0.75 if k_param is None else float(k_param)
        gs = GridPathState(problem, risk_cost_grid(problem), np.asarray(result.grid_path), k)
        return RepairState("borderland", planner, params, problem, geometry, result.waypoints_cells,
                           grid=gs, seed=seed)
    return None


def execute_plan(resolved: ResolvedPlan, registry: PlannerRegistry) -> PlanOutcome:
    """Run the planner (randomised ones with ``default_rng(seed)``) and build the repair state."""
    rng = np.random.default_rng(resolved.seed) if resolved.randomised else None
    planner = registry.make(resolved.planner, rng=rng, **resolved.params)
    result = planner.plan(resolved.problem, resolved.deadline_s)
    state = _make_state(resolved, registry, result)
    return PlanOutcome(result, state)


# --------------------------------------------------------------------------------------------- repair
@dataclass(frozen=True, eq=False)
class RepairOutcome:
    """A finished repair: the repaired result, the next state (None on failure), the from-scratch result."""

    result: PlanResult
    state: RepairState | None
    from_scratch: PlanResult | None = None
    report: dict[str, Any] = field(default_factory=dict)


def _same_grid(a: MapGeometry, b: MapGeometry) -> bool:
    return a.shape == b.shape and math.isclose(a.cell_size_m, b.cell_size_m) and math.isclose(
        a.anchor_lat_deg, b.anchor_lat_deg, abs_tol=1e-9) and math.isclose(
        a.anchor_lon_deg, b.anchor_lon_deg, abs_tol=1e-9)


def _point_polyline_distance(p: NDArray[np.float64], poly: NDArray[np.float64]) -> float:
    if len(poly) == 1:
        return float(np.hypot(*(p - poly[0])))
    a, b = poly[:-1], poly[1:]
    d = b - a
    L2 = np.maximum((d * d).sum(axis=1), 1e-300)
    t = np.clip(((p - a) * d).sum(axis=1) / L2, 0.0, 1.0)
    q = a + t[:, None] * d
    return float(np.hypot(q[:, 0] - p[0], q[:, 1] - p[1]).min())


@dataclass(frozen=True, eq=False)
class PreparedRepair:
    """A repair request checked against the kept state and the new map."""

    stored: Any
    cell: tuple[int, int]
    problem: PlanningProblem
    rc_new: NDArray[np.float64]
    path_index: int | None


def prepare_repair(state: RepairState, req: RepairCreate, repo: MapRepository) -> PreparedRepair:
    """Check a repair request (cheap: no planning); raises the errors listed in :func:`execute_repair`."""
    stored = load_map(repo, req.map_version)
    if not _same_grid(stored.geometry, state.geometry):
        raise PlanRequestInvalid("map_version", f"map '{req.map_version}' has another grid "
                                 f"({stored.geometry.shape}) than the plan's map ({state.geometry.shape})",
                                 cause="map_grid_mismatch")
    geo = state.geometry
    cell = locate(geo, req.position, "position")
    new_problem = replace(state.problem, risk_per_h=np.asarray(stored.total_per_h, dtype=np.float64),
                          map_version=str(stored.version_id))
    new_problem = _with_avoid(new_problem, geo, req.avoid)
    rc_new = risk_cost_grid(new_problem)
    _check_flyable(new_problem, rc_new, cell, "position")
    idx = None
    if state.kind == "borderland":
        rf = np.array(locate_float(geo, req.position))
        off = _point_polyline_distance(rf, np.asarray(state.waypoints_cells, dtype=np.float64))
        if off > OFF_PATH_TOLERANCE_CELLS:
            raise PlanRequestInvalid(
                "position", f"position is {off * geo.cell_size_m:.0f} m off the kept path (tolerance "
                f"{OFF_PATH_TOLERANCE_CELLS * geo.cell_size_m:.0f} m): plan anew", cause="position_off_path")
        if state.grid is not None:
            idx = int(np.argmin(np.hypot(*(state.grid.cells - np.array(cell)).T)))
    return PreparedRepair(stored, cell, new_problem, rc_new, idx)


def execute_repair(
    state: RepairState, req: RepairCreate, repo: MapRepository, registry: PlannerRegistry,
) -> RepairOutcome:
    """Repair the kept plan on the map ``req.map_version`` from ``req.position`` (Borderland or online).

    Raises :class:`UnknownMapVersion`, :class:`PlanRequestInvalid` (other grid, position off the kept
    path), :class:`EndpointOutsideMap` / :class:`ForbiddenEndpoint` (``which="position"``). A goal cut off
    or forbidden on the new map is a failed result (status ``no_path`` / ``goal_blocked``), not an error.
    """
    prep = prepare_repair(state, req, repo)
    stored, cell, new_problem, rc_new = prep.stored, prep.cell, prep.problem, prep.rc_new
    geo = state.geometry
    report: dict[str, Any] = {"method": "borderland" if state.kind == "borderland" else "online",
                              "base_map_version": state.problem.map_version}
    result: PlanResult
    new_state: RepairState | None = None
    if state.kind == "borderland":
        gs = state.grid
        if gs is None or prep.path_index is None:
            raise NotRepairable("the kept Borderland state has no path")
        idx = prep.path_index
        report["joined_path_at_cell"] = [int(v) for v in gs.cells[idx]]
        try:
            out = borderland_repair(gs, new_problem.risk_per_h, idx, map_version=str(stored.version_id),
                                    deadline_s=req.deadline_s, rc_new=rc_new)
        except NavigationError as e:
            result = failure_result(new_problem.with_endpoints(cell, new_problem.goal_cell), e,
                                    planner="borderland", params={"k": gs.k}, solve_time_s=0.0)
        else:
            result = out.result
            report.update(cases=list(out.report.cases), kept_old=list(out.report.kept_old))
            new_state = replace(state, problem=out.state.problem, grid=out.state,
                                waypoints_cells=result.waypoints_cells)
    else:
        pos_f = locate_float(geo, req.position)
        prob = new_problem.with_endpoints(cell, new_problem.goal_cell)
        result = replan_online(state.tree, prob, pos_f, planner=state.planner,
                               params={"objective": state.params.get("objective", "risk_cost")})
        if result.ok:
            new_state = replace(state, problem=prob, waypoints_cells=result.waypoints_cells)
    scratch = None
    if req.compare_from_scratch:
        scratch = _from_scratch(state, new_problem.with_endpoints(cell, new_problem.goal_cell), registry,
                                req.deadline_s)
    return RepairOutcome(result, new_state, scratch, report)


def _from_scratch(state: RepairState, problem: PlanningProblem, registry: PlannerRegistry,
                  deadline_s: float) -> PlanResult:
    """The same planner, same parameters and seed, run anew on the new map from the current position."""
    info = registry.info(state.planner)
    rng = np.random.default_rng(state.seed) if info.randomised else None
    planner = registry.make(state.planner, rng=rng, **state.params)
    return planner.plan(problem, deadline_s)


# --------------------------------------------------------------------------------------------- public JSON
def _num(v: Any) -> Any:
    if isinstance(v, bool | np.bool_):
        return bool(v)
    if isinstance(v, int | np.integer):
        return int(v)
    if isinstance(v, float | np.floating):
        f = float(v)
        return f if math.isfinite(f) else None
    return v


def _floats(a: NDArray[Any] | None) -> list[float | None]:
    if a is None:
        return []
    return [_num(x) for x in np.asarray(a, dtype=np.float64).ravel()]


def result_public(result: PlanResult, *, altitude_m: float, kind: str,
                  elos_per_h: float, extra: Mapping[str, Any] | None = None,
                  to_wgs84: Any = None) -> dict[str, Any]:
    """JSON of a result: status, GeoJSON path (lon, lat, altitude), metrics, risk profile.

    NaN metrics (failed results) become ``null``.
    """
    wgs = result.waypoints_wgs84
    coords = [] if wgs is None else [[float(lon), float(lat), float(altitude_m)] for lat, lon in wgs]
    props = {"kind": kind, "planner": result.planner, "map_version": result.map_version,
             "status": result.status.value}
    features: list[dict[str, Any]] = []
    if len(coords) >= 2:
        features.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": coords},
                         "properties": props})
    elif len(coords) == 1:
        features.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": coords[0]},
                         "properties": props})
    dub = result.extras.get("dubins")
    dubins = None
    if dub is not None:
        dubins = {"length_m": _num(result.extras.get("dubins_length_m")),
                  "clear": bool(result.extras.get("dubins_clear"))}
        if to_wgs84 is not None and len(dub.poses):
            ll = np.asarray(to_wgs84(np.asarray(dub.poses)[:, :2]))
            step = max(1, len(ll) // 500)
            line = [[float(lon), float(lat), float(altitude_m)] for lat, lon in ll[::step]]
            features.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": line},
                             "properties": {**props, "kind": f"{kind}_dubins"}})
    metrics = {
        "length_m": _num(result.length_m),
        "flight_time_s": _num(result.flight_time_s),
        "expected_casualties": _num(result.expected_casualties),
        "mean_risk_per_h": _num(result.mean_risk_per_h),
        "max_risk_per_h": _num(result.max_risk_per_h),
        "elos_per_h": float(elos_per_h),
        "elos_compliant": bool(result.elos_compliant),
        "cost": _num(result.cost),
        "mean_risk_cost": _num(result.mean_risk_cost),
        "solve_time_s": _num(result.solve_time_s),
        "nodes": int(result.nodes),
        "waypoints": len(coords),
    }
    rp = result.risk_profile
    profile = None if rp is None else {
        "distance_m": _floats(rp.distance_m), "length_m": _floats(rp.length_m),
        "risk_per_h": _floats(rp.risk_per_h), "risk_cost": _floats(rp.risk_cost),
    }
    out: dict[str, Any] = {
        "kind": kind,
        "status": result.status.value,
        "ok": result.ok,
        "message": result.message,
        "planner": result.planner,
        "params": {k: _num(v) for k, v in result.params.items() if k != "deadline_s"},
        "map_version": result.map_version,
        "altitude_m": float(altitude_m),
        "path": {"type": "FeatureCollection", "features": features},
        "waypoints_cells": [[float(r), float(c)] for r, c in result.waypoints_cells],
        "metrics": metrics,
        "risk_profile": profile,
        "dubins": dubins,
    }
    if extra:
        out.update(extra)
    return out
