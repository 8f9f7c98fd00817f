"""The Courier service in the store: visits (``courier_visits``), each robot's service state
(``courier_robots``) and every event of the service (``courier_events``, one ``seq`` across the service so
the apps' channel replays them in order and none is lost between a change and its announcement).

Every change is one transaction: :meth:`CourierStore.update_visit` / :meth:`CourierStore.update_robot` apply a
function of the current record (under a row lock on PostgreSQL) and write its events in the same transaction.
State times (``since_unix_s``) are stored, so a restarted manager counts time-outs from them.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from sqlalchemy import JSON, Boolean, Float, Integer, String, delete, func, select
from sqlalchemy.orm import Mapped, Session, mapped_column, sessionmaker

from app.store.store import Base, Store

__all__ = ["CourierEvent", "CourierRobotRecord", "CourierStore", "VisitRecord"]


class VisitRow(Base):
    """A visitor's request and where it is."""

    __tablename__ = "courier_visits"
    visit_id: Mapped[str] = mapped_column(String(32), primary_key=True)
    visitor_name: Mapped[str] = mapped_column(String(120))
    receiver_id: Mapped[str] = mapped_column(String(64), index=True)
    alone: Mapped[bool] = mapped_column(Boolean)
    state: Mapped[str] = mapped_column(String(24), index=True)
    since_unix_s: Mapped[float] = mapped_column(Float)
    created_unix_s: Mapped[float] = mapped_column(Float, index=True)
    updated_unix_s: Mapped[float] = mapped_column(Float)
    robot_id: Mapped[str | None] = mapped_column(String(64), nullable=True)
    reason: Mapped[str | None] = mapped_column(String(300), nullable=True)


class CourierRobotRow(Base):
    """One robot's Courier service state (the robot machine's record)."""

    __tablename__ = "courier_robots"
    robot_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    state: Mapped[str] = mapped_column(String(24))
    since_unix_s: Mapped[float] = mapped_column(Float)
    updated_unix_s: Mapped[float] = mapped_column(Float)
    dock_id: Mapped[str] = mapped_column(String(64), default="")
    data: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)


class CourierEventRow(Base):
    """An event of the Courier service, in ``seq`` order."""

    __tablename__ = "courier_events"
    seq: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    t_unix_s: Mapped[float] = mapped_column(Float)
    name: Mapped[str] = mapped_column(String(64))
    severity: Mapped[str] = mapped_column(String(16))
    message: Mapped[str] = mapped_column(String(1000))
    robot_id: Mapped[str | None] = mapped_column(String(64), nullable=True, index=True)
    visit_id: Mapped[str | None] = mapped_column(String(32), nullable=True, index=True)
    receiver_id: Mapped[str | None] = mapped_column(String(64), nullable=True)
    audience: Mapped[str] = mapped_column(String(16), default="all")
    data: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)


@dataclass(frozen=True)
class VisitRecord:
    visit_id: str
    visitor_name: str
    receiver_id: str
    alone: bool
    state: str
    since_unix_s: float
    created_unix_s: float
    updated_unix_s: float = 0.0
    robot_id: str | None = None
    reason: str | None = None


@dataclass(frozen=True)
class CourierRobotRecord:
    """``data`` holds the machine's fields beyond state and time (visit, office, resume, reason, goal ...)."""

    robot_id: str
    state: str
    since_unix_s: float
    dock_id: str = ""
    data: dict[str, Any] = field(default_factory=dict)
    updated_unix_s: float = 0.0


@dataclass(frozen=True)
class CourierEvent:
    """Something that happened in the service (``seq`` and ``t_unix_s`` are given by the store when 0).
    ``audience``: who it is for (``all``, ``kiosk``, ``receiver``, ``tablet``, ``operator``)."""

    name: str
    message: str
    severity: str = "info"
    robot_id: str | None = None
    visit_id: str | None = None
    receiver_id: str | None = None
    audience: str = "all"
    data: dict[str, Any] = field(default_factory=dict)
    seq: int = 0
    t_unix_s: float = 0.0

    def public(self) -> dict[str, Any]:
        return {"seq": self.seq, "t_unix_s": self.t_unix_s, "name": self.name, "severity": self.severity,
                "message": self.message, "robot_id": self.robot_id, "visit_id": self.visit_id,
                "receiver_id": self.receiver_id, "audience": self.audience, "data": self.data}


def _visit(r: VisitRow) -> VisitRecord:
    return VisitRecord(r.visit_id, r.visitor_name, r.receiver_id, bool(r.alone), r.state, r.since_unix_s,
                       r.created_unix_s, r.updated_unix_s, r.robot_id, r.reason)


def _robot(r: CourierRobotRow) -> CourierRobotRecord:
    return CourierRobotRecord(r.robot_id, r.state, r.since_unix_s, r.dock_id or "", dict(r.data or {}),
                              r.updated_unix_s)


def _event(r: CourierEventRow) -> CourierEvent:
    return CourierEvent(r.name, r.message, r.severity, r.robot_id, r.visit_id, r.receiver_id, r.audience,
                        dict(r.data or {}), r.seq, r.t_unix_s)


VisitChange = Callable[[VisitRecord], "tuple[VisitRecord, Sequence[CourierEvent]] | None"]
RobotChange = Callable[[CourierRobotRecord | None],
                       "tuple[CourierRobotRecord, Sequence[CourierEvent]] | None"]


class CourierStore:
    """The Courier tables on a :class:`~app.store.Store`'s database. Thread-safe (one session per call)."""

    def __init__(self, store: Store) -> None:
        self.store = store
        self._sessions = sessionmaker(store.engine, expire_on_commit=False)

    def _locked(self, s: Session, row: type[Any], key: str) -> Any:
        col = row.visit_id if row is VisitRow else row.robot_id
        q = select(row).where(col == key)
        if self.store.engine.dialect.name == "postgresql":
            q = q.with_for_update()
        return s.scalars(q).first()

    @staticmethod
    def _write(s: Session, events: Iterable[CourierEvent], now: float) -> list[CourierEvent]:
        rows = []
        for e in events:
            row = CourierEventRow(t_unix_s=e.t_unix_s or now, name=e.name[:64], severity=e.severity[:16],
                                  message=e.message[:1000], robot_id=e.robot_id, visit_id=e.visit_id,
                                  receiver_id=e.receiver_id, audience=e.audience[:16], data=e.data)
            s.add(row)
            rows.append((e, row))
        s.flush()
        return [replace(e, seq=row.seq, t_unix_s=row.t_unix_s) for e, row in rows]

    # ------------------------------------------------------------------ visits
    def create_visit(self, v: VisitRecord, events: Iterable[CourierEvent] = ()) -> tuple[VisitRecord,
                                                                                        list[CourierEvent]]:
        now = time.time()
        v = replace(v, updated_unix_s=now)
        with self._sessions.begin() as s:
            s.add(VisitRow(visit_id=v.visit_id, visitor_name=v.visitor_name[:120], receiver_id=v.receiver_id,
                           alone=v.alone, state=v.state, since_unix_s=v.since_unix_s,
                           created_unix_s=v.created_unix_s, updated_unix_s=now, robot_id=v.robot_id,
                           reason=v.reason))
            written = self._write(s, events, now)
        return v, written

    def get_visit(self, visit_id: str) -> VisitRecord | None:
        with self._sessions.begin() as s:
            row = s.get(VisitRow, visit_id)
            return _visit(row) if row is not None else None

    def list_visits(self, limit: int = 100, *, states: Iterable[str] | None = None,
                    receiver_id: str | None = None) -> list[VisitRecord]:
        """Visits newest first, optionally only in ``states`` / for one receiver."""
        q = select(VisitRow).order_by(VisitRow.created_unix_s.desc()).limit(limit)
        if states is not None:
            q = q.where(VisitRow.state.in_(list(states)))
        if receiver_id is not None:
            q = q.where(VisitRow.receiver_id == receiver_id)
        with self._sessions.begin() as s:
            return [_visit(r) for r in s.scalars(q)]

    def update_visit(self, visit_id: str, change: VisitChange
                     ) -> tuple[VisitRecord | None, list[CourierEvent]]:
        """Apply ``change`` in one transaction: the visit after it (None: no such visit) and the events
        written."""
        with self._sessions.begin() as s:
            row = self._locked(s, VisitRow, visit_id)
            if row is None:
                return None, []
            out = change(_visit(row))
            if out is None:
                return _visit(row), []
            new, events = out
            now = time.time()
            row.state, row.since_unix_s, row.robot_id = new.state, new.since_unix_s, new.robot_id
            row.reason = None if new.reason is None else new.reason[:300]
            row.updated_unix_s = now
            written = self._write(s, events, now)
            return _visit(row), written

    # ------------------------------------------------------------------ robots
    def get_robot(self, robot_id: str) -> CourierRobotRecord | None:
        with self._sessions.begin() as s:
            row = s.get(CourierRobotRow, robot_id)
            return _robot(row) if row is not None else None

    def list_robots(self) -> list[CourierRobotRecord]:
        with self._sessions.begin() as s:
            return [_robot(r) for r in s.scalars(select(CourierRobotRow).order_by(CourierRobotRow.robot_id))]

    def update_robot(self, robot_id: str, change: RobotChange) -> tuple[CourierRobotRecord | None,
                                                                          list[CourierEvent]]:
        """Apply ``change`` (current record, None if the robot has none yet -> new record and events, or None
        for no change) in one transaction; the record after it and the events written."""
        with self._sessions.begin() as s:
            row = self._locked(s, CourierRobotRow, robot_id)
            old = _robot(row) if row is not None else None
            out = change(old)
            if out is None:
                return old, []
            new, events = out
            now = time.time()
            if row is None:
                row = CourierRobotRow(robot_id=robot_id)
                s.add(row)
            row.state, row.since_unix_s = new.state, new.since_unix_s
            row.dock_id, row.data = new.dock_id, new.data
            row.updated_unix_s = now
            written = self._write(s, events, now)
            return _robot(row), written

    # ------------------------------------------------------------------ events
    def add_events(self, events: Iterable[CourierEvent]) -> list[CourierEvent]:
        with self._sessions.begin() as s:
            return self._write(s, list(events), time.time())

    def events(self, after_seq: int = 0, limit: int = 1000, *, visit_id: str | None = None
               ) -> list[CourierEvent]:
        """Events with ``seq > after_seq``, in order (optionally of one visit)."""
        q = select(CourierEventRow).where(CourierEventRow.seq > after_seq)
        if visit_id is not None:
            q = q.where(CourierEventRow.visit_id == visit_id)
        with self._sessions.begin() as s:
            return [_event(r) for r in s.scalars(q.order_by(CourierEventRow.seq).limit(limit))]

    def first_event_times(self, names: Iterable[str], since_unix_s: float = 0.0
                          ) -> dict[str, dict[str, float]]:
        """When each event of ``names`` first happened to each visit registered since ``since_unix_s``:
        visit id -> event name -> Unix s (one grouped query; the service metrics' milestones)."""
        q = (select(CourierEventRow.visit_id, CourierEventRow.name, func.min(CourierEventRow.t_unix_s))
             .join(VisitRow, VisitRow.visit_id == CourierEventRow.visit_id)
             .where(VisitRow.created_unix_s >= since_unix_s, CourierEventRow.name.in_(list(names)))
             .group_by(CourierEventRow.visit_id, CourierEventRow.name))
        out: dict[str, dict[str, float]] = {}
        with self._sessions.begin() as s:
            for vid, name, t in s.execute(q):
                out.setdefault(str(vid), {})[str(name)] = float(t)
        return out

    def list_visits_since(self, since_unix_s: float) -> list[VisitRecord]:
        """Every visit registered since ``since_unix_s``, oldest first."""
        q = select(VisitRow).where(VisitRow.created_unix_s >= since_unix_s).order_by(VisitRow.created_unix_s)
        with self._sessions.begin() as s:
            return [_visit(r) for r in s.scalars(q)]

    def last_seq(self) -> int:
        with self._sessions.begin() as s:
            return int(s.scalar(select(func.max(CourierEventRow.seq))) or 0)

    def clear(self) -> None:
        """Remove every Courier row (tests only)."""
        with self._sessions.begin() as s:
            for table in (CourierEventRow, VisitRow, CourierRobotRow):
                s.execute(delete(table))
