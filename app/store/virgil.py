"""Virgil guide sessions in the store: one row per robot (``virgil_sessions``) with the session's JSON, so an
API restart keeps what the wide screen shows and where the robot was sent."""

from __future__ import annotations

import time
from typing import Any

from sqlalchemy import JSON, Float, Integer, String, select
from sqlalchemy.orm import Mapped, mapped_column, sessionmaker

from app.store.store import Base, Store

__all__ = ["VirgilSessionRow", "VirgilStore"]


class VirgilSessionRow(Base):
    """The guide session of one robot (``data``: :meth:`app.coordinator.virgil.GuideSession.public`)."""

    __tablename__ = "virgil_sessions"
    robot_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    seq: Mapped[int] = mapped_column(Integer, default=0)
    data: Mapped[dict[str, Any]] = mapped_column(JSON)
    updated_unix_s: Mapped[float] = mapped_column(Float)


class VirgilStore:
    """Read and write guide sessions (one transaction each)."""

    def __init__(self, store: Store) -> None:
        self._sessions = sessionmaker(store.engine, expire_on_commit=False)

    def get(self, robot_id: str) -> dict[str, Any] | None:
        with self._sessions.begin() as s:
            row = s.get(VirgilSessionRow, robot_id)
            return dict(row.data) if row is not None else None

    def put(self, robot_id: str, seq: int, data: dict[str, Any]) -> None:
        with self._sessions.begin() as s:
            row = s.get(VirgilSessionRow, robot_id)
            if row is None:
                s.add(VirgilSessionRow(robot_id=robot_id, seq=seq, data=data, updated_unix_s=time.time()))
            else:
                row.seq, row.data, row.updated_unix_s = seq, data, time.time()

    def robot_ids(self) -> list[str]:
        with self._sessions.begin() as s:
            return list(s.scalars(select(VirgilSessionRow.robot_id)))
