"""The mission state machine of the Coordination Manager (thesis §2.2.1, SPEC §4).

A mission is requested, planned offline, uploaded to its vehicle as a MAVLink mission, flown (active,
monitored against its timetable) and ends completed, aborted or failed. While it is active every map
change re-plans it online from the vehicle's position and uploads the updated mission, so ``active`` may
go back to ``planning`` and ``uploading``.

::

    requested -> planning -> planned -> uploading -> active -> completed
                    ^           |           |         |  |
                    +-----------+-----------+---------+  +-> uploading (updated mission in flight)
    any non-terminal state -> aborted | failed

One explicit enum with its allowed transitions (CONVENTIONS 8): callers change a mission's state only
after :func:`check_transition` said yes. Pure: no I/O, no clock.

>>> check_transition(MissionState.ACTIVE, MissionState.PLANNING)        # in-flight re-plan
>>> check_transition(MissionState.COMPLETED, MissionState.ACTIVE)        # degenerate: terminal
Traceback (most recent call last):
...
app.coordinator.machine.InvalidMissionTransition: mission cannot go from 'completed' to 'active' ...
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from types import MappingProxyType

__all__ = ["TERMINAL", "TRANSITIONS", "InvalidMissionTransition", "MissionState", "check_transition"]


class MissionState(enum.StrEnum):
    """Where a mission is in its life (values are the strings stored and sent)."""

    REQUESTED = "requested"
    PLANNING = "planning"
    PLANNED = "planned"
    UPLOADING = "uploading"
    ACTIVE = "active"
    COMPLETED = "completed"
    ABORTED = "aborted"
    FAILED = "failed"


#: States a mission never leaves.
TERMINAL: frozenset[MissionState] = frozenset({MissionState.COMPLETED, MissionState.ABORTED,
                                               MissionState.FAILED})

_S = MissionState
#: The states each state may go to (terminal states: none).
TRANSITIONS: Mapping[MissionState, frozenset[MissionState]] = MappingProxyType({
    _S.REQUESTED: frozenset({_S.PLANNING, _S.ABORTED, _S.FAILED}),
    _S.PLANNING: frozenset({_S.PLANNED, _S.ABORTED, _S.FAILED}),
    # replanned before upload (a map change, a higher-priority mission in the area)
    _S.PLANNED: frozenset({_S.UPLOADING, _S.ABORTED, _S.FAILED, _S.PLANNING}),
    _S.UPLOADING: frozenset({_S.ACTIVE, _S.ABORTED, _S.FAILED, _S.PLANNING}),
    # an updated mission is uploaded in flight; an in-flight re-plan
    _S.ACTIVE: frozenset({_S.UPLOADING, _S.COMPLETED, _S.ABORTED, _S.FAILED, _S.PLANNING}),
    _S.COMPLETED: frozenset(),
    _S.ABORTED: frozenset(),
    _S.FAILED: frozenset(),
})


class InvalidMissionTransition(Exception):
    """A state change :data:`TRANSITIONS` does not allow.

    Attributes
    ----------
    old, new : MissionState
        The current state and the refused one.
    allowed : frozenset[MissionState]
        The states ``old`` may go to.
    """

    def __init__(self, old: MissionState, new: MissionState) -> None:
        self.old = old
        self.new = new
        self.allowed = TRANSITIONS.get(old, frozenset())
        allowed = ", ".join(repr(str(s)) for s in sorted(self.allowed)) or "none: it is terminal"
        super().__init__(f"mission cannot go from {str(old)!r} to {str(new)!r} (allowed from "
                         f"{str(old)!r}: {allowed})")


def check_transition(old: MissionState, new: MissionState) -> None:
    """Raise :class:`InvalidMissionTransition` unless a mission may go from ``old`` to ``new``.

    Strings are accepted for either argument (``"active"``); an unknown string raises ``ValueError``.
    Staying in the same state is not a transition and is refused like any other pair not listed.

    >>> check_transition("planned", "uploading")
    >>> try:
    ...     check_transition(MissionState.REQUESTED, MissionState.ACTIVE)
    ... except InvalidMissionTransition as e:
    ...     print(e.old, e.new, sorted(map(str, e.allowed)))
    requested active ['aborted', 'failed', 'planning']
    """
    o, n = MissionState(old), MissionState(new)
    if n not in TRANSITIONS[o]:
        raise InvalidMissionTransition(o, n)
