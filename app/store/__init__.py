"""Durable state: the fleet registry, tokens and events (SQLAlchemy 2: SQLite or PostgreSQL)."""

from app.store.store import AgentRow, EventRow, Store, TokenRow

__all__ = ["AgentRow", "EventRow", "Store", "TokenRow"]
