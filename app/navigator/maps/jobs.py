"""The risk-map job and its state machine: queued -> running(percent, phase) -> succeeded | failed.

Allowed transitions (anything else raises :class:`~app.navigator.maps.exceptions.InvalidTransition`):

* ``queued -> running`` (a worker starts), ``queued -> succeeded`` (the result was already stored),
  ``queued -> failed``;
* ``running -> running`` (progress: within one attempt the percent never goes back, and every
  change bumps ``seq`` so streams deliver changes in order), ``running -> succeeded | failed``,
  ``running -> queued`` (re-enqueued after its heartbeat went stale);
* ``failed -> queued`` (the same request submitted again);
* ``succeeded`` is final.

A redelivered message (worker killed, ``acks_late``) starts a new *attempt*: ``running -> running``
with ``attempt`` + 1 resets the percent.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace
from typing import Any

from app.navigator.maps.exceptions import InvalidTransition

__all__ = ["ALLOWED", "JobRecord", "JobState", "advance"]


class JobState(enum.StrEnum):
    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"


ALLOWED: dict[JobState, frozenset[JobState]] = {
    JobState.QUEUED: frozenset({JobState.RUNNING, JobState.SUCCEEDED, JobState.FAILED}),
    JobState.RUNNING: frozenset({JobState.RUNNING, JobState.SUCCEEDED, JobState.FAILED, JobState.QUEUED}),
    JobState.FAILED: frozenset({JobState.QUEUED}),
    JobState.SUCCEEDED: frozenset(),
}


@dataclass(frozen=True)
class JobRecord:
    """One risk-map job (its id is the content hash of the request, equal to the map version id)."""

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
    version_id: str | None = None
    base_version: str | None = None
    error: dict[str, Any] | None = None
    summary: dict[str, Any] = field(default_factory=dict)
    label: str = ""

    @property
    def terminal(self) -> bool:
        return self.state in (JobState.SUCCEEDED, JobState.FAILED)

    def public(self) -> dict[str, Any]:
        """The job resource of the API."""
        return {
            "id": self.job_id,
            "state": self.state.value,
            "percent": round(self.percent, 2),
            "phase": self.phase,
            "seq": self.seq,
            "attempt": self.attempt,
            "version_id": self.version_id,
            "base_version": self.base_version,
            "label": self.label,
            "error": self.error,
            "stats": self.summary or None,
            "created_unix_s": self.created_unix_s,
            "updated_unix_s": self.updated_unix_s,
            "heartbeat_unix_s": self.heartbeat_unix_s,
            "links": {
                "self": f"/api/v1/riskmaps/{self.job_id}",
                "raster": f"/api/v1/riskmaps/{self.job_id}/raster.tif",
                "preview": f"/api/v1/riskmaps/{self.job_id}/preview.png",
                "stats": f"/api/v1/riskmaps/{self.job_id}/stats",
            },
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
    >>> j = JobRecord("k", JobState.QUEUED, {}, 0.0, 0.0)
    >>> j = advance(j, JobState.RUNNING, 1.0, percent=40, phase="ballistic", attempt=1)
    >>> advance(j, JobState.RUNNING, 2.0, percent=30, phase="glide").percent   # never goes back
    40.0
    >>> advance(advance(j, JobState.SUCCEEDED, 3.0), JobState.RUNNING, 4.0)
    Traceback (most recent call last):
    ...
    app.navigator.maps.exceptions.InvalidTransition: job k: succeeded -> running is not allowed
    """
    if state not in ALLOWED[job.state]:
        raise InvalidTransition(f"job {job.job_id}: {job.state.value} -> {state.value} is not allowed")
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
