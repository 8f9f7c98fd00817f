"""The risk-map job: the Map Manager's part of a job run by :class:`app.navigator.runner.JobRunner`.

The state machine and the record are the Navigation Manager's one job machine
(:mod:`app.navigator.jobs`, re-exported here); a risk-map job's id is the content hash of its request, equal
to the map version id, which is also its result key. :class:`RiskMapWork` validates the stored request,
builds the map (:func:`app.navigator.maps.build.compute_map`, progress by phase), writes it to the
repository (atomic, content-addressed) and registers the version.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.navigator.jobs import (
    ALLOWED,
    RISKMAP_TASK,
    InvalidTransition,
    JobKind,
    JobQueue,
    JobRecord,
    JobState,
    advance,
    revive_stale,
)
from app.navigator.maps.repository import RiskMapRepository
from app.navigator.maps.schema import JobLimits, validate_request
from app.navigator.runner import JobFailed, JobOutcome, Progress
from app.settings import Settings
from app.store import Store
from app.store.riskmaps import RiskJobStore

__all__ = [
    "ALLOWED",
    "InvalidTransition",
    "JobRecord",
    "JobState",
    "RiskMapWork",
    "advance",
    "revive_if_stale",
    "stats_summary",
    "submit_riskmap_job",
]


log = logging.getLogger(__name__)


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


@dataclass
class RiskMapWork:
    """Build, store and register the risk map of a job (the :class:`~app.navigator.runner.JobWork` of
    kind ``riskmap``)."""

    jobs: RiskJobStore
    repo: RiskMapRepository
    datasets_dir: Path
    limits: JobLimits
    kind: JobKind = JobKind.RISKMAP

    @classmethod
    def of(cls, store: Store, settings: Settings) -> RiskMapWork:
        """The work on ``store``, the repository under ``settings.data_dir``, the data sets and limits."""
        return cls(RiskJobStore(store), RiskMapRepository(settings.data_dir / "riskmaps"),
                   settings.resolved_datasets_dir(), settings.riskmap.limits())

    def stored(self, job: JobRecord) -> JobOutcome | None:
        return self._register(job.job_id) if self.repo.exists(job.job_id) else None

    def compute(self, job: JobRecord, progress: Progress) -> JobOutcome:
        from app.navigator.maps import build
        from app.navigator.maps.exceptions import InvalidJobRequest
        from app.riskmap import MapInputError, PhysicsInputError

        try:
            spec = validate_request(job.request, self.limits, data_dir=self.datasets_dir)
            previous = self.repo.load(spec.base_version) if spec.base_version else None
            stored = build.compute_map(spec, self.datasets_dir, progress, previous)
            progress(96.0, "writing")
            self.repo.save(stored)
        except KeyError as exc:
            raise JobFailed({"field": "base_version", "reason": f"no stored version {exc}"}) from None
        except (InvalidJobRequest, MapInputError, PhysicsInputError) as exc:
            raise JobFailed({"field": exc.field, "reason": exc.reason}) from None
        return self._register(job.job_id)

    def internal_error(self, exc: Exception) -> dict[str, Any]:
        return {"field": None, "reason": f"{type(exc).__name__}: {exc}"}

    def _register(self, version_id: str) -> JobOutcome:
        meta = self.repo.load(version_id).meta
        summary = stats_summary(meta.get("stats") or {})
        self.jobs.record_version(
            version_id,
            version_id,
            label=str(meta.get("label") or ""),
            aircraft_id=str((meta.get("aircraft") or {}).get("id", "")),
            previous_version=meta.get("previous_version"),
            created_unix_s=float(meta.get("created_unix_s", time.time())),
            summary=summary,
        )
        return JobOutcome(version_id, summary)


# ------------------------------------------------------------------------------------- submission
def submit_riskmap_job(store: Store, settings: Settings, queue: JobQueue, body: dict[str, Any]) -> JobRecord:
    """Validate a risk-map request and record its job (the id is the content hash of its inputs).

    A job that needs a worker (new, or failed before) is recorded only if the queue can take it
    (:meth:`JobQueue.check` first; a publish that fails anyway undoes the record: a new job is deleted, a
    failed one goes back to failed saying why) — never a job left ``queued`` that nobody was sent. A stored
    job comes back as it is; a stale one is re-sent (:func:`revive_if_stale`). Raises
    :class:`~app.navigator.maps.exceptions.InvalidJobRequest` naming the field, or what the queue raises.
    """
    from app.navigator.maps.exceptions import InvalidJobRequest

    spec = validate_request(body, settings.riskmap.limits(), data_dir=settings.resolved_datasets_dir())
    jobs = RiskJobStore(store)
    repo = RiskMapRepository(settings.data_dir / "riskmaps")
    if spec.base_version is not None and not repo.exists(spec.base_version):
        raise InvalidJobRequest("base_version", f"no stored version {spec.base_version!r}")
    known = jobs.get(spec.key)
    if known is None or known.state is JobState.FAILED:  # it will need a worker: is the queue there?
        queue.check()
    job, fresh = jobs.submit(spec.key, spec.request, spec.label, spec.base_version)
    if not fresh:
        return revive_if_stale(jobs, queue, job, settings.riskmap.stale_after_s)
    try:
        queue.send_task(RISKMAP_TASK, [job.job_id])
    except Exception:
        _unrecord(jobs, job)
        raise
    return job


def _unrecord(jobs: RiskJobStore, job: JobRecord) -> None:
    """Undo :meth:`RiskJobStore.submit` of a job the queue did not take: a new job (``seq`` 1) is deleted;
    a failed job that was being queued again goes back to failed, saying why."""
    if job.seq == 1:
        jobs.jobs.discard(job.kind, job.job_id)
        return
    why = {"field": None, "reason": "the job queue (Redis) was unreachable when it was submitted again"}
    jobs.update(job.job_id, lambda j: (
        advance(j, JobState.FAILED, time.time(), phase="not queued: job queue unreachable", error=why)
        if j.state is JobState.QUEUED and j.seq == job.seq else None
    ))


def revive_if_stale(jobs: RiskJobStore, queue: JobQueue, job: JobRecord, limit_s: float) -> JobRecord:
    """Re-send a stale risk-map job (:func:`app.navigator.jobs.revive_stale`, ``riskmap.stale_after_s``)."""
    return revive_stale(lambda change: jobs.update(job.job_id, change), queue, RISKMAP_TASK, job, limit_s,
                        time.time())
