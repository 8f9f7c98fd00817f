"""The two jobs of the plan service, shared by the Celery tasks and the CLI: plan and repair.

Each job is idempotent: its public JSON is written last (atomically) under a deterministic key, and a
second run with the same ids returns what the first one wrote. Randomised planners take their seed from
the plan id (or the request), so a redelivered job recomputes the same path.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from app.navigation import PlannerRegistry, PlanResult, default_registry
from app.navigator.uav.files import PlanFiles, check_id
from app.navigator.uav.maps import MapRepository, open_map_repository
from app.navigator.uav.qgc import export_plan
from app.navigator.uav.requests import PlanCreate, RepairCreate
from app.navigator.uav.service import (
    execute_plan,
    execute_repair,
    plan_seed,
    resolve_plan,
    result_public,
)

__all__ = ["OFFLINE_REVISION", "mission_plan_text", "run_plan_job", "run_repair_job"]

#: state revision of the offline plan (repairs use their repair id)
OFFLINE_REVISION = "0"


def mission_plan_text(result: PlanResult, altitude_m: float) -> str | None:
    """The ``.plan`` text of a successful result (None if it has no WGS84 waypoints)."""
    if not result.ok or result.waypoints_wgs84 is None or not len(result.waypoints_wgs84):
        return None
    problem_speed = result.length_m / result.flight_time_s if result.flight_time_s else 10.0
    doc = export_plan([tuple(p) for p in result.waypoints_wgs84], altitude_m=altitude_m,
                      cruise_speed_mps=problem_speed)
    return json.dumps(doc, indent=2)


def run_plan_job(
    plan_id: str, request: PlanCreate | dict[str, Any], data_dir: Path, *,
    repo: MapRepository | None = None, registry: PlannerRegistry | None = None,
) -> dict[str, Any]:
    """Plan ``plan_id``: write ``result.json``, ``mission.plan`` and the repair state (revision "0").

    Raises the request errors of :func:`app.navigator.uav.service.resolve_plan` (the map may have gone since
    the API checked it).
    """
    files = PlanFiles(data_dir, check_id(plan_id))
    if files.exists("result.json"):
        return dict(files.read_json("result.json"))
    req = request if isinstance(request, PlanCreate) else PlanCreate.model_validate(request)
    repo = repo if repo is not None else open_map_repository(data_dir)
    registry = registry if registry is not None else default_registry()
    resolved = resolve_plan(req, repo, registry, seed=plan_seed(plan_id))
    outcome = execute_plan(resolved, registry)
    res = outcome.result
    if outcome.state is not None:
        files.save_state(outcome.state, OFFLINE_REVISION)
    plan_text = mission_plan_text(res, req.altitude_m)
    if plan_text is not None:
        files.write_text("mission.plan", plan_text)
    public = result_public(
        res, altitude_m=req.altitude_m, kind="offline", elos_per_h=resolved.problem.elos_per_h,
        to_wgs84=resolved.problem.to_wgs84,
        extra={"plan_id": plan_id, "seed": resolved.seed if resolved.randomised else None,
               "repairable": outcome.state is not None,
               "state_revision": OFFLINE_REVISION if outcome.state is not None else None,
               "start_cell": list(resolved.problem.start_cell), "goal_cell": list(resolved.problem.goal_cell),
               "map_shape": list(resolved.geometry.shape)},
    )
    files.write_json("result.json", public)
    return public


def run_repair_job(
    plan_id: str, repair_id: str, request: RepairCreate | dict[str, Any], base_revision: str,
    data_dir: Path, *, repo: MapRepository | None = None, registry: PlannerRegistry | None = None,
) -> dict[str, Any]:
    """Repair plan ``plan_id`` from state ``base_revision``: write ``repairs/<repair_id>.json`` (+ .plan) and,
    on success, the next state under revision ``repair_id``.

    Raises :class:`~app.navigator.uav.exceptions.StateMissing`, or the request errors of
    :func:`app.navigator.uav.service.execute_repair`.
    """
    files = PlanFiles(data_dir, check_id(plan_id))
    rel = f"repairs/{check_id(repair_id)}.json"
    if files.exists(rel):
        return dict(files.read_json(rel))
    req = request if isinstance(request, RepairCreate) else RepairCreate.model_validate(request)
    repo = repo if repo is not None else open_map_repository(data_dir)
    registry = registry if registry is not None else default_registry()
    state = files.load_state(base_revision)
    altitude = float(files.read_json("result.json").get("altitude_m", 50.0)) if files.exists(
        "result.json") else 50.0
    outcome = execute_repair(state, req, repo, registry)
    elos = state.problem.elos_per_h
    to_wgs = state.problem.to_wgs84
    if outcome.state is not None:
        files.save_state(outcome.state, repair_id)
    plan_text = mission_plan_text(outcome.result, altitude)
    if plan_text is not None:
        files.write_text(f"repairs/{repair_id}.plan", plan_text)
    public: dict[str, Any] = {
        "plan_id": plan_id,
        "repair_id": repair_id,
        "map_version": req.map_version,
        "base_revision": base_revision,
        "state_revision": repair_id if outcome.state is not None else None,
        "report": outcome.report,
        "repaired": result_public(outcome.result, altitude_m=altitude, kind="repaired", elos_per_h=elos,
                                  to_wgs84=to_wgs),
        "from_scratch": None if outcome.from_scratch is None else result_public(
            outcome.from_scratch, altitude_m=altitude, kind="from_scratch", elos_per_h=elos, to_wgs84=to_wgs),
    }
    files.write_json(rel, public)
    return public
