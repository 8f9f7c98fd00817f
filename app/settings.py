"""Cloud settings, read from ``CLOUDNAV_*`` environment variables (or passed explicitly in tests).

No import-time singleton: :func:`app.api.main.create_app` takes a :class:`Settings`.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from app.resources import default_datasets_dir


class Settings(BaseSettings):
    """Everything the cloud processes (API, workers) need to find each other."""

    model_config = SettingsConfigDict(env_prefix="CLOUDNAV_", extra="ignore")

    data_dir: Path = Field(default=Path(".cloudnav"), description="where the SQLite store and results live")
    datasets_dir: Path | None = Field(
        default=None, description="folder of the third-party data sets; default: the carried copy (data/)"
    )
    database_url: str | None = Field(
        default=None, description="SQLAlchemy URL; default: SQLite under data_dir"
    )
    redis_url: str = "redis://127.0.0.1:6379/0"
    celery_queue: str = Field(default="cloudnav", pattern=r"^[A-Za-z0-9_.-]{1,64}$", description="job queue")
    zenoh_listen: str = Field(
        default="tcp/127.0.0.1:7447", description="the router endpoint agents connect to"
    )
    zenoh_connect: list[str] = Field(default_factory=list, description="other routers to mesh with")
    zenoh_enabled: bool = True
    api_host: str = "127.0.0.1"
    api_port: int = Field(default=8000, ge=1, le=65535)
    # connection diagnostic, cloud side (thesis §2.2.2)
    degraded_rtt_ms: float = Field(default=400.0, gt=0)
    loss_timeout_s: float = Field(default=1.5, gt=0)
    ping_period_s: float = Field(default=0.2, gt=0)
    # fleet stream and persistence
    ws_min_interval_s: float = Field(
        default=0.05, ge=0, description="per-vehicle throttle of the fleet stream (at most 20 updates/s)"
    )
    persist_interval_s: float = Field(default=2.0, gt=0)
    health_timeout_s: float = Field(default=2.0, gt=0)
    command_timeout_s: float = Field(default=5.0, gt=0, le=60)
    bootstrap_token: str | None = Field(
        default=None, description="an operator token created at start if absent"
    )

    def resolved_datasets_dir(self) -> Path:
        """``datasets_dir``, else the data sets carried by the checkout or the installed package."""
        return self.datasets_dir if self.datasets_dir is not None else default_datasets_dir()

    def resolved_database_url(self) -> str:
        """The store URL: ``database_url`` or a SQLite file under ``data_dir``."""
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'cloudnav.sqlite3').resolve()}"
