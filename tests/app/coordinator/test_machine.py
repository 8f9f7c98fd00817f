"""The mission state machine allows exactly the transitions of the brief (SPEC §4 lifecycle)."""

import itertools

import pytest

from app.coordinator.machine import (
    TERMINAL,
    TRANSITIONS,
    InvalidMissionTransition,
    MissionState,
    check_transition,
)

S = MissionState

# the brief's table, written out independently of TRANSITIONS
EXPECTED = {
    (S.REQUESTED, S.PLANNING), (S.REQUESTED, S.ABORTED), (S.REQUESTED, S.FAILED),
    (S.PLANNING, S.PLANNED), (S.PLANNING, S.ABORTED), (S.PLANNING, S.FAILED),
    (S.PLANNED, S.UPLOADING), (S.PLANNED, S.ABORTED), (S.PLANNED, S.FAILED), (S.PLANNED, S.PLANNING),
    (S.UPLOADING, S.ACTIVE), (S.UPLOADING, S.ABORTED), (S.UPLOADING, S.FAILED), (S.UPLOADING, S.PLANNING),
    (S.ACTIVE, S.UPLOADING), (S.ACTIVE, S.COMPLETED), (S.ACTIVE, S.ABORTED), (S.ACTIVE, S.FAILED),
    (S.ACTIVE, S.PLANNING),
}


def test_values_are_the_stored_strings():
    assert [s.value for s in S] == ["requested", "planning", "planned", "uploading", "active", "completed",
                                    "aborted", "failed"]
    assert S("active") is S.ACTIVE and S.ACTIVE == "active"


def test_terminal_states():
    assert frozenset({S.COMPLETED, S.ABORTED, S.FAILED}) == TERMINAL
    for s in TERMINAL:
        assert TRANSITIONS[s] == frozenset()


def test_every_state_has_an_entry():
    assert set(TRANSITIONS) == set(S)


@pytest.mark.parametrize(("old", "new"), list(itertools.product(S, S)))
def test_every_pair(old, new):
    if (old, new) in EXPECTED:
        check_transition(old, new)
        assert new in TRANSITIONS[old]
    else:
        with pytest.raises(InvalidMissionTransition) as e:
            check_transition(old, new)
        assert e.value.old is old and e.value.new is new
        assert e.value.allowed == TRANSITIONS[old]
        msg = str(e.value)
        assert repr(old.value) in msg and repr(new.value) in msg
        for a in TRANSITIONS[old]:
            assert repr(a.value) in msg
        if old in TERMINAL:
            assert "terminal" in msg


def test_strings_are_accepted_and_unknown_ones_refused():
    check_transition("active", "completed")
    with pytest.raises(ValueError):
        check_transition("active", "landed")


def test_transitions_are_read_only():
    with pytest.raises(TypeError):
        TRANSITIONS[S.COMPLETED] = frozenset({S.ACTIVE})  # type: ignore[index]
