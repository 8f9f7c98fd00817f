"""The wire contract between the cloud and the on-board agents.

Zenoh key expressions (:mod:`protocol.keys`), versioned pydantic payloads (:mod:`protocol.messages`)
and the connection-diagnostic rules both ends apply (:mod:`protocol.link`). Imports pydantic only.
"""

from protocol.keys import (
    AGENT_KINDS,
    PREFIX,
    AgentKind,
    alive_key,
    alive_pattern,
    command_key,
    event_key,
    link_key,
    parse_agent_key,
    telemetry_key,
    telemetry_pattern,
)
from protocol.link import LinkMonitor, LinkState, LinkThresholds
from protocol.messages import (
    SCHEMA_VERSION,
    CommandAck,
    CommandRequest,
    CommandResult,
    Event,
    LinkReport,
    Ping,
    Pong,
    RobotCommand,
    RobotTelemetry,
    Severity,
    UavCommand,
    UavTelemetry,
    decode,
    encode,
)

__all__ = [
    "AGENT_KINDS",
    "PREFIX",
    "SCHEMA_VERSION",
    "AgentKind",
    "CommandAck",
    "CommandRequest",
    "CommandResult",
    "Event",
    "LinkMonitor",
    "LinkReport",
    "LinkState",
    "LinkThresholds",
    "Ping",
    "Pong",
    "RobotCommand",
    "RobotTelemetry",
    "Severity",
    "UavCommand",
    "UavTelemetry",
    "alive_key",
    "alive_pattern",
    "command_key",
    "decode",
    "encode",
    "event_key",
    "link_key",
    "parse_agent_key",
    "telemetry_key",
    "telemetry_pattern",
]
