"""The risk-map job: the Map Manager's part of a job run by :class:`app.navigator.runner.JobRunner`.

The state machine and the record are the Navigation Manager's one job machine
(:mod:`app.navigator.jobs`, re-exported here); a risk-map job's id is the content hash of its request, equal
to the map version id, which is also its result key. :class:`RiskMapWork` validates the stored request,
builds the map (:func:`app.navigator.maps.build.compute_map`, progress by phase), writes it to the
repository (atomic, content-addressed) and registers the version.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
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
    "stats_summary",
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
