"""What every on-board agent shares: the Zenoh session lifecycle, presence, and the connection diagnostic."""

from agents.common.link import (
    AgentIdentity,
    AgentLink,
    AgentLinkConfig,
    IdentityError,
    LongCommand,
    is_mission_command,
    zenoh_client_config,
)
from agents.common.settings import AgentSettings

__all__ = [
    "AgentIdentity",
    "AgentLink",
    "AgentLinkConfig",
    "AgentSettings",
    "IdentityError",
    "LongCommand",
    "is_mission_command",
    "zenoh_client_config",
]
