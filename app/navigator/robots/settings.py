"""Settings of the robot navigation parts, from ``CLOUDNAV_*`` environment variables (or passed in tests).

Kept apart from :class:`app.settings.Settings` (owned by the backbone); the Zenoh endpoint is the same
``CLOUDNAV_ZENOH_LISTEN`` the API's router listens on, which the navigator connects to as a client.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from app.resources import default_datasets_dir


class RobotNavSettings(BaseSettings):
    """Where the maps are, how fast the navigator loops, and where the cloud's Zenoh router is."""

    model_config = SettingsConfigDict(env_prefix="CLOUDNAV_", extra="ignore")

    maps_dir: Path | None = Field(
        default=None, description="folder of map_server maps; default: the carried data sets' maps/"
    )
    zenoh_listen: str = Field(default="tcp/127.0.0.1:7447", description="the cloud router's endpoint")
    navigator_rate_hz: float = Field(default=5.0, ge=2.0, le=100.0, description="planner loop rate")
    navigator_scan_timeout_s: float = Field(default=2.0, gt=0)
    navigator_seed: int | None = Field(default=None, description="seed of the planners' randomness")
    nav_ws_min_interval_s: float = Field(default=0.1, ge=0, description="nav stream throttle per topic")

    def resolved_maps_dir(self) -> Path:
        """``maps_dir``, else ``maps/`` of the carried data sets."""
        if self.maps_dir is not None:
            return self.maps_dir
        return default_datasets_dir() / "maps"
