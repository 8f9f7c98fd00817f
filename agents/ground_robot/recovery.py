"""Recovery behaviours (thesis §9.2.2, ROS move_base): four actions in sequence, then blocked. Pure.

When the local planner reports that the robot cannot move (every direction obstructed) for
``patience_s``, the behaviours run in this order, each only if the robot is still stuck after the
previous one: (i) clear the obstacle memory outside a region around the robot (``keep_radius_m``),
(ii) rotate in place (a full turn, so the sensors see all around and refresh the memory), (iii) clear
the whole memory, (iv) rotate in place again. If the robot is still stuck after (iv), the state is
*blocked* (the service alerts the receiver) until :meth:`Recovery.reset` (a new path or command).

A clearing behaviour is an instantaneous action returned once by :meth:`Recovery.update` (the caller
clears its memory); the machine then waits ``settle_s`` and moves on if the planner still says stuck.
A rotation is done when the heading has turned ``rotate_angle_rad`` (or after ``rotate_timeout_s``).
As soon as the planner is not stuck any more the machine returns to normal navigation.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

__all__ = ["SEQUENCE", "Recovery", "RecoveryAction", "RecoveryBehaviour", "RecoveryParams"]


class RecoveryBehaviour(enum.StrEnum):
    """The four behaviours of §9.2.2, in order."""

    CLEAR_OUTSIDE = "clear_outside"
    ROTATE = "rotate"
    CLEAR_ALL = "clear_all"
    ROTATE_AGAIN = "rotate_again"


SEQUENCE: tuple[RecoveryBehaviour, ...] = (
    RecoveryBehaviour.CLEAR_OUTSIDE,
    RecoveryBehaviour.ROTATE,
    RecoveryBehaviour.CLEAR_ALL,
    RecoveryBehaviour.ROTATE_AGAIN,
)


class RecoveryAction(enum.StrEnum):
    """One-shot action the caller must perform this cycle."""

    NONE = "none"
    CLEAR_OUTSIDE = "clear_outside"
    CLEAR_ALL = "clear_all"


@dataclass(frozen=True)
class RecoveryParams:
    """Timings of the recovery sequence (ROS move_base defaults where it has one)."""

    patience_s: float = 3.0
    """Stuck this long before the first behaviour (move_base ``planner_patience`` 5 s; shorter here)."""
    settle_s: float = 1.0
    keep_radius_m: float = 3.0
    """move_base ``conservative_reset_dist`` (3 m)."""
    rotate_speed_radps: float = 0.5
    rotate_angle_rad: float = 2.0 * math.pi
    rotate_timeout_s: float = 20.0


class Recovery:
    """The recovery state machine.

    Examples
    --------
    >>> r = Recovery(RecoveryParams(patience_s=1.0, settle_s=0.5))
    >>> r.update(True, 0.0, 0.0).value, r.active                     # stuck, but not for long yet
    ('none', None)
    >>> r.update(True, 1.0, 0.0).value, r.active.value               # patience used up: first behaviour
    ('clear_outside', 'clear_outside')
    >>> r.update(False, 1.2, 0.0).value, r.active, r.blocked          # the planner moves again: recovered
    ('none', None, False)
    """

    def __init__(self, params: RecoveryParams = RecoveryParams()) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        """Back to normal navigation (a new path or command)."""
        self.active: RecoveryBehaviour | None = None
        self.blocked = False
        self._index = -1
        self._stuck_since: float | None = None
        self._started_s = 0.0
        self._turned_rad = 0.0
        self._last_heading: float | None = None
        self.history: list[RecoveryBehaviour] = []

    @property
    def rotating(self) -> bool:
        """Whether a rotation behaviour is driving the base now."""
        return self.active in (RecoveryBehaviour.ROTATE, RecoveryBehaviour.ROTATE_AGAIN)

    @property
    def rotate_command_radps(self) -> float:
        """Yaw rate of the rotation behaviours."""
        return self.params.rotate_speed_radps

    def _start(self, index: int, now_s: float, heading_rad: float) -> RecoveryAction:
        if index >= len(SEQUENCE):
            self.active = None
            self.blocked = True
            return RecoveryAction.NONE
        self._index = index
        self.active = SEQUENCE[index]
        self.history.append(self.active)
        self._started_s = now_s
        self._turned_rad = 0.0
        self._last_heading = heading_rad
        if self.active is RecoveryBehaviour.CLEAR_OUTSIDE:
            return RecoveryAction.CLEAR_OUTSIDE
        if self.active is RecoveryBehaviour.CLEAR_ALL:
            return RecoveryAction.CLEAR_ALL
        return RecoveryAction.NONE

    def update(self, stuck: bool, now_s: float, heading_rad: float) -> RecoveryAction:
        """Advance with this cycle's planner verdict (``stuck``), clock and heading estimate."""
        p = self.params
        if self.blocked:
            return RecoveryAction.NONE
        if self.active is None:
            if not stuck:
                self._stuck_since = None
                return RecoveryAction.NONE
            if self._stuck_since is None:
                self._stuck_since = now_s
            if now_s - self._stuck_since >= p.patience_s:
                return self._start(0, now_s, heading_rad)
            return RecoveryAction.NONE
        if self.rotating:
            assert self._last_heading is not None
            turn = heading_rad - self._last_heading
            d = math.atan2(math.sin(turn), math.cos(turn))
            self._turned_rad += abs(d)
            self._last_heading = heading_rad
            done = self._turned_rad >= p.rotate_angle_rad or now_s - self._started_s >= p.rotate_timeout_s
            if not done:
                return RecoveryAction.NONE
        elif now_s - self._started_s < p.settle_s:
            if not stuck:
                self._finish()
            return RecoveryAction.NONE
        if not stuck:
            self._finish()
            return RecoveryAction.NONE
        return self._start(self._index + 1, now_s, heading_rad)

    def _finish(self) -> None:
        self.active = None
        self._index = -1
        self._stuck_since = None
