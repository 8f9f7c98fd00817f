"""Agent settings from the environment (``CLOUDNAV_AGENT_*``) or the command line."""

from __future__ import annotations

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class AgentSettings(BaseSettings):
    """Where the cloud is and how the link is judged; one instance per agent process."""

    model_config = SettingsConfigDict(env_prefix="CLOUDNAV_AGENT_", extra="ignore")

    cloud_endpoint: str = Field(default="tls/127.0.0.1:7447",
                                description="Zenoh router endpoint (tls/ needs the identity)")
    degraded_rtt_ms: float = Field(default=400.0, gt=0)
    loss_timeout_s: float = Field(default=1.5, gt=0)
    ping_period_s: float = Field(default=0.2, gt=0)
    reconnect_after_s: float = Field(
        default=3.0, gt=0, description="reopen the session after this long without pongs"
    )
    telemetry_rate_hz: float = Field(default=10.0, gt=0, le=100)
