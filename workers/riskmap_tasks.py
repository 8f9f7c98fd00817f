"""The risk-map task: job id in, map version key out (thin: the job runner and the Map Manager do the work).

Idempotent before ``acks_late``: the key is the content hash of the request, the repository write is
atomic and content-addressed, and a job already stored is marked succeeded without recomputing
(:class:`app.navigator.runner.JobRunner`, :class:`app.navigator.maps.jobs.RiskMapWork`). A worker killed
mid-job (SIGKILL) leaves its message unacked; Redis hands it back after the ``visibility_timeout``
(``settings.celery.visibility_timeout_s``) and the next attempt starts from the beginning (attempt + 1). The
API also re-enqueues a running job whose heartbeat went stale (``settings.riskmap.stale_after_s``), so a
job survives a lost message too.
"""

from __future__ import annotations

from typing import Any

from celery import shared_task

from app.navigator.jobs import RISKMAP_TASK as TASK_NAME
from workers.celery_app import WorkerResources, retrying


@shared_task(  # type: ignore[untyped-decorator]
    bind=True, name=TASK_NAME, acks_late=True, reject_on_worker_lost=True, ignore_result=False
)
def build_riskmap(self: Any, job_id: str) -> str | None:
    """Build, store and register the risk map of job ``job_id``; returns its version key."""
    from app.navigator.maps.jobs import RiskMapWork

    res: WorkerResources = self.app.resources
    return retrying(self, res.runner().run, job_id, RiskMapWork.of(res.store(), res.settings))
