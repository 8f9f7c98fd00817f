"""Plan and repair records (app/store/plans.py) on SQLite: round trip, updates, compare-and-set."""

from __future__ import annotations

import pytest

from app.store import Store
from app.store.plans import PlanStore


def test_plan_and_repair_records(tmp_path):
    store = Store(f"sqlite:///{tmp_path / 's.sqlite3'}")
    store.create_schema()
    plans = PlanStore(store)
    req = {"map_version": "v1", "planner": "riskastar", "start": {"lat_deg": 1, "lon_deg": 2}}
    row = plans.create_plan("a" * 32, req, name="n", owner="op")
    assert row.status == "queued" and plans.get_plan("a" * 32).request == req
    plans.update_plan("a" * 32, status="succeeded", result_key="plans/x/result.json", state_revision="0")
    assert plans.get_plan("a" * 32).status == "succeeded"
    with pytest.raises(ValueError, match="unknown job state"):
        plans.update_plan("a" * 32, status="weird")
    with pytest.raises(ValueError, match="cannot update"):
        plans.update_plan("a" * 32, planner="x")
    assert plans.update_plan("b" * 32, status="failed") is None
    plans.create_repair("c" * 32, "a" * 32, {"map_version": "v2"}, "0")
    plans.create_repair("d" * 32, "a" * 32, {"map_version": "v3"}, "0")
    assert [r.repair_id for r in plans.list_repairs("a" * 32)] == ["c" * 32, "d" * 32]
    # two repairs from the same base: the first to finish moves the state, the second does not
    assert plans.advance_state("a" * 32, "0", "c" * 32)
    assert not plans.advance_state("a" * 32, "0", "d" * 32)
    assert plans.get_plan("a" * 32).state_revision == "c" * 32
    # a second PlanStore on the same database sees the same rows (the worker and the API)
    assert PlanStore(store).get_plan("a" * 32).state_revision == "c" * 32
    store.close()
