"""Mission priorities (thesis §2.2, §2.2.1): who avoids whom.

Deconfliction is priority-based and distributed: each vehicle plans to avoid only the planned
trajectories of vehicles with a **higher** priority. As in ASTM F3548-21 (``Priority`` of an operational
intent), a priority is an integer ordering set by the regulator: a greater number is a higher priority,
and a lower-priority intent may not conflict with a higher-priority one. Following §2.2.1, flights for
emergencies and public safety rank highest; the assignment is dynamic: a vehicle that declares an
emergency gets :data:`EMERGENCY_DECLARED_PRIORITY`, above every mission type, to reach a safe landing point.

The numbers in :data:`DEFAULT_PRIORITIES` are CloudNav's defaults (gaps leave room for a regulator's own
classes); a deployment may pass its own table. Equal priorities do not avoid each other here: the caller
decides ties (e.g. first planned wins).

>>> priority_of(MissionType.MEDICAL) > priority_of("delivery")
True
>>> priority_of("recreational", emergency_declared=True)
1000
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from types import MappingProxyType

__all__ = [
    "DEFAULT_PRIORITIES",
    "EMERGENCY_DECLARED_PRIORITY",
    "MissionType",
    "UnknownMissionType",
    "priority_of",
]


class MissionType(enum.StrEnum):
    """What a mission is for (the key of a priority table)."""

    EMERGENCY = "emergency"
    PUBLIC_SAFETY = "public_safety"
    MEDICAL = "medical"
    INSPECTION = "inspection"
    DELIVERY = "delivery"
    SURVEY = "survey"
    RECREATIONAL = "recreational"


#: Priority of each mission type (greater = higher, as ASTM F3548 ``Priority``).
DEFAULT_PRIORITIES: Mapping[str, int] = MappingProxyType({
    MissionType.EMERGENCY.value: 100,
    MissionType.PUBLIC_SAFETY.value: 90,
    MissionType.MEDICAL.value: 70,
    MissionType.INSPECTION.value: 30,
    MissionType.DELIVERY.value: 20,
    MissionType.SURVEY.value: 20,
    MissionType.RECREATIONAL.value: 10,
})

#: Priority of a vehicle that has declared an emergency: above every mission type (§2.2.1).
EMERGENCY_DECLARED_PRIORITY = 1000


class UnknownMissionType(ValueError):
    """A mission type the priority table does not list.

    Attributes
    ----------
    mission_type : str
        The refused type.
    known : tuple[str, ...]
        The types the table lists, sorted.
    """

    def __init__(self, mission_type: str, known: tuple[str, ...]) -> None:
        self.mission_type = mission_type
        self.known = known
        super().__init__(f"unknown mission type {mission_type!r} (known: {', '.join(known)})")


def priority_of(mission_type: str, table: Mapping[str, int] = DEFAULT_PRIORITIES, *,
                emergency_declared: bool = False) -> int:
    """The priority of a mission of ``mission_type`` (greater = higher).

    Parameters
    ----------
    mission_type
        A key of ``table`` (a :class:`MissionType` or its string value); matched exactly.
    table
        Mission type -> priority.
    emergency_declared
        The vehicle has declared an emergency: :data:`EMERGENCY_DECLARED_PRIORITY` whatever the type, even
        one the table does not list (an emergency must never fail on a lookup).

    Raises
    ------
    UnknownMissionType
        ``mission_type`` is not in ``table`` (and no emergency is declared).

    Examples
    --------
    >>> priority_of("emergency"), priority_of("survey", {"survey": 5})
    (100, 5)
    >>> priority_of("crop_dusting")                     # degenerate: not in the table
    Traceback (most recent call last):
    ...
    app.coordinator.priorities.UnknownMissionType: unknown mission type 'crop_dusting' (known: delivery, ...)
    """
    if emergency_declared:
        return EMERGENCY_DECLARED_PRIORITY
    key = str(mission_type)
    if key not in table:
        raise UnknownMissionType(key, tuple(sorted(str(k) for k in table)))
    return int(table[key])
