"""The task body without Celery: a real SQLite store and repository in a temporary folder."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import app.store.riskmaps  # noqa: F401
from app.navigator.maps.jobs import JobState
from app.navigator.maps.repository import RiskMapRepository
from app.navigator.maps.schema import validate_request
from app.resources import default_datasets_dir
from app.settings import Settings
from app.store import Store
from app.store.riskmaps import RiskJobStore
from tests.integration.test_riskmaps import SMALL
from workers import riskmap_tasks

TINY = copy.deepcopy(SMALL)
TINY["area"] = {"bbox": [9.188, 45.463, 9.192, 45.466]}  # ~310 x 330 m: 33 x 31 cells
TINY["params"] = {"n_samples": 2000, "seed": 1}


@pytest.fixture
def env(tmp_path):
    settings = Settings(data_dir=tmp_path)
    store = Store(settings.resolved_database_url())
    store.create_schema()
    yield settings, RiskJobStore(store), RiskMapRepository(tmp_path / "riskmaps")
    store.close()


def _submit(jobs, body):
    spec = validate_request(body)
    job, new = jobs.submit(spec.key, spec.request, spec.label, spec.base_version)
    return spec, job, new


def test_run_job_succeeds_and_is_idempotent(env, monkeypatch):
    settings, jobs, repo = env
    spec, job, new = _submit(jobs, TINY)
    assert new and job.state is JobState.QUEUED
    assert riskmap_tasks.run_job(spec.key, settings) == spec.key
    done = jobs.get(spec.key)
    assert done.state is JobState.SUCCEEDED and done.version_id == spec.key and done.attempt == 1
    events = jobs.events_since(spec.key, 0)
    assert [e["seq"] for e in events] == list(range(1, len(events) + 1))
    assert events[0]["state"] == "queued" and events[-1]["state"] == "succeeded"
    pct = [e["percent"] for e in events if e["state"] == "running"]
    assert pct == sorted(pct) and len(pct) >= 5
    stored = repo.load(spec.key)
    assert stored.total_per_h.shape == spec.geometry.shape
    assert done.summary["bands"]["total"]["max"] == pytest.approx(stored.total_per_h.max())
    assert [v["version_id"] for v in jobs.list_versions()] == [spec.key]
    # run again (a duplicate delivery): nothing is recomputed
    monkeypatch.setattr("app.navigator.maps.build.compute_map", lambda *a, **k: pytest.fail("recomputed"))
    assert riskmap_tasks.run_job(spec.key, settings) == spec.key
    again, enqueue = jobs.submit(spec.key, spec.request)
    assert not enqueue and again.state is JobState.SUCCEEDED


def test_stored_but_not_marked_is_marked_without_recomputing(env, monkeypatch):
    """A worker that died between the atomic write and marking success: the next attempt just marks it."""
    settings, jobs, repo = env
    spec, _, _ = _submit(jobs, TINY)
    from app.navigator.maps.build import compute_map

    repo.save(compute_map(spec, default_datasets_dir()))
    monkeypatch.setattr("app.navigator.maps.build.compute_map", lambda *a, **k: pytest.fail("recomputed"))
    riskmap_tasks.run_job(spec.key, settings)
    assert jobs.get(spec.key).state is JobState.SUCCEEDED


def test_same_seed_same_map_and_population_update_records_the_differential(env):
    settings, jobs, repo = env
    spec, _, _ = _submit(jobs, TINY)
    riskmap_tasks.run_job(spec.key, settings)
    from app.navigator.maps.schema import with_population
    from app.riskmap import differential_map

    body = with_population(spec.request, {"kind": "uniform", "density_ppl_per_m2": 0.05}, spec.key)
    spec2, _, _ = _submit(jobs, body)
    riskmap_tasks.run_job(spec2.key, settings)
    a, b = repo.load(spec.key), repo.load(spec2.key)
    assert b.meta["previous_version"] == spec.key
    np.testing.assert_array_equal(b.bands["differential"], differential_map(a.total_per_h, b.total_per_h))
    np.testing.assert_array_equal(a.bands["no_fly"], b.bands["no_fly"])


def test_failure_is_recorded_with_the_field_and_resubmission_requeues(env):
    settings, jobs, _ = env
    body = copy.deepcopy(TINY)
    spec = validate_request(body)
    bad_request = {**spec.request, "base_version": "doesnotexist"}
    jobs.submit("badjob", bad_request)
    riskmap_tasks.run_job("badjob", settings)
    j = jobs.get("badjob")
    assert j.state is JobState.FAILED and j.error["field"] == "base_version"
    again, enqueue = jobs.submit("badjob", bad_request)
    assert enqueue and again.state is JobState.QUEUED and again.error is None


def test_unknown_job_and_live_duplicates_retry_later_stale_ones_take_over(env):
    import time

    from app.navigator.maps.jobs import advance

    settings, jobs, repo = env
    with pytest.raises(riskmap_tasks.RetryLater):  # a message of another deployment's store
        riskmap_tasks.run_job("not-here", settings)
    spec, _, _ = _submit(jobs, TINY)
    now = time.time()
    jobs.update(spec.key, lambda j: advance(j, JobState.RUNNING, now, attempt=1, heartbeat_unix_s=now))
    with pytest.raises(riskmap_tasks.RetryLater) as ei:  # a live worker has it: this delivery waits
        riskmap_tasks.run_job(spec.key, settings)
    assert ei.value.countdown_s == riskmap_tasks.FRESH_HEARTBEAT_S
    assert jobs.get(spec.key).attempt == 1
    old = now - 2 * riskmap_tasks.FRESH_HEARTBEAT_S
    jobs.update(spec.key, lambda j: advance(j, JobState.RUNNING, old, heartbeat_unix_s=old))
    riskmap_tasks.run_job(spec.key, settings)  # that worker died: this attempt takes over
    done = jobs.get(spec.key)
    assert done.state is JobState.SUCCEEDED and done.attempt == 2
    assert repo.exists(spec.key)
