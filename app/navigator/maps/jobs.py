"""The risk-map job: the Map Manager's part of a job run by :class:`app.navigator.runner.JobRunner`.

The state machine and the record are the Navigation Manager's one job machine
(:mod:`app.navigator.jobs`, re-exported here); a risk-map job's id is the content hash of its request, equal
to the map version id, which is also its result key. :class:`RiskMapWork` validates the stored request,
builds the map (:func:`app.navigator.maps.build.compute_map`, progress by phase), writes it to the
repository (atomic, content-addressed) and registers the version.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from app.navigator.jobs import ALLOWED, InvalidTransition, JobKind, JobRecord, JobState, advance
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
def submit_riskmap_job(store: Store, settings: Settings, enqueue: Callable[[str], None],
                       body: dict[str, Any]) -> JobRecord:
    """Validate a risk-map request and record its job (the id is the content hash of its inputs): a new or
    previously failed job is handed to ``enqueue``; a stored one comes back as it is, a stale one (a queued
    job nobody took, a running one whose worker stopped beating for ``riskmap.stale_after_s``) is
    re-enqueued. Raises :class:`~app.navigator.maps.exceptions.InvalidJobRequest` naming the field.
    """
    from app.navigator.maps.exceptions import InvalidJobRequest

    spec = validate_request(body, settings.riskmap.limits(), data_dir=settings.resolved_datasets_dir())
    jobs = RiskJobStore(store)
    repo = RiskMapRepository(settings.data_dir / "riskmaps")
    if spec.base_version is not None and not repo.exists(spec.base_version):
        raise InvalidJobRequest("base_version", f"no stored version {spec.base_version!r}")
    job, fresh = jobs.submit(spec.key, spec.request, spec.label, spec.base_version)
    if fresh:
        enqueue(job.job_id)
        return job
    return revive_if_stale(jobs, enqueue, job, settings.riskmap.stale_after_s)


def revive_if_stale(jobs: RiskJobStore, enqueue: Callable[[str], None], job: JobRecord,
                    limit_s: float) -> JobRecord:
    """Re-enqueue a running job whose worker stopped beating for ``limit_s`` seconds, or a queued one
    nobody took for that long; the job after it."""
    now = time.time()
    if job.state is JobState.RUNNING and (job.heartbeat_unix_s or job.updated_unix_s) < now - limit_s:
        new = jobs.update(
            job.job_id,
            lambda j: (
                advance(j, JobState.QUEUED, now, phase="re-enqueued: worker heartbeat stale")
                if j.state is JobState.RUNNING and (j.heartbeat_unix_s or j.updated_unix_s) < now - limit_s
                else None
            ),
        )
        if new is not None and new.state is JobState.QUEUED:
            enqueue(job.job_id)
            return new
    elif job.state is JobState.QUEUED and job.updated_unix_s < now - limit_s:
        new = jobs.update(
            job.job_id, lambda j: replace(j, updated_unix_s=now) if j.state is JobState.QUEUED else None
        )
        enqueue(job.job_id)
        return new or job
    return job
