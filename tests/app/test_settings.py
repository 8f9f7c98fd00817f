"""The one settings object: every documented flat environment name lands in its group, groups can be passed
in, nothing reads the environment at import."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import app.settings as settings_module
from app.settings import (
    ENV_NAMES,
    CelerySettings,
    RedisSettings,
    RiskMapSettings,
    Settings,
    StoreSettings,
)

ROOT = Path(__file__).resolve().parents[2]

#: a value for every name, and what it reads back as
VALUES: dict[str, tuple[str, object]] = {
    "CLOUDNAV_DATA_DIR": ("/srv/cn", Path("/srv/cn")),
    "CLOUDNAV_DATASETS_DIR": ("/srv/data", Path("/srv/data")),
    "CLOUDNAV_BOOTSTRAP_TOKEN": ("cn_tok", "cn_tok"),
    "CLOUDNAV_DATABASE_URL": ("postgresql+psycopg://u@h/db", "postgresql+psycopg://u@h/db"),
    "CLOUDNAV_STORE_TIMEOUT_S": ("4", 4.0),
    "CLOUDNAV_REDIS_URL": ("redis://h:6380/3", "redis://h:6380/3"),
    "CLOUDNAV_CELERY_QUEUE": ("q-1", "q-1"),
    "CLOUDNAV_VISIBILITY_TIMEOUT_S": ("3", 3.0),
    "CLOUDNAV_ZENOH_LISTEN": ("tcp/0.0.0.0:7448", "tcp/0.0.0.0:7448"),
    "CLOUDNAV_ZENOH_CONNECT": ('["tcp/a:1", "tcp/b:2"]', ["tcp/a:1", "tcp/b:2"]),
    "CLOUDNAV_ZENOH_ENABLED": ("false", False),
    "CLOUDNAV_API_HOST": ("0.0.0.0", "0.0.0.0"),
    "CLOUDNAV_API_PORT": ("8123", 8123),
    "CLOUDNAV_API_MAX_BODY_BYTES": ("2048", 2048),
    "CLOUDNAV_API_MAX_UPLOAD_BYTES": ("4096", 4096),
    "CLOUDNAV_API_RATE_PER_MIN": ("60", 60),
    "CLOUDNAV_API_RATE_BURST": ("5", 5),
    "CLOUDNAV_DEGRADED_RTT_MS": ("250", 250.0),
    "CLOUDNAV_LOSS_TIMEOUT_S": ("2.5", 2.5),
    "CLOUDNAV_PING_PERIOD_S": ("0.1", 0.1),
    "CLOUDNAV_WS_MIN_INTERVAL_S": ("0.2", 0.2),
    "CLOUDNAV_PERSIST_INTERVAL_S": ("0.5", 0.5),
    "CLOUDNAV_HEALTH_TIMEOUT_S": ("1", 1.0),
    "CLOUDNAV_COMMAND_TIMEOUT_S": ("7", 7.0),
    "CLOUDNAV_PKI_LOCK_TIMEOUT_S": ("2", 2.0),
    "CLOUDNAV_RISKMAP_MAX_CELLS": ("1000", 1000),
    "CLOUDNAV_RISKMAP_MAX_AREA_KM2": ("0.1", 0.1),
    "CLOUDNAV_RISKMAP_MAX_SAMPLES": ("500", 500),
    "CLOUDNAV_RISKJOB_STALE_S": ("5", 5.0),
    "CLOUDNAV_MAPS_DIR": ("/srv/maps", Path("/srv/maps")),
    "CLOUDNAV_NAVIGATOR_RATE_HZ": ("10", 10.0),
    "CLOUDNAV_NAVIGATOR_SCAN_TIMEOUT_S": ("3", 3.0),
    "CLOUDNAV_NAVIGATOR_SEED": ("42", 42),
    "CLOUDNAV_NAV_WS_MIN_INTERVAL_S": ("0.3", 0.3),
    "CLOUDNAV_MISSION_MONITOR_HZ": ("2", 2.0),
    "CLOUDNAV_MISSION_LEASE_S": ("3", 3.0),
    "CLOUDNAV_MISSION_AREA_MARGIN_M": ("500", 500.0),
    "CLOUDNAV_MISSION_ALONG_TRACK_M": ("150", 150.0),
    "CLOUDNAV_MISSION_CROSS_TRACK_M": ("25", 25.0),
    "CLOUDNAV_MISSION_SEPARATION_M": ("80", 80.0),
    "CLOUDNAV_MISSION_SEPARATION_S": ("20", 20.0),
    "CLOUDNAV_MISSION_PRIORITIES": ('{"delivery": 5, "emergency": 99}', {"delivery": 5, "emergency": 99}),
    "CLOUDNAV_MISSION_PLANNER": ("riskastar", "riskastar"),
    "CLOUDNAV_MISSION_PLAN_DEADLINE_S": ("5", 5.0),
    "CLOUDNAV_MISSION_AIRCRAFT": ("phantom4", "phantom4"),
    "CLOUDNAV_MISSION_CRUISE_SPEED_MPS": ("12", 12.0),
    "CLOUDNAV_MISSION_TURN_RADIUS_M": ("30", 30.0),
    "CLOUDNAV_MISSION_CELL_SIZE_M": ("20", 20.0),
    "CLOUDNAV_MISSION_MAP_SOURCES": ('{"population": {"kind": "none"}}', {"population": {"kind": "none"}}),
    "CLOUDNAV_MISSION_UPLOAD_TIMEOUT_S": ("10", 10.0),
    "CLOUDNAV_COURIER_DIRECTORY": ("/srv/dir.json", Path("/srv/dir.json")),
    "CLOUDNAV_COURIER_TICK_HZ": ("4", 4.0),
    "CLOUDNAV_COURIER_LEASE_S": ("3", 3.0),
    "CLOUDNAV_COURIER_ANSWER_S": ("30", 30.0),
    "CLOUDNAV_COURIER_START_S": ("20", 20.0),
    "CLOUDNAV_COURIER_PAUSED_S": ("25", 25.0),
    "CLOUDNAV_COURIER_RECOVERY_S": ("35", 35.0),
    "CLOUDNAV_COURIER_NO_PATH_GRACE_S": ("4", 4.0),
    "CLOUDNAV_COURIER_BLOCKED_ALERT_S": ("45", 45.0),
    "CLOUDNAV_COURIER_DOCKING_S": ("55", 55.0),
    "CLOUDNAV_COURIER_ARRIVED_DWELL_S": ("2", 2.0),
    "CLOUDNAV_COURIER_ROBOT_WAIT_S": ("100", 100.0),
    "CLOUDNAV_COURIER_BATTERY_MIN_PCT": ("15", 15.0),
    "CLOUDNAV_COURIER_BATTERY_HYST_PCT": ("5", 5.0),
    "CLOUDNAV_COURIER_MAX_RTT_MS": ("300", 300.0),
    "CLOUDNAV_COURIER_PLANNER": ("dynamic", "dynamic"),
}


def _get(settings: Settings, dotted: str) -> object:
    value: object = settings
    for part in dotted.split("."):
        value = getattr(value, part)
    return value


@pytest.fixture
def clean_env(monkeypatch):
    for name in list(os.environ):
        if name.startswith("CLOUDNAV_"):
            monkeypatch.delenv(name)
    return monkeypatch


def test_every_name_is_tested_and_documented_in_the_module_docstring():
    assert set(VALUES) == set(ENV_NAMES)
    doc = settings_module.__doc__ or ""
    rows = dict(re.findall(r"``(CLOUDNAV_[A-Z0-9_]+)``\s+``([a-z0-9_.]+)``", doc))
    assert rows == ENV_NAMES


def test_flat_environment_names_land_in_their_groups(clean_env):
    for name, (text, _) in VALUES.items():
        clean_env.setenv(name, text)
    s = Settings()
    for name, (_, expected) in VALUES.items():
        assert _get(s, ENV_NAMES[name]) == expected, name
    assert s.resolved_database_url() == "postgresql+psycopg://u@h/db"
    assert s.riskmap.limits().max_area_m2 == pytest.approx(0.1e6)


def test_the_deployment_files_set_only_names_the_settings_know():
    """docker-compose.yml, ``cloudnav up`` and the integration system set these: each is a setting."""
    cloud = set(ENV_NAMES)
    texts = [ROOT / "docker-compose.yml", ROOT / "cloudnav/cli.py", ROOT / "tests/integration/conftest.py"]
    for path in texts:
        for name in re.findall(r"\b(CLOUDNAV_[A-Z0-9_]+)\b", path.read_text()):
            if name.startswith(("CLOUDNAV_AGENT_", "CLOUDNAV_TEST_")):
                continue  # the agents' own settings; the tests' own switches
            assert name in cloud, f"{path.name}: {name}"


def test_defaults_without_environment(clean_env):
    s = Settings()
    assert s.data_dir == Path(".cloudnav") and s.datasets_dir is None
    assert s.redis.url == "redis://127.0.0.1:6379/0" and s.celery.queue == "cloudnav"
    assert s.zenoh.listen == "tls/127.0.0.1:7447" and s.api.port == 8000
    assert s.riskmap.stale_after_s == 60.0 and s.celery.visibility_timeout_s == 3600.0
    assert s.resolved_database_url().endswith("/.cloudnav/cloudnav.sqlite3")
    lim = s.riskmap.limits()
    assert (lim.max_cells, lim.max_area_m2, lim.max_samples) == (4_000_000, 400e6, 1_000_000)


def test_groups_are_passed_in_by_field_name_and_read_the_rest_from_the_environment(clean_env, tmp_path):
    clean_env.setenv("CLOUDNAV_CELERY_QUEUE", "from-env")
    s = Settings(
        data_dir=tmp_path,
        store=StoreSettings(database_url="sqlite://"),
        redis=RedisSettings(url="redis://127.0.0.1:1/0"),
        celery=CelerySettings(visibility_timeout_s=2.0),
        riskmap=RiskMapSettings(stale_after_s=5.0),
    )
    assert s.resolved_database_url() == "sqlite://" and s.redis.url == "redis://127.0.0.1:1/0"
    assert s.celery.visibility_timeout_s == 2.0 and s.celery.queue == "from-env"
    assert s.riskmap.stale_after_s == 5.0


def test_unprefixed_names_are_not_read(clean_env):
    clean_env.setenv("STALE_AFTER_S", "1")
    clean_env.setenv("VISIBILITY_TIMEOUT_S", "1")
    clean_env.setenv("URL", "redis://elsewhere")
    s = Settings()
    assert s.riskmap.stale_after_s == 60.0 and s.celery.visibility_timeout_s == 3600.0
    assert s.redis.url == "redis://127.0.0.1:6379/0"


def test_bad_values_name_the_variable(clean_env):
    clean_env.setenv("CLOUDNAV_API_PORT", "0")
    with pytest.raises(ValueError, match="port"):
        Settings()


def test_no_module_reads_the_environment_at_import():
    """Every module that takes settings imports cleanly with every value invalid: nothing builds one."""
    env = {**os.environ, **{name: "not-valid-[" for name in ENV_NAMES}}
    modules = [
        "app.settings",
        "app.api.main",
        "workers.celery_app",
        "workers.riskmap_tasks",
        "workers.planning_tasks",
        "workers.tasks",
        "cloudnav.cli",
    ]
    code = "import importlib, sys\nfor m in sys.argv[1:]: importlib.import_module(m)\n"
    subprocess.run([sys.executable, "-c", code, *modules], env=env, cwd=ROOT, check=True, timeout=120)
    bad = subprocess.run(
        [sys.executable, "-c", "from app.settings import Settings; Settings()"],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode != 0 and "ValidationError" in bad.stderr


def test_only_the_settings_module_and_the_entry_points_read_the_environment():
    allowed = {"app/settings.py", "cloudnav/cli.py", "workers/celery_app.py"}
    pattern = re.compile(r"os\.environ|os\.getenv|getenv\(")
    offenders = []
    for top in ("app", "workers"):
        for path in (ROOT / top).rglob("*.py"):
            rel = path.relative_to(ROOT).as_posix()
            if rel not in allowed and pattern.search(path.read_text()):
                offenders.append(rel)
    assert offenders == []
