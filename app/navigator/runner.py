"""The job runner every kind of job shares: claim, heartbeat, progress, fail or succeed, and announce.

A Celery task hands a job id and the kind's :class:`JobWork` to :meth:`JobRunner.run`; the work loads what
it needs, calls the core and stores the result under a deterministic key; the runner does the rest:

* **claim** — a queued job, or a running one whose heartbeat went stale (its worker died), becomes
  ``running`` with ``attempt`` + 1. A running job with a fresh heartbeat belongs to a live worker: this
  delivery is a duplicate and raises :class:`RetryLater`. So does a job this store does not know (a broker
  shared with another deployment).
* **idempotent** — a succeeded job returns its key at once; a result already stored by an attempt that died
  before marking success (:meth:`JobWork.stored`) is marked without recomputing.
* **heartbeat** — every :attr:`JobRunner.heartbeat_s` while the work runs (not a state change).
* **progress** — ``progress(percent, phase)`` from the work, at most every
  :attr:`JobRunner.progress_min_interval_s` per phase, never backwards within an attempt.
* **end** — :class:`JobOutcome` without ``error``: ``succeeded``; with ``error`` (a result that says the
  request could not be served, e.g. no path): ``failed`` with the result kept; :class:`JobFailed`:
  ``failed``; any other exception: ``failed`` with :meth:`JobWork.internal_error`, re-raised.

Every change that moves the state machine (:func:`app.navigator.jobs.advance`) is published, after its
transaction, on :func:`~app.navigator.jobs.job_channel` as the job's public JSON through the
:class:`~app.navigator.jobs.JobPublisher` port.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

from app.navigator.jobs import (
    JobKind,
    JobPublisher,
    JobRecord,
    JobState,
    NullJobPublisher,
    advance,
    announce,
)
from app.store.jobs import JobStore

__all__ = ["JobFailed", "JobOutcome", "JobRunner", "JobWork", "Progress", "RetryLater"]

log = logging.getLogger(__name__)

#: ``progress(percent 0..100, phase)``
Progress = Callable[[float, str], None]


class RetryLater(Exception):
    """This delivery cannot run the job now (unknown here, or a live worker has it): retry later."""

    def __init__(self, reason: str, countdown_s: float) -> None:
        super().__init__(reason)
        self.countdown_s = countdown_s


class JobFailed(Exception):
    """An expected failure of the work (a bad request found late): the job fails with ``error``."""

    def __init__(self, error: dict[str, Any]) -> None:
        super().__init__(str(error))
        self.error = error


@dataclass(frozen=True)
class JobOutcome:
    """What the work stored: its key, the summary a listing shows, and ``error`` if the stored result says
    the request could not be served (the job then fails, its result kept)."""

    result_key: str
    summary: dict[str, Any] = field(default_factory=dict)
    error: dict[str, Any] | None = None


class JobWork(Protocol):
    """One kind's part of a job."""

    kind: JobKind

    def stored(self, job: JobRecord) -> JobOutcome | None:
        """The outcome if the result is already stored (an earlier attempt wrote it), else None."""
        ...

    def compute(self, job: JobRecord, progress: Progress) -> JobOutcome:
        """Run the core on ``job.request``, store the result under its key; raise :class:`JobFailed`."""
        ...

    def internal_error(self, exc: Exception) -> dict[str, Any]:
        """The job's ``error`` for an unexpected exception."""
        ...


class JobRunner:
    """Runs jobs of any kind on a :class:`JobStore`, announcing changes on ``publisher``."""

    def __init__(
        self,
        jobs: JobStore,
        publisher: JobPublisher | None = None,
        *,
        heartbeat_s: float = 1.0,
        fresh_heartbeat_s: float = 5.0,
        progress_min_interval_s: float = 0.2,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.jobs = jobs
        self.publisher: JobPublisher = publisher if publisher is not None else NullJobPublisher()
        self.heartbeat_s = heartbeat_s
        #: a running job whose heartbeat is younger than this belongs to a live worker (duplicates wait)
        self.fresh_heartbeat_s = fresh_heartbeat_s
        self.progress_min_interval_s = progress_min_interval_s
        self.clock = clock

    # ------------------------------------------------------------------ changes
    def _change(
        self, kind: JobKind, job_id: str, change: Callable[[JobRecord], JobRecord | None]
    ) -> tuple[JobRecord | None, JobRecord | None]:
        """Apply ``change`` in one transaction; (record after it, the new record if it moved the machine).
        A move is published once committed."""
        moved: list[JobRecord] = []

        def tracked(j: JobRecord) -> JobRecord | None:
            new = change(j)
            if new is not None and new.seq != j.seq:
                moved.append(new)
            return new

        current = self.jobs.update(kind, job_id, tracked)
        if not moved:
            return current, None
        self._publish(moved[-1])
        return current, moved[-1]

    def _publish(self, job: JobRecord) -> None:
        try:
            announce(self.publisher, job)
        except Exception:  # a lost announcement must not lose the job: the store has the change
            log.warning("could not publish %s job %s seq %d", job.kind.value, job.job_id, job.seq,
                        exc_info=True)

    # ------------------------------------------------------------------ run
    def run(self, job_id: str, work: JobWork) -> str | None:
        """Run job ``job_id`` of ``work.kind`` to its end; the key of its result (None if it failed without
        one). Raises :class:`RetryLater`, or the work's unexpected exception once the job is marked failed."""
        kind = work.kind
        job = self.jobs.get(kind, job_id)
        if job is None:
            raise RetryLater(f"no {kind.value} job {job_id!r} in this worker's store", 1.0)
        if job.state is JobState.SUCCEEDED:
            return job.result_key
        already = work.stored(job)
        if already is not None:
            return self._finish(kind, job_id, already, attempt=None)
        now = self.clock()

        def claim(j: JobRecord) -> JobRecord | None:
            if j.terminal:
                return None
            if j.state is JobState.RUNNING and now - (j.heartbeat_unix_s or 0.0) < self.fresh_heartbeat_s:
                return None  # a live worker has it: this delivery is a duplicate
            return advance(
                j, JobState.RUNNING, now, percent=0.0, phase="starting", attempt=j.attempt + 1,
                heartbeat_unix_s=now,
            )

        current, started = self._change(kind, job_id, claim)
        if started is None:
            if current is not None and current.terminal:
                return current.result_key
            # look again when that worker's heartbeat would have gone stale if it died
            raise RetryLater(f"{kind.value} job {job_id} is running on a live worker", self.fresh_heartbeat_s)
        return self._attempt(started, work)

    def _attempt(self, job: JobRecord, work: JobWork) -> str | None:
        kind, job_id, attempt = job.kind, job.job_id, job.attempt

        def mine(j: JobRecord) -> bool:
            return j.state is JobState.RUNNING and j.attempt == attempt

        stop = threading.Event()

        def beat() -> None:
            while not stop.wait(self.heartbeat_s):
                t = self.clock()

                def touch(j: JobRecord, t: float = t) -> JobRecord | None:
                    return replace(j, heartbeat_unix_s=t) if mine(j) else None

                try:  # not a state change: nothing is published
                    self.jobs.update(kind, job_id, touch)
                except Exception:  # a busy database: the next beat will do
                    log.debug("heartbeat of %s job %s failed", kind.value, job_id, exc_info=True)

        last: dict[str, Any] = {"t": 0.0, "phase": ""}

        def progress(pct: float, phase: str) -> None:
            t = self.clock()
            if phase == last["phase"] and t - float(last["t"]) < self.progress_min_interval_s:
                return
            last["t"], last["phase"] = t, phase
            self._change(
                kind, job_id,
                lambda j: advance(j, JobState.RUNNING, t, percent=pct, phase=phase, heartbeat_unix_s=t)
                if mine(j) else None,
            )

        hb = threading.Thread(target=beat, name=f"heartbeat-{kind.value}-{job_id}", daemon=True)
        hb.start()
        try:
            try:
                outcome = work.compute(job, progress)
            except JobFailed as exc:
                self._fail(kind, job_id, attempt, exc.error)
                return None
            except Exception as exc:
                log.exception("%s job %s failed", kind.value, job_id)
                self._fail(kind, job_id, attempt, work.internal_error(exc))
                raise
        finally:
            stop.set()
            hb.join(timeout=5)
        return self._finish(kind, job_id, outcome, attempt=attempt)

    def _finish(self, kind: JobKind, job_id: str, outcome: JobOutcome, attempt: int | None) -> str:
        """Mark the stored result: succeeded, or failed with its error (a job already over stays as it is)."""
        t = self.clock()
        state = JobState.SUCCEEDED if outcome.error is None else JobState.FAILED

        def end(j: JobRecord) -> JobRecord | None:
            if j.terminal or (attempt is not None and j.attempt != attempt):
                return None
            return advance(
                j, state, t, phase="done" if state is JobState.SUCCEEDED else "failed",
                result_key=outcome.result_key, summary=outcome.summary, error=outcome.error,
            )

        self._change(kind, job_id, end)
        return outcome.result_key

    def _fail(self, kind: JobKind, job_id: str, attempt: int, error: dict[str, Any]) -> None:
        t = self.clock()
        self._change(
            kind, job_id,
            lambda j: advance(j, JobState.FAILED, t, phase="failed", error=error)
            if j.state is JobState.RUNNING and j.attempt == attempt else None,
        )
