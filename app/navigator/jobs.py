"""The one job state machine of the Navigation Manager, for every kind of job (risk maps, plans, repairs).

    queued -> running(percent, phase) -> succeeded | failed

Allowed transitions (anything else raises :class:`InvalidTransition`):

* ``queued -> running`` (a worker starts), ``queued -> succeeded`` (the result was already stored),
  ``queued -> failed``;
* ``running -> running`` (progress: within one attempt the percent never goes back, and every
  change bumps ``seq`` so streams deliver changes in order), ``running -> succeeded | failed``,
  ``running -> queued`` (re-enqueued after its heartbeat went stale);
* ``failed -> queued`` (the same request submitted again);
* ``succeeded`` is final.

A redelivered message (worker killed, ``acks_late``) starts a new *attempt*: ``running -> running``
with ``attempt`` + 1 resets the percent.

A job is a :class:`JobRecord` (one table for every kind, :mod:`app.store.jobs`); its public JSON is
:meth:`JobRecord.public` — what the API returns for it and what the job runner
(:mod:`app.navigator.runner`) publishes on :func:`job_channel` at every change, through a
:class:`JobPublisher` (Redis pub/sub in the workers, :class:`InMemoryJobPublisher` in tests).
No I/O here.
"""

from __future__ import annotations

import enum
import json
import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

_log = logging.getLogger(__name__)

__all__ = [
    "ALLOWED",
    "CHANNEL_PREFIX",
    "PLAN_TASK",
    "REPAIR_TASK",
    "RISKMAP_TASK",
    "InMemoryJobPublisher",
    "InvalidTransition",
    "JobKind",
    "JobPublisher",
    "JobQueue",
    "JobRecord",
    "JobState",
    "NullJobPublisher",
    "RedisJobPublisher",
    "advance",
    "announce",
    "job_channel",
    "plan_progress",
    "revive_stale",
]


class InvalidTransition(Exception):
    """A job state change the state machine does not allow (e.g. succeeded -> running)."""


class JobKind(enum.StrEnum):
    """What a job computes; part of its key (ids are unique per kind) and of its channel."""

    RISKMAP = "riskmap"
    PLAN = "plan"
    REPAIR = "repair"


class JobState(enum.StrEnum):
    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"


ALLOWED: Mapping[JobState, frozenset[JobState]] = {
    JobState.QUEUED: frozenset({JobState.RUNNING, JobState.SUCCEEDED, JobState.FAILED}),
    JobState.RUNNING: frozenset({JobState.RUNNING, JobState.SUCCEEDED, JobState.FAILED, JobState.QUEUED}),
    JobState.FAILED: frozenset({JobState.QUEUED}),
    JobState.SUCCEEDED: frozenset(),
}


@dataclass(frozen=True)
class JobRecord:
    """One job of any kind.

    ``request`` is the validated request; ``parent_id`` the job it derives from (a risk map's base version,
    a repair's plan); ``result_key`` where its result is stored (a risk map's version id, a plan's
    ``plans/<id>/result.json``); ``summary`` the compact result a listing shows; ``error`` why it failed
    (``{"field", "reason"}`` for risk maps, ``{"cause", "message", ...}`` for plans); ``meta`` what one kind
    keeps beside the machine (a plan's repair-state revision, a repair's base revision).
    """

    kind: JobKind
    job_id: str
    state: JobState
    request: dict[str, Any]
    created_unix_s: float
    updated_unix_s: float
    percent: float = 0.0
    phase: str = "queued"
    seq: int = 0
    attempt: int = 0
    heartbeat_unix_s: float | None = None
    parent_id: str | None = None
    label: str = ""
    owner: str = ""
    result_key: str | None = None
    error: dict[str, Any] | None = None
    summary: dict[str, Any] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def terminal(self) -> bool:
        return self.state in (JobState.SUCCEEDED, JobState.FAILED)

    def public(self) -> dict[str, Any]:
        """The job's public JSON (the resource of ``/api/v1/riskmaps/<id>``, ``/plans/<id>``,
        ``/plans/<plan>/repairs/<id>`` without what the API adds from the result files)."""
        if self.kind is JobKind.RISKMAP:
            return _riskmap_public(self)
        if self.kind is JobKind.PLAN:
            return _plan_public(self)
        return _repair_public(self)


def _riskmap_public(j: JobRecord) -> dict[str, Any]:
    return {
        "id": j.job_id,
        "state": j.state.value,
        "percent": round(j.percent, 2),
        "phase": j.phase,
        "seq": j.seq,
        "attempt": j.attempt,
        "version_id": j.result_key,
        "base_version": j.parent_id,
        "label": j.label,
        "error": j.error,
        "stats": j.summary or None,
        "created_unix_s": j.created_unix_s,
        "updated_unix_s": j.updated_unix_s,
        "heartbeat_unix_s": j.heartbeat_unix_s,
        "links": {
            "self": f"/api/v1/riskmaps/{j.job_id}",
            "raster": f"/api/v1/riskmaps/{j.job_id}/raster.tif",
            "preview": f"/api/v1/riskmaps/{j.job_id}/preview.png",
            "stats": f"/api/v1/riskmaps/{j.job_id}/stats",
        },
    }


def plan_progress(j: JobRecord) -> float:
    """A plan's or repair's ``progress`` (0..1): percent / 100, and 1 once it is over."""
    return 1.0 if j.terminal else round(j.percent / 100.0, 4)


def _plan_public(j: JobRecord) -> dict[str, Any]:
    base = f"/api/v1/plans/{j.job_id}"
    return {
        "id": j.job_id, "status": j.state.value, "progress": plan_progress(j), "name": j.label,
        "map_version": str(j.request.get("map_version", "")),
        "planner": str(j.request.get("planner", "riskastar")),
        "created_unix_s": j.created_unix_s, "updated_unix_s": j.updated_unix_s, "request": j.request,
        "error": j.error, "state_revision": j.meta.get("state_revision"),
        "links": {"self": base, "mission_plan": f"{base}/mission.plan", "repair": f"{base}/repair",
                  "view": f"/plans/#plan={j.job_id}"},
    }


def _repair_public(j: JobRecord) -> dict[str, Any]:
    base = f"/api/v1/plans/{j.parent_id}/repairs/{j.job_id}"
    return {
        "id": j.job_id, "plan_id": j.parent_id, "status": j.state.value, "progress": plan_progress(j),
        "request": j.request, "base_revision": j.meta.get("base_revision"), "error": j.error,
        "created_unix_s": j.created_unix_s,
        "links": {"self": base, "mission_plan": f"{base}/mission.plan"},
    }


def advance(
    job: JobRecord,
    state: JobState,
    now_unix_s: float,
    *,
    percent: float | None = None,
    phase: str | None = None,
    attempt: int | None = None,
    **changes: Any,
) -> JobRecord:
    """The job after a transition to ``state`` (see the module docstring for the rules).

    Examples
    --------
    >>> j = JobRecord(JobKind.RISKMAP, "k", JobState.QUEUED, {}, 0.0, 0.0)
    >>> j = advance(j, JobState.RUNNING, 1.0, percent=40, phase="ballistic", attempt=1)
    >>> advance(j, JobState.RUNNING, 2.0, percent=30, phase="glide").percent   # never goes back
    40.0
    >>> advance(advance(j, JobState.SUCCEEDED, 3.0), JobState.RUNNING, 4.0)
    Traceback (most recent call last):
    ...
    app.navigator.jobs.InvalidTransition: riskmap job k: succeeded -> running is not allowed
    """
    if state not in ALLOWED[job.state]:
        raise InvalidTransition(
            f"{job.kind.value} job {job.job_id}: {job.state.value} -> {state.value} is not allowed"
        )
    new_attempt = job.attempt if attempt is None else int(attempt)
    if new_attempt < job.attempt:
        raise InvalidTransition(f"job {job.job_id}: attempt {new_attempt} is older than {job.attempt}")
    pct = job.percent
    if state is JobState.QUEUED:
        pct = 0.0
    elif percent is not None:
        p = min(100.0, max(0.0, float(percent)))
        same_attempt = job.state is JobState.RUNNING and new_attempt == job.attempt
        pct = max(pct, p) if same_attempt else p
    if state is JobState.SUCCEEDED:
        pct = 100.0
    return replace(
        job,
        state=state,
        percent=pct,
        phase=phase if phase is not None else (state.value if state is not JobState.RUNNING else job.phase),
        attempt=new_attempt,
        seq=job.seq + 1,
        updated_unix_s=now_unix_s,
        **changes,
    )


# ------------------------------------------------------------------------------------- the job queue
class JobQueue(Protocol):
    """Where jobs are handed to the workers (the port; the API's :class:`~app.api.deps.Broker` in production).

    :meth:`check` raises if no job can be taken now (call it before recording a job); :meth:`send_task`
    publishes once and raises if the broker did not take the job.
    """

    def check(self) -> None: ...

    def send_task(self, name: str, args: list[str]) -> None: ...


# ------------------------------------------------------------------------------------- task names
#: the Celery task of each job kind (the workers register these names; the API and the managers send them)
RISKMAP_TASK = "cloudnav.riskmap.build"
PLAN_TASK = "cloudnav.plan"
REPAIR_TASK = "cloudnav.plan_repair"


# ------------------------------------------------------------------------------------- progress channel
CHANNEL_PREFIX = "cloudnav:jobs"


def job_channel(kind: JobKind | str, job_id: str) -> str:
    """The Redis pub/sub channel of one job: ``cloudnav:jobs:<kind>:<job_id>``.

    Every state or progress change of the job is published there as its :meth:`JobRecord.public` JSON
    (a UTF-8 JSON object; ``seq`` increases by one per change).

    >>> job_channel(JobKind.RISKMAP, "ab12")
    'cloudnav:jobs:riskmap:ab12'
    >>> job_channel("plan", "0f")
    'cloudnav:jobs:plan:0f'
    """
    return f"{CHANNEL_PREFIX}:{JobKind(kind).value}:{job_id}"


class JobPublisher(Protocol):
    """Where the job runner announces changes (the port; Redis pub/sub in production)."""

    def publish(self, channel: str, payload: Mapping[str, Any]) -> None: ...


def announce(publisher: JobPublisher, job: JobRecord) -> None:
    """Publish ``job`` (after its change is committed) on its channel as its public JSON. The job runner
    announces every transition it makes; whoever else moves a job (the API re-enqueueing a stale one) can
    announce it the same way."""
    publisher.publish(job_channel(job.kind, job.job_id), job.public())


class NullJobPublisher:
    """Announces nothing (the CLI, tests that do not listen)."""

    def publish(self, channel: str, payload: Mapping[str, Any]) -> None:
        return None


class InMemoryJobPublisher:
    """Keeps every ``(channel, payload)`` in order (tests)."""

    def __init__(self) -> None:
        self.messages: list[tuple[str, dict[str, Any]]] = []

    def publish(self, channel: str, payload: Mapping[str, Any]) -> None:
        self.messages.append((channel, json.loads(json.dumps(payload))))  # what a subscriber would decode

    def payloads(self, channel: str) -> list[dict[str, Any]]:
        return [p for c, p in self.messages if c == channel]


class _PubSubClient(Protocol):
    def publish(self, channel: str, message: str) -> Any: ...


class RedisJobPublisher:
    """Publishes the payload as JSON with ``client.publish`` (a ``redis.Redis``; the caller opens and
    closes it)."""

    def __init__(self, client: _PubSubClient) -> None:
        self.client = client

    def publish(self, channel: str, payload: Mapping[str, Any]) -> None:
        self.client.publish(channel, json.dumps(payload, separators=(",", ":"), allow_nan=False))


def revive_stale(update: Callable[[Callable[[JobRecord], JobRecord | None]], JobRecord | None],
                 queue: JobQueue, task: str, job: JobRecord, limit_s: float, now: float) -> JobRecord:
    """Send again a running job whose worker stopped beating for ``limit_s`` seconds (back to queued, the
    next attempt), or a queued one nobody took for that long; the job after it. ``update`` applies a change
    to this job in one transaction (the store's). A send that fails leaves the job as it is: the next look
    at it tries again, as does the broker's own redelivery."""

    def send() -> None:
        try:
            queue.send_task(task, [job.job_id])
        except Exception as exc:
            _log.warning("%s job %s not re-sent (%s): tried again later", job.kind.value, job.job_id,
                         type(exc).__name__)

    def stale(j: JobRecord) -> bool:
        return (j.heartbeat_unix_s or j.updated_unix_s) < now - limit_s

    if job.state is JobState.RUNNING and stale(job):
        new = update(lambda j: advance(j, JobState.QUEUED, now, phase="re-enqueued: worker heartbeat stale")
                     if j.state is JobState.RUNNING and stale(j) else None)
        if new is not None and new.state is JobState.QUEUED:
            send()
            return new
    elif job.state is JobState.QUEUED and job.updated_unix_s < now - limit_s:
        new = update(lambda j: replace(j, updated_unix_s=now) if j.state is JobState.QUEUED else None)
        send()
        return new or job
    return job
