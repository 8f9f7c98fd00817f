"""Stale risk-map jobs are sent again (the second safety net besides the broker's redelivery)."""

from __future__ import annotations

import time
from dataclasses import replace

import pytest

from app.navigator.jobs import RISKMAP_TASK
from app.navigator.maps.jobs import JobState, advance, revive_if_stale
from app.settings import Settings
from app.store import Store
from app.store.riskmaps import RiskJobStore

STALE_S = 5.0  # settings.riskmap.stale_after_s


class FakeCelery:
    """Records what would be sent to the broker (unit test of the re-enqueue logic)."""

    def __init__(self) -> None:
        self.sent: list[tuple[str, list[str]]] = []

    def send_task(self, name: str, args: list[str]) -> None:
        self.sent.append((name, args))


@pytest.fixture
def jobs(tmp_path):
    store = Store(Settings(data_dir=tmp_path).resolved_database_url())
    store.create_schema()
    yield RiskJobStore(store)
    store.close()


def test_running_job_with_a_stale_heartbeat_is_requeued_once(jobs):
    jobs.submit("j1", {"x": 1})
    now = time.time()
    jobs.update(
        "j1",
        lambda j: advance(j, JobState.RUNNING, now - 10, percent=30, attempt=1, heartbeat_unix_s=now - 10),
    )
    celery = FakeCelery()
    revived = revive_if_stale(jobs, celery, jobs.get("j1"), STALE_S)
    assert revived.state is JobState.QUEUED and "stale" in revived.phase
    assert celery.sent == [(RISKMAP_TASK, ["j1"])]
    # a fresh heartbeat: left alone
    jobs.update(
        "j1", lambda j: advance(j, JobState.RUNNING, time.time(), attempt=2, heartbeat_unix_s=time.time())
    )
    assert revive_if_stale(jobs, celery, jobs.get("j1"), STALE_S).state is JobState.RUNNING
    assert len(celery.sent) == 1


def test_queued_job_nobody_took_is_sent_again(jobs):
    jobs.submit("j2", {"x": 2})
    jobs.update("j2", lambda j: replace(j, updated_unix_s=time.time() - 60))
    celery = FakeCelery()
    assert revive_if_stale(jobs, celery, jobs.get("j2"), STALE_S).state is JobState.QUEUED
    assert celery.sent == [(RISKMAP_TASK, ["j2"])]
    # just touched: not sent twice in a row
    revive_if_stale(jobs, celery, jobs.get("j2"), STALE_S)
    assert len(celery.sent) == 1
