"""Operator holds: operator commands win over automatic ones until the operator releases them.

A hold is set on a vehicle or robot when a person's operator token sends it a stop, a goal or a command, or
aborts its mission; while it is set, the goals and new missions that automatic clients (``service`` tokens,
such as the demo errands of ``cloudnav up``) request for it are refused (409 ``operator_hold``, naming who
holds it and since when). An operator releases it (``POST /api/v1/{vehicles|robots}/{id}/release``).

Holds are rows of the store (they survive an API restart) and are shown on the agent's resource
(``hold``, also in the fleet stream's deltas). The store is the authority (every check reads it, so several
API replicas agree); the fleet state carries a copy for the views.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from app.fleet.state import FleetState
from app.store import HoldRecord, Store

__all__ = ["Holds", "hold_public"]


def hold_public(h: HoldRecord) -> dict[str, Any]:
    """The hold as the API shows it."""
    return {"holder": h.holder, "token_id": h.token_id, "command": h.command,
            "since_unix_s": h.since_unix_s, "updated_unix_s": h.updated_unix_s}


@dataclass
class Holds:
    """The holds of the fleet: the store's rows, mirrored on the fleet state's views."""

    store: Store
    state: FleetState

    def load(self) -> None:
        """Show the persisted holds on the agents (at start, after the registry is loaded)."""
        for h in self.store.list_holds():
            self.state.set_hold(h.kind, h.agent_id, hold_public(h))

    def get(self, kind: str, agent_id: str) -> HoldRecord | None:
        return self.store.get_hold(kind, agent_id)

    def set(self, kind: str, agent_id: str, token_id: str, holder: str, command: str
            ) -> tuple[HoldRecord, bool]:
        """Set (or renew) the hold; returns it and whether it is new."""
        now = time.time()
        h, new = self.store.put_hold(HoldRecord(kind, agent_id, token_id, holder, command, now, now))
        self.state.set_hold(kind, agent_id, hold_public(h))
        return h, new

    def release(self, kind: str, agent_id: str) -> HoldRecord | None:
        """Remove the hold; the removed one (None: there was none)."""
        h = self.store.delete_hold(kind, agent_id)
        self.state.set_hold(kind, agent_id, None)
        return h
