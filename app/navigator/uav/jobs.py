"""The two jobs of the plan service, plan and repair: the functions the CLI and the job runner share, and
the plan service's part of a job run by :class:`app.navigator.runner.JobRunner` (:class:`PlanWork`,
:class:`RepairWork`; state, progress and heartbeats are the runner's).

Each job is idempotent: its public JSON is written last (atomically) under a deterministic key, and a
second run with the same ids returns what the first one wrote. Randomised planners take their seed from
the plan id (or the request), so a redelivered job recomputes the same path.
"""

from __future__ import annotations

import json
import logging
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.navigation import PlannerRegistry, PlanResult, default_registry
from app.navigator.jobs import PLAN_TASK, REPAIR_TASK, JobKind, JobQueue, JobRecord
from app.navigator.runner import JobFailed, JobOutcome, Progress
from app.navigator.uav.exceptions import PlanningServiceError, PlanRequestInvalid
from app.navigator.uav.files import PlanFiles, check_id
from app.navigator.uav.maps import MapRepository, open_map_repository
from app.navigator.uav.qgc import export_plan
from app.navigator.uav.requests import PlanCreate, RepairCreate
from app.navigator.uav.service import (
    execute_plan,
    execute_repair,
    plan_seed,
    resolve_plan,
    result_public,
)
from app.settings import Settings
from app.store import Store
from app.store.plans import PlanRecord, PlanStore, RepairRecord

__all__ = [
    "OFFLINE_REVISION",
    "PlanWork",
    "RepairWork",
    "enqueue_plan",
    "enqueue_repair",
    "mission_plan_text",
    "plan_error",
    "plan_summary",
    "run_plan_job",
    "run_repair_job",
    "warm_up_planners",
]

log = logging.getLogger(__name__)

#: state revision of the offline plan (repairs use their repair id)
OFFLINE_REVISION = "0"


def mission_plan_text(result: PlanResult, altitude_m: float) -> str | None:
    """The ``.plan`` text of a successful result (None if it has no WGS84 waypoints)."""
    if not result.ok or result.waypoints_wgs84 is None or not len(result.waypoints_wgs84):
        return None
    problem_speed = result.length_m / result.flight_time_s if result.flight_time_s else 10.0
    doc = export_plan([tuple(p) for p in result.waypoints_wgs84], altitude_m=altitude_m,
                      cruise_speed_mps=problem_speed)
    return json.dumps(doc, indent=2)


def run_plan_job(
    plan_id: str, request: PlanCreate | dict[str, Any], data_dir: Path, *,
    repo: MapRepository | None = None, registry: PlannerRegistry | None = None,
) -> dict[str, Any]:
    """Plan ``plan_id``: write ``result.json``, ``mission.plan`` and the repair state (revision "0").

    Raises the request errors of :func:`app.navigator.uav.service.resolve_plan` (the map may have gone since
    the API checked it).
    """
    files = PlanFiles(data_dir, check_id(plan_id))
    if files.exists("result.json"):
        return dict(files.read_json("result.json"))
    req = request if isinstance(request, PlanCreate) else PlanCreate.model_validate(request)
    repo = repo if repo is not None else open_map_repository(data_dir)
    registry = registry if registry is not None else default_registry()
    resolved = resolve_plan(req, repo, registry, seed=plan_seed(plan_id))
    outcome = execute_plan(resolved, registry)
    res = outcome.result
    if outcome.state is not None:
        files.save_state(outcome.state, OFFLINE_REVISION)
    plan_text = mission_plan_text(res, req.altitude_m)
    if plan_text is not None:
        files.write_text("mission.plan", plan_text)
    public = result_public(
        res, altitude_m=req.altitude_m, kind="offline", elos_per_h=resolved.problem.elos_per_h,
        to_wgs84=resolved.problem.to_wgs84,
        extra={"plan_id": plan_id, "seed": resolved.seed if resolved.randomised else None,
               "repairable": outcome.state is not None,
               "state_revision": OFFLINE_REVISION if outcome.state is not None else None,
               "start_cell": list(resolved.problem.start_cell), "goal_cell": list(resolved.problem.goal_cell),
               "map_shape": list(resolved.geometry.shape)},
    )
    files.write_json("result.json", public)
    return public


def run_repair_job(
    plan_id: str, repair_id: str, request: RepairCreate | dict[str, Any], base_revision: str,
    data_dir: Path, *, repo: MapRepository | None = None, registry: PlannerRegistry | None = None,
) -> dict[str, Any]:
    """Repair plan ``plan_id`` from state ``base_revision``: write ``repairs/<repair_id>.json`` (+ .plan) and,
    on success, the next state under revision ``repair_id``.

    Raises :class:`~app.navigator.uav.exceptions.StateMissing`, or the request errors of
    :func:`app.navigator.uav.service.execute_repair`.
    """
    files = PlanFiles(data_dir, check_id(plan_id))
    rel = f"repairs/{check_id(repair_id)}.json"
    if files.exists(rel):
        return dict(files.read_json(rel))
    req = request if isinstance(request, RepairCreate) else RepairCreate.model_validate(request)
    repo = repo if repo is not None else open_map_repository(data_dir)
    registry = registry if registry is not None else default_registry()
    state = files.load_state(base_revision)
    altitude = float(files.read_json("result.json").get("altitude_m", 50.0)) if files.exists(
        "result.json") else 50.0
    outcome = execute_repair(state, req, repo, registry)
    elos = state.problem.elos_per_h
    to_wgs = state.problem.to_wgs84
    if outcome.state is not None:
        files.save_state(outcome.state, repair_id)
    plan_text = mission_plan_text(outcome.result, altitude)
    if plan_text is not None:
        files.write_text(f"repairs/{repair_id}.plan", plan_text)
    public: dict[str, Any] = {
        "plan_id": plan_id,
        "repair_id": repair_id,
        "map_version": req.map_version,
        "base_revision": base_revision,
        "state_revision": repair_id if outcome.state is not None else None,
        "report": outcome.report,
        "repaired": result_public(outcome.result, altitude_m=altitude, kind="repaired", elos_per_h=elos,
                                  to_wgs84=to_wgs),
        "from_scratch": None if outcome.from_scratch is None else result_public(
            outcome.from_scratch, altitude_m=altitude, kind="from_scratch", elos_per_h=elos, to_wgs84=to_wgs),
    }
    files.write_json(rel, public)
    return public


# ------------------------------------------------------------------------------ warm-up
def warm_up_planners() -> float:
    """Plan and repair a tiny problem with riskA* and riskRRT^X, so that a worker process compiles the
    planners' kernels before its first job (a cold riskRRT^X repair spent 1.7 s compiling: an in-flight
    re-plan must not). Returns the seconds it took."""
    import time

    import numpy as np

    from app.navigation import PlanningProblem
    from app.navigation.rrt_planners import replan_online

    t0 = time.perf_counter()
    risk = np.full((24, 24), 1e-8)
    problem = PlanningProblem(risk, 10.0, (2, 2), (21, 21), cruise_speed_mps=10.0, elos_per_h=1e-6)
    registry = default_registry()
    registry.make("riskastar").plan(problem, 10.0)
    rrt = registry.make("riskrrtx", rng=np.random.default_rng(0), n_samples=300)
    result = rrt.plan(problem, 10.0)
    tree = result.extras.get("tree")
    if tree is not None:
        risk2 = risk.copy()
        risk2[8:16, 8:16] = -1.0
        replan_online(tree, problem.with_risk(risk2), (2.0, 2.0))
    return time.perf_counter() - t0


# ------------------------------------------------------------------------------ submission
def _send_or_discard(queue: JobQueue, plans: PlanStore, task: str, kind: JobKind, job_id: str) -> None:
    """Enqueue the job just recorded; if the queue refuses it, delete the record (never a job that was not
    enqueued) and re-raise."""
    try:
        queue.send_task(task, [job_id])
    except Exception:
        plans.jobs.discard(kind, job_id)
        raise


def enqueue_plan(store: Store, queue: JobQueue, request: PlanCreate, *, owner: str) -> PlanRecord:
    """Record a checked plan request as a job and hand it to the workers: the queue is checked first and a
    record whose publish fails is deleted again. Raises what the queue raises."""
    queue.check()
    plans = PlanStore(store)
    plan_id = uuid.uuid4().hex
    row = plans.create_plan(plan_id, request.model_dump(mode="json"), name=request.name, owner=owner)
    _send_or_discard(queue, plans, PLAN_TASK, JobKind.PLAN, plan_id)
    return row


def enqueue_repair(store: Store, queue: JobQueue, plan_id: str, request: RepairCreate, base_revision: str
                   ) -> RepairRecord:
    """Record a checked repair of ``plan_id`` from ``base_revision`` and hand it to the workers (as
    :func:`enqueue_plan`)."""
    queue.check()
    plans = PlanStore(store)
    repair_id = uuid.uuid4().hex
    row = plans.create_repair(repair_id, plan_id, request.model_dump(mode="json"), base_revision)
    _send_or_discard(queue, plans, REPAIR_TASK, JobKind.REPAIR, repair_id)
    return row


# ------------------------------------------------------------------------------ the runner's part
def plan_error(exc: Exception) -> dict[str, Any]:
    """A plan's or repair's ``error`` for an exception (the request's field and cause when it names one)."""
    if isinstance(exc, PlanRequestInvalid):
        return {"cause": exc.cause, "field": exc.field, "message": exc.message}
    return {"cause": "internal_error", "message": f"{type(exc).__name__}: {exc}"}


def plan_summary(public: dict[str, Any]) -> dict[str, Any]:
    """The compact result a plan listing shows."""
    m = public.get("metrics") or {}
    keys = ("length_m", "flight_time_s", "expected_casualties", "max_risk_per_h", "elos_compliant", "cost",
            "solve_time_s")
    return {"status": public.get("status"), **{k: m.get(k) for k in keys}}


@dataclass
class PlanWork:
    """Plan a job (the :class:`~app.navigator.runner.JobWork` of kind ``plan``): result under
    ``plans/<plan_id>/result.json``; a repairable plan's state revision becomes :data:`OFFLINE_REVISION`."""

    plans: PlanStore
    data_dir: Path
    kind: JobKind = JobKind.PLAN

    @classmethod
    def of(cls, store: Store, settings: Settings) -> PlanWork:
        """The work on ``store`` and ``settings.data_dir``."""
        return cls(PlanStore(store), settings.data_dir)

    def stored(self, job: JobRecord) -> JobOutcome | None:
        files = PlanFiles(self.data_dir, check_id(job.job_id))
        if not files.exists("result.json"):
            return None
        return self._outcome(job, dict(files.read_json("result.json")))

    def compute(self, job: JobRecord, progress: Progress) -> JobOutcome:
        progress(10.0, "planning")
        try:
            public = run_plan_job(job.job_id, job.request, self.data_dir)
        except PlanningServiceError as exc:
            raise JobFailed(plan_error(exc)) from None
        return self._outcome(job, public)

    def internal_error(self, exc: Exception) -> dict[str, Any]:
        return plan_error(exc)

    def _outcome(self, job: JobRecord, public: dict[str, Any]) -> JobOutcome:
        if public.get("repairable"):
            self.plans.advance_state(job.job_id, None, OFFLINE_REVISION)
        ok = bool(public.get("ok"))
        error = None if ok else {"cause": public.get("status"), "message": public.get("message", "")}
        return JobOutcome(f"plans/{job.job_id}/result.json", plan_summary(public), error)


@dataclass
class RepairWork:
    """Repair a plan from its kept state (the :class:`~app.navigator.runner.JobWork` of kind ``repair``):
    result under ``plans/<plan_id>/repairs/<repair_id>.json``; a successful repair moves the plan's state
    revision to the repair id unless another repair moved it first (then its state is kept as a branch)."""

    plans: PlanStore
    data_dir: Path
    kind: JobKind = JobKind.REPAIR

    @classmethod
    def of(cls, store: Store, settings: Settings) -> RepairWork:
        """The work on ``store`` and ``settings.data_dir``."""
        return cls(PlanStore(store), settings.data_dir)

    def _rel(self, job: JobRecord) -> str:
        return f"repairs/{check_id(job.job_id)}.json"

    def stored(self, job: JobRecord) -> JobOutcome | None:
        files = PlanFiles(self.data_dir, check_id(str(job.parent_id)))
        rel = self._rel(job)
        return self._outcome(job, dict(files.read_json(rel))) if files.exists(rel) else None

    def compute(self, job: JobRecord, progress: Progress) -> JobOutcome:
        progress(10.0, "repairing")
        base = str(job.meta.get("base_revision", ""))
        try:
            public = run_repair_job(str(job.parent_id), job.job_id, job.request, base, self.data_dir)
        except PlanningServiceError as exc:
            raise JobFailed(plan_error(exc)) from None
        return self._outcome(job, public)

    def internal_error(self, exc: Exception) -> dict[str, Any]:
        return plan_error(exc)

    def _outcome(self, job: JobRecord, public: dict[str, Any]) -> JobOutcome:
        plan_id, base = str(job.parent_id), str(job.meta.get("base_revision", ""))
        rep = public["repaired"]
        ok = bool(rep.get("ok"))
        if ok and public.get("state_revision") and not self.plans.advance_state(plan_id, base, job.job_id):
            log.info("repair %s: plan %s moved on meanwhile; its state is kept as a branch", job.job_id,
                     plan_id)
        error = None if ok else {"cause": rep.get("status"), "message": rep.get("message", "")}
        return JobOutcome(f"plans/{plan_id}/{self._rel(job)}", {}, error)
