"""The risk-map job through the shared runner, without Celery: a real SQLite store and repository in a
temporary folder, an in-memory publisher."""

from __future__ import annotations

import copy
import time

import numpy as np
import pytest

from app.navigator.jobs import InMemoryJobPublisher, JobKind, JobState, advance, job_channel
from app.navigator.maps.jobs import RiskMapWork
from app.navigator.maps.repository import RiskMapRepository
from app.navigator.maps.schema import validate_request
from app.navigator.runner import JobRunner, RetryLater
from app.resources import default_datasets_dir
from app.settings import RiskMapSettings, Settings
from app.store import Store
from app.store.riskmaps import RiskJobStore
from tests.integration.test_riskmaps import SMALL

TINY = copy.deepcopy(SMALL)
TINY["area"] = {"bbox": [9.188, 45.463, 9.192, 45.466]}  # ~310 x 330 m: 33 x 31 cells
TINY["params"] = {"n_samples": 2000, "seed": 1}


@pytest.fixture
def env(tmp_path):
    settings = Settings(data_dir=tmp_path)
    store = Store(settings.resolved_database_url())
    store.create_schema()
    pub = InMemoryJobPublisher()
    runner = JobRunner(RiskJobStore(store).jobs, pub)
    yield runner, RiskMapWork.of(store, settings), pub
    store.close()


def _submit(jobs, body):
    spec = validate_request(body)
    job, new = jobs.submit(spec.key, spec.request, spec.label, spec.base_version)
    return spec, job, new


def test_run_succeeds_publishes_progress_in_order_and_is_idempotent(env, monkeypatch):
    runner, work, pub = env
    jobs, repo = work.jobs, work.repo
    spec, job, new = _submit(jobs, TINY)
    assert new and job.state is JobState.QUEUED
    assert runner.run(spec.key, work) == spec.key
    done = jobs.get(spec.key)
    assert done.state is JobState.SUCCEEDED and done.public()["version_id"] == spec.key and done.attempt == 1
    events = jobs.events_since(spec.key, 0)
    assert [e["seq"] for e in events] == list(range(1, len(events) + 1))
    assert events[0]["state"] == "queued" and events[-1]["state"] == "succeeded"
    pct = [e["percent"] for e in events if e["state"] == "running"]
    assert pct == sorted(pct) and len(pct) >= 5
    # the channel carried every change after the submission, in order, as the job's public JSON
    msgs = pub.payloads(job_channel(JobKind.RISKMAP, spec.key))
    assert [m["seq"] for m in msgs] == [e["seq"] for e in events[1:]]
    assert [m["percent"] for m in msgs if m["state"] == "running"] == pct
    assert msgs[-1] == done.public() and msgs[-1]["stats"]["bands"]["total"]["max"] > 0
    stored = repo.load(spec.key)
    assert stored.total_per_h.shape == spec.geometry.shape
    assert done.summary["bands"]["total"]["max"] == pytest.approx(stored.total_per_h.max())
    assert [v["version_id"] for v in jobs.list_versions()] == [spec.key]
    # run again (a duplicate delivery): nothing is recomputed
    monkeypatch.setattr("app.navigator.maps.build.compute_map", lambda *a, **k: pytest.fail("recomputed"))
    assert runner.run(spec.key, work) == spec.key
    again, enqueue = jobs.submit(spec.key, spec.request)
    assert not enqueue and again.state is JobState.SUCCEEDED


def test_stored_but_not_marked_is_marked_without_recomputing(env, monkeypatch):
    """A worker that died between the atomic write and marking success: the next attempt just marks it."""
    runner, work, _ = env
    spec, _, _ = _submit(work.jobs, TINY)
    from app.navigator.maps.build import compute_map

    work.repo.save(compute_map(spec, default_datasets_dir()))
    monkeypatch.setattr("app.navigator.maps.build.compute_map", lambda *a, **k: pytest.fail("recomputed"))
    runner.run(spec.key, work)
    assert work.jobs.get(spec.key).state is JobState.SUCCEEDED


def test_same_seed_same_map_and_population_update_records_the_differential(env):
    runner, work, _ = env
    spec, _, _ = _submit(work.jobs, TINY)
    runner.run(spec.key, work)
    from app.navigator.maps.schema import with_population
    from app.riskmap import differential_map

    body = with_population(spec.request, {"kind": "uniform", "density_ppl_per_m2": 0.05}, spec.key)
    spec2, job2, _ = _submit(work.jobs, body)
    assert job2.public()["base_version"] == spec.key
    runner.run(spec2.key, work)
    a, b = work.repo.load(spec.key), work.repo.load(spec2.key)
    assert b.meta["previous_version"] == spec.key
    np.testing.assert_array_equal(b.bands["differential"], differential_map(a.total_per_h, b.total_per_h))
    np.testing.assert_array_equal(a.bands["no_fly"], b.bands["no_fly"])


def test_failure_is_recorded_with_the_field_and_resubmission_requeues(env):
    runner, work, pub = env
    spec = validate_request(copy.deepcopy(TINY))
    bad_request = {**spec.request, "base_version": "doesnotexist"}
    work.jobs.submit("badjob", bad_request)
    assert runner.run("badjob", work) is None
    j = work.jobs.get("badjob")
    assert j.state is JobState.FAILED and j.error["field"] == "base_version"
    assert pub.payloads(job_channel(JobKind.RISKMAP, "badjob"))[-1]["state"] == "failed"
    again, enqueue = work.jobs.submit("badjob", bad_request)
    assert enqueue and again.state is JobState.QUEUED and again.error is None


def test_limits_come_from_the_settings(env, tmp_path):
    runner, work, _ = env
    small = RiskMapWork.of(
        work.jobs.store, Settings(data_dir=tmp_path, riskmap=RiskMapSettings(max_cells=100))
    )
    spec, _, _ = _submit(work.jobs, TINY)  # 34 x 32 cells > 100
    runner.run(spec.key, small)
    j = work.jobs.get(spec.key)
    assert j.state is JobState.FAILED and j.error["field"] == "area.cell_count", j.error


def test_a_live_duplicate_waits_and_a_stale_one_is_taken_over(env):
    runner, work, _ = env
    spec, _, _ = _submit(work.jobs, TINY)
    now = time.time()
    work.jobs.update(spec.key, lambda j: advance(j, JobState.RUNNING, now, attempt=1, heartbeat_unix_s=now))
    with pytest.raises(RetryLater):
        runner.run(spec.key, work)
    old = now - 2 * runner.fresh_heartbeat_s
    work.jobs.update(spec.key, lambda j: advance(j, JobState.RUNNING, old, heartbeat_unix_s=old))
    runner.run(spec.key, work)
    done = work.jobs.get(spec.key)
    assert done.state is JobState.SUCCEEDED and done.attempt == 2 and isinstance(work.repo, RiskMapRepository)
