"""The Celery application, built from :class:`app.settings.Settings` (broker and backend: Redis).

``celery -A workers.celery_app worker`` loads the module-level ``app`` built from the environment; tests
and the API build their own with :func:`create_celery`. Prefork workers must keep numpy single-threaded
(``OPENBLAS_NUM_THREADS=1``) — set before numpy is imported, here and by ``cloudnav up``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from celery import Celery

from app.settings import Settings

TASK_MODULES = ["workers.tasks", "workers.riskmap_tasks", "workers.planning_tasks"]


def create_celery(settings: Settings) -> Celery:
    """A Celery app on the settings' Redis, with late acks so a killed worker's job is redelivered."""
    # unacked messages of a killed worker come back after the visibility timeout (risk-map jobs, issue 3)
    visibility_s = float(os.environ.get("CLOUDNAV_VISIBILITY_TIMEOUT_S", "3600"))
    transport = {"visibility_timeout": visibility_s}
    if visibility_s < 600:  # sweep for abandoned messages often enough to matter
        transport |= {"unacked_restore_interval": max(1, int(visibility_s // 2))}
        transport |= {"unacked_restore_throttle": 1}
    celery = Celery("cloudnav", broker=settings.redis_url, backend=settings.redis_url, include=TASK_MODULES)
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
        task_default_queue=settings.celery_queue,
        worker_hijack_root_logger=False,
        broker_connection_timeout=3,
        redis_socket_timeout=5,
        redis_socket_connect_timeout=3,
    )
    return celery


app = create_celery(Settings())
