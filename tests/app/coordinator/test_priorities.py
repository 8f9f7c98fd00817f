"""Priorities: emergency and public safety highest, a declared emergency above all (§2.2.1)."""

import pytest

from app.coordinator.priorities import (
    DEFAULT_PRIORITIES,
    EMERGENCY_DECLARED_PRIORITY,
    MissionType,
    UnknownMissionType,
    priority_of,
)


def test_every_mission_type_has_a_default():
    assert set(DEFAULT_PRIORITIES) == {t.value for t in MissionType}


def test_order_of_the_defaults():
    p = {t: priority_of(t) for t in MissionType}
    assert p[MissionType.EMERGENCY] > p[MissionType.PUBLIC_SAFETY] > max(
        p[t] for t in MissionType if t not in (MissionType.EMERGENCY, MissionType.PUBLIC_SAFETY))
    assert p[MissionType.MEDICAL] > p[MissionType.DELIVERY] > p[MissionType.RECREATIONAL]
    assert all(isinstance(v, int) for v in p.values())


def test_declared_emergency_outranks_everything():
    assert max(DEFAULT_PRIORITIES.values()) < EMERGENCY_DECLARED_PRIORITY
    for t in MissionType:
        assert priority_of(t, emergency_declared=True) == EMERGENCY_DECLARED_PRIORITY
    # even a type the table does not know: an emergency never fails on a lookup
    assert priority_of("unlisted", emergency_declared=True) == EMERGENCY_DECLARED_PRIORITY


def test_custom_table_and_unknown_type():
    table = {"delivery": 7, "survey": 3}
    assert priority_of("delivery", table) == 7
    with pytest.raises(UnknownMissionType) as e:
        priority_of("medical", table)
    assert e.value.known == ("delivery", "survey")
    assert isinstance(e.value, ValueError)
    assert "medical" in str(e.value) and "delivery" in str(e.value)


def test_strings_and_enum_members_are_the_same_key():
    assert priority_of("medical") == priority_of(MissionType.MEDICAL) == 70


def test_defaults_are_read_only():
    with pytest.raises(TypeError):
        DEFAULT_PRIORITIES["delivery"] = 99  # type: ignore[index]
