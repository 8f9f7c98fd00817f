"""Durable state: the fleet registry, tokens and events (SQLAlchemy 2: SQLite or PostgreSQL).

Naming, everywhere in this package: an ORM class (a table) is ``XRow``; the plain frozen dataclass that
leaves the session and that callers hold is ``XRecord`` (``AgentRow`` / ``AgentRecord``).
"""

from app.store.store import AgentRecord, EventRecord, Store, TokenRecord

__all__ = ["AgentRecord", "EventRecord", "Store", "TokenRecord"]
