"""Risk-map routes: submit a job (202), follow it (GET or the WebSocket on the same path: snapshot, then
progress events in order), download its results, and update its population (a new version).

Roles: viewers read, operators submit. A request's id is the content hash of its inputs, so the same
inputs twice return the same job (and its stored result). Bad input: 422 with the failing ``field``.
"""

from __future__ import annotations

import asyncio
import json
import os
import time
from typing import Any

import numpy as np
from fastapi import APIRouter, Body, HTTPException, Query, WebSocket, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, JSONResponse, Response

import app.store.riskmaps  # noqa: F401  (registers the risk-map tables before create_schema)
from app.api.auth import READ_ROLES, authenticate
from app.api.deps import CeleryDep, Commander, Reader, SettingsDep, StoreDep
from app.api.streaming import run_until_disconnect
from app.navigator.maps.exceptions import InvalidJobRequest
from app.navigator.maps.jobs import JobRecord, JobState, advance
from app.navigator.maps.repository import RiskMapRepository
from app.navigator.maps.schema import (
    JobLimits,
    PopulationIn,
    RiskMapRequestIn,
    validate_request,
    with_population,
)
from app.settings import Settings
from app.store import Store
from app.store.riskmaps import RiskJobStore
from workers.riskmap_tasks import TASK_NAME

router = APIRouter(prefix="/api/v1", tags=["riskmaps"])

_FILES = {
    "raster.tif": ("raster.tif", "image/tiff"),
    "layers.tif": ("layers.tif", "image/tiff"),
    "diff.tif": ("diff.tif", "image/tiff"),
    "preview.png": ("preview.png", "image/png"),
}


def stale_after_s() -> float:
    """A running job whose heartbeat is older than this is re-enqueued (``CLOUDNAV_RISKJOB_STALE_S``)."""
    return float(os.environ.get("CLOUDNAV_RISKJOB_STALE_S", "60"))


def _unprocessable(exc: InvalidJobRequest) -> JSONResponse:
    loc = ["body", *[p for p in exc.field.replace("[", ".[").split(".") if p]]
    return JSONResponse(
        {
            "detail": [{"loc": loc, "msg": exc.reason, "type": "value_error"}],
            "field": exc.field,
            "reason": exc.reason,
        },
        status_code=status.HTTP_422_UNPROCESSABLE_CONTENT,
    )


def _repo(settings: Settings) -> RiskMapRepository:
    return RiskMapRepository(settings.data_dir / "riskmaps")


def _enqueue(celery: Any, job_id: str) -> None:
    celery.send_task(TASK_NAME, args=[job_id])  # to the app's default queue (settings.celery_queue)


def _job_or_404(jobs: RiskJobStore, job_id: str) -> JobRecord:
    job = jobs.get(job_id)
    if job is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"no risk-map job with id '{job_id}'")
    return job


def _revive_if_stale(jobs: RiskJobStore, celery: Any, job: JobRecord) -> JobRecord:
    """Re-enqueue a running job whose worker stopped beating, or a queued one nobody took."""
    now = time.time()
    limit = stale_after_s()
    if job.state is JobState.RUNNING and (job.heartbeat_unix_s or job.updated_unix_s) < now - limit:
        new = jobs.update(
            job.job_id,
            lambda j: (
                advance(j, JobState.QUEUED, now, phase="re-enqueued: worker heartbeat stale")
                if j.state is JobState.RUNNING and (j.heartbeat_unix_s or j.updated_unix_s) < now - limit
                else None
            ),
        )
        if new is not None and new.state is JobState.QUEUED:
            _enqueue(celery, job.job_id)
            return new
    elif job.state is JobState.QUEUED and job.updated_unix_s < now - limit:
        from dataclasses import replace

        new = jobs.update(
            job.job_id, lambda j: replace(j, updated_unix_s=now) if j.state is JobState.QUEUED else None
        )
        _enqueue(celery, job.job_id)
        return new or job
    return job


def _resource(job: JobRecord, repo: RiskMapRepository) -> dict[str, Any]:
    out = job.public()
    if job.state is JobState.SUCCEEDED and repo.exists(job.job_id):
        meta = json.loads((repo.path(job.job_id) / "meta.json").read_text(encoding="utf-8"))
        out["geometry"] = meta.get("geometry")
        out["bands"] = ["total", *meta.get("bands", [])]
        out["aircraft"] = meta.get("aircraft")
        out["previous_version"] = meta.get("previous_version")
        out["differential"] = meta.get("differential")
        out["wgs84_bounds"] = (meta.get("stats") or {}).get("wgs84_bounds")
    return out


# --------------------------------------------------------------------------------------- submit
_BODY_DOC = {
    "requestBody": {"content": {"application/json": {"schema": RiskMapRequestIn.model_json_schema()}}}
}


def _submit(store: Store, settings: Settings, celery: Any, body: Any) -> JSONResponse:
    spec = validate_request(body, JobLimits.from_env(), data_dir=settings.resolved_datasets_dir())
    jobs = RiskJobStore(store)
    if spec.base_version is not None and not _repo(settings).exists(spec.base_version):
        raise InvalidJobRequest("base_version", f"no stored version {spec.base_version!r}")
    job, enqueue = jobs.submit(spec.key, spec.request, spec.label, spec.base_version)
    if enqueue:
        _enqueue(celery, job.job_id)
    else:
        job = _revive_if_stale(jobs, celery, job)
    code = status.HTTP_200_OK if job.state is JobState.SUCCEEDED else status.HTTP_202_ACCEPTED
    return JSONResponse(
        _resource(job, _repo(settings)),
        status_code=code,
        headers={"Location": f"/api/v1/riskmaps/{job.job_id}"},
    )


@router.post(
    "/riskmaps",
    status_code=status.HTTP_202_ACCEPTED,
    summary="Submit a risk-map job (202 + job; the same inputs again return the same job / stored result)",
    openapi_extra=_BODY_DOC,
)
def submit_riskmap(
    store: StoreDep, settings: SettingsDep, celery: CeleryDep, _: Commander, body: Any = Body(...)
) -> Response:
    try:
        return _submit(store, settings, celery, body)
    except InvalidJobRequest as exc:
        return _unprocessable(exc)


@router.get("/riskmaps", summary="Risk-map jobs, newest first, and the stored versions")
def list_riskmaps(
    store: StoreDep, _: Reader, limit: int = Query(default=100, ge=1, le=1000)
) -> dict[str, Any]:
    jobs = RiskJobStore(store)
    return {"jobs": [j.public() for j in jobs.list_jobs(limit)], "versions": jobs.list_versions()}


@router.get("/riskmaps/{job_id}", summary="One job: state, percent, phase, version id, statistics")
def get_riskmap(
    job_id: str, store: StoreDep, settings: SettingsDep, celery: CeleryDep, _: Reader
) -> dict[str, Any]:
    jobs = RiskJobStore(store)
    job = _revive_if_stale(jobs, celery, _job_or_404(jobs, job_id))
    return _resource(job, _repo(settings))


@router.put(
    "/riskmaps/{job_id}/population",
    status_code=status.HTTP_202_ACCEPTED,
    summary="A new population layer for the area: a new map version recording the differential map (4.10)",
    openapi_extra={
        "requestBody": {"content": {"application/json": {"schema": PopulationIn.model_json_schema()}}}
    },
)
def put_population(
    job_id: str,
    store: StoreDep,
    settings: SettingsDep,
    celery: CeleryDep,
    _: Commander,
    body: Any = Body(...),
) -> Response:
    jobs = RiskJobStore(store)
    base = _job_or_404(jobs, job_id)
    if base.state is not JobState.SUCCEEDED:
        raise HTTPException(
            status.HTTP_409_CONFLICT,
            detail=f"job '{job_id}' is {base.state.value}: update it once it succeeded",
        )
    try:
        request = with_population(base.request, body, base_version=job_id)
        return _submit(store, settings, celery, request)
    except InvalidJobRequest as exc:
        return _unprocessable(exc)


# --------------------------------------------------------------------------------------- results
def _stored_dir(store: Store, settings: Settings, job_id: str) -> Any:
    job = _job_or_404(RiskJobStore(store), job_id)
    repo = _repo(settings)
    if job.state is not JobState.SUCCEEDED or not repo.exists(job_id):
        raise HTTPException(
            status.HTTP_409_CONFLICT, detail=f"job '{job_id}' is {job.state.value}: no result yet"
        )
    return repo.path(job_id)


@router.get("/riskmaps/{job_id}/stats", summary="JSON statistics of the map (per event min/max/mean, ELOS)")
def get_stats(job_id: str, store: StoreDep, settings: SettingsDep, _: Reader) -> Response:
    d = _stored_dir(store, settings, job_id)
    return Response((d / "stats.json").read_bytes(), media_type="application/json")


@router.get(
    "/riskmaps/{job_id}/bands/{band}", summary="Raw values of one band: little-endian float32, row 0 north"
)
def get_band(job_id: str, band: str, store: StoreDep, settings: SettingsDep, _: Reader) -> Response:
    d = _stored_dir(store, settings, job_id)
    stored = _repo(settings).load(job_id)
    if band == "total":
        arr = stored.total_per_h
    elif band in stored.bands:
        arr = stored.bands[band]
    else:
        raise HTTPException(
            status.HTTP_404_NOT_FOUND, detail=f"no band '{band}'; bands: total, {', '.join(stored.bands)}"
        )
    del d
    rows, cols = arr.shape
    return Response(
        np.ascontiguousarray(arr, dtype="<f4").tobytes(),
        media_type="application/octet-stream",
        headers={"X-Rows": str(rows), "X-Cols": str(cols), "Cache-Control": "max-age=3600, immutable"},
    )


@router.get("/riskmaps/{job_id}/{filename}", summary="raster.tif, layers.tif, diff.tif or preview.png")
def get_file(job_id: str, filename: str, store: StoreDep, settings: SettingsDep, _: Reader) -> Response:
    if filename not in _FILES:
        raise HTTPException(
            status.HTTP_404_NOT_FOUND, detail=f"no file '{filename}'; files: {', '.join(_FILES)}"
        )
    d = _stored_dir(store, settings, job_id)
    name, media = _FILES[filename]
    if not (d / name).is_file():
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"version '{job_id}' has no {name}")
    return FileResponse(d / name, media_type=media, filename=f"riskmap_{job_id}_{name}")


# --------------------------------------------------------------------------------------- stream
@router.websocket("/riskmaps/{job_id}")
async def riskmap_stream(websocket: WebSocket, job_id: str, token: str = Query(default="")) -> None:
    """Snapshot of the job first, then one ``progress`` message per change (``seq`` increasing), the
    last one in a final state; then the server closes (1000). Authenticate with ``?token=``."""
    app = websocket.app
    principal = await run_in_threadpool(authenticate, app.state.store, token) if token else None
    if principal is None or principal.role not in READ_ROLES:
        await websocket.close(code=4401 if principal is None else 4403, reason="invalid or missing token")
        return
    jobs = RiskJobStore(app.state.store)
    repo = _repo(app.state.settings)
    job = await run_in_threadpool(jobs.get, job_id)
    if job is None:
        await websocket.close(code=4404, reason=f"no risk-map job with id '{job_id}'")
        return
    await websocket.accept()

    async def sender() -> None:
        current = await run_in_threadpool(_resource, job, repo)
        await websocket.send_json({"type": "snapshot", "job": current})
        seq, last_ping = current["seq"], time.monotonic()
        terminal = job.terminal
        while not terminal:
            await asyncio.sleep(0.1)
            events = await run_in_threadpool(jobs.events_since, job_id, seq)
            for ev in events:
                seq = ev["seq"]
                if ev["state"] in (JobState.SUCCEEDED.value, JobState.FAILED.value):
                    terminal = True
                    j = await run_in_threadpool(jobs.get, job_id)
                    body = await run_in_threadpool(_resource, j, repo) if j else {}
                    await websocket.send_json({"type": "progress", "job": {**body, **ev, "id": job_id}})
                    break
                await websocket.send_json({"type": "progress", "job": {**ev, "id": job_id}})
            if not events and time.monotonic() - last_ping > 15:
                last_ping = time.monotonic()
                await websocket.send_json({"type": "keepalive", "t_unix_s": time.time()})
                j = await run_in_threadpool(jobs.get, job_id)
                if j is not None:
                    await run_in_threadpool(_revive_if_stale, jobs, app.state.celery, j)
            elif events:
                last_ping = time.monotonic()
        await websocket.close(code=1000)

    await run_until_disconnect(websocket, sender)
