"""Risk-map routes: submit a job (202), follow it (GET or the WebSocket on the same path: snapshot, then
progress events in order), download its results, and update its population (a new version).

Roles: viewers read, operators submit. A request's id is the content hash of its inputs, so the same
inputs twice return the same job (and its stored result). Bad input: 422 naming the failing ``field``
(pydantic's checks of :class:`~app.api.schemas.riskmaps.RiskMapCreate`, then the Map Manager's
:func:`~app.navigator.maps.schema.validate_request`, whose :class:`InvalidJobRequest` the handlers answer).

A job is recorded only if the broker takes it (:class:`~app.api.deps.Broker`): a submission that needs a
worker pings the broker before it writes, and a record whose publish failed anyway is undone — a new job is
deleted, a failed job that was being queued again stays failed (with the reason). The answer is then 503
``broker_unavailable`` with ``Retry-After``; the same request repeated later creates the job. A stale job
that cannot be re-sent during an outage is left as it is and tried again later (a read never fails on it).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from fastapi import APIRouter, Query, Response, WebSocket, WebSocketException, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse

import app.store.riskmaps  # noqa: F401  (registers the risk-map tables before create_schema)
from app.api.deps import (
    WS_NOT_FOUND,
    BrokerDep,
    Commander,
    Reader,
    SettingsDep,
    StoreDep,
    StreamReader,
    get_broker,
)
from app.api.errors import ApiError, error_responses
from app.api.schemas import PopulationCreate, RiskMapCreate, RiskMapJobPublic, RiskMapsPublic
from app.api.streaming import ChannelWake, Deltas, StreamSource, serve_stream
from app.navigator.jobs import JobKind, job_channel
from app.navigator.maps.jobs import JobRecord, JobState, revive_if_stale, submit_riskmap_job
from app.navigator.maps.repository import RiskMapRepository
from app.navigator.maps.schema import with_population
from app.settings import Settings
from app.store import Store
from app.store.riskmaps import RiskJobStore

router = APIRouter(prefix="/api/v1", tags=["riskmaps"])
log = logging.getLogger(__name__)

_FILES = {
    "raster.tif": ("raster.tif", "image/tiff"),
    "layers.tif": ("layers.tif", "image/tiff"),
    "diff.tif": ("diff.tif", "image/tiff"),
    "preview.png": ("preview.png", "image/png"),
}

_SUBMITTED = {
    200: {"model": RiskMapJobPublic, "description": "The same inputs were already mapped: the stored result"},
    **error_responses(401, 403, 422, 503),
}


def _repo(settings: Settings) -> RiskMapRepository:
    return RiskMapRepository(settings.data_dir / "riskmaps")


def _job_or_404(jobs: RiskJobStore, job_id: str) -> JobRecord:
    job = jobs.get(job_id)
    if job is None:
        raise ApiError(404, "riskmap_not_found", f"no risk-map job with id '{job_id}'")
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
def _submit(store: Store, settings: Settings, broker: Any, body: dict[str, Any], response: Response) -> Any:
    job = submit_riskmap_job(store, settings, broker, body)
    response.status_code = status.HTTP_200_OK if job.state is JobState.SUCCEEDED else status.HTTP_202_ACCEPTED
    response.headers["Location"] = f"/api/v1/riskmaps/{job.job_id}"
    return _resource(job, _repo(settings))


@router.post(
    "/riskmaps",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=RiskMapJobPublic,
    responses=_SUBMITTED,
    summary="Submit a risk-map job (202 + job; the same inputs again return the same job / stored result)",
)
def submit_riskmap(
    body: RiskMapCreate, response: Response, store: StoreDep, settings: SettingsDep, broker: BrokerDep,
    _: Commander,
) -> Any:
    return _submit(store, settings, broker, body.model_dump(mode="json", exclude_unset=True), response)


@router.get("/riskmaps", response_model=RiskMapsPublic, responses=error_responses(401, 422),
            summary="Risk-map jobs, newest first, and the stored versions")
def list_riskmaps(
    store: StoreDep, _: Reader, limit: int = Query(default=100, ge=1, le=1000)
) -> dict[str, Any]:
    jobs = RiskJobStore(store)
    return {"jobs": [j.public() for j in jobs.list_jobs(limit)], "versions": jobs.list_versions()}


@router.get("/riskmaps/{job_id}", response_model=RiskMapJobPublic, responses=error_responses(401, 404, 422),
            summary="One job: state, percent, phase, version id, statistics")
def get_riskmap(
    job_id: str, store: StoreDep, settings: SettingsDep, broker: BrokerDep, _: Reader
) -> dict[str, Any]:
    jobs = RiskJobStore(store)
    job = revive_if_stale(jobs, broker, _job_or_404(jobs, job_id), settings.riskmap.stale_after_s)
    return _resource(job, _repo(settings))


@router.put(
    "/riskmaps/{job_id}/population",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=RiskMapJobPublic,
    responses={**_SUBMITTED, **error_responses(404, 409)},
    summary="A new population layer for the area: a new map version recording the differential map (4.10)",
)
def put_population(
    job_id: str,
    body: PopulationCreate,
    response: Response,
    store: StoreDep,
    settings: SettingsDep,
    broker: BrokerDep,
    _: Commander,
) -> Any:
    jobs = RiskJobStore(store)
    base = _job_or_404(jobs, job_id)
    if base.state is not JobState.SUCCEEDED:
        raise ApiError(409, "riskmap_not_ready", f"job '{job_id}' is {base.state.value}: update it once it "
                       "succeeded")
    request = with_population(base.request, body.model_dump(mode="json", exclude_unset=True),
                              base_version=job_id)
    return _submit(store, settings, broker, request, response)


# --------------------------------------------------------------------------------------- results
def _stored_dir(store: Store, settings: Settings, job_id: str) -> Path:
    job = _job_or_404(RiskJobStore(store), job_id)
    repo = _repo(settings)
    if job.state is not JobState.SUCCEEDED or not repo.exists(job_id):
        raise ApiError(409, "riskmap_not_ready", f"job '{job_id}' is {job.state.value}: no result yet")
    return repo.path(job_id)


_RESULT_ERRORS = error_responses(401, 404, 409, 422)


@router.get(
    "/riskmaps/{job_id}/stats",
    response_class=Response,
    responses={
        200: {
            "description": "The map's statistics as stored with it",
            "content": {"application/json": {"schema": {"type": "object", "additionalProperties": True}}},
        },
        **_RESULT_ERRORS,
    },
    summary="JSON statistics of the map (per event min/max/mean, ELOS)",
)
def get_stats(job_id: str, store: StoreDep, settings: SettingsDep, _: Reader) -> Response:
    d = _stored_dir(store, settings, job_id)
    return Response((d / "stats.json").read_bytes(), media_type="application/json")


@router.get(
    "/riskmaps/{job_id}/bands/{band}",
    response_class=Response,
    responses={
        200: {
            "description": "little-endian float32, rows x cols (headers X-Rows, X-Cols), row 0 north",
            "content": {"application/octet-stream": {"schema": {"type": "string", "format": "binary"}}},
        },
        **_RESULT_ERRORS,
    },
    summary="Raw values of one band: little-endian float32, row 0 north",
)
def get_band(job_id: str, band: str, store: StoreDep, settings: SettingsDep, _: Reader) -> Response:
    _stored_dir(store, settings, job_id)
    stored = _repo(settings).load(job_id)
    if band == "total":
        arr = stored.total_per_h
    elif band in stored.bands:
        arr = stored.bands[band]
    else:
        raise ApiError(404, "band_not_found", f"no band '{band}'; bands: total, {', '.join(stored.bands)}",
                       field="band")
    rows, cols = arr.shape
    return Response(
        np.ascontiguousarray(arr, dtype="<f4").tobytes(),
        media_type="application/octet-stream",
        headers={"X-Rows": str(rows), "X-Cols": str(cols), "Cache-Control": "max-age=3600, immutable"},
    )


@router.get(
    "/riskmaps/{job_id}/{filename}",
    response_class=FileResponse,
    responses={
        200: {
            "description": "raster.tif, layers.tif, diff.tif (GeoTIFF) or preview.png",
            "content": {
                "image/tiff": {"schema": {"type": "string", "format": "binary"}},
                "image/png": {"schema": {"type": "string", "format": "binary"}},
            },
        },
        **_RESULT_ERRORS,
    },
    summary="raster.tif, layers.tif, diff.tif or preview.png",
)
def get_file(job_id: str, filename: str, store: StoreDep, settings: SettingsDep, _: Reader) -> FileResponse:
    if filename not in _FILES:
        raise ApiError(404, "file_not_found", f"no file '{filename}'; files: {', '.join(_FILES)}",
                       field="filename")
    d = _stored_dir(store, settings, job_id)
    name, media = _FILES[filename]
    if not (d / name).is_file():
        raise ApiError(404, "file_not_found", f"version '{job_id}' has no {name}", field="filename")
    return FileResponse(d / name, media_type=media, filename=f"riskmap_{job_id}_{name}")


# --------------------------------------------------------------------------------------- stream
class JobStream(StreamSource):
    """Snapshot of the job, then one ``progress`` message per state change (``seq`` increasing), the last
    one (a final state) with the whole resource; then the server closes.

    The job runner announces every change on the job's Redis channel (:func:`job_channel`): that wakes
    the stream, which then reads the changes from the store in order. A slow poll covers a Redis outage.
    """

    poll_s = 2.0

    def __init__(self, jobs: RiskJobStore, settings: Settings, broker: Any, job: JobRecord) -> None:
        self.jobs, self.repo, self.broker, self.job = jobs, _repo(settings), broker, job
        self.stale_after_s = settings.riskmap.stale_after_s
        self.seq = job.seq
        self.wakeups = ChannelWake(settings.redis.url, job_channel(JobKind.RISKMAP, job.job_id))

    def subscribe(self, wake: Callable[[], None]) -> None:
        self.wakeups.start(wake)

    def unsubscribe(self) -> None:
        self.wakeups.stop()

    async def snapshot(self) -> dict[str, Any]:
        current = await run_in_threadpool(_resource, self.job, self.repo)
        self.seq = current["seq"]
        self.finished = self.job.terminal
        return {"type": "snapshot", "job": current}

    async def deltas(self) -> Deltas:
        out = Deltas()
        for ev in await run_in_threadpool(self.jobs.events_since, self.job.job_id, self.seq):
            self.seq = ev["seq"]
            if ev["state"] in (JobState.SUCCEEDED.value, JobState.FAILED.value):
                self.finished = True
                j = await run_in_threadpool(self.jobs.get, self.job.job_id)
                body = await run_in_threadpool(_resource, j, self.repo) if j else {}
                out.messages.append({"type": "progress", "job": {**body, **ev, "id": self.job.job_id}})
                break
            out.messages.append({"type": "progress", "job": {**ev, "id": self.job.job_id}})
        return out

    async def on_keepalive(self) -> None:
        j = await run_in_threadpool(self.jobs.get, self.job.job_id)
        if j is not None:
            await run_in_threadpool(revive_if_stale, self.jobs, self.broker, j, self.stale_after_s)


@router.websocket("/riskmaps/{job_id}")
async def riskmap_stream(websocket: WebSocket, job_id: str, _: StreamReader) -> None:
    """Snapshot of the job first, then one ``progress`` message per change (``seq`` increasing), the
    last one in a final state; then the server closes (1000). Authenticate with ``?token=`` (4401 / 4403
    when refused; 4404 for an unknown job)."""
    app = websocket.app
    jobs = RiskJobStore(app.state.store)
    job = await run_in_threadpool(jobs.get, job_id)
    if job is None:
        raise WebSocketException(WS_NOT_FOUND, f"no risk-map job with id '{job_id}'")
    await serve_stream(websocket, JobStream(jobs, app.state.settings, get_broker(websocket), job))
