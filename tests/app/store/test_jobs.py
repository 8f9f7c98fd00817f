"""The one job table (app/store/jobs.py) on SQLite and, when configured, PostgreSQL: kinds apart, submit is
idempotent and re-queues a failed job, every transition is an event in order, changes are transactions."""

from __future__ import annotations

import time
from dataclasses import replace

import pytest

from app.navigator.jobs import JobKind, JobState, advance
from app.store import Store
from app.store.jobs import JobStore


@pytest.fixture
def jobs(store_url):
    store = Store(store_url)
    store.create_schema()
    yield JobStore(store)
    with store.engine.begin() as conn:  # a shared PostgreSQL database: leave it as found
        conn.exec_driver_sql("DELETE FROM job_events")
        conn.exec_driver_sql("DELETE FROM jobs")
    store.close()


def test_submit_is_idempotent_per_kind_and_requeues_a_failed_job(jobs):
    a, new = jobs.submit(JobKind.RISKMAP, "k1", {"x": 1}, label="L", parent_id="k0")
    assert new and a.state is JobState.QUEUED and a.seq == 1 and (a.label, a.parent_id) == ("L", "k0")
    again, new = jobs.submit(JobKind.RISKMAP, "k1", {"x": 1})
    assert not new and again == jobs.get(JobKind.RISKMAP, "k1")
    other, new = jobs.submit(JobKind.PLAN, "k1", {"y": 2}, owner="op", meta={"state_revision": None})
    assert new and other.kind is JobKind.PLAN and jobs.get(JobKind.PLAN, "k1").owner == "op"
    assert jobs.get(JobKind.REPAIR, "k1") is None
    t = time.time()
    jobs.update(JobKind.RISKMAP, "k1", lambda j: advance(j, JobState.RUNNING, t, attempt=1))
    jobs.update(JobKind.RISKMAP, "k1", lambda j: advance(j, JobState.FAILED, t, error={"reason": "x"}))
    back, new = jobs.submit(JobKind.RISKMAP, "k1", {"x": 1})
    assert new and back.state is JobState.QUEUED and back.error is None
    assert [e["state"] for e in jobs.events_since(JobKind.RISKMAP, "k1", 0)] == [
        "queued",
        "running",
        "failed",
        "queued",
    ]
    assert [e["state"] for e in jobs.events_since(JobKind.PLAN, "k1", 0)] == ["queued"]


def test_update_writes_an_event_only_for_transitions_and_keeps_meta(jobs):
    jobs.submit(JobKind.PLAN, "p", {})
    t = time.time()
    assert jobs.update(JobKind.PLAN, "p", lambda j: None).seq == 1  # no change
    jobs.update(JobKind.PLAN, "p", lambda j: replace(j, heartbeat_unix_s=t, meta={"state_revision": "0"}))
    jobs.update(
        JobKind.PLAN, "p", lambda j: advance(j, JobState.RUNNING, t, percent=40, phase="x", attempt=1)
    )
    p = jobs.get(JobKind.PLAN, "p")
    assert p.meta == {"state_revision": "0"} and p.heartbeat_unix_s == t and p.percent == 40
    assert [e["seq"] for e in jobs.events_since(JobKind.PLAN, "p", 0)] == [1, 2]
    assert jobs.events_since(JobKind.PLAN, "p", 1)[0]["phase"] == "x"
    assert jobs.update(JobKind.PLAN, "missing", lambda j: j) is None
    with pytest.raises(ValueError, match="rename"):
        jobs.update(JobKind.PLAN, "p", lambda j: replace(j, job_id="q"))


def test_a_failing_change_changes_nothing(jobs):
    jobs.submit(JobKind.PLAN, "p", {})
    t = time.time()
    with pytest.raises(Exception, match="not allowed"):
        jobs.update(
            JobKind.PLAN, "p", lambda j: advance(advance(j, JobState.SUCCEEDED, t), JobState.RUNNING, t)
        )
    assert jobs.get(JobKind.PLAN, "p").state is JobState.QUEUED


def test_lists_by_kind_and_parent_in_creation_order(jobs):
    jobs.submit(JobKind.PLAN, "p", {})
    for rid in ("r1", "r2", "r3"):
        jobs.submit(JobKind.REPAIR, rid, {}, parent_id="p" if rid != "r2" else "other")
        time.sleep(0.002)
    assert [j.job_id for j in jobs.list_jobs(JobKind.REPAIR, parent_id="p", oldest_first=True)] == [
        "r1",
        "r3",
    ]
    assert [j.job_id for j in jobs.list_jobs(JobKind.REPAIR, 2)] == ["r3", "r2"]
    assert [j.job_id for j in jobs.list_jobs(JobKind.PLAN)] == ["p"]
