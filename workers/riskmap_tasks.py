"""The risk-map task: job id in, map version key out (thin: load, compute, store, report).

Idempotent before ``acks_late``: the key is the content hash of the request, the repository write is
atomic and content-addressed, and a job already stored is marked succeeded without recomputing. A
worker killed mid-job (SIGKILL) leaves its message unacked; Redis hands it back after the
``visibility_timeout`` (``CLOUDNAV_VISIBILITY_TIMEOUT_S``, see :func:`workers.celery_app.create_celery`)
and the next attempt starts from the beginning (attempt + 1). The API also re-enqueues a running job
whose heartbeat went stale (:data:`STALE_AFTER_S`), so a job survives a lost message too.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from celery import shared_task

import app.store.riskmaps  # noqa: F401  (registers the risk-map tables before create_schema)
from app.navigator.maps.jobs import JobRecord, JobState, advance
from app.navigator.maps.repository import RiskMapRepository
from app.navigator.maps.schema import JobLimits, validate_request
from app.settings import Settings
from app.store import Store
from app.store.riskmaps import RiskJobStore

log = logging.getLogger(__name__)

TASK_NAME = "cloudnav.riskmap.build"
HEARTBEAT_S = 1.0
FRESH_HEARTBEAT_S = 5.0
"""A running job whose heartbeat is younger than this belongs to a live worker (duplicates wait)."""
MAX_RETRIES = 120


class RetryLater(Exception):
    """This delivery cannot run the job now (unknown here, or a live worker has it): retry later."""

    def __init__(self, reason: str, countdown_s: float) -> None:
        super().__init__(reason)
        self.countdown_s = countdown_s


PROGRESS_MIN_INTERVAL_S = 0.2


def stats_summary(stats: dict[str, Any]) -> dict[str, Any]:
    """The compact statistics a job resource carries (the full ones are at ``/stats``)."""
    return {
        "forbidden_share": stats.get("forbidden_share"),
        "elos_per_h": stats.get("elos_per_h"),
        "bands": {
            k: {m: v.get(m) for m in ("min", "max", "mean", "share_above_elos")}
            for k, v in (stats.get("bands") or {}).items()
        },
    }


def run_job(job_id: str, settings: Settings) -> str:
    """Run one job to its end (the body of the task, callable without Celery)."""
    store = Store(settings.resolved_database_url())
    try:
        store.create_schema()
        jobs = RiskJobStore(store)
        repo = RiskMapRepository(settings.data_dir / "riskmaps")
        job = jobs.get(job_id)
        if job is None:
            # not in this worker's store: a broker shared with another deployment; let another worker
            # have it (the message is re-published; after the retries the API's re-enqueue is the net)
            raise RetryLater(f"no risk-map job {job_id!r} in this worker's store", 1.0)
        if job.state is JobState.SUCCEEDED:
            return job.version_id or job_id
        if repo.exists(job_id):  # stored by an earlier attempt that died before marking success
            return _succeed(jobs, repo, job_id)
        now = time.time()
        claimed: list[JobRecord] = []

        def claim(j: JobRecord) -> JobRecord | None:
            if j.terminal:
                return None
            if j.state is JobState.RUNNING and now - (j.heartbeat_unix_s or 0.0) < FRESH_HEARTBEAT_S:
                return None  # a live worker has it: this delivery is a duplicate
            new = advance(
                j,
                JobState.RUNNING,
                now,
                percent=0.0,
                phase="starting",
                attempt=j.attempt + 1,
                heartbeat_unix_s=now,
            )
            claimed.append(new)
            return new

        current = jobs.update(job_id, claim)
        if not claimed:
            if current is not None and current.terminal:
                return current.version_id or job_id
            # look again when that worker's heartbeat would have gone stale if it died
            raise RetryLater(f"job {job_id} is running on a live worker", FRESH_HEARTBEAT_S)
        started = claimed[0]
        attempt = started.attempt
        return _compute(
            job_id, started, attempt, jobs, repo, settings.resolved_datasets_dir(), settings.riskmap.limits()
        )
    finally:
        store.close()


def _compute(
    job_id: str,
    job: JobRecord,
    attempt: int,
    jobs: RiskJobStore,
    repo: RiskMapRepository,
    datasets: Path,
    limits: JobLimits,
) -> str:
    from app.navigator.maps.build import compute_map
    from app.navigator.maps.exceptions import InvalidJobRequest
    from app.riskmap import MapInputError, PhysicsInputError

    stop = threading.Event()
    last_t = [0.0]
    last_phase = [""]

    def mine(j: JobRecord) -> bool:
        return j.state is JobState.RUNNING and j.attempt == attempt

    def beat() -> None:
        while not stop.wait(HEARTBEAT_S):
            t = time.time()

            def touch(j: JobRecord, t: float = t) -> JobRecord | None:
                return replace(j, heartbeat_unix_s=t) if mine(j) else None  # not a state change

            try:
                jobs.update(job_id, touch)
            except Exception:  # a busy database: the next beat will do
                log.debug("heartbeat of %s failed", job_id, exc_info=True)

    def progress(pct: float, phase: str) -> None:
        t = time.time()
        if phase == last_phase[0] and t - last_t[0] < PROGRESS_MIN_INTERVAL_S:
            return
        last_t[0], last_phase[0] = t, phase
        jobs.update(
            job_id,
            lambda j: (
                advance(j, JobState.RUNNING, t, percent=pct, phase=phase, heartbeat_unix_s=t)
                if mine(j)
                else None
            ),
        )

    hb = threading.Thread(target=beat, name=f"heartbeat-{job_id}", daemon=True)
    hb.start()
    try:
        try:
            spec = validate_request(job.request, limits, data_dir=datasets)
            previous = repo.load(spec.base_version) if spec.base_version else None
            stored = compute_map(spec, datasets, progress, previous)
            progress(96.0, "writing")
            repo.save(stored)
        except KeyError as exc:
            return _fail(
                jobs, job_id, attempt, {"field": "base_version", "reason": f"no stored version {exc}"}
            )
        except (InvalidJobRequest, MapInputError, PhysicsInputError) as exc:
            return _fail(jobs, job_id, attempt, {"field": exc.field, "reason": exc.reason})
        except Exception as exc:
            log.exception("risk-map job %s failed", job_id)
            _fail(jobs, job_id, attempt, {"field": None, "reason": f"{type(exc).__name__}: {exc}"})
            raise
    finally:
        stop.set()
        hb.join(timeout=5)
    return _succeed(jobs, repo, job_id)


def _succeed(jobs: RiskJobStore, repo: RiskMapRepository, job_id: str) -> str:
    stored = repo.load(job_id)
    meta = stored.meta
    summary = stats_summary(meta.get("stats") or {})
    jobs.record_version(
        job_id,
        job_id,
        label=str(meta.get("label") or ""),
        aircraft_id=str((meta.get("aircraft") or {}).get("id", "")),
        previous_version=meta.get("previous_version"),
        created_unix_s=float(meta.get("created_unix_s", time.time())),
        summary=summary,
    )
    t = time.time()
    jobs.update(
        job_id,
        lambda j: (
            None
            if j.state is JobState.SUCCEEDED
            else advance(
                j, JobState.SUCCEEDED, t, phase="done", version_id=job_id, summary=summary, error=None
            )
        ),
    )
    return job_id


def _fail(jobs: RiskJobStore, job_id: str, attempt: int, error: dict[str, Any]) -> str:
    t = time.time()
    jobs.update(
        job_id,
        lambda j: (
            advance(j, JobState.FAILED, t, phase="failed", error=error)
            if j.state is JobState.RUNNING and j.attempt == attempt
            else None
        ),
    )
    return job_id


@shared_task(  # type: ignore[untyped-decorator]
    bind=True, name=TASK_NAME, acks_late=True, reject_on_worker_lost=True, ignore_result=False
)
def build_riskmap(self: Any, job_id: str) -> str:
    """Build, store and register the risk map of job ``job_id``; returns its version key."""
    try:
        return run_job(job_id, self.app.settings)
    except RetryLater as exc:
        log.info("risk-map job %s: %s; retrying in %.0f s", job_id, exc, exc.countdown_s)
        raise self.retry(countdown=exc.countdown_s, max_retries=MAX_RETRIES, exc=exc) from None
