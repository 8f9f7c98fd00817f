"""The Celery application (broker, backend: Redis), built from :class:`app.settings.Settings` by a function.

Nothing is built at import. :func:`create_celery` is the app the API sends tasks with;
:func:`worker_app` is the same app for a worker process, carrying its settings (tasks read
``self.app.settings``). ``cloudnav worker`` builds the settings and this app and runs the worker in its own
process; ``celery -A workers.celery_app worker|inspect ...`` (``docker-compose.yml``) finds the module's
``app``, which the module builds on that first access from the environment (:func:`__getattr__`) — only a
Celery command asks for it. Prefork workers must keep numpy single-threaded (``OPENBLAS_NUM_THREADS=1``,
set before numpy is imported: by ``cloudnav worker``, ``cloudnav up`` and :func:`worker_app`).
"""

from __future__ import annotations

from typing import Any

from celery import Celery

from app.settings import Settings

__all__ = ["TASK_MODULES", "CloudNavCelery", "create_celery", "worker_app"]

TASK_MODULES = ["workers.tasks", "workers.riskmap_tasks", "workers.planning_tasks"]


class CloudNavCelery(Celery):  # type: ignore[misc]
    """A Celery app that keeps the settings it was built from (``self.app.settings`` in a bound task)."""

    settings: Settings


def create_celery(settings: Settings) -> CloudNavCelery:
    """A Celery app on the settings' Redis, with late acks so a killed worker's job is redelivered."""
    # unacked messages of a killed worker come back after the visibility timeout (risk-map jobs, issue 3)
    visibility_s = settings.celery.visibility_timeout_s
    transport: dict[str, Any] = {"visibility_timeout": visibility_s}
    if visibility_s < 600:  # sweep for abandoned messages often enough to matter
        transport |= {"unacked_restore_interval": max(1, int(visibility_s // 2))}
        transport |= {"unacked_restore_throttle": 1}
    url = settings.redis.url
    celery = CloudNavCelery("cloudnav", broker=url, backend=url, include=TASK_MODULES)
    celery.settings = settings
    celery.conf.update(
        task_serializer="json",
        result_serializer="json",
        accept_content=["json"],
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        result_expires=24 * 3600,
        broker_connection_retry_on_startup=True,
        broker_transport_options=transport,
        task_default_queue=settings.celery.queue,
        worker_hijack_root_logger=False,
        broker_connection_timeout=3,
        redis_socket_timeout=5,
        redis_socket_connect_timeout=3,
    )
    return celery


def worker_app(settings: Settings | None = None) -> CloudNavCelery:
    """The app of a worker process: ``settings`` (default: from the environment, now) and the task modules."""
    import os

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before the task modules import numpy
    celery = create_celery(settings if settings is not None else Settings())
    celery.set_default()
    return celery


def __getattr__(name: str) -> Any:
    """``workers.celery_app.app`` for ``celery -A workers.celery_app``: built on first access, then kept."""
    if name == "app":
        app = worker_app()
        globals()["app"] = app
        return app
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
