"""Risk-map jobs and versions in the store.

The jobs are rows of the one job table (:mod:`app.store.jobs`, kind ``riskmap``; the job id is the content
hash of the request, equal to the map version id): :class:`RiskJobStore` is that store bound to the kind,
plus the ``riskmap_versions`` table of stored versions. Every change is one transaction; a job's state
changes go through :func:`app.navigator.jobs.advance` (the state machine), under a row lock where the
database has one.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from sqlalchemy import JSON, Float, String, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Mapped, mapped_column, sessionmaker

from app.navigator.jobs import JobKind, JobRecord
from app.store.jobs import JobStore
from app.store.store import Base, Store

__all__ = ["RiskJobStore", "RiskMapVersionRow"]

KIND = JobKind.RISKMAP


class RiskMapVersionRow(Base):
    """A stored map version (its files live in the repository folder of the same id)."""

    __tablename__ = "riskmap_versions"
    version_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    job_id: Mapped[str] = mapped_column(String(64))
    label: Mapped[str] = mapped_column(String(200), default="")
    aircraft_id: Mapped[str] = mapped_column(String(64), default="")
    previous_version: Mapped[str | None] = mapped_column(String(64), nullable=True)
    created_unix_s: Mapped[float] = mapped_column(Float)
    summary: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)


class RiskJobStore:
    """Risk-map jobs (the job table, kind ``riskmap``) and stored versions in a :class:`~app.store.Store`."""

    def __init__(self, store: Store) -> None:
        self.store = store
        self.jobs = JobStore(store)
        self._sessions = sessionmaker(store.engine, expire_on_commit=False)

    # ------------------------------------------------------------------ jobs
    def submit(
        self, job_id: str, request: dict[str, Any], label: str = "", base_version: str | None = None
    ) -> tuple[JobRecord, bool]:
        """Insert a queued job, or return the existing one; ``True`` when it must be (re)enqueued
        (new, or failed before and now queued again)."""
        return self.jobs.submit(KIND, job_id, request, label=label, parent_id=base_version)

    def get(self, job_id: str) -> JobRecord | None:
        return self.jobs.get(KIND, job_id)

    def list_jobs(self, limit: int = 100) -> list[JobRecord]:
        return self.jobs.list_jobs(KIND, limit)

    def update(self, job_id: str, change: Callable[[JobRecord], JobRecord | None]) -> JobRecord | None:
        """Apply ``change`` (current record -> new record, or None for no change) in one transaction."""
        return self.jobs.update(KIND, job_id, change)

    def events_since(self, job_id: str, seq: int) -> list[dict[str, Any]]:
        """State changes of a job with ``seq`` greater than the given one, in order."""
        return self.jobs.events_since(KIND, job_id, seq)

    # ------------------------------------------------------------------ versions
    def record_version(
        self,
        version_id: str,
        job_id: str,
        *,
        label: str,
        aircraft_id: str,
        previous_version: str | None,
        created_unix_s: float,
        summary: dict[str, Any],
    ) -> None:
        with self._sessions.begin() as s:
            if s.get(RiskMapVersionRow, version_id) is not None:
                return
            try:
                with s.begin_nested():
                    s.add(
                        RiskMapVersionRow(
                            version_id=version_id,
                            job_id=job_id,
                            label=label,
                            aircraft_id=aircraft_id,
                            previous_version=previous_version,
                            created_unix_s=created_unix_s,
                            summary=summary,
                        )
                    )
            except IntegrityError:
                pass

    def list_versions(self) -> list[dict[str, Any]]:
        with self._sessions.begin() as s:
            q = select(RiskMapVersionRow).order_by(RiskMapVersionRow.created_unix_s)
            return [
                {
                    "version_id": r.version_id,
                    "job_id": r.job_id,
                    "label": r.label,
                    "aircraft_id": r.aircraft_id,
                    "previous_version": r.previous_version,
                    "created_unix_s": r.created_unix_s,
                    "summary": r.summary,
                }
                for r in s.scalars(q)
            ]
