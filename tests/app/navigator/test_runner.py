"""The shared job runner on a real SQLite store with an in-memory publisher and a scripted work."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

import pytest

from app.navigator.jobs import InMemoryJobPublisher, JobKind, JobRecord, JobState, advance, job_channel
from app.navigator.runner import JobFailed, JobOutcome, JobRunner, RetryLater
from app.store import Store
from app.store.jobs import JobStore


@dataclass
class Scripted:
    """A work that reports the given progress, then returns / raises what it is told."""

    steps: list[tuple[float, str]] = field(default_factory=list)
    outcome: JobOutcome | None = None
    raises: Exception | None = None
    already: JobOutcome | None = None
    kind: JobKind = JobKind.PLAN
    calls: int = 0
    seen_jobs: list[JobRecord] = field(default_factory=list)
    pause_s: float = 0.0

    def stored(self, job: JobRecord) -> JobOutcome | None:
        return self.already

    def compute(self, job: JobRecord, progress: Any) -> JobOutcome:
        self.calls += 1
        self.seen_jobs.append(job)
        for pct, phase in self.steps:
            progress(pct, phase)
        if self.pause_s:
            time.sleep(self.pause_s)
        if self.raises is not None:
            raise self.raises
        assert self.outcome is not None
        return self.outcome

    def internal_error(self, exc: Exception) -> dict[str, Any]:
        return {"cause": "internal_error", "message": str(exc)}


@pytest.fixture
def jobs(tmp_path):
    store = Store(f"sqlite:///{tmp_path / 's.sqlite3'}")
    store.create_schema()
    yield JobStore(store)
    store.close()


def _runner(jobs, pub, **kw):
    return JobRunner(jobs, pub, progress_min_interval_s=0.0, **kw)


def test_progress_and_states_are_published_in_order_and_match_the_store(jobs):
    pub = InMemoryJobPublisher()
    jobs.submit(JobKind.PLAN, "p1", {"map_version": "m"})
    work = Scripted(
        steps=[(10, "a"), (40, "b"), (30, "c"), (90, "d")],
        outcome=JobOutcome("plans/p1/result.json", {"status": "ok"}),
    )
    assert _runner(jobs, pub).run("p1", work) == "plans/p1/result.json"
    got = pub.payloads(job_channel(JobKind.PLAN, "p1"))
    assert [m["status"] for m in got] == ["running"] * 5 + ["succeeded"]
    assert [m["progress"] for m in got] == [0.0, 0.1, 0.4, 0.4, 0.9, 1.0]  # never back (30 < 40)
    seqs = [jobs.events_since(JobKind.PLAN, "p1", 0)[i]["seq"] for i in range(7)]
    assert seqs == list(range(1, 8))  # queued (1, not published: the submitter's), then the six above
    done = jobs.get(JobKind.PLAN, "p1")
    assert got[-1] == done.public() and done.result_key == "plans/p1/result.json" and done.attempt == 1
    assert done.summary == {"status": "ok"} and done.phase == "done"


def test_throttle_keeps_phase_changes_and_drops_repeats(jobs):
    pub = InMemoryJobPublisher()
    jobs.submit(JobKind.RISKMAP, "v1", {})
    work = Scripted(
        kind=JobKind.RISKMAP, steps=[(1, "x"), (2, "x"), (3, "x"), (4, "y")], outcome=JobOutcome("v1")
    )
    JobRunner(jobs, pub, progress_min_interval_s=60.0).run("v1", work)
    got = pub.payloads(job_channel(JobKind.RISKMAP, "v1"))
    assert [(m["phase"], m["percent"]) for m in got] == [("starting", 0), ("x", 1), ("y", 4), ("done", 100)]


def test_expected_failure_failed_result_and_internal_error(jobs):
    pub = InMemoryJobPublisher()
    for jid in ("a", "b", "c"):
        jobs.submit(JobKind.PLAN, jid, {})
    r = _runner(jobs, pub)
    assert r.run("a", Scripted(raises=JobFailed({"cause": "unknown_map_version"}))) is None
    assert jobs.get(JobKind.PLAN, "a").state is JobState.FAILED
    assert jobs.get(JobKind.PLAN, "a").error == {"cause": "unknown_map_version"}
    key = r.run("b", Scripted(outcome=JobOutcome("plans/b/result.json", {}, {"cause": "no_path"})))
    b = jobs.get(JobKind.PLAN, "b")
    assert key == "plans/b/result.json" and b.state is JobState.FAILED and b.result_key == key
    with pytest.raises(ZeroDivisionError):
        r.run("c", Scripted(raises=ZeroDivisionError("boom")))
    c = jobs.get(JobKind.PLAN, "c")
    assert c.state is JobState.FAILED and c.error == {"cause": "internal_error", "message": "boom"}
    assert pub.payloads(job_channel(JobKind.PLAN, "c"))[-1]["status"] == "failed"


def test_idempotent_a_finished_job_and_a_stored_result_are_not_recomputed(jobs):
    pub = InMemoryJobPublisher()
    jobs.submit(JobKind.RISKMAP, "v1", {})
    r = _runner(jobs, pub)
    work = Scripted(kind=JobKind.RISKMAP, outcome=JobOutcome("v1"))
    r.run("v1", work)
    assert r.run("v1", work) == "v1" and work.calls == 1
    jobs.submit(JobKind.RISKMAP, "v2", {})
    stored = Scripted(kind=JobKind.RISKMAP, already=JobOutcome("v2", {"n": 1}))
    assert r.run("v2", stored) == "v2" and stored.calls == 0
    v2 = jobs.get(JobKind.RISKMAP, "v2")
    assert (
        v2.state is JobState.SUCCEEDED and v2.summary == {"n": 1} and v2.attempt == 0
    )  # queued -> succeeded


def test_unknown_job_and_live_duplicates_retry_later_stale_ones_take_over(jobs):
    r = _runner(jobs, InMemoryJobPublisher())
    with pytest.raises(RetryLater):  # a message of another deployment's store
        r.run("not-here", Scripted())
    jobs.submit(JobKind.REPAIR, "r1", {}, parent_id="p1")
    now = time.time()
    jobs.update(
        JobKind.REPAIR, "r1", lambda j: advance(j, JobState.RUNNING, now, attempt=1, heartbeat_unix_s=now)
    )
    work = Scripted(kind=JobKind.REPAIR, outcome=JobOutcome("plans/p1/repairs/r1.json"))
    with pytest.raises(RetryLater) as ei:  # a live worker has it: this delivery waits
        r.run("r1", work)
    assert ei.value.countdown_s == r.fresh_heartbeat_s and work.calls == 0
    old = now - 2 * r.fresh_heartbeat_s
    jobs.update(JobKind.REPAIR, "r1", lambda j: advance(j, JobState.RUNNING, old, heartbeat_unix_s=old))
    assert r.run("r1", work) == "plans/p1/repairs/r1.json"  # that worker died: this attempt takes over
    done = jobs.get(JobKind.REPAIR, "r1")
    assert done.state is JobState.SUCCEEDED and done.attempt == 2 and work.seen_jobs[0].attempt == 2


def test_heartbeat_while_the_work_runs_and_a_taken_over_attempt_cannot_report(jobs):
    jobs.submit(JobKind.PLAN, "p", {})
    r = JobRunner(jobs, InMemoryJobPublisher(), heartbeat_s=0.05, progress_min_interval_s=0.0)
    beats: list[float | None] = []
    outcome = JobOutcome("plans/p/result.json")

    class Slow(Scripted):
        def compute(self, job: JobRecord, progress: Any) -> JobOutcome:
            t0 = jobs.get(JobKind.PLAN, "p").heartbeat_unix_s
            time.sleep(0.4)
            beats.append(t0)
            beats.append(jobs.get(JobKind.PLAN, "p").heartbeat_unix_s)
            # another worker took the job over meanwhile (attempt 2): this attempt's end is ignored
            jobs.update(JobKind.PLAN, "p", lambda j: advance(j, JobState.RUNNING, time.time(), attempt=2))
            progress(50, "late")
            return outcome

    r.run("p", Slow())
    assert beats[1] > beats[0]
    p = jobs.get(JobKind.PLAN, "p")
    assert p.state is JobState.RUNNING and p.attempt == 2 and p.phase != "late"
    assert threading.active_count() < 50  # the heartbeat thread ended


def test_a_publisher_that_fails_does_not_fail_the_job(jobs):
    class Broken:
        def publish(self, channel: str, payload: Any) -> None:
            raise ConnectionError("redis down")

    jobs.submit(JobKind.PLAN, "p", {})
    assert JobRunner(jobs, Broken()).run("p", Scripted(outcome=JobOutcome("k"))) == "k"
    assert jobs.get(JobKind.PLAN, "p").state is JobState.SUCCEEDED
