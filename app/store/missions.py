"""Drone missions in the store: one row per mission (``missions``), its events in order
(``mission_events``) and its flown track (``mission_track``).

The record is :class:`MissionRecord`. Every change is one transaction: :meth:`MissionStore.update` applies
a function of the current record under a row lock where the database has one (PostgreSQL); the events the
change produces are written in the same transaction with consecutive ``seq`` numbers, so a stream replays
them in order and none is lost when a process stops between the change and its announcement.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from sqlalchemy import JSON, Boolean, Float, Index, Integer, String, delete, func, select
from sqlalchemy.orm import Mapped, Session, mapped_column, sessionmaker

from app.store.store import Base, Store

__all__ = ["MissionEvent", "MissionEventRow", "MissionRecord", "MissionRow", "MissionStore", "TrackRow"]

#: the flown track keeps at most this many samples per mission (at 1 Hz: more than 5 hours)
MAX_TRACK_SAMPLES = 20_000


class MissionRow(Base):
    """One mission: its state, the Coordination Manager's assignments and the plan in force."""

    __tablename__ = "missions"
    mission_id: Mapped[str] = mapped_column(String(32), primary_key=True)
    vehicle_id: Mapped[str] = mapped_column(String(64), index=True)
    state: Mapped[str] = mapped_column(String(16), index=True)
    mission_type: Mapped[str] = mapped_column(String(32))
    priority: Mapped[int] = mapped_column(Integer)
    emergency: Mapped[bool] = mapped_column(Boolean, default=False)
    seq: Mapped[int] = mapped_column(Integer, default=0)
    owner: Mapped[str] = mapped_column(String(120), default="")
    request: Mapped[dict[str, Any]] = mapped_column(JSON)
    data: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    reason: Mapped[str | None] = mapped_column(String(1000), nullable=True)
    created_unix_s: Mapped[float] = mapped_column(Float)
    updated_unix_s: Mapped[float] = mapped_column(Float)

    __table_args__ = (Index("ix_missions_created", "created_unix_s"),)


class MissionEventRow(Base):
    """An event of a mission, in ``seq`` order."""

    __tablename__ = "mission_events"
    mission_id: Mapped[str] = mapped_column(String(32), primary_key=True)
    seq: Mapped[int] = mapped_column(Integer, primary_key=True)
    t_unix_s: Mapped[float] = mapped_column(Float)
    name: Mapped[str] = mapped_column(String(64))
    severity: Mapped[str] = mapped_column(String(16))
    message: Mapped[str] = mapped_column(String(1000))
    data: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)


class TrackRow(Base):
    """A reported position of a mission's vehicle (WGS84, altitude above the take-off point)."""

    __tablename__ = "mission_track"
    mission_id: Mapped[str] = mapped_column(String(32), primary_key=True)
    t_unix_s: Mapped[float] = mapped_column(Float, primary_key=True)
    lat_deg: Mapped[float] = mapped_column(Float)
    lon_deg: Mapped[float] = mapped_column(Float)
    alt_rel_m: Mapped[float] = mapped_column(Float)


@dataclass(frozen=True)
class MissionEvent:
    """Something that happened to a mission (``seq`` is given by the store)."""

    name: str
    message: str
    severity: str = "info"
    data: dict[str, Any] = field(default_factory=dict)
    seq: int = 0
    t_unix_s: float = 0.0

    def public(self, mission_id: str) -> dict[str, Any]:
        return {"mission_id": mission_id, "seq": self.seq, "t_unix_s": self.t_unix_s, "name": self.name,
                "severity": self.severity, "message": self.message, "data": self.data}


@dataclass(frozen=True)
class MissionRecord:
    """A mission as the Coordination Manager keeps it. ``state`` is a
    :class:`app.coordinator.machine.MissionState` value; ``data`` holds what the managers add as the mission
    goes on (operational area, risk map and plan ids, the plan in force, timetable, current item, ...)."""

    mission_id: str
    vehicle_id: str
    state: str
    mission_type: str
    priority: int
    request: dict[str, Any]
    created_unix_s: float
    updated_unix_s: float
    emergency: bool = False
    seq: int = 0
    owner: str = ""
    data: dict[str, Any] = field(default_factory=dict)
    reason: str | None = None

    def with_data(self, **changes: Any) -> MissionRecord:
        """A copy whose ``data`` has ``changes`` merged in (a value None removes the key)."""
        merged = {**self.data, **changes}
        return replace(self, data={k: v for k, v in merged.items() if v is not None})


def _record(r: MissionRow) -> MissionRecord:
    return MissionRecord(
        mission_id=r.mission_id, vehicle_id=r.vehicle_id, state=r.state, mission_type=r.mission_type,
        priority=r.priority, request=r.request, created_unix_s=r.created_unix_s,
        updated_unix_s=r.updated_unix_s, emergency=bool(r.emergency), seq=r.seq, owner=r.owner or "",
        data=dict(r.data or {}), reason=r.reason,
    )


def _apply(row: MissionRow, m: MissionRecord) -> None:
    row.state = m.state
    row.priority = m.priority
    row.emergency = m.emergency
    row.seq = m.seq
    row.data = m.data
    row.reason = None if m.reason is None else m.reason[:1000]
    row.updated_unix_s = m.updated_unix_s


Change = Callable[[MissionRecord], "tuple[MissionRecord, Sequence[MissionEvent]] | None"]


class MissionStore:
    """Missions on a :class:`~app.store.Store`'s database. Thread-safe (one session per call)."""

    def __init__(self, store: Store) -> None:
        self.store = store
        self._sessions = sessionmaker(store.engine, expire_on_commit=False)

    def _lock(self, s: Session, mission_id: str) -> MissionRow | None:
        q = select(MissionRow).where(MissionRow.mission_id == mission_id)
        if self.store.engine.dialect.name == "postgresql":
            q = q.with_for_update()
        return s.scalars(q).first()

    @staticmethod
    def _add_events(s: Session, m: MissionRecord, events: Sequence[MissionEvent], now: float
                    ) -> tuple[MissionRecord, list[MissionEvent]]:
        out = []
        seq = m.seq
        for e in events:
            seq += 1
            ev = replace(e, seq=seq, t_unix_s=now)
            s.add(MissionEventRow(mission_id=m.mission_id, seq=seq, t_unix_s=now, name=ev.name[:64],
                                  severity=ev.severity[:16], message=ev.message[:1000], data=ev.data))
            out.append(ev)
        return replace(m, seq=seq), out

    def create(self, m: MissionRecord, events: Iterable[MissionEvent] = ()) -> MissionRecord:
        """Insert a new mission (its id must be new) with its first events."""
        with self._sessions.begin() as s:
            m, _ = self._add_events(s, m, list(events), m.created_unix_s)
            row = MissionRow(mission_id=m.mission_id, vehicle_id=m.vehicle_id, mission_type=m.mission_type,
                             owner=m.owner[:120], request=m.request, created_unix_s=m.created_unix_s)
            _apply(row, m)
            s.add(row)
        return m

    def get(self, mission_id: str) -> MissionRecord | None:
        with self._sessions.begin() as s:
            row = s.get(MissionRow, mission_id)
            return _record(row) if row is not None else None

    def list(self, limit: int = 100, *, states: Iterable[str] | None = None,
             vehicle_id: str | None = None) -> list[MissionRecord]:
        """Missions newest first, optionally only in ``states`` / of one vehicle."""
        q = select(MissionRow).order_by(MissionRow.created_unix_s.desc()).limit(limit)
        if states is not None:
            q = q.where(MissionRow.state.in_(list(states)))
        if vehicle_id is not None:
            q = q.where(MissionRow.vehicle_id == vehicle_id)
        with self._sessions.begin() as s:
            return [_record(r) for r in s.scalars(q)]

    def update(self, mission_id: str, change: Change) -> tuple[MissionRecord | None, list[MissionEvent]]:
        """Apply ``change`` (current record -> (new record, its events), or None for no change) in one
        transaction; returns the record after it (None if there is no such mission) and the events written."""
        with self._sessions.begin() as s:
            row = self._lock(s, mission_id)
            if row is None:
                return None, []
            old = _record(row)
            out = change(old)
            if out is None:
                return old, []
            new, events = out
            now = time.time()
            new, written = self._add_events(s, replace(new, updated_unix_s=now), list(events), now)
            _apply(row, new)
            return new, written

    def events(self, mission_id: str, after_seq: int = 0, limit: int = 1000) -> list[MissionEvent]:
        """The mission's events with ``seq > after_seq``, in order."""
        q = (select(MissionEventRow).where(MissionEventRow.mission_id == mission_id,
                                           MissionEventRow.seq > after_seq)
             .order_by(MissionEventRow.seq).limit(limit))
        with self._sessions.begin() as s:
            return [MissionEvent(r.name, r.message, r.severity, dict(r.data or {}), r.seq, r.t_unix_s)
                    for r in s.scalars(q)]

    def add_track(self, mission_id: str, samples: Iterable[tuple[float, float, float, float]]) -> None:
        """Append ``(t_unix_s, lat_deg, lon_deg, alt_rel_m)`` samples (a repeated time is ignored)."""
        rows = list(samples)
        if not rows:
            return
        with self._sessions.begin() as s:
            last = s.scalar(select(func.max(TrackRow.t_unix_s)).where(TrackRow.mission_id == mission_id))
            n = s.scalar(select(func.count()).select_from(TrackRow).where(TrackRow.mission_id == mission_id))
            for t, lat, lon, alt in rows:
                if last is not None and t <= last:
                    continue
                if (n or 0) >= MAX_TRACK_SAMPLES:
                    break
                s.add(TrackRow(mission_id=mission_id, t_unix_s=t, lat_deg=lat, lon_deg=lon, alt_rel_m=alt))
                last, n = t, (n or 0) + 1

    def track(self, mission_id: str) -> list[tuple[float, float, float, float]]:
        """The flown track, oldest first: ``(t_unix_s, lat_deg, lon_deg, alt_rel_m)``."""
        q = select(TrackRow).where(TrackRow.mission_id == mission_id).order_by(TrackRow.t_unix_s)
        with self._sessions.begin() as s:
            return [(r.t_unix_s, r.lat_deg, r.lon_deg, r.alt_rel_m) for r in s.scalars(q)]

    def delete(self, mission_id: str) -> None:
        """Remove a mission with its events and track (tests and retention only)."""
        with self._sessions.begin() as s:
            for table in (TrackRow, MissionEventRow, MissionRow):
                s.execute(delete(table).where(table.mission_id == mission_id))
