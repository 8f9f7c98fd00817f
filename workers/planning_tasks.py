"""Thin Celery tasks of the plan service: ids in, result key out (CONVENTIONS §6).

``cloudnav.plan(plan_id)`` and ``cloudnav.plan_repair(repair_id)`` hand their job to the job runner
(:class:`app.navigator.runner.JobRunner`) with the plan service's part of it
(:class:`app.navigator.uav.jobs.PlanWork`, :class:`~app.navigator.uav.jobs.RepairWork`), which writes its
result file last, atomically, under a deterministic key. Both are idempotent (a finished job returns its
key at once; a redelivered one recomputes the same result from the same seed), so they run with late acks:
a worker killed mid-plan gets its job redelivered. Planning runs here, in worker processes, never in the
API (OMPL holds the GIL).
"""

from __future__ import annotations

from typing import Any

from celery import shared_task

from app.navigator.jobs import PLAN_TASK, REPAIR_TASK
from workers.celery_app import WorkerResources, retrying


@shared_task(bind=True, name=PLAN_TASK, acks_late=True, reject_on_worker_lost=True)  # type: ignore[untyped-decorator]
def plan(self: Any, plan_id: str) -> str | None:
    """Plan ``plan_id``; return the key of its result file (None if the request could not be served)."""
    from app.navigator.uav.jobs import PlanWork

    res: WorkerResources = self.app.resources
    return retrying(self, res.runner().run, plan_id, PlanWork.of(res.store(), res.settings))


@shared_task(bind=True, name=REPAIR_TASK, acks_late=True, reject_on_worker_lost=True)  # type: ignore[untyped-decorator]
def repair(self: Any, repair_id: str) -> str | None:
    """Repair a plan on a new map version from its kept state; return the key of the repair's result."""
    from app.navigator.uav.jobs import RepairWork

    res: WorkerResources = self.app.resources
    return retrying(self, res.runner().run, repair_id, RepairWork.of(res.store(), res.settings))
