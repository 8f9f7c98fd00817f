"""SQLAlchemy 2 store. Every write is one transaction, so a failed request never leaves half a change."""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from sqlalchemy import JSON, Boolean, Float, Index, Integer, String, create_engine, event, select, text
from sqlalchemy.engine import Engine
from sqlalchemy.orm import DeclarativeBase, Mapped, Session, mapped_column, sessionmaker


class Base(DeclarativeBase):
    pass


class AgentRow(Base):
    """A vehicle or robot, registered on first contact; keeps its last state across restarts."""

    __tablename__ = "agents"
    key: Mapped[str] = mapped_column(String(80), primary_key=True)  # "{kind}/{agent_id}"
    kind: Mapped[str] = mapped_column(String(16), index=True)
    agent_id: Mapped[str] = mapped_column(String(64))
    first_seen_unix_s: Mapped[float] = mapped_column(Float)
    last_seen_unix_s: Mapped[float] = mapped_column(Float)
    last_state: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    link_state: Mapped[str] = mapped_column(String(16), default="disconnected")
    link_rtt_ms: Mapped[float | None] = mapped_column(Float, nullable=True)


class TokenRow(Base):
    """A bearer token: only its SHA-256 is stored."""

    __tablename__ = "tokens"
    token_id: Mapped[str] = mapped_column(String(32), primary_key=True)
    name: Mapped[str] = mapped_column(String(120))
    role: Mapped[str] = mapped_column(String(16))
    token_sha256: Mapped[str] = mapped_column(String(64), unique=True)
    created_unix_s: Mapped[float] = mapped_column(Float)
    revoked: Mapped[bool] = mapped_column(Boolean, default=False)


class EventRow(Base):
    """An event from an agent or from the cloud (link changes, contingencies, command outcomes)."""

    __tablename__ = "events"
    event_id: Mapped[str] = mapped_column(String(40), primary_key=True)
    source_kind: Mapped[str] = mapped_column(String(16))
    source_id: Mapped[str] = mapped_column(String(64))
    t_unix_s: Mapped[float] = mapped_column(Float)
    name: Mapped[str] = mapped_column(String(80))
    severity: Mapped[str] = mapped_column(String(16))
    message: Mapped[str] = mapped_column(String(1000), default="")
    data: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)

    __table_args__ = (Index("ix_events_t", "t_unix_s"),)


class AuditRow(Base):
    """A command sent to a vehicle or robot through the API: who (token id, role), what, to whom, outcome."""

    __tablename__ = "audit"
    audit_id: Mapped[str] = mapped_column(String(32), primary_key=True)
    t_unix_s: Mapped[float] = mapped_column(Float)
    token_id: Mapped[str] = mapped_column(String(32))
    role: Mapped[str] = mapped_column(String(16))
    command: Mapped[str] = mapped_column(String(40))
    target_kind: Mapped[str] = mapped_column(String(16))
    target_id: Mapped[str] = mapped_column(String(64))
    params: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    result: Mapped[str] = mapped_column(String(64))
    status_code: Mapped[int] = mapped_column(Integer)

    __table_args__ = (Index("ix_audit_t", "t_unix_s"),)


class HoldRow(Base):
    """An operator hold on a vehicle or robot: automatic clients' goals and missions for it are refused until
    an operator releases it (:mod:`app.fleet.holds`)."""

    __tablename__ = "holds"
    key: Mapped[str] = mapped_column(String(80), primary_key=True)  # "{kind}/{agent_id}"
    kind: Mapped[str] = mapped_column(String(16))
    agent_id: Mapped[str] = mapped_column(String(64))
    token_id: Mapped[str] = mapped_column(String(32))
    holder: Mapped[str] = mapped_column(String(120))  # the token's name
    command: Mapped[str] = mapped_column(String(40))  # the operator command that set (or last renewed) it
    since_unix_s: Mapped[float] = mapped_column(Float)
    updated_unix_s: Mapped[float] = mapped_column(Float)


@dataclass(frozen=True)
class HoldRecord:
    """An operator hold (plain, detached from the session)."""

    kind: str
    agent_id: str
    token_id: str
    holder: str
    command: str
    since_unix_s: float
    updated_unix_s: float


@dataclass(frozen=True)
class AgentRecord:
    """A registry record (plain, detached from the session)."""

    kind: str
    agent_id: str
    first_seen_unix_s: float
    last_seen_unix_s: float
    last_state: dict[str, Any] | None
    link_state: str
    link_rtt_ms: float | None


@dataclass(frozen=True)
class TokenRecord:
    token_id: str
    name: str
    role: str
    token_sha256: str
    created_unix_s: float
    revoked: bool


@dataclass(frozen=True)
class EventRecord:
    event_id: str
    source_kind: str
    source_id: str
    t_unix_s: float
    name: str
    severity: str
    message: str
    data: dict[str, Any]


@dataclass(frozen=True)
class AuditRecord:
    audit_id: str
    t_unix_s: float
    token_id: str
    role: str
    command: str
    target_kind: str
    target_id: str
    params: dict[str, Any]
    result: str
    status_code: int


def _agent_record(r: AgentRow) -> AgentRecord:
    return AgentRecord(
        r.kind, r.agent_id, r.first_seen_unix_s, r.last_seen_unix_s, r.last_state, r.link_state, r.link_rtt_ms
    )


def _hold_record(r: HoldRow) -> HoldRecord:
    return HoldRecord(r.kind, r.agent_id, r.token_id, r.holder, r.command, r.since_unix_s, r.updated_unix_s)


def _token_record(r: TokenRow) -> TokenRecord:
    return TokenRecord(r.token_id, r.name, r.role, r.token_sha256, r.created_unix_s, r.revoked)


def _event_record(r: EventRow) -> EventRecord:
    return EventRecord(
        r.event_id, r.source_kind, r.source_id, r.t_unix_s, r.name, r.severity, r.message, r.data or {}
    )


class Store:
    """The durable store. Thread-safe (one session per call)."""

    def __init__(self, url: str, timeout_s: float = 15.0) -> None:
        """``timeout_s`` bounds every wait on the database (``store.timeout_s``): SQLite's busy wait on a
        locked file; PostgreSQL's connect, statement and lock waits; a free connection of the pool. Past it
        SQLAlchemy raises (``OperationalError``, ``TimeoutError``), which the API answers 503."""
        connect_args: dict[str, Any] = {}
        if url.startswith("sqlite"):
            connect_args = {"check_same_thread": False, "timeout": timeout_s}
        elif url.startswith("postgresql"):
            ms = max(1, int(timeout_s * 1000))
            connect_args = {"connect_timeout": max(2, math.ceil(timeout_s)),
                            "options": f"-c statement_timeout={ms} -c lock_timeout={ms}"}
        self.url = url
        self.timeout_s = timeout_s
        memory = url.startswith("sqlite") and (":memory:" in url or url.rstrip("/") == "sqlite:")
        pool: dict[str, Any] = {} if memory else {"pool_timeout": timeout_s}  # one connection: no pool wait
        self.engine: Engine = create_engine(url, connect_args=connect_args, pool_pre_ping=True, **pool)
        if url.startswith("sqlite"):
            event.listen(self.engine, "connect", _sqlite_pragmas)
        self._sessions = sessionmaker(self.engine, expire_on_commit=False)

    def create_schema(self) -> None:
        """Create missing tables (idempotent)."""
        Base.metadata.create_all(self.engine)

    def close(self) -> None:
        self.engine.dispose()

    @contextmanager
    def _tx(self) -> Iterator[Session]:
        with self._sessions.begin() as session:
            yield session

    def ping(self) -> None:
        """Raise if the database does not answer."""
        with self.engine.connect() as conn:
            conn.execute(text("SELECT 1"))

    # ----------------------------------------------------------------- agents
    def upsert_agents(self, rows: Iterable[AgentRecord]) -> None:
        """Insert new agents and update known ones, in one transaction."""
        rows = list(rows)
        if not rows:
            return
        with self._tx() as s:
            for row in rows:
                key = f"{row.kind}/{row.agent_id}"
                rec = s.get(AgentRow, key)
                if rec is None:
                    s.add(
                        AgentRow(
                            key=key,
                            kind=row.kind,
                            agent_id=row.agent_id,
                            first_seen_unix_s=row.first_seen_unix_s,
                            last_seen_unix_s=row.last_seen_unix_s,
                            last_state=row.last_state,
                            link_state=row.link_state,
                            link_rtt_ms=row.link_rtt_ms,
                        )
                    )
                else:
                    rec.last_seen_unix_s = max(rec.last_seen_unix_s, row.last_seen_unix_s)
                    if row.last_state is not None:
                        rec.last_state = row.last_state
                    rec.link_state = row.link_state
                    rec.link_rtt_ms = row.link_rtt_ms

    def list_agents(self, kind: str | None = None) -> list[AgentRecord]:
        with self._tx() as s:
            q = select(AgentRow).order_by(AgentRow.key)
            if kind is not None:
                q = q.where(AgentRow.kind == kind)
            return [_agent_record(r) for r in s.scalars(q)]

    def delete_agent(self, kind: str, agent_id: str) -> bool:
        """Remove an agent from the registry (and its hold); False when it was not registered."""
        with self._tx() as s:
            key = f"{kind}/{agent_id}"
            for row in (s.get(HoldRow, key), s.get(AgentRow, key)):
                if row is not None:
                    s.delete(row)
            return row is not None

    # ----------------------------------------------------------------- holds
    def put_hold(self, row: HoldRecord) -> tuple[HoldRecord, bool]:
        """Set or renew a hold: a new one is stored as given; an existing one keeps its ``since_unix_s``
        and takes the new holder, command and ``updated_unix_s``. Returns the stored hold and whether it is
        new."""
        key = f"{row.kind}/{row.agent_id}"
        with self._tx() as s:
            rec = s.get(HoldRow, key)
            new = rec is None
            if rec is None:
                rec = HoldRow(key=key, kind=row.kind, agent_id=row.agent_id, since_unix_s=row.since_unix_s)
                s.add(rec)
            rec.token_id, rec.holder, rec.command = row.token_id[:32], row.holder[:120], row.command[:40]
            rec.updated_unix_s = row.updated_unix_s
            s.flush()
            return _hold_record(rec), new

    def get_hold(self, kind: str, agent_id: str) -> HoldRecord | None:
        with self._tx() as s:
            rec = s.get(HoldRow, f"{kind}/{agent_id}")
            return _hold_record(rec) if rec is not None else None

    def list_holds(self) -> list[HoldRecord]:
        with self._tx() as s:
            return [_hold_record(r) for r in s.scalars(select(HoldRow).order_by(HoldRow.key))]

    def delete_hold(self, kind: str, agent_id: str) -> HoldRecord | None:
        """Remove a hold; the removed hold, or None when there was none."""
        with self._tx() as s:
            rec = s.get(HoldRow, f"{kind}/{agent_id}")
            if rec is None:
                return None
            out = _hold_record(rec)
            s.delete(rec)
            return out

    # ----------------------------------------------------------------- tokens
    def add_token(self, row: TokenRecord) -> None:
        with self._tx() as s:
            s.add(
                TokenRow(
                    token_id=row.token_id,
                    name=row.name,
                    role=row.role,
                    token_sha256=row.token_sha256,
                    created_unix_s=row.created_unix_s,
                    revoked=row.revoked,
                )
            )

    def find_token(self, token_sha256: str) -> TokenRecord | None:
        with self._tx() as s:
            rec = s.scalars(select(TokenRow).where(TokenRow.token_sha256 == token_sha256)).first()
            return _token_record(rec) if rec is not None else None

    def list_tokens(self) -> list[TokenRecord]:
        with self._tx() as s:
            return [
                _token_record(r) for r in s.scalars(select(TokenRow).order_by(TokenRow.created_unix_s))
            ]

    def revoke_token(self, token_id: str) -> bool:
        with self._tx() as s:
            rec = s.get(TokenRow, token_id)
            if rec is None:
                return False
            rec.revoked = True
            return True

    # ----------------------------------------------------------------- events
    def add_events(self, rows: Iterable[EventRecord]) -> None:
        rows = list(rows)
        if not rows:
            return
        with self._tx() as s:
            for r in rows:
                if s.get(EventRow, r.event_id) is not None:
                    continue  # the same event delivered twice (an agent's outbox after a reconnect)
                s.add(
                    EventRow(
                        event_id=r.event_id,
                        source_kind=r.source_kind,
                        source_id=r.source_id,
                        t_unix_s=r.t_unix_s,
                        name=r.name,
                        severity=r.severity,
                        message=r.message[:1000],
                        data=r.data,
                    )
                )

    def recent_events(self, limit: int = 100, source_id: str | None = None) -> list[EventRecord]:
        with self._tx() as s:
            q = select(EventRow).order_by(EventRow.t_unix_s.desc()).limit(limit)
            if source_id is not None:
                q = q.where(EventRow.source_id == source_id)
            return [_event_record(r) for r in s.scalars(q)]

    # ----------------------------------------------------------------- audit
    def add_audit(self, row: AuditRecord) -> None:
        with self._tx() as s:
            s.add(AuditRow(
                audit_id=row.audit_id, t_unix_s=row.t_unix_s, token_id=row.token_id[:32], role=row.role[:16],
                command=row.command[:40], target_kind=row.target_kind[:16], target_id=row.target_id[:64],
                params=row.params, result=row.result[:64], status_code=row.status_code,
            ))

    def recent_audit(self, limit: int = 100) -> list[AuditRecord]:
        """The latest ``limit`` audit entries, newest first."""
        with self._tx() as s:
            q = select(AuditRow).order_by(AuditRow.t_unix_s.desc()).limit(limit)
            return [
                AuditRecord(r.audit_id, r.t_unix_s, r.token_id, r.role, r.command, r.target_kind, r.target_id,
                            r.params or {}, r.result, r.status_code)
                for r in s.scalars(q)
            ]


def _sqlite_pragmas(dbapi_conn: Any, _record: Any) -> None:
    cur = dbapi_conn.cursor()
    cur.execute("PRAGMA journal_mode=WAL")
    cur.execute("PRAGMA synchronous=NORMAL")
    cur.close()
