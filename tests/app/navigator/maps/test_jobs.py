"""The job state machine: the full transition table, progress order within and across attempts."""

from __future__ import annotations

import itertools

import pytest

from app.navigator.maps import InvalidTransition
from app.navigator.maps.jobs import JobRecord, JobState, advance

Q, R, S, F = JobState.QUEUED, JobState.RUNNING, JobState.SUCCEEDED, JobState.FAILED
# written out by hand from the module docstring (the oracle), not from ALLOWED
EXPECTED = {(Q, R), (Q, S), (Q, F), (R, R), (R, S), (R, F), (R, Q), (F, Q)}


def _job(state: JobState) -> JobRecord:
    return JobRecord("k", state, {}, 0.0, 0.0, percent=10.0, attempt=1, seq=3)


@pytest.mark.parametrize(("a", "b"), list(itertools.product(JobState, JobState)))
def test_transition_table(a, b):
    if (a, b) in EXPECTED:
        j = advance(_job(a), b, 5.0)
        assert j.state is b and j.seq == 4 and j.updated_unix_s == 5.0
    else:
        with pytest.raises(InvalidTransition):
            advance(_job(a), b, 5.0)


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
