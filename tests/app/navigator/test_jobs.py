"""The one job state machine: the full transition table (every kind), progress order within and across
attempts, the public JSON of each kind, the channel and the publishers."""

from __future__ import annotations

import itertools
import json

import pytest

from app.navigator.jobs import (
    ALLOWED,
    InMemoryJobPublisher,
    InvalidTransition,
    JobKind,
    JobRecord,
    JobState,
    RedisJobPublisher,
    advance,
    announce,
    job_channel,
)
from app.navigator.maps import InvalidTransition as MapsInvalidTransition

Q, R, S, F = JobState.QUEUED, JobState.RUNNING, JobState.SUCCEEDED, JobState.FAILED
# written out by hand from the module docstring (the oracle), not from ALLOWED
EXPECTED = {(Q, R), (Q, S), (Q, F), (R, R), (R, S), (R, F), (R, Q), (F, Q)}


def _job(state: JobState, kind: JobKind = JobKind.RISKMAP) -> JobRecord:
    return JobRecord(kind, "k", state, {}, 0.0, 0.0, percent=10.0, attempt=1, seq=3)


@pytest.mark.parametrize("kind", list(JobKind))
@pytest.mark.parametrize(("a", "b"), list(itertools.product(JobState, JobState)))
def test_transition_table_is_the_same_for_every_kind(a, b, kind):
    if (a, b) in EXPECTED:
        j = advance(_job(a, kind), b, 5.0)
        assert j.state is b and j.seq == 4 and j.updated_unix_s == 5.0 and j.kind is kind
    else:
        with pytest.raises(InvalidTransition):
            advance(_job(a, kind), b, 5.0)


def test_allowed_table_matches_the_docstring():
    assert {(a, b) for a, bs in ALLOWED.items() for b in bs} == EXPECTED
    assert MapsInvalidTransition is InvalidTransition  # the Map Manager raises the same error


def test_progress_never_goes_back_within_an_attempt_and_resets_on_a_new_one():
    j = advance(_job(Q), R, 1.0, percent=0, phase="starting", attempt=1)
    seen = []
    for pct in (5, 20, 15, 60, 40, 90):
        j = advance(j, R, 2.0, percent=pct, phase=f"p{pct}")
        seen.append(j.percent)
    assert seen == [5, 20, 20, 60, 60, 90]
    j2 = advance(j, R, 3.0, percent=1, phase="starting", attempt=2)  # redelivered after a crash
    assert j2.percent == 1 and j2.attempt == 2
    with pytest.raises(InvalidTransition):
        advance(j2, R, 4.0, attempt=1)  # a stale older attempt cannot report
    done = advance(j2, S, 5.0)
    assert done.percent == 100 and done.terminal and done.phase == "succeeded"
    requeued = advance(advance(j2, F, 6.0, error={"reason": "x"}), Q, 7.0)
    assert requeued.percent == 0 and requeued.state is Q


def test_public_json_of_a_riskmap_job_keeps_its_resource_shape():
    j = JobRecord(
        JobKind.RISKMAP,
        "v1",
        S,
        {"x": 1},
        1.0,
        2.0,
        percent=100.0,
        phase="done",
        seq=7,
        attempt=1,
        parent_id="v0",
        label="lbl",
        result_key="v1",
        summary={"elos_per_h": 1e-6},
    )
    pub = j.public()
    assert list(pub) == [
        "id",
        "state",
        "percent",
        "phase",
        "seq",
        "attempt",
        "version_id",
        "base_version",
        "label",
        "error",
        "stats",
        "created_unix_s",
        "updated_unix_s",
        "heartbeat_unix_s",
        "links",
    ]
    assert (pub["state"], pub["version_id"], pub["base_version"], pub["stats"]) == (
        "succeeded",
        "v1",
        "v0",
        {"elos_per_h": 1e-6},
    )
    assert pub["links"]["raster"] == "/api/v1/riskmaps/v1/raster.tif"
    assert JobRecord(JobKind.RISKMAP, "v2", Q, {}, 0.0, 0.0).public()["stats"] is None


def test_public_json_of_plans_and_repairs_keeps_status_and_progress():
    req = {"map_version": "m1", "planner": "riskrrtx"}
    plan = JobRecord(
        JobKind.PLAN, "p1", R, req, 1.0, 2.0, percent=10.0, label="n", meta={"state_revision": None}
    )
    pub = plan.public()
    assert (pub["status"], pub["progress"], pub["name"], pub["map_version"], pub["planner"]) == (
        "running",
        0.1,
        "n",
        "m1",
        "riskrrtx",
    )
    assert pub["links"]["view"] == "/plans/#plan=p1" and pub["state_revision"] is None
    failed = advance(plan, F, 3.0, error={"cause": "no_path"})
    assert failed.public()["progress"] == 1.0  # over: 1, as before
    rep = JobRecord(
        JobKind.REPAIR, "r1", Q, {"map_version": "m2"}, 1.0, 1.0, parent_id="p1", meta={"base_revision": "0"}
    )
    rp = rep.public()
    assert (rp["plan_id"], rp["base_revision"], rp["status"], rp["progress"]) == ("p1", "0", "queued", 0.0)
    assert rp["links"]["self"] == "/api/v1/plans/p1/repairs/r1"


def test_channel_names_kind_and_id():
    assert job_channel(JobKind.RISKMAP, "abc") == "cloudnav:jobs:riskmap:abc"
    assert job_channel("repair", "r1") == "cloudnav:jobs:repair:r1"
    with pytest.raises(ValueError):
        job_channel("nope", "x")


def test_in_memory_and_redis_publishers_send_the_json():
    mem = InMemoryJobPublisher()
    mem.publish("c", {"a": 1})
    mem.publish("d", {"b": 2})
    assert mem.payloads("c") == [{"a": 1}] and mem.messages[1] == ("d", {"b": 2})

    class Client:
        def __init__(self) -> None:
            self.sent: list[tuple[str, str]] = []

        def publish(self, channel: str, message: str) -> int:
            self.sent.append((channel, message))
            return 1

    client = Client()
    RedisJobPublisher(client).publish("cloudnav:jobs:plan:p", {"id": "p", "progress": 0.1})
    assert client.sent[0][0] == "cloudnav:jobs:plan:p"
    assert json.loads(client.sent[0][1]) == {"id": "p", "progress": 0.1}


def test_announce_publishes_the_public_json_on_the_jobs_channel():
    pub = InMemoryJobPublisher()
    job = JobRecord(JobKind.RISKMAP, "v9", R, {}, 1.0, 2.0, seq=4)
    announce(pub, job)
    assert pub.messages == [("cloudnav:jobs:riskmap:v9", job.public())]
