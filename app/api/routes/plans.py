"""Plan routes: risk-aware planning jobs on stored risk maps, repairs on new map versions, ``.plan`` export.

Thin: validate (pydantic for types and ranges, :mod:`app.navigator.uav.service` for what needs the map or the
planner registry), record the job, hand it to a worker, return 202 with the job resource. Planning never
runs in the API process (OMPL holds the GIL). A refused request raises the plan service's typed errors; the
handlers answer 422 with ``error.field`` naming the field and ``error.code`` the cause (``start_outside_map``,
``goal_forbidden``, ``unknown_planner`` ...).

A job is recorded only if the broker takes it: the broker is pinged before the record is written, and a
record whose publish failed anyway is deleted again (:meth:`~app.store.jobs.JobStore.discard`); either way
the answer is 503 ``broker_unavailable`` with ``Retry-After``, and the same request repeated later creates
the job.
"""

from __future__ import annotations

import io
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query, Request, Response, status

import app.store.plans as _plan_tables  # noqa: F401  (registers the plan tables before create_schema)
from app.api.auth import Principal, Role
from app.api.deps import BrokerDep, Reader, SettingsDep, StoreDep, require
from app.api.errors import ApiError, error_responses
from app.api.schemas import (
    PlanCreate,
    PlannerPublic,
    PlanPublic,
    PlanSummaryPublic,
    RepairCreate,
    RepairPublic,
)
from app.navigation import default_registry
from app.navigator.uav.exceptions import PlanRequestInvalid
from app.navigator.uav.files import PlanFiles
from app.navigator.uav.jobs import OFFLINE_REVISION, enqueue_plan, enqueue_repair
from app.navigator.uav.maps import open_map_repository
from app.navigator.uav.service import load_map, prepare_repair, resolve_plan
from app.settings import Settings
from app.store.plans import PlanRecord, PlanStore, RepairRecord

router = APIRouter(prefix="/api/v1", tags=["plans"])

PLAN_ROLES = frozenset({Role.OPERATOR, Role.SERVICE})
PlanRequester = Annotated[Principal, Depends(require(PLAN_ROLES, "request plans"))]



def _registry(request: Request) -> Any:
    reg = getattr(request.app.state, "planner_registry", None)
    if reg is None:
        reg = default_registry()
        request.app.state.planner_registry = reg
    return reg


_PLAN_FILE = {
    200: {
        "description": "A QGroundControl .plan file (JSON), as an attachment",
        "content": {"application/json": {"schema": {"type": "object", "additionalProperties": True}}},
    },
}
_PNG = {200: {"description": "A PNG image", "content": {"image/png": {"schema": {"type": "string",
                                                                               "format": "binary"}}}}}


def _links(plan_id: str) -> dict[str, str]:
    base = f"/api/v1/plans/{plan_id}"
    return {"self": base, "mission_plan": f"{base}/mission.plan", "repair": f"{base}/repair",
            "view": f"/plans/#plan={plan_id}"}


def _plan_resource(row: PlanRecord, settings: Settings, plans: PlanStore) -> dict[str, Any]:
    out: dict[str, Any] = {
        "id": row.plan_id, "status": row.status, "progress": row.progress, "name": row.name,
        "map_version": row.map_version, "planner": row.planner, "created_unix_s": row.created_unix_s,
        "updated_unix_s": row.updated_unix_s, "request": row.request, "error": row.error,
        "state_revision": row.state_revision, "links": _links(row.plan_id), "result": None,
    }
    if row.result_key:
        files = PlanFiles(settings.data_dir, row.plan_id)
        if files.exists("result.json"):
            out["result"] = files.read_json("result.json")
    reps = plans.list_repairs(row.plan_id)
    out["repairs"] = [_repair_resource(r, settings, with_result=False) for r in reps]
    return out


def _repair_resource(row: RepairRecord, settings: Settings, *, with_result: bool = True) -> dict[str, Any]:
    out: dict[str, Any] = {
        "id": row.repair_id, "plan_id": row.plan_id, "status": row.status, "progress": row.progress,
        "request": row.request, "base_revision": row.base_revision, "error": row.error,
        "created_unix_s": row.created_unix_s,
        "links": {"self": f"/api/v1/plans/{row.plan_id}/repairs/{row.repair_id}",
                  "mission_plan": f"/api/v1/plans/{row.plan_id}/repairs/{row.repair_id}/mission.plan"},
    }
    if with_result:
        out["result"] = None
        files = PlanFiles(settings.data_dir, row.plan_id)
        rel = f"repairs/{row.repair_id}.json"
        if row.result_key and files.exists(rel):
            out["result"] = files.read_json(rel)
    return out


def _plan_or_404(plans: PlanStore, plan_id: str) -> PlanRecord:
    row = plans.get_plan(plan_id) if len(plan_id) <= 32 else None
    if row is None:
        raise ApiError(404, "plan_not_found", f"no plan with id '{plan_id}'")
    return row


def _repair_or_404(plans: PlanStore, plan_id: str, repair_id: str) -> RepairRecord:
    _plan_or_404(plans, plan_id)
    rrow = plans.get_repair(repair_id) if len(repair_id) <= 32 else None
    if rrow is None or rrow.plan_id != plan_id:
        raise ApiError(404, "repair_not_found", f"plan '{plan_id}' has no repair '{repair_id}'")
    return rrow


@router.get("/plans/planners", response_model=list[PlannerPublic], responses=error_responses(401),
            summary="Registered planners, their parameters (type, default, range)")
def list_planners(request: Request, _: Reader) -> list[dict[str, Any]]:
    reg = _registry(request)
    out = []
    for name in reg.names():
        info = reg.info(name)
        out.append({
            "name": name, "randomised": info.randomised, "doc": info.doc,
            "repair": info.repair,
            "params": [{"name": s.name, "type": s.kind.__name__, "default": s.default, "min": s.low,
                        "max": s.high, "choices": list(s.choices) if s.choices else None, "doc": s.doc}
                       for s in info.params],
        })
    return out


@router.post("/plans", status_code=status.HTTP_202_ACCEPTED, response_model=PlanPublic,
             responses=error_responses(401, 403, 422, 503),
             summary="Plan a flight on a stored risk map (runs on a worker; poll the returned job)")
def create_plan(body: PlanCreate, request: Request, response: Response, store: StoreDep,
                settings: SettingsDep, broker: BrokerDep, who: PlanRequester) -> Any:
    resolve_plan(body, open_map_repository(settings.data_dir), _registry(request), seed=0)
    row = enqueue_plan(store, broker, body, owner=who.name)
    response.headers["Location"] = f"/api/v1/plans/{row.plan_id}"
    return _plan_resource(row, settings, PlanStore(store))


@router.get("/plans", response_model=list[PlanSummaryPublic], responses=error_responses(401, 422),
            summary="Plans, newest first")
def list_plans(
    store: StoreDep, _: Reader, limit: int = Query(default=50, ge=1, le=500)
) -> list[dict[str, Any]]:
    return [{"id": r.plan_id, "status": r.status, "name": r.name, "planner": r.planner,
             "map_version": r.map_version, "created_unix_s": r.created_unix_s, "summary": r.summary,
             "links": _links(r.plan_id)} for r in PlanStore(store).list_plans(limit)]


@router.get("/plans/{plan_id}", response_model=PlanPublic, responses=error_responses(401, 404, 422),
            summary="One plan: job status, progress, and the result when done")
def get_plan(plan_id: str, store: StoreDep, settings: SettingsDep, _: Reader) -> dict[str, Any]:
    plans = PlanStore(store)
    return _plan_resource(_plan_or_404(plans, plan_id), settings, plans)


@router.get("/plans/{plan_id}/mission.plan", response_class=Response,
            responses={**_PLAN_FILE, **error_responses(401, 404, 409, 422)},
            summary="QGroundControl .plan of the offline path")
def get_mission_plan(plan_id: str, store: StoreDep, settings: SettingsDep, _: Reader) -> Response:
    row = _plan_or_404(PlanStore(store), plan_id)
    files = PlanFiles(settings.data_dir, row.plan_id)
    if not files.exists("mission.plan"):
        raise ApiError(409, "plan_not_ready", f"plan '{plan_id}' is {row.status}: no flyable path to export")
    return Response(files.read_text("mission.plan"), media_type="application/json",
                    headers={"Content-Disposition": f'attachment; filename="cloudnav_{plan_id}.plan"'})


@router.get("/plans/{plan_id}/riskmap.png", response_class=Response,
            responses={**_PNG, **error_responses(401, 404, 422)},
            summary="The risk map of a version as an image, one block of pixels per cell, row 0 north")
def get_riskmap_png(plan_id: str, store: StoreDep, settings: SettingsDep, _: Reader,
                    version: str | None = Query(default=None, max_length=80)) -> Response:
    from app.navigator.maps.formats.outputs import render_preview

    row = _plan_or_404(PlanStore(store), plan_id)
    try:
        stored = load_map(open_map_repository(settings.data_dir), version or row.map_version, "version")
    except PlanRequestInvalid as exc:  # a missing image is a 404, not a bad request
        raise ApiError(404, "riskmap_not_found", exc.message, field=exc.field) from None
    rows, cols = stored.total_per_h.shape
    s = max(1, min(8, 800 // max(rows, cols)))
    img = render_preview(stored.total_per_h, scale=s).crop((0, 0, cols * s, rows * s))
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return Response(buf.getvalue(), media_type="image/png", headers={"Cache-Control": "max-age=3600"})


@router.post("/plans/{plan_id}/repair", status_code=status.HTTP_202_ACCEPTED, response_model=RepairPublic,
             responses=error_responses(401, 403, 404, 409, 422, 503),
             summary="Repair the plan on a new map version from the current position (Borderland or "
                     "riskRRT^X online, on the kept state); optionally also plan from scratch")
def create_repair(plan_id: str, body: RepairCreate, response: Response, store: StoreDep,
                  settings: SettingsDep, broker: BrokerDep, _: PlanRequester) -> Any:
    plans = PlanStore(store)
    row = _plan_or_404(plans, plan_id)
    if row.state_revision is None:
        why = "has not finished yet" if row.status in ("queued", "running") else (
            "failed" if row.status == "failed" else
            f"was made with {row.planner}, which keeps no repair state")
        raise ApiError(409, "not_repairable", f"plan '{plan_id}' cannot be repaired: it {why}")
    files = PlanFiles(settings.data_dir, plan_id)
    state = files.load_state(row.state_revision, with_tree=False)  # StateMissing: 409 by the handlers
    prepare_repair(state, body, open_map_repository(settings.data_dir))
    rrow = enqueue_repair(store, broker, plan_id, body, row.state_revision)
    response.headers["Location"] = f"/api/v1/plans/{plan_id}/repairs/{rrow.repair_id}"
    return _repair_resource(rrow, settings)


@router.get("/plans/{plan_id}/repairs/{repair_id}", response_model=RepairPublic,
            responses=error_responses(401, 404, 422), summary="One repair: status, and the result when done")
def get_repair(
    plan_id: str, repair_id: str, store: StoreDep, settings: SettingsDep, _: Reader
) -> dict[str, Any]:
    return _repair_resource(_repair_or_404(PlanStore(store), plan_id, repair_id), settings)


@router.get("/plans/{plan_id}/repairs/{repair_id}/mission.plan", response_class=Response,
            responses={**_PLAN_FILE, **error_responses(401, 404, 409, 422)},
            summary="QGroundControl .plan of a repair")
def get_repair_mission_plan(plan_id: str, repair_id: str, store: StoreDep, settings: SettingsDep,
                            _: Reader) -> Response:
    rrow = _repair_or_404(PlanStore(store), plan_id, repair_id)
    files = PlanFiles(settings.data_dir, plan_id)
    rel = f"repairs/{repair_id}.plan"
    if not files.exists(rel):
        raise ApiError(409, "repair_not_ready", f"repair '{repair_id}' is {rrow.status}: no path")
    return Response(files.read_text(rel), media_type="application/json",
                    headers={"Content-Disposition": f'attachment; filename="cloudnav_{repair_id}.plan"'})


__all__ = ["OFFLINE_REVISION", "router"]
