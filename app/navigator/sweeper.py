"""The job sweeper: sends again, every few seconds, the jobs nobody is working on.

A job is re-sent by :func:`app.navigator.jobs.revive_stale` when its worker stopped beating (killed mid-job)
or when it stayed queued for ``limit_s`` (its message lost: a Redis restart without persistence empties the
queue). The routes and the Coordination Manager already do that for a job they look at; the sweeper does it
for every open job, so a job nobody reads is not left queued for ever.

One process sweeps at a time: ``hold`` is the caller's lease (a Redis key in the API, see
:class:`app.coordinator.service.Leases`); without it the sweep is skipped (another replica, or no Redis,
in which case nothing could be sent anyway). The plan and repair jobs are idempotent (same seed, result
written last) and a risk-map job is keyed by its content, so a job sent twice is computed once or twice,
never wrongly.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from app.navigator.jobs import PLAN_TASK, REPAIR_TASK, RISKMAP_TASK, JobKind, JobQueue, JobState, revive_stale
from app.store import Store
from app.store.jobs import JobStore

log = logging.getLogger(__name__)

__all__ = ["TASKS", "JobSweeper"]

#: the Celery task that computes each kind of job
TASKS: dict[JobKind, str] = {JobKind.RISKMAP: RISKMAP_TASK, JobKind.PLAN: PLAN_TASK,
                             JobKind.REPAIR: REPAIR_TASK}


class JobSweeper:
    """Re-sends stale open jobs of every kind every ``period_s`` seconds (in a daemon thread)."""

    def __init__(self, store: Store, queue: JobQueue, limit_s: float, hold: Callable[[], bool],
                 period_s: float | None = None, batch: int = 200) -> None:
        if not limit_s > 0:
            raise ValueError(f"limit_s must be > 0, got {limit_s}")
        self.jobs = JobStore(store)
        self.queue = queue
        self.limit_s = float(limit_s)
        self.hold = hold
        #: a job is looked at within limit_s of going stale (at most every 30 s, at least every second)
        self.period_s = float(period_s) if period_s is not None else min(30.0, max(1.0, limit_s / 2))
        self.batch = batch
        self.resent = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def sweep(self, now: float | None = None) -> int:
        """One pass over the open jobs (oldest first, ``batch`` per kind); how many were re-sent. Nothing
        without the lease."""
        if not self.hold():
            return 0
        now = time.time() if now is None else now
        sent = 0
        for kind, task in TASKS.items():
            for job in self.jobs.list_jobs(kind, self.batch, oldest_first=True,
                                           states=(JobState.QUEUED, JobState.RUNNING)):
                def update(change, kind=kind, job_id=job.job_id):  # type: ignore[no-untyped-def]
                    return self.jobs.update(kind, job_id, change)

                after = revive_stale(update, self.queue, task, job, self.limit_s, now)
                if after is not job:
                    sent += 1
                    log.info("%s job %s was stale (%s): sent again", kind.value, job.job_id, job.state.value)
        self.resent += sent
        return sent

    def start(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="job-sweeper", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)

    def _loop(self) -> None:
        while not self._stop.wait(self.period_s):
            try:
                self.sweep()
            except Exception as exc:  # the store away for a moment: the next pass tries again
                log.warning("job sweep failed: %s", exc)
