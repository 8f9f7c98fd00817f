"""The Celery app is built from the settings by a function; a worker process opens its own clients."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from app.settings import CelerySettings, RedisSettings, Settings
from workers import celery_app

ROOT = Path(__file__).resolve().parents[2]


def test_the_app_follows_the_settings(tmp_path):
    s = Settings(
        data_dir=tmp_path,
        redis=RedisSettings(url="redis://127.0.0.1:1/5"),
        celery=CelerySettings(queue="q-x", visibility_timeout_s=3.0),
    )
    app = celery_app.create_celery(s)
    assert app.settings is s and app.conf.task_default_queue == "q-x"
    assert app.conf.broker_url == "redis://127.0.0.1:1/5" and app.conf.task_acks_late
    opts = app.conf.broker_transport_options
    assert opts["visibility_timeout"] == 3.0 and opts["unacked_restore_interval"] == 1
    assert app.resources is None  # the API's app opens nothing
    assert (
        "unacked_restore_interval" not in celery_app.create_celery(Settings()).conf.broker_transport_options
    )


def test_worker_resources_open_once_per_process_and_close(tmp_path):
    res = celery_app.WorkerResources(
        Settings(data_dir=tmp_path, redis=RedisSettings(url="redis://127.0.0.1:1/0"))
    )
    store = res.store()
    assert res.store() is store and res.runner().jobs.store is store
    res._pid = -1  # as if this were a forked child: it opens its own
    assert res.store() is not store
    res.close()
    assert res._store is None


def test_the_module_app_is_built_only_when_celery_asks_for_it():
    """``celery -A workers.celery_app``: importing builds nothing; ``app`` is built from the environment."""
    code = (
        "import workers.celery_app as m\n"
        "assert 'app' not in vars(m)\n"
        "a = m.app\n"
        "assert m.app is a and a.conf.task_default_queue == 'from-env' and a.resources is not None\n"
    )
    env = {**os.environ, "CLOUDNAV_CELERY_QUEUE": "from-env"}
    subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, check=True, timeout=120)
