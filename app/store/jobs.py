"""Jobs of every kind in one table (``jobs``) and their state changes in another (``job_events``).

The record is :class:`app.navigator.jobs.JobRecord`; a job's key is ``(kind, job_id)``. Every change is
one transaction: :meth:`JobStore.update` applies a function of the current record under a row lock where
the database has one (PostgreSQL), and a change that bumps ``seq`` (a transition of the state machine,
:func:`app.navigator.jobs.advance`) is also written to ``job_events``, so a stream can replay them in order.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from sqlalchemy import JSON, Float, Index, Integer, String, delete, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Mapped, Session, mapped_column, sessionmaker

from app.navigator.jobs import JobKind, JobRecord, JobState, advance
from app.store.store import Base, Store

__all__ = ["JobEventRow", "JobRow", "JobStore"]


class JobRow(Base):
    """One job: the state machine's fields, the request, and where its result is."""

    __tablename__ = "jobs"
    kind: Mapped[str] = mapped_column(String(16), primary_key=True)
    job_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    state: Mapped[str] = mapped_column(String(16), index=True)
    percent: Mapped[float] = mapped_column(Float, default=0.0)
    phase: Mapped[str] = mapped_column(String(120), default="queued")
    seq: Mapped[int] = mapped_column(Integer, default=0)
    attempt: Mapped[int] = mapped_column(Integer, default=0)
    request: Mapped[dict[str, Any]] = mapped_column(JSON)
    parent_id: Mapped[str | None] = mapped_column(String(64), nullable=True)
    label: Mapped[str] = mapped_column(String(200), default="")
    owner: Mapped[str] = mapped_column(String(120), default="")
    result_key: Mapped[str | None] = mapped_column(String(200), nullable=True)
    error: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    summary: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    meta: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    created_unix_s: Mapped[float] = mapped_column(Float)
    updated_unix_s: Mapped[float] = mapped_column(Float)
    heartbeat_unix_s: Mapped[float | None] = mapped_column(Float, nullable=True)

    __table_args__ = (
        Index("ix_jobs_kind_created", "kind", "created_unix_s"),
        Index("ix_jobs_kind_parent", "kind", "parent_id"),
    )


class JobEventRow(Base):
    """A state change of a job, in ``seq`` order (the WebSocket replays them, none coalesced)."""

    __tablename__ = "job_events"
    kind: Mapped[str] = mapped_column(String(16), primary_key=True)
    job_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    seq: Mapped[int] = mapped_column(Integer, primary_key=True)
    state: Mapped[str] = mapped_column(String(16))
    percent: Mapped[float] = mapped_column(Float)
    phase: Mapped[str] = mapped_column(String(120))
    attempt: Mapped[int] = mapped_column(Integer)
    t_unix_s: Mapped[float] = mapped_column(Float)


def _record(r: JobRow) -> JobRecord:
    return JobRecord(
        kind=JobKind(r.kind),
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
        parent_id=r.parent_id,
        label=r.label or "",
        owner=r.owner or "",
        result_key=r.result_key,
        error=r.error,
        summary=r.summary or {},
        meta=r.meta or {},
    )


def _event(j: JobRecord) -> JobEventRow:
    return JobEventRow(
        kind=j.kind.value,
        job_id=j.job_id,
        seq=j.seq,
        state=j.state.value,
        percent=j.percent,
        phase=j.phase[:120],
        attempt=j.attempt,
        t_unix_s=j.updated_unix_s,
    )


def _apply(row: JobRow, j: JobRecord) -> None:
    """Write the mutable fields (kind, id, request, parent, creation time never change)."""
    row.state = j.state.value
    row.percent = j.percent
    row.phase = j.phase[:120]
    row.seq = j.seq
    row.attempt = j.attempt
    row.label = j.label[:200]
    row.result_key = j.result_key
    row.error = j.error
    row.summary = j.summary
    row.meta = j.meta
    row.updated_unix_s = j.updated_unix_s
    row.heartbeat_unix_s = j.heartbeat_unix_s


class JobStore:
    """Jobs of every kind in a :class:`~app.store.Store`'s database. Thread-safe (one session per call)."""

    def __init__(self, store: Store) -> None:
        self.store = store
        self._sessions = sessionmaker(store.engine, expire_on_commit=False)

    def _lock(self, s: Session, kind: JobKind, job_id: str) -> JobRow | None:
        q = select(JobRow).where(JobRow.kind == kind.value, JobRow.job_id == job_id)
        if self.store.engine.dialect.name == "postgresql":
            q = q.with_for_update()
        return s.scalars(q).first()

    def submit(
        self,
        kind: JobKind,
        job_id: str,
        request: dict[str, Any],
        *,
        label: str = "",
        owner: str = "",
        parent_id: str | None = None,
        meta: dict[str, Any] | None = None,
    ) -> tuple[JobRecord, bool]:
        """Insert a queued job, or return the existing one; ``True`` when it must be (re)enqueued
        (new, or failed before and now queued again)."""
        now = time.time()
        new = JobRecord(
            kind, job_id, JobState.QUEUED, request, now, now, phase="queued", seq=1, label=label[:200],
            owner=owner[:120], parent_id=parent_id, meta=dict(meta or {}),
        )
        with self._sessions.begin() as s:
            row = self._lock(s, kind, job_id)
            if row is None:
                try:
                    with s.begin_nested():
                        row = JobRow(kind=kind.value, job_id=job_id, request=request, parent_id=parent_id,
                                     owner=new.owner, created_unix_s=now)
                        _apply(row, new)
                        s.add(row)
                        s.flush()
                        s.add(_event(new))
                    return new, True
                except IntegrityError:  # the same request submitted concurrently
                    row = self._lock(s, kind, job_id)
                    assert row is not None
            job = _record(row)
            if job.state is JobState.FAILED:
                job = advance(job, JobState.QUEUED, now, phase="queued", error=None)
                _apply(row, job)
                s.add(_event(job))
                return job, True
            return job, False

    def discard(self, kind: JobKind, job_id: str) -> None:
        """Delete a job and its events: for a job recorded but never enqueued (the broker was down), which
        must not stay ``queued`` for ever. Nothing happens if there is no such job."""
        with self._sessions.begin() as s:
            s.execute(delete(JobEventRow).where(JobEventRow.kind == kind.value, JobEventRow.job_id == job_id))
            s.execute(delete(JobRow).where(JobRow.kind == kind.value, JobRow.job_id == job_id))

    def get(self, kind: JobKind, job_id: str) -> JobRecord | None:
        with self._sessions.begin() as s:
            row = s.get(JobRow, (kind.value, job_id))
            return _record(row) if row is not None else None

    def list_jobs(
        self, kind: JobKind, limit: int = 100, *, parent_id: str | None = None, oldest_first: bool = False,
        states: tuple[JobState, ...] | None = None,
    ) -> list[JobRecord]:
        """Jobs of ``kind`` (of one ``parent_id``, in one of ``states``, if given), newest first unless
        ``oldest_first``."""
        order = JobRow.created_unix_s.asc() if oldest_first else JobRow.created_unix_s.desc()
        q = select(JobRow).where(JobRow.kind == kind.value).order_by(order).limit(limit)
        if parent_id is not None:
            q = q.where(JobRow.parent_id == parent_id)
        if states is not None:
            q = q.where(JobRow.state.in_([st.value for st in states]))
        with self._sessions.begin() as s:
            return [_record(r) for r in s.scalars(q)]

    def update(
        self, kind: JobKind, job_id: str, change: Callable[[JobRecord], JobRecord | None]
    ) -> JobRecord | None:
        """Apply ``change`` (current record -> new record, or None for no change) in one transaction;
        the record after it (None if there is no such job)."""
        with self._sessions.begin() as s:
            row = self._lock(s, kind, job_id)
            if row is None:
                return None
            old = _record(row)
            new = change(old)
            if new is None:
                return old
            if (new.kind, new.job_id) != (old.kind, old.job_id):
                raise ValueError(f"a change may not rename job {kind.value}/{job_id}")
            _apply(row, new)
            if new.seq != old.seq:
                s.add(_event(new))
            return new

    def events_since(self, kind: JobKind, job_id: str, seq: int) -> list[dict[str, Any]]:
        """State changes of a job with ``seq`` greater than the given one, in order."""
        q = (
            select(JobEventRow)
            .where(JobEventRow.kind == kind.value, JobEventRow.job_id == job_id, JobEventRow.seq > seq)
            .order_by(JobEventRow.seq)
        )
        with self._sessions.begin() as s:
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
