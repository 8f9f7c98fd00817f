"""Durable state: the fleet registry, tokens, events, the command audit log, jobs of every kind, risk-map
versions (SQLAlchemy 2: SQLite or PostgreSQL).

Naming, everywhere in this package: an ORM class (a table) is ``XRow``; the plain frozen dataclass that
leaves the session and that callers hold is ``XRecord`` (``AgentRow`` / ``AgentRecord``).
"""

from app.store.store import AgentRecord, AuditRecord, EventRecord, HoldRecord, Store, TokenRecord

# every table is on the same Base: import them so Store.create_schema() creates all of them
from app.store import courier as _courier, jobs as _jobs, plans as _plans, riskmaps as _riskmaps  # noqa: F401  isort: skip

__all__ = ["AgentRecord", "AuditRecord", "EventRecord", "HoldRecord", "Store", "TokenRecord"]
