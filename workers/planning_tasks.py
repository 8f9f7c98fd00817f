"""Thin Celery tasks of the plan service: ids in, result key out (CONVENTIONS §6).

``cloudnav.plan(plan_id)`` and ``cloudnav.plan_repair(repair_id)`` load their record, run the job of
:mod:`app.navigator.uav.jobs` (which writes its result file last, atomically, under a deterministic key) and
record the outcome. Both are idempotent (a finished job returns its key at once; a redelivered one
recomputes the same result from the same seed), so they run with late acks: a worker killed mid-plan gets
its job redelivered. Planning runs here, in worker processes, never in the API (OMPL holds the GIL).
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from celery import shared_task

from app.settings import Settings

log = logging.getLogger(__name__)


@contextmanager
def _plan_store(settings: Settings) -> Iterator[tuple[Settings, Any]]:
    from app.store import Store
    from app.store.plans import PlanStore

    store = Store(settings.resolved_database_url())
    try:
        yield settings, PlanStore(store)
    finally:
        store.close()


def _error(exc: Exception) -> dict[str, Any]:
    from app.navigator.uav.exceptions import PlanRequestInvalid

    if isinstance(exc, PlanRequestInvalid):
        return {"cause": exc.cause, "field": exc.field, "message": exc.message}
    return {"cause": "internal_error", "message": f"{type(exc).__name__}: {exc}"}


def _summary(public: dict[str, Any]) -> dict[str, Any]:
    m = public.get("metrics") or {}
    keys = ("length_m", "flight_time_s", "expected_casualties", "max_risk_per_h", "elos_compliant", "cost",
            "solve_time_s")
    return {"status": public.get("status"), **{k: m.get(k) for k in keys}}


@shared_task(bind=True, name="cloudnav.plan", acks_late=True, reject_on_worker_lost=True)  # type: ignore[untyped-decorator]
def plan(self: Any, plan_id: str) -> str | None:
    """Plan ``plan_id``; return the key of its result file (None if the request could not be served)."""
    from app.navigator.uav.exceptions import PlanningServiceError
    from app.navigator.uav.jobs import OFFLINE_REVISION, run_plan_job

    with _plan_store(self.app.settings) as (settings, plans):
        row = plans.get_plan(plan_id)
        if row is None:
            log.warning("plan %s: no such record", plan_id)
            return None
        if row.status == "succeeded" and row.result_key:
            return str(row.result_key)
        plans.update_plan(plan_id, status="running", progress=0.1)
        try:
            public = run_plan_job(plan_id, row.request, settings.data_dir)
        except PlanningServiceError as exc:
            plans.update_plan(plan_id, status="failed", progress=1.0, error=_error(exc))
            return None
        except Exception as exc:
            plans.update_plan(plan_id, status="failed", progress=1.0, error=_error(exc))
            raise
        key = f"plans/{plan_id}/result.json"
        ok = bool(public.get("ok"))
        plans.update_plan(
            plan_id, status="succeeded" if ok else "failed", progress=1.0, result_key=key,
            summary=_summary(public),
            error=None if ok else {"cause": public.get("status"), "message": public.get("message", "")},
            state_revision=OFFLINE_REVISION if public.get("repairable") else None,
        )
        return key


@shared_task(bind=True, name="cloudnav.plan_repair", acks_late=True, reject_on_worker_lost=True)  # type: ignore[untyped-decorator]
def repair(self: Any, repair_id: str) -> str | None:
    """Repair a plan on a new map version from its kept state; return the key of the repair's result."""
    from app.navigator.uav.exceptions import PlanningServiceError
    from app.navigator.uav.jobs import run_repair_job

    with _plan_store(self.app.settings) as (settings, plans):
        row = plans.get_repair(repair_id)
        if row is None:
            log.warning("repair %s: no such record", repair_id)
            return None
        key = f"plans/{row.plan_id}/repairs/{repair_id}.json"
        if row.status == "succeeded" and row.result_key:
            return str(row.result_key)
        plans.update_repair(repair_id, status="running", progress=0.1)
        try:
            public = run_repair_job(row.plan_id, repair_id, row.request, row.base_revision, settings.data_dir)
        except PlanningServiceError as exc:
            plans.update_repair(repair_id, status="failed", progress=1.0, error=_error(exc))
            return None
        except Exception as exc:
            plans.update_repair(repair_id, status="failed", progress=1.0, error=_error(exc))
            raise
        rep = public["repaired"]
        ok = bool(rep.get("ok"))
        moved = ok and bool(public.get("state_revision"))
        if moved and not plans.advance_state(row.plan_id, row.base_revision, repair_id):
            log.info("repair %s: plan %s moved on meanwhile; its state is kept as a branch",
                         repair_id, row.plan_id)
        plans.update_repair(
            repair_id, status="succeeded" if ok else "failed", progress=1.0, result_key=key,
            error=None if ok else {"cause": rep.get("status"), "message": rep.get("message", "")},
        )
        return key
