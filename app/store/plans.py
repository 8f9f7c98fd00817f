"""Plan jobs and repairs in the store: rows of the one job table (:mod:`app.store.jobs`, kinds ``plan`` and
``repair``), read as :class:`PlanRecord` / :class:`RepairRecord`.

A plan's record holds the request, the job state and the key of its result file; the results themselves
(paths, profiles, repair state) live under ``data_dir/plans/<plan_id>`` (:mod:`app.navigator.uav.files`).
What a plan keeps beside the state machine is in the job's ``meta``: ``state_revision``, the revision of the
repair state the next repair starts from (moved by :meth:`PlanStore.advance_state`, compare-and-set); a
repair's ``base_revision`` is the revision it started from and its ``parent_id`` the plan. Each write is one
transaction.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from app.navigator.jobs import JobKind, JobRecord, plan_progress
from app.store.jobs import JobStore
from app.store.store import Store

__all__ = ["PlanRecord", "PlanStore", "RepairRecord"]


@dataclass(frozen=True)
class _JobView:
    """What a plan and a repair read alike from their :class:`JobRecord`."""

    job: JobRecord

    @property
    def status(self) -> str:
        return self.job.state.value

    @property
    def progress(self) -> float:
        return plan_progress(self.job)

    @property
    def request(self) -> dict[str, Any]:
        return self.job.request

    @property
    def created_unix_s(self) -> float:
        return self.job.created_unix_s

    @property
    def updated_unix_s(self) -> float:
        return self.job.updated_unix_s

    @property
    def result_key(self) -> str | None:
        return self.job.result_key

    @property
    def error(self) -> dict[str, Any] | None:
        return self.job.error


@dataclass(frozen=True)
class PlanRecord(_JobView):
    """A plan job (a :class:`JobRecord` of kind ``plan``) under the names of the plan resource."""

    @property
    def plan_id(self) -> str:
        return self.job.job_id

    @property
    def name(self) -> str:
        return self.job.label

    @property
    def owner(self) -> str:
        return self.job.owner

    @property
    def map_version(self) -> str:
        return str(self.job.request.get("map_version", ""))

    @property
    def planner(self) -> str:
        return str(self.job.request.get("planner", "riskastar"))

    @property
    def summary(self) -> dict[str, Any] | None:
        return self.job.summary or None

    @property
    def state_revision(self) -> str | None:
        rev = self.job.meta.get("state_revision")
        return None if rev is None else str(rev)


@dataclass(frozen=True)
class RepairRecord(_JobView):
    """A repair of a plan on a new map version (a :class:`JobRecord` of kind ``repair``)."""

    @property
    def repair_id(self) -> str:
        return self.job.job_id

    @property
    def plan_id(self) -> str:
        return str(self.job.parent_id)

    @property
    def base_revision(self) -> str:
        return str(self.job.meta.get("base_revision", ""))


class PlanStore:
    """Plan and repair jobs on a :class:`Store`'s engine."""

    def __init__(self, store: Store) -> None:
        self.store = store
        self.jobs = JobStore(store)

    # ------------------------------------------------------------------ plans
    def create_plan(
        self, plan_id: str, request: dict[str, Any], *, name: str = "", owner: str = ""
    ) -> PlanRecord:
        job, _ = self.jobs.submit(JobKind.PLAN, plan_id, request, label=name, owner=owner)
        return PlanRecord(job)

    def get_plan(self, plan_id: str) -> PlanRecord | None:
        job = self.jobs.get(JobKind.PLAN, plan_id)
        return PlanRecord(job) if job is not None else None

    def list_plans(self, limit: int = 50) -> list[PlanRecord]:
        return [PlanRecord(j) for j in self.jobs.list_jobs(JobKind.PLAN, limit)]

    def advance_state(self, plan_id: str, expected: str | None, new: str) -> bool:
        """Compare-and-set the plan's current repair-state revision: True if it is ``new`` now, False if
        another repair moved it from ``expected``."""
        moved: list[bool] = []

        def cas(j: JobRecord) -> JobRecord | None:
            current = j.meta.get("state_revision")
            if current == new:  # moved by an earlier run of the same repair
                moved.append(True)
            if current != expected:
                return None
            moved.append(True)
            return replace(j, meta={**j.meta, "state_revision": new})

        self.jobs.update(JobKind.PLAN, plan_id, cas)
        return bool(moved)

    # ------------------------------------------------------------------ repairs
    def create_repair(
        self, repair_id: str, plan_id: str, request: dict[str, Any], base_revision: str
    ) -> RepairRecord:
        job, _ = self.jobs.submit(JobKind.REPAIR, repair_id, request, parent_id=plan_id,
                                  meta={"base_revision": base_revision})
        return RepairRecord(job)

    def get_repair(self, repair_id: str) -> RepairRecord | None:
        job = self.jobs.get(JobKind.REPAIR, repair_id)
        return RepairRecord(job) if job is not None else None

    def list_repairs(self, plan_id: str) -> list[RepairRecord]:
        jobs = self.jobs.list_jobs(JobKind.REPAIR, 10_000, parent_id=plan_id, oldest_first=True)
        return [RepairRecord(j) for j in jobs]
