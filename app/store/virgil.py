"""Virgil guide sessions in the store: one row per robot (``virgil_sessions``) with the session's JSON, so an
API restart keeps what the wide screen shows and where the robot was sent, and the session's messages to the
apps (``virgil_events``, one per change, keyed by the session's ``seq``), so every API replica's channel
sends the same messages in the same order."""

from __future__ import annotations

import time
from typing import Any, cast

from sqlalchemy import JSON, Float, Integer, String, delete, select, update
from sqlalchemy.engine import CursorResult
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Mapped, mapped_column, sessionmaker

from app.store.store import Base, Store

__all__ = ["SessionConflict", "VirgilEventRow", "VirgilSessionRow", "VirgilStore"]


class SessionConflict(Exception):
    """Another writer (another API replica) changed the session first: re-read it and apply again."""


class VirgilSessionRow(Base):
    """The guide session of one robot (``data``: :meth:`app.coordinator.virgil.GuideSession.public`)."""

    __tablename__ = "virgil_sessions"
    robot_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    seq: Mapped[int] = mapped_column(Integer, default=0)
    data: Mapped[dict[str, Any]] = mapped_column(JSON)
    updated_unix_s: Mapped[float] = mapped_column(Float)


class VirgilEventRow(Base):
    """The message the apps were told when the session of ``robot_id`` reached ``seq``."""

    __tablename__ = "virgil_events"
    robot_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    seq: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=False)
    message: Mapped[dict[str, Any]] = mapped_column(JSON)
    t_unix_s: Mapped[float] = mapped_column(Float)


class VirgilStore:
    """Read and write guide sessions (one transaction each). ``keep_events``: the messages kept per robot
    (older ones are deleted as new ones come; a channel further behind gets the session instead)."""

    def __init__(self, store: Store, keep_events: int = 500) -> None:
        self._sessions = sessionmaker(store.engine, expire_on_commit=False)
        self.keep_events = keep_events

    def get(self, robot_id: str) -> dict[str, Any] | None:
        with self._sessions.begin() as s:
            row = s.get(VirgilSessionRow, robot_id)
            return dict(row.data) if row is not None else None

    def seq(self, robot_id: str) -> int:
        """The stored session's ``seq`` (0: none): one indexed read, what a channel polls."""
        with self._sessions.begin() as s:
            return int(s.scalar(select(VirgilSessionRow.seq).where(VirgilSessionRow.robot_id == robot_id))
                       or 0)

    def put(self, robot_id: str, seq: int, data: dict[str, Any], message: dict[str, Any] | None = None,
            *, after_seq: int) -> None:
        """Store the session at ``seq`` and the message that change told the apps, in one transaction, only
        if the stored session is still at ``after_seq`` (0: none stored yet); else :class:`SessionConflict`
        (another replica changed it first)."""
        now = time.time()
        try:
            with self._sessions.begin() as s:
                done = cast(CursorResult[Any], s.execute(
                    update(VirgilSessionRow)
                    .where(VirgilSessionRow.robot_id == robot_id, VirgilSessionRow.seq == after_seq)
                    .values(seq=seq, data=data, updated_unix_s=now))).rowcount
                if not done:
                    if after_seq != 0 or s.get(VirgilSessionRow, robot_id) is not None:
                        raise SessionConflict(robot_id)
                    s.add(VirgilSessionRow(robot_id=robot_id, seq=seq, data=data, updated_unix_s=now))
                if message is not None:
                    s.add(VirgilEventRow(robot_id=robot_id, seq=seq, message=message, t_unix_s=now))
                    s.execute(delete(VirgilEventRow).where(VirgilEventRow.robot_id == robot_id,
                                                           VirgilEventRow.seq <= seq - self.keep_events))
        except IntegrityError:  # the same seq written by another replica at the same moment
            raise SessionConflict(robot_id) from None

    def events(self, robot_id: str, after_seq: int, limit: int = 200) -> list[dict[str, Any]]:
        """The messages of the robot's session changes with ``seq > after_seq``, in ``seq`` order."""
        q = (select(VirgilEventRow.message)
             .where(VirgilEventRow.robot_id == robot_id, VirgilEventRow.seq > after_seq)
             .order_by(VirgilEventRow.seq).limit(limit))
        with self._sessions.begin() as s:
            return [dict(m) for m in s.scalars(q)]

    def robot_ids(self) -> list[str]:
        with self._sessions.begin() as s:
            return list(s.scalars(select(VirgilSessionRow.robot_id)))
