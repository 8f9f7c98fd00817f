"""What every on-board agent shares: the Zenoh session lifecycle, presence, and the connection diagnostic."""

from agents.common.link import AgentLink, AgentLinkConfig, zenoh_client_config
from agents.common.settings import AgentSettings

__all__ = ["AgentLink", "AgentLinkConfig", "AgentSettings", "zenoh_client_config"]
