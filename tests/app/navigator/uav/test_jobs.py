"""The plan service's part of a job (PlanWork, RepairWork) through the shared runner: a real SQLite store,
the small maps of conftest.py under data_dir/riskmaps, an in-memory publisher."""

from __future__ import annotations

import pytest

from app.navigator.jobs import InMemoryJobPublisher, JobKind, job_channel
from app.navigator.runner import JobRunner
from app.navigator.uav.jobs import OFFLINE_REVISION, PlanWork, RepairWork
from app.navigator.uav.requests import PlanCreate, RepairCreate
from app.settings import Settings
from app.store import Store
from app.store.plans import PlanStore
from tests.app.navigator.uav.conftest import ll

PID, RID, RID2 = "aa" * 16, "bb" * 16, "cc" * 16


@pytest.fixture
def env(repo, tmp_path):
    settings = Settings(data_dir=tmp_path)  # the maps of `repo` are under tmp_path/riskmaps
    store = Store(settings.resolved_database_url())
    store.create_schema()
    pub = InMemoryJobPublisher()
    runner = JobRunner(PlanStore(store).jobs, pub, progress_min_interval_s=0.0)
    yield runner, PlanWork.of(store, settings), RepairWork.of(store, settings), pub
    store.close()


def _plan_body(**kw):
    body = {"map_version": "v1", "start": ll(30, 5), "goal": ll(30, 75), **kw}
    return PlanCreate.model_validate(body).model_dump(mode="json")


def test_plan_then_repair_publish_status_and_progress_and_move_the_state(env):
    runner, plan_work, repair_work, pub = env
    plans = plan_work.plans
    plans.create_plan(PID, _plan_body(), name="n", owner="op")
    assert runner.run(PID, plan_work) == f"plans/{PID}/result.json"
    done = plans.get_plan(PID)
    assert (done.status, done.progress, done.state_revision) == ("succeeded", 1.0, OFFLINE_REVISION)
    assert done.summary["status"] == "success" and done.summary["length_m"] > 0
    msgs = pub.payloads(job_channel(JobKind.PLAN, PID))
    assert [(m["status"], m["progress"]) for m in msgs] == [
        ("running", 0.0),
        ("running", 0.1),
        ("succeeded", 1.0),
    ]
    assert msgs[-1]["state_revision"] == OFFLINE_REVISION and msgs[-1]["name"] == "n"
    # a repair on v2 from the kept state
    body = RepairCreate.model_validate({"map_version": "v2", "position": ll(30, 5)}).model_dump(mode="json")
    plans.create_repair(RID, PID, body, OFFLINE_REVISION)
    assert runner.run(RID, repair_work) == f"plans/{PID}/repairs/{RID}.json"
    rep = plans.get_repair(RID)
    assert (rep.status, rep.plan_id, rep.base_revision) == ("succeeded", PID, OFFLINE_REVISION)
    assert plans.get_plan(PID).state_revision == RID
    rmsgs = pub.payloads(job_channel(JobKind.REPAIR, RID))
    assert rmsgs[-1]["status"] == "succeeded" and rmsgs[-1]["plan_id"] == PID
    # a second repair from the old base finishes after the first moved the state: kept as a branch
    plans.create_repair(RID2, PID, body, OFFLINE_REVISION)
    runner.run(RID2, repair_work)
    assert plans.get_repair(RID2).status == "succeeded" and plans.get_plan(PID).state_revision == RID
    # a redelivered plan: its stored result is marked again without planning
    assert runner.run(PID, plan_work) == f"plans/{PID}/result.json"


def test_a_request_error_fails_the_plan_with_its_cause_and_field(env):
    runner, plan_work, _, pub = env
    plan_work.plans.create_plan(PID, _plan_body(map_version="gone"))
    assert runner.run(PID, plan_work) is None
    p = plan_work.plans.get_plan(PID)
    assert (p.status, p.progress, p.result_key) == ("failed", 1.0, None)
    assert p.error["cause"] == "unknown_map_version" and p.error["field"] == "map_version"
    assert pub.payloads(job_channel(JobKind.PLAN, PID))[-1]["error"] == p.error


def test_a_plan_that_finds_no_path_fails_with_its_result_kept(env, repo):
    from tests.app.navigator.uav.conftest import GEOMETRY, base_risk

    walled = base_risk()
    walled[:, 40] = -1.0  # the wall closed: start and goal apart
    stored_map = type(repo.load("v1"))  # the repository's own stored-map type
    repo.save(stored_map("walled", GEOMETRY, walled, {}, {"elos_per_h": 1e-6}))
    runner, plan_work, _, _ = env
    plan_work.plans.create_plan(PID, _plan_body(map_version="walled"))
    assert runner.run(PID, plan_work) == f"plans/{PID}/result.json"
    p = plan_work.plans.get_plan(PID)
    assert (
        p.status == "failed" and p.result_key and p.error["cause"] == "no_path" and p.state_revision is None
    )
