"""The job sweeper re-sends the open jobs nobody works on, of every kind, once per stale period, and only
with its lease (a real SQLite store; the queue records what it is given)."""

from __future__ import annotations

import time
from dataclasses import replace

import pytest

from app.navigator.jobs import PLAN_TASK, REPAIR_TASK, RISKMAP_TASK, JobKind, JobState, advance
from app.navigator.sweeper import JobSweeper
from app.store import Store
from app.store.jobs import JobStore


class Queue:
    def __init__(self, fail: bool = False) -> None:
        self.sent: list[tuple[str, list[str]]] = []
        self.fail = fail

    def check(self) -> None:
        pass

    def send_task(self, name: str, args: list[str]) -> None:
        if self.fail:
            raise RuntimeError("broker away")
        self.sent.append((name, args))


@pytest.fixture
def store(tmp_path) -> Store:
    s = Store(f"sqlite:///{tmp_path / 'store.sqlite'}")
    s.create_schema()
    return s


def _age(jobs: JobStore, kind: JobKind, job_id: str, seconds: float, *, running: bool = False) -> None:
    """Make a job look ``seconds`` old (queued), or running with a heartbeat that old."""
    t = time.time() - seconds

    def change(j):
        if running:
            j = advance(j, JobState.RUNNING, t, attempt=1)
            return replace(j, heartbeat_unix_s=t, updated_unix_s=t)
        return replace(j, updated_unix_s=t)

    jobs.update(kind, job_id, change)


def test_stale_jobs_of_every_kind_are_sent_again_and_fresh_ones_not(store: Store) -> None:
    jobs = JobStore(store)
    for kind, jid in [(JobKind.RISKMAP, "rm-lost"), (JobKind.PLAN, "pl-lost"), (JobKind.REPAIR, "rp-dead"),
                      (JobKind.PLAN, "pl-fresh"), (JobKind.RISKMAP, "rm-done"), (JobKind.PLAN, "pl-busy")]:
        jobs.submit(kind, jid, {"n": jid})
    _age(jobs, JobKind.RISKMAP, "rm-lost", 120)                 # queued for 2 min: its message was lost
    _age(jobs, JobKind.PLAN, "pl-lost", 61)
    _age(jobs, JobKind.REPAIR, "rp-dead", 90, running=True)     # its worker stopped beating
    _age(jobs, JobKind.PLAN, "pl-busy", 5, running=True)        # beating: left alone
    _age(jobs, JobKind.RISKMAP, "rm-done", 500)
    jobs.update(JobKind.RISKMAP, "rm-done", lambda j: advance(j, JobState.SUCCEEDED, time.time()))
    q = Queue()
    sw = JobSweeper(store, q, limit_s=60.0, hold=lambda: True)
    assert sw.sweep() == 3
    assert sorted(q.sent) == sorted([(RISKMAP_TASK, ["rm-lost"]), (PLAN_TASK, ["pl-lost"]),
                                     (REPAIR_TASK, ["rp-dead"])])
    dead = jobs.get(JobKind.REPAIR, "rp-dead")
    assert dead is not None and dead.state is JobState.QUEUED and "heartbeat stale" in dead.phase
    assert jobs.get(JobKind.PLAN, "pl-busy").state is JobState.RUNNING  # type: ignore[union-attr]
    # a second pass at once sends nothing: each re-sent job counts its staleness again from now
    assert sw.sweep() == 0 and len(q.sent) == 3
    # ... and once that long has passed, the ones still not taken are sent again
    # (and pl-fresh, which nobody took either, and pl-busy, whose worker has not beaten since)
    assert sw.sweep(now=time.time() + 61) == 5
    assert sw.resent == 8


def test_without_the_lease_nothing_is_sent(store: Store) -> None:
    jobs = JobStore(store)
    jobs.submit(JobKind.PLAN, "p", {})
    _age(jobs, JobKind.PLAN, "p", 600)
    q = Queue()
    assert JobSweeper(store, q, limit_s=60.0, hold=lambda: False).sweep() == 0
    assert q.sent == []


def test_a_broker_that_refuses_leaves_the_job_to_the_next_pass(store: Store) -> None:
    jobs = JobStore(store)
    jobs.submit(JobKind.RISKMAP, "r", {})
    _age(jobs, JobKind.RISKMAP, "r", 120, running=True)
    q = Queue(fail=True)
    sw = JobSweeper(store, q, limit_s=60.0, hold=lambda: True)
    sw.sweep()
    assert q.sent == [] and jobs.get(JobKind.RISKMAP, "r").state is JobState.QUEUED  # type: ignore[union-attr]
    q.fail = False
    assert sw.sweep(now=time.time() + 61) == 1 and q.sent == [(RISKMAP_TASK, ["r"])]


def test_the_loop_sweeps_in_the_background(store: Store) -> None:
    jobs = JobStore(store)
    jobs.submit(JobKind.PLAN, "p", {})
    _age(jobs, JobKind.PLAN, "p", 600)
    q = Queue()
    sw = JobSweeper(store, q, limit_s=60.0, hold=lambda: True, period_s=0.05)
    sw.start()
    try:
        deadline = time.monotonic() + 5
        while not q.sent and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        sw.stop()
    assert q.sent == [(PLAN_TASK, ["p"])]


def test_a_limit_that_is_not_positive_is_refused(store: Store) -> None:
    with pytest.raises(ValueError, match="limit_s"):
        JobSweeper(store, Queue(), limit_s=0.0, hold=lambda: True)
