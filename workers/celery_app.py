"""The Celery application (broker, backend: Redis), built from :class:`app.settings.Settings` by a function.

Nothing is built at import. :func:`create_celery` is the app the API sends tasks with; :func:`worker_app`
is the same app for a worker process, carrying its settings (``self.app.settings`` in a bound task) and
the process's :class:`WorkerResources` (``self.app.resources``). ``cloudnav worker`` builds the settings
and this app and runs the worker in its own process; ``celery -A workers.celery_app worker|inspect``
(``docker-compose.yml``) finds the module's ``app``, built from the environment on that first access
(:func:`__getattr__`) — only a Celery command asks for it. Prefork workers must keep numpy single-threaded
(``OPENBLAS_NUM_THREADS=1``, set before numpy is imported: by ``cloudnav worker``, ``cloudnav up`` and
:func:`worker_app`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeVar

from celery import Celery

from app.settings import Settings

if TYPE_CHECKING:
    from app.navigator.runner import JobRunner
    from app.store import Store

__all__ = ["MAX_RETRIES", "TASK_MODULES", "CloudNavCelery", "WorkerResources", "create_celery", "retrying",
           "worker_app"]

log = logging.getLogger(__name__)
T = TypeVar("T")

TASK_MODULES = ["workers.tasks", "workers.riskmap_tasks", "workers.planning_tasks"]


#: how often a task retries a delivery it cannot run yet (unknown job, or a live worker has it)
MAX_RETRIES = 120


class WorkerResources:
    """What a worker process keeps open between tasks: the store and the Redis client the job runner
    publishes progress with. Opened on first use in the process (after the prefork), closed at its end."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self._pid: int | None = None
        self._store: Store | None = None
        self._redis: Any = None

    def _open(self) -> None:
        import os

        import redis

        from app.store import Store

        if self._pid == os.getpid():
            return
        self._pid = os.getpid()  # a forked child opens its own (never the parent's connections)
        self._store = Store(self.settings.resolved_database_url())
        self._store.create_schema()
        url = self.settings.redis.url
        self._redis = redis.Redis.from_url(url, socket_timeout=5, socket_connect_timeout=3)

    def store(self) -> Store:
        self._open()
        assert self._store is not None
        return self._store

    def runner(self) -> JobRunner:
        """A job runner on this process's store, publishing on Redis (``job_channel(kind, id)``)."""
        from app.navigator.jobs import RedisJobPublisher
        from app.navigator.runner import JobRunner
        from app.store.jobs import JobStore

        self._open()
        return JobRunner(JobStore(self.store()), RedisJobPublisher(self._redis))

    def close(self) -> None:
        if self._store is not None:
            self._store.close()
        if self._redis is not None:
            self._redis.close()
        self._pid = self._store = self._redis = None


class CloudNavCelery(Celery):  # type: ignore[misc]
    """A Celery app that keeps the settings it was built from and, in a worker, the process's resources
    (``self.app.settings`` / ``self.app.resources`` in a bound task)."""

    settings: Settings
    resources: WorkerResources | None = None


def retrying(task: Any, run: Callable[..., T], *args: Any) -> T:
    """``run(*args)``; a :class:`~app.navigator.runner.RetryLater` becomes a retry after its countdown."""
    from app.navigator.runner import RetryLater

    try:
        return run(*args)
    except RetryLater as exc:
        log.info("%s%s: %s; retrying in %.0f s", task.name, list(args[:1]), exc, exc.countdown_s)
        raise task.retry(countdown=exc.countdown_s, max_retries=MAX_RETRIES, exc=exc) from None


def create_celery(settings: Settings) -> CloudNavCelery:
    """A Celery app on the settings' Redis, with late acks so a killed worker's job is redelivered."""
    # unacked messages of a killed worker come back after the visibility timeout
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


def _warm_up() -> None:
    """Compile the planners' kernels in each new worker process, before its first job."""
    from app.navigator.uav.jobs import warm_up_planners

    try:
        log.info("planners warmed up in %.2f s", warm_up_planners())
    except Exception:  # a failed warm-up only costs the first job its compile time
        log.exception("planner warm-up failed")


def worker_app(settings: Settings | None = None) -> CloudNavCelery:
    """The app of a worker process: ``settings`` (default: from the environment, now) and the task modules."""
    import os

    from celery.signals import worker_process_init, worker_process_shutdown

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before the task modules import numpy
    celery = create_celery(settings if settings is not None else Settings())
    resources = celery.resources = WorkerResources(celery.settings)
    worker_process_shutdown.connect(lambda **_: resources.close(), weak=False)
    worker_process_init.connect(lambda **_: _warm_up(), weak=False)
    celery.set_default()
    return celery


def __getattr__(name: str) -> Any:
    """``workers.celery_app.app`` for ``celery -A workers.celery_app``: built on first access, then kept."""
    if name == "app":
        app = worker_app()
        globals()["app"] = app
        return app
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
