"""Risk-map jobs and versions in the store (tables on the same ``Base`` as :mod:`app.store.store`).

Importing this module registers the tables, so ``Store.create_schema()`` creates them: the risk-map
route module and the worker task module import it. Every change is one transaction; a job's
state changes go through :func:`app.navigator.maps.jobs.advance` (the state machine), under a row lock
where the database has one.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from sqlalchemy import JSON, Float, Integer, String, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Mapped, Session, mapped_column, sessionmaker

from app.navigator.maps.jobs import JobRecord, JobState, advance
from app.store.store import Base, Store

__all__ = ["RiskJobEventRow", "RiskJobRow", "RiskJobStore", "RiskMapVersionRow"]


class RiskJobRow(Base):
    """One risk-map job; ``job_id`` is the content hash of its request (= the map version id)."""

    __tablename__ = "riskmap_jobs"
    job_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    state: Mapped[str] = mapped_column(String(16), index=True)
    percent: Mapped[float] = mapped_column(Float, default=0.0)
    phase: Mapped[str] = mapped_column(String(120), default="queued")
    seq: Mapped[int] = mapped_column(Integer, default=0)
    attempt: Mapped[int] = mapped_column(Integer, default=0)
    request: Mapped[dict[str, Any]] = mapped_column(JSON)
    version_id: Mapped[str | None] = mapped_column(String(64), nullable=True)
    base_version: Mapped[str | None] = mapped_column(String(64), nullable=True)
    error: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    summary: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    label: Mapped[str] = mapped_column(String(200), default="")
    created_unix_s: Mapped[float] = mapped_column(Float)
    updated_unix_s: Mapped[float] = mapped_column(Float)
    heartbeat_unix_s: Mapped[float | None] = mapped_column(Float, nullable=True)


class RiskJobEventRow(Base):
    """Every state change of a job, in ``seq`` order (the WebSocket replays them, none coalesced)."""

    __tablename__ = "riskmap_job_events"
    job_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    seq: Mapped[int] = mapped_column(Integer, primary_key=True)
    state: Mapped[str] = mapped_column(String(16))
    percent: Mapped[float] = mapped_column(Float)
    phase: Mapped[str] = mapped_column(String(120))
    attempt: Mapped[int] = mapped_column(Integer)
    t_unix_s: Mapped[float] = mapped_column(Float)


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


def _record(r: RiskJobRow) -> JobRecord:
    return JobRecord(
        job_id=r.job_id,
        state=JobState(r.state),
        request=r.request,
        created_unix_s=r.created_unix_s,
        updated_unix_s=r.updated_unix_s,
        percent=r.percent,
        phase=r.phase,
        seq=r.seq,
        attempt=r.attempt,
        heartbeat_unix_s=r.heartbeat_unix_s,
        version_id=r.version_id,
        base_version=r.base_version,
        error=r.error,
        summary=r.summary or {},
        label=r.label or "",
    )


def _event(j: JobRecord) -> RiskJobEventRow:
    return RiskJobEventRow(
        job_id=j.job_id,
        seq=j.seq,
        state=j.state.value,
        percent=j.percent,
        phase=j.phase[:120],
        attempt=j.attempt,
        t_unix_s=j.updated_unix_s,
    )


def _apply(row: RiskJobRow, j: JobRecord) -> None:
    row.state = j.state.value
    row.percent = j.percent
    row.phase = j.phase[:120]
    row.seq = j.seq
    row.attempt = j.attempt
    row.version_id = j.version_id
    row.error = j.error
    row.summary = j.summary
    row.updated_unix_s = j.updated_unix_s
    row.heartbeat_unix_s = j.heartbeat_unix_s


class RiskJobStore:
    """Jobs and versions of risk maps in a :class:`~app.store.Store`'s database."""

    def __init__(self, store: Store) -> None:
        self.store = store
        self._sessions = sessionmaker(store.engine, expire_on_commit=False)

    def _lock(self, s: Session, job_id: str) -> RiskJobRow | None:
        q = select(RiskJobRow).where(RiskJobRow.job_id == job_id)
        if self.store.engine.dialect.name == "postgresql":
            q = q.with_for_update()
        return s.scalars(q).first()

    # ------------------------------------------------------------------ jobs
    def submit(
        self, job_id: str, request: dict[str, Any], label: str = "", base_version: str | None = None
    ) -> tuple[JobRecord, bool]:
        """Insert a queued job, or return the existing one; ``True`` when it must be (re)enqueued
        (new, or failed before and now queued again)."""
        now = time.time()
        with self._sessions.begin() as s:
            row = self._lock(s, job_id)
            if row is None:
                try:
                    with s.begin_nested():
                        s.add(
                            RiskJobRow(
                                job_id=job_id,
                                state=JobState.QUEUED.value,
                                percent=0.0,
                                phase="queued",
                                seq=1,
                                attempt=0,
                                request=request,
                                base_version=base_version,
                                summary={},
                                label=label,
                                created_unix_s=now,
                                updated_unix_s=now,
                            )
                        )
                        s.flush()
                        s.add(_event(_record(s.get(RiskJobRow, job_id))))  # type: ignore[arg-type]
                    return self.get_in(s, job_id), True
                except IntegrityError:  # the same request submitted concurrently
                    row = self._lock(s, job_id)
                    assert row is not None
            job = _record(row)
            if job.state is JobState.FAILED:
                job = advance(job, JobState.QUEUED, now, phase="queued", error=None)
                _apply(row, job)
                s.add(_event(job))
                return job, True
            return job, False

    def get_in(self, s: Session, job_id: str) -> JobRecord:
        row = s.get(RiskJobRow, job_id)
        assert row is not None
        return _record(row)

    def get(self, job_id: str) -> JobRecord | None:
        with self._sessions.begin() as s:
            row = s.get(RiskJobRow, job_id)
            return _record(row) if row is not None else None

    def list_jobs(self, limit: int = 100) -> list[JobRecord]:
        with self._sessions.begin() as s:
            q = select(RiskJobRow).order_by(RiskJobRow.created_unix_s.desc()).limit(limit)
            return [_record(r) for r in s.scalars(q)]

    def update(self, job_id: str, change: Callable[[JobRecord], JobRecord | None]) -> JobRecord | None:
        """Apply ``change`` (current record -> new record, or None for no change) in one transaction."""
        with self._sessions.begin() as s:
            row = self._lock(s, job_id)
            if row is None:
                return None
            old = _record(row)
            new = change(old)
            if new is None:
                return old
            _apply(row, new)
            if new.seq != old.seq:
                s.add(_event(new))
            return new

    def events_since(self, job_id: str, seq: int) -> list[dict[str, Any]]:
        """State changes of a job with ``seq`` greater than the given one, in order."""
        with self._sessions.begin() as s:
            q = (
                select(RiskJobEventRow)
                .where(RiskJobEventRow.job_id == job_id, RiskJobEventRow.seq > seq)
                .order_by(RiskJobEventRow.seq)
            )
            return [
                {
                    "seq": e.seq,
                    "state": e.state,
                    "percent": round(e.percent, 2),
                    "phase": e.phase,
                    "attempt": e.attempt,
                    "t_unix_s": e.t_unix_s,
                }
                for e in s.scalars(q)
            ]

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
