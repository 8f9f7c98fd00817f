"""Plan jobs and repairs in the durable store (tables on :class:`app.store.store.Base`).

A record holds the request, the job status and the key of the result file; the results themselves (paths,
profiles, repair state) live under ``data_dir/plans/<plan_id>`` (:mod:`app.navigator.uav.files`).
Each write is
one transaction.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from sqlalchemy import JSON, Float, String, select
from sqlalchemy.orm import Mapped, Session, mapped_column, sessionmaker

from app.store.store import Base, Store

__all__ = ["JOB_STATES", "PlanRecord", "PlanRow", "PlanStore", "RepairRecord", "RepairRow"]

#: job states, in order; ``succeeded`` / ``failed`` are final
JOB_STATES = ("queued", "running", "succeeded", "failed")


class PlanRow(Base):
    """A plan job."""

    __tablename__ = "plans"
    plan_id: Mapped[str] = mapped_column(String(32), primary_key=True)
    created_unix_s: Mapped[float] = mapped_column(Float, index=True)
    updated_unix_s: Mapped[float] = mapped_column(Float)
    status: Mapped[str] = mapped_column(String(16), default="queued")
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    name: Mapped[str] = mapped_column(String(120), default="")
    owner: Mapped[str] = mapped_column(String(120), default="")
    map_version: Mapped[str] = mapped_column(String(80))
    planner: Mapped[str] = mapped_column(String(40))
    request: Mapped[dict[str, Any]] = mapped_column(JSON)
    result_key: Mapped[str | None] = mapped_column(String(200), nullable=True)
    error: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    state_revision: Mapped[str | None] = mapped_column(String(64), nullable=True)
    summary: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)


class RepairRow(Base):
    """A repair of a plan on a new map version."""

    __tablename__ = "plan_repairs"
    repair_id: Mapped[str] = mapped_column(String(32), primary_key=True)
    plan_id: Mapped[str] = mapped_column(String(32), index=True)
    created_unix_s: Mapped[float] = mapped_column(Float)
    updated_unix_s: Mapped[float] = mapped_column(Float)
    status: Mapped[str] = mapped_column(String(16), default="queued")
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    request: Mapped[dict[str, Any]] = mapped_column(JSON)
    base_revision: Mapped[str] = mapped_column(String(64))
    result_key: Mapped[str | None] = mapped_column(String(200), nullable=True)
    error: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)


@dataclass(frozen=True)
class PlanRecord:
    plan_id: str
    created_unix_s: float
    updated_unix_s: float
    status: str
    progress: float
    name: str
    owner: str
    map_version: str
    planner: str
    request: dict[str, Any]
    result_key: str | None
    error: dict[str, Any] | None
    state_revision: str | None
    summary: dict[str, Any] | None


@dataclass(frozen=True)
class RepairRecord:
    repair_id: str
    plan_id: str
    created_unix_s: float
    updated_unix_s: float
    status: str
    progress: float
    request: dict[str, Any]
    base_revision: str
    result_key: str | None
    error: dict[str, Any] | None


def _plan_record(r: PlanRow) -> PlanRecord:
    return PlanRecord(r.plan_id, r.created_unix_s, r.updated_unix_s, r.status, r.progress, r.name, r.owner,
                   r.map_version, r.planner, r.request, r.result_key, r.error, r.state_revision, r.summary)


def _repair_record(r: RepairRow) -> RepairRecord:
    return RepairRecord(r.repair_id, r.plan_id, r.created_unix_s, r.updated_unix_s, r.status, r.progress,
                     r.request, r.base_revision, r.result_key, r.error)


class PlanStore:
    """Plan and repair records on a :class:`Store`'s engine (creates its two tables if missing)."""

    def __init__(self, store: Store) -> None:
        self.store = store
        md = Base.metadata
        tables = [md.tables[PlanRow.__tablename__], md.tables[RepairRow.__tablename__]]
        Base.metadata.create_all(store.engine, tables=tables)
        self._sessions = sessionmaker(store.engine, expire_on_commit=False)

    @contextmanager
    def _tx(self) -> Iterator[Session]:
        with self._sessions.begin() as s:
            yield s

    # ------------------------------------------------------------------ plans
    def create_plan(
        self, plan_id: str, request: dict[str, Any], *, name: str = "", owner: str = ""
    ) -> PlanRecord:
        now = time.time()
        rec = PlanRow(plan_id=plan_id, created_unix_s=now, updated_unix_s=now, status="queued",
                         progress=0.0, name=name, owner=owner, map_version=str(request["map_version"]),
                         planner=str(request.get("planner", "riskastar")), request=request)
        with self._tx() as s:
            s.add(rec)
        return _plan_record(rec)

    def get_plan(self, plan_id: str) -> PlanRecord | None:
        with self._tx() as s:
            rec = s.get(PlanRow, plan_id)
            return _plan_record(rec) if rec is not None else None

    def list_plans(self, limit: int = 50) -> list[PlanRecord]:
        with self._tx() as s:
            q = select(PlanRow).order_by(PlanRow.created_unix_s.desc()).limit(limit)
            return [_plan_record(r) for r in s.scalars(q)]

    def update_plan(self, plan_id: str, **fields: Any) -> PlanRecord | None:
        """Set ``status``, ``progress``, ``result_key``, ``error``, ``state_revision`` or ``summary``."""
        allowed = {"status", "progress", "result_key", "error", "state_revision", "summary"}
        bad = set(fields) - allowed
        if bad:
            raise ValueError(f"cannot update {sorted(bad)}")
        if "status" in fields and fields["status"] not in JOB_STATES:
            raise ValueError(f"unknown job state {fields['status']!r}")
        with self._tx() as s:
            rec = s.get(PlanRow, plan_id)
            if rec is None:
                return None
            for k, v in fields.items():
                setattr(rec, k, v)
            rec.updated_unix_s = time.time()
            return _plan_record(rec)

    def advance_state(self, plan_id: str, expected: str | None, new: str) -> bool:
        """Compare-and-set the plan's current repair-state revision (False if another repair moved it)."""
        with self._tx() as s:
            rec = s.get(PlanRow, plan_id, with_for_update=True)
            if rec is None or rec.state_revision != expected:
                return False
            rec.state_revision = new
            rec.updated_unix_s = time.time()
            return True

    # ------------------------------------------------------------------ repairs
    def create_repair(
        self, repair_id: str, plan_id: str, request: dict[str, Any], base_revision: str
    ) -> RepairRecord:
        now = time.time()
        rec = RepairRow(repair_id=repair_id, plan_id=plan_id, created_unix_s=now, updated_unix_s=now,
                           status="queued", progress=0.0, request=request, base_revision=base_revision)
        with self._tx() as s:
            s.add(rec)
        return _repair_record(rec)

    def get_repair(self, repair_id: str) -> RepairRecord | None:
        with self._tx() as s:
            rec = s.get(RepairRow, repair_id)
            return _repair_record(rec) if rec is not None else None

    def list_repairs(self, plan_id: str) -> list[RepairRecord]:
        with self._tx() as s:
            q = select(RepairRow).where(RepairRow.plan_id == plan_id)
            q = q.order_by(RepairRow.created_unix_s)
            return [_repair_record(r) for r in s.scalars(q)]

    def update_repair(self, repair_id: str, **fields: Any) -> RepairRecord | None:
        allowed = {"status", "progress", "result_key", "error"}
        bad = set(fields) - allowed
        if bad:
            raise ValueError(f"cannot update {sorted(bad)}")
        with self._tx() as s:
            rec = s.get(RepairRow, repair_id)
            if rec is None:
                return None
            for k, v in fields.items():
                setattr(rec, k, v)
            rec.updated_unix_s = time.time()
            return _repair_record(rec)
