"""The operator-hold rule of the routes (:mod:`app.fleet.holds`): an operator's stop, goal, command or
mission abort takes the hold of its vehicle or robot (audited ``hold.set`` when it is new); a goal or new
mission from an automatic client (:data:`~app.api.auth.AUTOMATIC_ROLES`) for a held one is refused with
409 ``operator_hold``; an operator releases it (audited ``hold.release``)."""

from __future__ import annotations

import datetime as dt
import time

from app.api.audit import audited
from app.api.auth import AUTOMATIC_ROLES, COMMAND_ROLES, Principal
from app.api.errors import ApiError
from app.fleet.service import FleetService
from app.store import HoldRecord, Store
from protocol import Event, Severity

__all__ = ["OPERATOR_HOLD", "refuse_if_held", "release_hold", "take_hold"]

#: the ``code`` of the 409 that refuses an automatic client
OPERATOR_HOLD = "operator_hold"


def _noun(kind: str) -> str:
    return "vehicle" if kind == "uav" else "robot"


def _iso(t: float) -> str:
    return dt.datetime.fromtimestamp(t, dt.UTC).isoformat(timespec="seconds")


def take_hold(store: Store, fleet: FleetService, principal: Principal, kind: str, agent_id: str,
              command: str) -> None:
    """An operator's ``command`` to a known agent: set (or renew) its hold. Other roles: nothing."""
    if principal.role not in COMMAND_ROLES:
        return
    hold, new = fleet.holds.set(kind, agent_id, principal.token_id, principal.name, command)
    if new:
        audited(store, principal, "hold.set", kind, agent_id, {"by_command": command}, lambda: None)
        _event(fleet, "operator.hold", kind, agent_id,
               f"{_noun(kind)} {agent_id} held by '{principal.name}' ({command}): automatic goals and "
               "missions are refused until an operator releases it", hold)


def refuse_if_held(fleet: FleetService, principal: Principal, kind: str, agent_id: str) -> None:
    """409 ``operator_hold`` for an automatic client's request to a held agent."""
    if principal.role not in AUTOMATIC_ROLES:
        return
    hold = fleet.holds.get(kind, agent_id)
    if hold is None:
        return
    raise ApiError(
        409, OPERATOR_HOLD,
        f"{_noun(kind)} '{agent_id}' is held by operator '{hold.holder}' (token {hold.token_id}) since "
        f"{_iso(hold.since_unix_s)} (its '{hold.command}'): automatic requests are refused until an operator "
        f"releases it (POST /api/v1/{'vehicles' if kind == 'uav' else 'robots'}/{agent_id}/release)",
        reason=f"held by operator '{hold.holder}' since {_iso(hold.since_unix_s)}",
    )


def release_hold(store: Store, fleet: FleetService, principal: Principal, kind: str,
                 agent_id: str) -> HoldRecord | None:
    """Release the hold (audited ``hold.release``); the released hold (None: there was none)."""

    def act() -> HoldRecord | None:
        hold = fleet.holds.release(kind, agent_id)
        if hold is not None:
            held_s = time.time() - hold.since_unix_s
            _event(fleet, "operator.release", kind, agent_id,
                   f"{_noun(kind)} {agent_id} released by '{principal.name}' after {held_s:.0f} s held by "
                   f"'{hold.holder}'", hold)
        return hold

    return audited(store, principal, "hold.release", kind, agent_id, {}, act)


def _event(fleet: FleetService, name: str, kind: str, agent_id: str, message: str, hold: HoldRecord) -> None:
    fleet.record_event(Event(source_kind="cloud", source_id=agent_id, t_unix_s=time.time(), name=name,
                             severity=Severity.INFO, message=message,
                             data={"kind": kind, "holder": hold.holder, "token_id": hold.token_id,
                                   "command": hold.command, "since_unix_s": hold.since_unix_s}))
