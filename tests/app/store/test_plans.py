"""Plan and repair records (app/store/plans.py): jobs of the one job table under the plan resource's names,
and the compare-and-set of the repair-state revision."""

from __future__ import annotations

import time

from app.navigator.jobs import JobKind, JobState, advance
from app.store import Store
from app.store.plans import PlanStore


def test_plan_and_repair_records(tmp_path):
    store = Store(f"sqlite:///{tmp_path / 's.sqlite3'}")
    store.create_schema()
    plans = PlanStore(store)
    req = {"map_version": "v1", "planner": "riskastar", "start": {"lat_deg": 1, "lon_deg": 2}}
    row = plans.create_plan("a" * 32, req, name="n", owner="op")
    assert (row.status, row.progress, row.name, row.owner, row.map_version, row.planner) == (
        "queued",
        0.0,
        "n",
        "op",
        "v1",
        "riskastar",
    )
    assert plans.get_plan("a" * 32).request == req and row.state_revision is None and row.summary is None
    t = time.time()
    plans.jobs.update(
        JobKind.PLAN, "a" * 32, lambda j: advance(j, JobState.RUNNING, t, percent=10, attempt=1)
    )
    assert (plans.get_plan("a" * 32).status, plans.get_plan("a" * 32).progress) == ("running", 0.1)
    plans.jobs.update(
        JobKind.PLAN,
        "a" * 32,
        lambda j: advance(
            j, JobState.SUCCEEDED, t, result_key="plans/x/result.json", summary={"status": "success"}
        ),
    )
    done = plans.get_plan("a" * 32)
    assert (done.status, done.progress, done.result_key, done.summary) == (
        "succeeded",
        1.0,
        "plans/x/result.json",
        {"status": "success"},
    )
    assert plans.get_plan("b" * 32) is None
    assert plans.advance_state("a" * 32, None, "0") and plans.get_plan("a" * 32).state_revision == "0"
    plans.create_repair("c" * 32, "a" * 32, {"map_version": "v2"}, "0")
    time.sleep(0.002)
    plans.create_repair("d" * 32, "a" * 32, {"map_version": "v3"}, "0")
    reps = plans.list_repairs("a" * 32)
    assert [r.repair_id for r in reps] == ["c" * 32, "d" * 32]
    assert (reps[0].plan_id, reps[0].base_revision, reps[0].status) == ("a" * 32, "0", "queued")
    # two repairs from the same base: the first to finish moves the state, the second does not
    assert plans.advance_state("a" * 32, "0", "c" * 32)
    assert not plans.advance_state("a" * 32, "0", "d" * 32)
    assert plans.advance_state("a" * 32, "0", "c" * 32)  # the same repair again (redelivered): still moved
    assert plans.get_plan("a" * 32).state_revision == "c" * 32
    # a second PlanStore on the same database sees the same rows (the worker and the API)
    assert PlanStore(store).get_plan("a" * 32).state_revision == "c" * 32
    assert [p.plan_id for p in plans.list_plans()] == ["a" * 32]
    store.close()
