"""Zenoh key expressions of CloudNav, version 1.

Layout (``{kind}`` is ``uav`` or ``robot``; ``{id}`` matches ``[A-Za-z0-9_-]{1,64}``)::

    cloudnav/v1/{kind}/{id}/telemetry        agent -> cloud   UavTelemetry | RobotTelemetry
    cloudnav/v1/{kind}/{id}/event            agent -> cloud   Event
    cloudnav/v1/{kind}/{id}/cmd              cloud -> agent   queryable: CommandRequest -> CommandAck
    cloudnav/v1/alive/{kind}/{id}            liveliness token declared by the agent
    cloudnav/v1/link/{kind}/{id}/{dir}/{msg} connection diagnostic, dir "up" (agent->cloud) or
                                             "down" (cloud->agent), msg "ping" or "pong"

Robot topics (scan, control, path, nav: :mod:`protocol.robot`; camera frames: :mod:`protocol.camera`) sit
under ``cloudnav/v1/robot/{id}/`` too.
"""

from __future__ import annotations

import re
from typing import Literal, get_args

PREFIX = "cloudnav/v1"
AgentKind = Literal["uav", "robot"]
AGENT_KINDS: tuple[str, ...] = get_args(AgentKind)
LinkDirection = Literal["up", "down"]
LinkMessage = Literal["ping", "pong"]

_ID_RE = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


def check_agent_id(agent_id: str) -> str:
    """Return ``agent_id`` if it is a valid key chunk, else raise ``ValueError`` saying why.

    >>> check_agent_id("uav-1")
    'uav-1'
    """
    if not _ID_RE.match(agent_id):
        raise ValueError(f"agent id {agent_id!r} must match [A-Za-z0-9_-]{{1,64}}")
    return agent_id


def _check_kind(kind: str) -> str:
    if kind not in AGENT_KINDS:
        raise ValueError(f"agent kind {kind!r} must be one of {AGENT_KINDS}")
    return kind


def telemetry_key(kind: str, agent_id: str) -> str:
    """Key of an agent's telemetry, e.g. ``cloudnav/v1/uav/uav-1/telemetry``."""
    return f"{PREFIX}/{_check_kind(kind)}/{check_agent_id(agent_id)}/telemetry"


def telemetry_pattern(kind: str = "*") -> str:
    """Key expression matching the telemetry of every agent of ``kind`` (``*`` for all kinds)."""
    return f"{PREFIX}/{kind}/*/telemetry"


def event_key(kind: str, agent_id: str) -> str:
    """Key of an agent's events."""
    return f"{PREFIX}/{_check_kind(kind)}/{check_agent_id(agent_id)}/event"


def command_key(kind: str, agent_id: str) -> str:
    """Key of the queryable an agent declares for commands."""
    return f"{PREFIX}/{_check_kind(kind)}/{check_agent_id(agent_id)}/cmd"


def alive_key(kind: str, agent_id: str) -> str:
    """Key of an agent's liveliness token."""
    return f"{PREFIX}/alive/{_check_kind(kind)}/{check_agent_id(agent_id)}"


def alive_pattern() -> str:
    """Key expression matching every agent's liveliness token."""
    return f"{PREFIX}/alive/*/*"


def link_key(kind: str, agent_id: str, direction: LinkDirection, message: LinkMessage) -> str:
    """Key of a connection-diagnostic message; ``direction`` "up" is agent -> cloud."""
    return f"{PREFIX}/link/{_check_kind(kind)}/{check_agent_id(agent_id)}/{direction}/{message}"


def link_pattern(direction: LinkDirection, kind: str = "*", agent_id: str = "*") -> str:
    """Key expression matching the link messages travelling in ``direction``."""
    return f"{PREFIX}/link/{kind}/{agent_id}/{direction}/*"


def parse_agent_key(key: str) -> tuple[str, str, str]:
    """Split a key of this layout into ``(kind, agent_id, rest)``.

    >>> parse_agent_key("cloudnav/v1/uav/u1/telemetry")
    ('uav', 'u1', 'telemetry')
    >>> parse_agent_key("cloudnav/v1/alive/robot/r1")
    ('robot', 'r1', 'alive')
    >>> parse_agent_key("cloudnav/v1/link/uav/u1/up/ping")
    ('uav', 'u1', 'up/ping')
    """
    parts = key.split("/")
    if len(parts) < 4 or "/".join(parts[:2]) != PREFIX:
        raise ValueError(f"key {key!r} is not under {PREFIX}")
    if parts[2] == "alive" and len(parts) == 5:
        return _check_kind(parts[3]), check_agent_id(parts[4]), "alive"
    if parts[2] == "link" and len(parts) == 7:
        return _check_kind(parts[3]), check_agent_id(parts[4]), f"{parts[5]}/{parts[6]}"
    if len(parts) == 5:
        return _check_kind(parts[2]), check_agent_id(parts[3]), parts[4]
    raise ValueError(f"key {key!r} has an unknown layout")
