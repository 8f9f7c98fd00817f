"""The cloud's one settings object, read from ``CLOUDNAV_*`` environment variables (or passed in tests).

No import-time singleton and no other module reads the environment: the entry points build one
:class:`Settings` — :func:`app.api.main.create_app` (the ``cloudnav api`` command), the worker start
(:func:`workers.celery_app.worker_app`), the ``cloudnav`` sub-commands — and pass it (or one of its
groups) down.

Every setting has exactly one environment variable; the names are the flat ones deployments already set
(``docker-compose.yml``, ``cloudnav up``, the integration tests), so grouping changed no name:

=====================================  ==========================================  ==========================
environment variable                   setting                                     default
=====================================  ==========================================  ==========================
``CLOUDNAV_DATA_DIR``                  ``data_dir``                                ``.cloudnav``
``CLOUDNAV_DATASETS_DIR``              ``datasets_dir``                            the carried ``data/``
``CLOUDNAV_BOOTSTRAP_TOKEN``           ``bootstrap_token``                         none
``CLOUDNAV_DATABASE_URL``              ``store.database_url``                      SQLite under ``data_dir``
``CLOUDNAV_STORE_TIMEOUT_S``           ``store.timeout_s``                         15
``CLOUDNAV_REDIS_URL``                 ``redis.url``                               ``redis://127.0.0.1:6379/0``
``CLOUDNAV_CELERY_QUEUE``              ``celery.queue``                            ``cloudnav``
``CLOUDNAV_VISIBILITY_TIMEOUT_S``      ``celery.visibility_timeout_s``             3600
``CLOUDNAV_ZENOH_LISTEN``              ``zenoh.listen``                            ``tls/127.0.0.1:7447``
``CLOUDNAV_ZENOH_CONNECT``             ``zenoh.connect`` (JSON list)               ``[]``
``CLOUDNAV_ZENOH_ENABLED``             ``zenoh.enabled``                           true
``CLOUDNAV_API_HOST``                  ``api.host``                                ``127.0.0.1``
``CLOUDNAV_API_PORT``                  ``api.port``                                8000
``CLOUDNAV_API_MAX_BODY_BYTES``        ``api.max_body_bytes``                      1 048 576 (1 MiB)
``CLOUDNAV_API_MAX_UPLOAD_BYTES``      ``api.max_upload_bytes``                    33 554 432 (32 MiB)
``CLOUDNAV_API_RATE_PER_MIN``          ``api.rate_per_min``                        120
``CLOUDNAV_API_RATE_BURST``            ``api.rate_burst``                          30
``CLOUDNAV_DEGRADED_RTT_MS``           ``fleet.degraded_rtt_ms``                   400
``CLOUDNAV_LOSS_TIMEOUT_S``            ``fleet.loss_timeout_s``                    1.5
``CLOUDNAV_PING_PERIOD_S``             ``fleet.ping_period_s``                     0.2
``CLOUDNAV_WS_MIN_INTERVAL_S``         ``fleet.ws_min_interval_s``                 0.05
``CLOUDNAV_PERSIST_INTERVAL_S``        ``fleet.persist_interval_s``                2.0
``CLOUDNAV_HEALTH_TIMEOUT_S``          ``fleet.health_timeout_s``                  2.0
``CLOUDNAV_COMMAND_TIMEOUT_S``         ``fleet.command_timeout_s``                 5.0
``CLOUDNAV_PKI_LOCK_TIMEOUT_S``        ``fleet.pki_lock_timeout_s``                5.0
``CLOUDNAV_RISKMAP_MAX_CELLS``         ``riskmap.max_cells``                       4 000 000
``CLOUDNAV_RISKMAP_MAX_AREA_KM2``      ``riskmap.max_area_km2``                    400
``CLOUDNAV_RISKMAP_MAX_SAMPLES``       ``riskmap.max_samples``                     1 000 000
``CLOUDNAV_RISKJOB_STALE_S``           ``riskmap.stale_after_s``                   60
``CLOUDNAV_MAPS_DIR``                  ``robots.maps_dir``                         the carried ``data/maps``
``CLOUDNAV_NAVIGATOR_RATE_HZ``         ``robots.navigator_rate_hz``                5
``CLOUDNAV_NAVIGATOR_SCAN_TIMEOUT_S``  ``robots.navigator_scan_timeout_s``         2.0
``CLOUDNAV_NAVIGATOR_SEED``            ``robots.navigator_seed``                   none
``CLOUDNAV_NAV_WS_MIN_INTERVAL_S``     ``robots.nav_ws_min_interval_s``            0.1
``CLOUDNAV_MISSION_MONITOR_HZ``        ``missions.monitor_hz``                     1
``CLOUDNAV_MISSION_LEASE_S``           ``missions.lease_s``                        5
``CLOUDNAV_MISSION_AREA_MARGIN_M``     ``missions.area_margin_m``                  300
``CLOUDNAV_MISSION_ALONG_TRACK_M``     ``missions.along_track_m``                  200
``CLOUDNAV_MISSION_CROSS_TRACK_M``     ``missions.cross_track_m``                  40
``CLOUDNAV_MISSION_SEPARATION_M``      ``missions.separation_m``                   100
``CLOUDNAV_MISSION_SEPARATION_S``      ``missions.separation_s``                   30
``CLOUDNAV_MISSION_PRIORITIES``        ``missions.priorities`` (JSON object)       by mission type
``CLOUDNAV_MISSION_PLANNER``           ``missions.planner``                        ``riskrrtx``
``CLOUDNAV_MISSION_PLAN_DEADLINE_S``   ``missions.plan_deadline_s``                20
``CLOUDNAV_MISSION_AIRCRAFT``          ``missions.aircraft``                       ``evo``
``CLOUDNAV_MISSION_CRUISE_SPEED_MPS``  ``missions.cruise_speed_mps``               10
``CLOUDNAV_MISSION_TURN_RADIUS_M``     ``missions.turn_radius_m``                  20
``CLOUDNAV_MISSION_CELL_SIZE_M``       ``missions.cell_size_m``                    10
``CLOUDNAV_MISSION_MAP_SOURCES``       ``missions.map_sources`` (JSON object)      the Helsinki OSM sources
``CLOUDNAV_MISSION_UPLOAD_TIMEOUT_S``  ``missions.upload_timeout_s``               30
``CLOUDNAV_COURIER_DIRECTORY``         ``courier.directory``                       ``data/courier`` (carried)
``CLOUDNAV_COURIER_TICK_HZ``           ``courier.tick_hz``                         2
``CLOUDNAV_COURIER_LEASE_S``           ``courier.lease_s``                         5
``CLOUDNAV_COURIER_ANSWER_S``          ``courier.answer_s``                        120
``CLOUDNAV_COURIER_START_S``           ``courier.start_s``                         60
``CLOUDNAV_COURIER_PAUSED_S``          ``courier.paused_s``                        60
``CLOUDNAV_COURIER_RECOVERY_S``        ``courier.recovery_s``                      60
``CLOUDNAV_COURIER_NO_PATH_GRACE_S``   ``courier.no_path_grace_s``                 20
``CLOUDNAV_COURIER_BLOCKED_ALERT_S``   ``courier.blocked_alert_s``                 120
``CLOUDNAV_COURIER_DOCKING_S``         ``courier.docking_s``                       90
``CLOUDNAV_COURIER_ARRIVED_DWELL_S``   ``courier.arrived_dwell_s``                 5
``CLOUDNAV_COURIER_ROBOT_WAIT_S``      ``courier.robot_wait_s``                    300
``CLOUDNAV_COURIER_BATTERY_MIN_PCT``   ``courier.battery_min_pct``                 20
``CLOUDNAV_COURIER_BATTERY_HYST_PCT``  ``courier.battery_hysteresis_pct``          10
``CLOUDNAV_COURIER_MAX_RTT_MS``        ``courier.max_rtt_ms``                      400
``CLOUDNAV_COURIER_PLANNER``           ``courier.planner``                         ``courier``
=====================================  ==========================================  ==========================

(:data:`ENV_NAMES` is this table as data; a test keeps the two equal.) The on-board agents have their own
``CLOUDNAV_AGENT_*`` settings (:mod:`agents.common.settings`): they are not the cloud.

Each group is a settings class of its own with the prefix of its names, so ``Settings()`` reads every group
from the environment, and a test passes only what it needs: ``Settings(data_dir=tmp,
redis=RedisSettings(url="redis://127.0.0.1:1/0"))``.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from app.resources import default_datasets_dir

if TYPE_CHECKING:
    from app.navigator.maps.schema import JobLimits

__all__ = [
    "ENV_NAMES",
    "ApiSettings",
    "CelerySettings",
    "CourierSettings",
    "FleetSettings",
    "MissionSettings",
    "RedisSettings",
    "RiskMapSettings",
    "RobotNavSettings",
    "Settings",
    "StoreSettings",
    "ZenohSettings",
]


def _config(prefix: str) -> SettingsConfigDict:
    return SettingsConfigDict(
        env_prefix=prefix, extra="ignore", validate_by_name=True, validate_by_alias=True
    )


class StoreSettings(BaseSettings):
    """The durable store."""

    model_config = _config("CLOUDNAV_")

    database_url: str | None = Field(
        default=None, description="SQLAlchemy URL; default: SQLite under data_dir"
    )
    timeout_s: float = Field(
        default=15.0, gt=0, le=300, validation_alias="CLOUDNAV_STORE_TIMEOUT_S",
        description="the longest a request waits on the store: a locked SQLite file, a PostgreSQL connect, "
                    "statement or lock, a free pooled connection; then 503 store_unavailable",
    )


class RedisSettings(BaseSettings):
    """Redis: the Celery broker and result backend, and the job-progress pub/sub."""

    model_config = _config("CLOUDNAV_REDIS_")

    url: str = "redis://127.0.0.1:6379/0"


class CelerySettings(BaseSettings):
    """The job queue."""

    model_config = _config("CLOUDNAV_CELERY_")

    queue: str = Field(default="cloudnav", pattern=r"^[A-Za-z0-9_.-]{1,64}$", description="job queue")
    visibility_timeout_s: float = Field(
        default=3600.0,
        gt=0,
        validation_alias="CLOUDNAV_VISIBILITY_TIMEOUT_S",
        description="an unacked message of a killed worker is handed out again after this long",
    )


class ZenohSettings(BaseSettings):
    """The cloud's Zenoh router (the API hosts it; the robot navigator connects to it as a client)."""

    model_config = _config("CLOUDNAV_ZENOH_")

    listen: str = Field(
        default="tls/127.0.0.1:7447",
        description="the router endpoint agents connect to (tls/: mutual TLS and access control; "
        "tcp/ lets anyone in and is warned at start)",
    )
    connect: list[str] = Field(default_factory=list, description="other routers to mesh with")
    enabled: bool = True


class ApiSettings(BaseSettings):
    """Where the API listens, and the largest request body it reads (413 above it): ``max_body_bytes``
    for every route but those that take layer documents (risk-map requests and population updates under
    ``/api/v1/riskmaps``: a census GeoJSON is megabytes), which get ``max_upload_bytes``."""

    model_config = _config("CLOUDNAV_API_")

    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=1, le=65535)
    max_body_bytes: int = Field(default=1 << 20, gt=0)
    max_upload_bytes: int = Field(default=32 << 20, gt=0)
    rate_per_min: int = Field(default=120, gt=0, description="mutating requests per token per minute")
    rate_burst: int = Field(default=30, gt=0, description="mutating requests a token may make at once")


class FleetSettings(BaseSettings):
    """The connection diagnostic, cloud side (thesis §2.2.2), the fleet stream and its persistence."""

    model_config = _config("CLOUDNAV_")

    degraded_rtt_ms: float = Field(default=400.0, gt=0)
    loss_timeout_s: float = Field(default=1.5, gt=0)
    ping_period_s: float = Field(default=0.2, gt=0)
    persist_interval_s: float = Field(default=2.0, gt=0)
    health_timeout_s: float = Field(default=2.0, gt=0)
    command_timeout_s: float = Field(default=5.0, gt=0, le=60)
    pki_lock_timeout_s: float = Field(
        default=5.0, gt=0, le=120,
        description="the longest an enrolment or revocation waits for the CA folder's lock (held by another "
                    "process's `cloudnav agent enroll`): then 503 pki_locked",
    )
    ws_min_interval_s: float = Field(
        default=0.05, ge=0, description="per-vehicle throttle of the fleet stream (at most 20 updates/s)"
    )


class RiskMapSettings(BaseSettings):
    """Limits of a risk-map request (422 above them) and the job re-enqueue rule."""

    model_config = _config("CLOUDNAV_RISKMAP_")

    max_cells: int = Field(default=4_000_000, gt=0)
    max_area_km2: float = Field(default=400.0, gt=0)
    max_samples: int = Field(default=1_000_000, gt=0)
    stale_after_s: float = Field(
        default=60.0,
        gt=0,
        validation_alias="CLOUDNAV_RISKJOB_STALE_S",
        description="a running job whose heartbeat is older than this is re-enqueued",
    )

    def limits(self) -> JobLimits:
        """The request limits as :class:`app.navigator.maps.schema.JobLimits`."""
        from app.navigator.maps.schema import JobLimits

        return JobLimits(
            max_cells=self.max_cells, max_area_m2=self.max_area_km2 * 1e6, max_samples=self.max_samples
        )


class RobotNavSettings(BaseSettings):
    """The robot navigator (``cloudnav navigator``) and its stream (the router is ``zenoh.listen``)."""

    model_config = _config("CLOUDNAV_")

    maps_dir: Path | None = Field(
        default=None, description="folder of map_server maps; default: the carried data sets' maps/"
    )
    navigator_rate_hz: float = Field(default=5.0, ge=2.0, le=100.0, description="planner loop rate")
    navigator_scan_timeout_s: float = Field(default=2.0, gt=0)
    navigator_seed: int | None = Field(default=None, description="seed of the planners' randomness")
    nav_ws_min_interval_s: float = Field(default=0.1, ge=0, description="nav stream throttle per topic")

    def resolved_maps_dir(self) -> Path:
        """``maps_dir``, else ``maps/`` of the carried data sets."""
        if self.maps_dir is not None:
            return self.maps_dir
        return default_datasets_dir() / "maps"


def _default_priorities() -> dict[str, int]:
    from app.coordinator.priorities import DEFAULT_PRIORITIES

    return dict(DEFAULT_PRIORITIES)


def _default_map_sources() -> dict[str, Any]:
    return {
        "population": {"kind": "osm_buildings", "hour": 10.0},
        "buildings": {"kind": "osm", "dataset": "helsinki_osm"},
        "no_fly": [{"kind": "demo", "dataset": "helsinki_demo_zones"}],
        "coverage": {"kind": "antennas", "spacing_m": 600.0},
    }


class MissionSettings(BaseSettings):
    """Drone missions: the Coordination Manager's monitoring, areas, priorities and separation (thesis
    §2.2.1), and what each mission's Navigation Manager plans with (§2.2.2)."""

    model_config = _config("CLOUDNAV_MISSION_")

    monitor_hz: float = Field(default=1.0, gt=0, le=20, description="monitoring rate of each active mission")
    lease_s: float = Field(default=5.0, gt=0, le=120,
                           description="a mission's monitor lease in Redis; another replica takes over "
                                       "after it")
    area_margin_m: float = Field(default=300.0, gt=0, le=20_000,
                                 description="operational area: the start-goal corridor widened by this")
    along_track_m: float = Field(default=200.0, gt=0, description="along-track tolerance of the timetable")
    cross_track_m: float = Field(default=40.0, gt=0, description="cross-track tolerance of the plan")
    separation_m: float = Field(default=100.0, ge=0,
                                description="horizontal separation from higher priorities")
    separation_s: float = Field(default=30.0, ge=0, description="time separation from higher priorities")
    priorities: dict[str, int] = Field(default_factory=_default_priorities,
                                       description="priority of each mission type (higher wins)")
    planner: str = Field(default="riskrrtx", description="offline planner of a mission")
    plan_deadline_s: float = Field(default=20.0, gt=0, le=600)
    aircraft: str = Field(default="evo", description="aircraft of a vehicle whose request names none")
    cruise_speed_mps: float = Field(default=10.0, gt=0, le=100)
    turn_radius_m: float = Field(default=20.0, gt=0, le=5000, description="Dubins smoothing radius")
    cell_size_m: float = Field(default=10.0, gt=0, le=1000, description="risk-map cell of a mission's area")
    map_sources: dict[str, Any] = Field(default_factory=_default_map_sources,
                                        description="the risk-map sources of a mission's area")
    upload_timeout_s: float = Field(default=30.0, gt=0, le=120)


class CourierSettings(BaseSettings):
    """The Courier Service Manager (thesis §9.2.2, Fig. 9.7): its directory, loop, time-outs, battery and link
    rules."""

    model_config = _config("CLOUDNAV_COURIER_")

    directory: Path | None = Field(default=None, description="the directory of people and offices (JSON); "
                                   "default: the carried data/courier/directory.json")
    tick_hz: float = Field(default=2.0, gt=0, le=20, description="rate of the service loop")
    lease_s: float = Field(default=5.0, gt=0, le=120,
                           description="a robot service's lease in Redis; another replica takes over")
    answer_s: float = Field(default=120.0, gt=0, description="the receiver's answer; then no_answer")
    start_s: float = Field(default=60.0, gt=0, description="ready without Start; then back to dock")
    paused_s: float = Field(default=60.0, gt=0, description="paused; then back to dock")
    recovery_s: float = Field(default=60.0, gt=0, description="recovery that does not end; blocked")
    no_path_grace_s: float = Field(default=20.0, ge=0,
                                   description="a no-path in recovery waited out before the robot pauses")
    blocked_alert_s: float = Field(default=120.0, gt=0,
                                   description="blocked or off the link this long: the visit fails (blocked: "
                                               "the alert repeats this often)")
    docking_s: float = Field(default=90.0, gt=0, description="docking that does not end; blocked")
    arrived_dwell_s: float = Field(default=5.0, ge=0, description="at the office before going back")
    robot_wait_s: float = Field(default=300.0, gt=0,
                                        description="a visit no robot was assigned to fails after this")
    battery_min_pct: float = Field(default=20.0, ge=0, le=100,
                                   description="below it a robot is unavailable and docks")
    battery_hysteresis_pct: float = Field(default=10.0, ge=0, le=100,
                                          validation_alias="CLOUDNAV_COURIER_BATTERY_HYST_PCT",
                                          description="available again at battery_min_pct + this")
    max_rtt_ms: float = Field(default=400.0, gt=0,
                              description="link round trip above which the service is unavailable (§9.2.2)")
    planner: str = Field(default="courier", pattern=r"^(courier|dynamic|from_scratch)$",
                         description="the navigator planner of Courier goals (courier: RRT* cost (9.1))")

    def resolved_directory(self) -> Path:
        """``directory``, else ``courier/directory.json`` of the carried data sets."""
        if self.directory is not None:
            return self.directory
        return default_datasets_dir() / "courier" / "directory.json"


class Settings(BaseSettings):
    """Everything the cloud processes (API, workers, navigator) need, in groups."""

    model_config = _config("CLOUDNAV_")

    data_dir: Path = Field(default=Path(".cloudnav"), description="where the SQLite store and results live")
    datasets_dir: Path | None = Field(
        default=None, description="folder of the third-party data sets; default: the carried copy (data/)"
    )
    bootstrap_token: str | None = Field(
        default=None, description="an operator token created at start if absent"
    )
    store: StoreSettings = Field(default_factory=StoreSettings)
    redis: RedisSettings = Field(default_factory=RedisSettings)
    celery: CelerySettings = Field(default_factory=CelerySettings)
    zenoh: ZenohSettings = Field(default_factory=ZenohSettings)
    api: ApiSettings = Field(default_factory=ApiSettings)
    fleet: FleetSettings = Field(default_factory=FleetSettings)
    riskmap: RiskMapSettings = Field(default_factory=RiskMapSettings)
    robots: RobotNavSettings = Field(default_factory=RobotNavSettings)
    missions: MissionSettings = Field(default_factory=MissionSettings)
    courier: CourierSettings = Field(default_factory=CourierSettings)

    def resolved_datasets_dir(self) -> Path:
        """``datasets_dir``, else the data sets carried by the checkout or the installed package."""
        return self.datasets_dir if self.datasets_dir is not None else default_datasets_dir()

    def resolved_database_url(self) -> str:
        """The store URL: ``store.database_url`` or a SQLite file under ``data_dir``."""
        if self.store.database_url:
            return self.store.database_url
        return f"sqlite:///{(self.data_dir / 'cloudnav.sqlite3').resolve()}"


def _env_names(model: type[BaseSettings], path: str = "") -> dict[str, str]:
    out: dict[str, str] = {}
    prefix = str(model.model_config.get("env_prefix", ""))
    for name, info in model.model_fields.items():
        dotted = f"{path}{name}"
        ann: Any = info.annotation
        if isinstance(ann, type) and issubclass(ann, BaseSettings):
            out |= _env_names(ann, f"{dotted}.")
            continue
        alias = info.validation_alias  # a group's name outside its prefix
        out[alias if isinstance(alias, str) else f"{prefix}{name}".upper()] = dotted
    return out


ENV_NAMES: dict[str, str] = _env_names(Settings)
"""Environment variable -> dotted setting, derived from the classes above (the table of the docstring)."""
