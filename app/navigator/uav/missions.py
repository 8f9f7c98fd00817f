"""A mission's Navigation Manager (thesis §2.2.2): the risk map of its operational area (a risk-map job,
cached by content), the offline plan (a plan job: riskRRT^X by default), the flight path (the Dubins-smoothed
path reduced to waypoints), the MAVLink mission, and the in-flight replan (a repair job of the plan on the
new map version, from the vehicle's position).

Jobs run on the workers (OMPL holds the GIL); this module submits them and reads their results, it never
waits for one. The Coordination Manager (:mod:`app.coordinator.service`) calls it at each tick of a mission.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.navigator.jobs import PLAN_TASK, JobKind, JobQueue, JobState, revive_stale
from app.navigator.maps.jobs import submit_riskmap_job
from app.navigator.uav.files import PlanFiles
from app.navigator.uav.jobs import enqueue_plan, enqueue_repair
from app.navigator.uav.mission_items import mission_items, updated_mission, waypoints_of_dubins
from app.navigator.uav.requests import PlanCreate, RepairCreate
from app.settings import Settings
from app.store import Store
from app.store.plans import PlanStore
from app.store.riskmaps import RiskJobStore

__all__ = [
    "JobView",
    "flight_path",
    "mission_for_path",
    "plan_job",
    "repair_job",
    "revive_plan_if_stale",
    "revive_riskmap_if_stale",
    "riskmap_body",
    "riskmap_job",
    "submit_plan",
    "submit_repair",
    "submit_riskmap",
    "updated_mission_for",
]


@dataclass(frozen=True)
class JobView:
    """What a mission needs of a job: its state, and its result or error when it ended."""

    job_id: str
    state: str
    result: dict[str, Any] | None = None
    error: dict[str, Any] | None = None

    @property
    def done(self) -> bool:
        return self.state in (JobState.SUCCEEDED.value, JobState.FAILED.value)


# ----------------------------------------------------------------------------------- the risk map
def riskmap_body(bbox_lonlat: tuple[float, float, float, float], *, aircraft: str, altitude_m: float,
                 settings: Settings, label: str = "") -> dict[str, Any]:
    """The body of the risk-map job of an operational area (``POST /api/v1/riskmaps`` accepts the same)."""
    return {
        "area": {"bbox": [float(v) for v in bbox_lonlat]},
        "cell_size_m": settings.missions.cell_size_m,
        "sources": settings.missions.map_sources,
        "aircraft": aircraft,
        "altitude_m": {"mean": float(altitude_m), "std": 5.0},
        "params": {"n_samples": 100_000, "seed": 0},
        "label": label[:120],
    }


def submit_riskmap(store: Store, settings: Settings, queue: JobQueue, body: dict[str, Any]) -> str:
    """Submit (or find, by content) the risk-map job of ``body``; its id. Raises the Map Manager's
    :class:`~app.navigator.maps.exceptions.InvalidJobRequest` for a request it refuses, or what the queue
    raises (nothing is left recorded then)."""
    return submit_riskmap_job(store, settings, queue, body).job_id


def riskmap_job(store: Store, job_id: str) -> JobView | None:
    """The risk-map job (its result is the map version id, which is the job id)."""
    j = RiskJobStore(store).get(job_id)
    if j is None:
        return None
    return JobView(job_id, j.state.value, {"version": job_id} if j.state is JobState.SUCCEEDED else None,
                   j.error)


def newer_versions(store: Store, version_id: str) -> list[str]:
    """Map versions made from ``version_id`` (a population update, §4.3.2) that are ready, newest first."""
    from app.navigator.jobs import JobKind
    from app.store.jobs import JobStore

    jobs = JobStore(store).list_jobs(JobKind.RISKMAP, 20, parent_id=version_id)
    return [j.job_id for j in jobs if j.state is JobState.SUCCEEDED]


# ----------------------------------------------------------------------------------- the plan
def submit_plan(store: Store, queue: JobQueue, request: PlanCreate, *, owner: str) -> str:
    """Record and enqueue a plan job; its id (nothing recorded if the queue refuses it: it raises)."""
    return enqueue_plan(store, queue, request, owner=owner).plan_id


def revive_riskmap_if_stale(store: Store, queue: JobQueue, job_id: str, limit_s: float) -> None:
    """Send the area's risk-map job again if its worker stopped beating or nobody took it (as the risk-map
    routes do when they look at a job)."""
    from app.navigator.maps.jobs import revive_if_stale

    jobs = RiskJobStore(store)
    job = jobs.get(job_id)
    if job is not None:
        revive_if_stale(jobs, queue, job, limit_s)


def revive_plan_if_stale(store: Store, queue: JobQueue, plan_id: str, limit_s: float) -> None:
    """Send a mission's plan job again if its worker stopped beating (killed) or nobody took it for
    ``limit_s`` seconds: the plan job is idempotent (same seed, result written last)."""
    import time

    from app.store.jobs import JobStore

    jobs = JobStore(store)
    job = jobs.get(JobKind.PLAN, plan_id)
    if job is not None:
        revive_stale(lambda change: jobs.update(JobKind.PLAN, plan_id, change), queue, PLAN_TASK, job,
                     limit_s, time.time())


def plan_job(store: Store, settings: Settings, plan_id: str) -> JobView | None:
    """The plan job, with its public result (``result.json``) once it succeeded."""
    row = PlanStore(store).get_plan(plan_id)
    if row is None:
        return None
    result = None
    files = PlanFiles(settings.data_dir, plan_id)
    if row.status in (JobState.SUCCEEDED.value, JobState.FAILED.value) and files.exists("result.json"):
        result = dict(files.read_json("result.json"))
    return JobView(plan_id, row.status, result, row.error)


def submit_repair(store: Store, queue: JobQueue, plan_id: str, *, map_version: str,
                  position: tuple[float, float], deadline_s: float,
                  avoid: list[dict[str, Any]] | None = None) -> str:
    """Record and enqueue a repair of ``plan_id`` on ``map_version`` from ``position`` (lat, lon); its id.

    Raises ``LookupError`` if the plan keeps no repair state.
    """
    row = PlanStore(store).get_plan(plan_id)
    if row is None or row.state_revision is None:
        raise LookupError(f"plan {plan_id} keeps no repair state")
    req = RepairCreate.model_validate({"map_version": map_version,
                                       "position": {"lat_deg": position[0], "lon_deg": position[1]},
                                       "deadline_s": deadline_s, "avoid": avoid or []})
    return enqueue_repair(store, queue, plan_id, req, row.state_revision).repair_id


def repair_job(store: Store, settings: Settings, plan_id: str, repair_id: str) -> JobView | None:
    """The repair job, with its public result once it ended."""
    row = PlanStore(store).get_repair(repair_id)
    if row is None:
        return None
    result = None
    files = PlanFiles(settings.data_dir, plan_id)
    rel = f"repairs/{repair_id}.json"
    if row.status in (JobState.SUCCEEDED.value, JobState.FAILED.value) and files.exists(rel):
        result = dict(files.read_json(rel))
    return JobView(repair_id, row.status, result, row.error)


# ----------------------------------------------------------------------------------- path and mission
def _local(points_latlon: np.ndarray) -> tuple[np.ndarray, Any]:
    """Equirectangular metres about the first point, and the inverse (error < 0.1 % over 20 km)."""
    lat0, lon0 = float(points_latlon[0, 0]), float(points_latlon[0, 1])
    r = 6_371_008.8
    kx = math.radians(1.0) * r * math.cos(math.radians(lat0))
    ky = math.radians(1.0) * r
    xy = np.column_stack([(points_latlon[:, 1] - lon0) * kx, (points_latlon[:, 0] - lat0) * ky])

    def to_wgs84(q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64)
        return np.column_stack([lat0 + q[:, 1] / ky, lon0 + q[:, 0] / kx])

    return xy, to_wgs84


def flight_path(result: dict[str, Any], *, max_error_m: float = 2.0) -> tuple[list[tuple[float, float]], str]:
    """The path to fly from a plan's or repair's public result: the Dubins-smoothed path (§4.3.3) reduced
    to the fewest waypoints within ``max_error_m`` of it when the smoothing is clear of forbidden cells,
    else the planner's waypoints. Returns ``([(lat, lon), ...], "dubins" | "waypoints")``."""
    feats = (result.get("path") or {}).get("features") or []
    raw: list[tuple[float, float]] = []
    dubins: list[tuple[float, float]] = []
    for f in feats:
        coords = f.get("geometry", {}).get("coordinates") or []
        kind = str(f.get("properties", {}).get("kind", ""))
        if f.get("geometry", {}).get("type") != "LineString":
            continue
        pts = [(float(c[1]), float(c[0])) for c in coords]
        if kind.endswith("_dubins"):
            dubins = pts
        else:
            raw = pts
    if dubins and (result.get("dubins") or {}).get("clear") and len(dubins) >= 2 \
            and _polyline_m(dubins) <= DUBINS_MAX_STRETCH * max(_polyline_m(raw), 1.0):
        arr = np.asarray(dubins, dtype=np.float64)
        xy, inv = _local(arr)
        poses = np.column_stack([xy, np.zeros(len(xy))])
        path = waypoints_of_dubins(poses, inv, max_error_m=max_error_m)
        path[0], path[-1] = raw[0] if raw else path[0], raw[-1] if raw else path[-1]
        return [(float(a), float(b)) for a, b in path], "dubins"
    return raw, "waypoints"


#: the smoothed path is flown only if it is at most this much longer than the planner's (else it loops:
#: a turn radius too large for a jagged grid path makes circles)
DUBINS_MAX_STRETCH = 1.2


def _polyline_m(path: list[tuple[float, float]]) -> float:
    if len(path) < 2:
        return 0.0
    xy, _ = _local(np.asarray(path, dtype=np.float64))
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def mission_for_path(path: list[tuple[float, float]], *, altitude_m: float,
                     cruise_speed_mps: float) -> list[dict[str, Any]]:
    """The MAVLink mission (take-off, speed, waypoints, land) of a path."""
    return mission_items(path, altitude_m=altitude_m, cruise_speed_mps=cruise_speed_mps)


def updated_mission_for(remaining: list[tuple[float, float]], *, altitude_m: float,
                        cruise_speed_mps: float) -> tuple[list[dict[str, Any]], int]:
    """The mission uploaded in flight from the vehicle's position, and the item to continue from."""
    return updated_mission(remaining, altitude_m=altitude_m, cruise_speed_mps=cruise_speed_mps)
