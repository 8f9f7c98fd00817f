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

    patience_s: float = 5.0
    """Blocked, or no progress, this long before the first behaviour (move_base ``planner_patience``)."""
    progress_m: float = 0.10
    """Moving this far from the last progress point counts as progress (recovered)."""
    settle_s: float = 2.0
    """After each behaviour the planner drives again this long; still stuck then -> the next one."""
    keep_radius_m: float = 3.0
    """move_base ``conservative_reset_dist`` (3 m)."""
    rotate_speed_radps: float = 0.5
    rotate_angle_rad: float = 2.0 * math.pi
    rotate_timeout_s: float = 20.0


class Recovery:
    """The recovery state machine.

    ``update(planner_blocked, now_s, pose)`` every cycle. The robot is *stuck* when the planner has
    said blocked for ``patience_s``, or it has not moved ``progress_m`` for ``patience_s``. Any progress
    returns to normal navigation and restarts the sequence from its first behaviour.

    Examples
    --------
    >>> r = Recovery(RecoveryParams(patience_s=1.0, settle_s=0.5))
    >>> r.update(True, 0.0, (0.0, 0.0, 0.0)).value, r.active          # blocked, but not for long yet
    ('none', None)
    >>> r.update(True, 1.0, (0.0, 0.0, 0.0)).value, r.active.value    # patience used up: first behaviour
    ('clear_outside', 'clear_outside')
    >>> r.update(False, 1.2, (0.3, 0.0, 0.0)).value, r.active, r.blocked   # it moves again: recovered
    ('none', None, False)
    """

    def __init__(self, params: RecoveryParams = RecoveryParams()) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        """Back to normal navigation (a new path or command)."""
        self.active: RecoveryBehaviour | None = None
        self.blocked = False
        self.settling = False
        self._index = -1
        self._blocked_since: float | None = None
        self._anchor: tuple[float, float, float] | None = None  # x, y, t of the last progress
        self._started_s = 0.0
        self._turned_rad = 0.0
        self._last_heading: float | None = None
        self.history: list[RecoveryBehaviour] = []

    @property
    def rotating(self) -> bool:
        """Whether a rotation behaviour is driving the base now."""
        return not self.settling and self.active in (RecoveryBehaviour.ROTATE, RecoveryBehaviour.ROTATE_AGAIN)

    @property
    def rotate_command_radps(self) -> float:
        """Yaw rate of the rotation behaviours."""
        return self.params.rotate_speed_radps

    def _start(self, index: int, now_s: float, heading_rad: float) -> RecoveryAction:
        if index >= len(SEQUENCE):
            self.active = None
            self.settling = False
            self.blocked = True
            return RecoveryAction.NONE
        self._index = index
        self.active = SEQUENCE[index]
        self.history.append(self.active)
        self._started_s = now_s
        self._turned_rad = 0.0
        self._last_heading = heading_rad
        if self.active is RecoveryBehaviour.CLEAR_OUTSIDE:
            self._settle(now_s)
            return RecoveryAction.CLEAR_OUTSIDE
        if self.active is RecoveryBehaviour.CLEAR_ALL:
            self._settle(now_s)
            return RecoveryAction.CLEAR_ALL
        self.settling = False
        return RecoveryAction.NONE

    def _settle(self, now_s: float) -> None:
        self.settling = True
        self._started_s = now_s

    def update(self, planner_blocked: bool, now_s: float, pose: tuple[float, float, float]) -> RecoveryAction:
        """Advance with this cycle's planner verdict, clock and pose estimate (x_m, y_m, theta_rad)."""
        p = self.params
        if self.blocked:
            return RecoveryAction.NONE
        x, y, heading = pose
        if self._anchor is None:
            self._anchor = (x, y, now_s)
        if self.rotating:
            assert self._last_heading is not None
            turn = heading - self._last_heading
            self._turned_rad += abs(math.atan2(math.sin(turn), math.cos(turn)))
            self._last_heading = heading
            if self._turned_rad >= p.rotate_angle_rad or now_s - self._started_s >= p.rotate_timeout_s:
                self._settle(now_s)
                self._anchor = (x, y, now_s)
            return RecoveryAction.NONE
        if math.hypot(x - self._anchor[0], y - self._anchor[1]) >= p.progress_m:
            self._anchor = (x, y, now_s)
            self._blocked_since = None
            self._finish()
            return RecoveryAction.NONE
        if planner_blocked:
            if self._blocked_since is None:
                self._blocked_since = now_s
        else:
            self._blocked_since = None
        if self.active is None:
            stuck_for = now_s - self._anchor[2]
            if self._blocked_since is not None:
                stuck_for = max(stuck_for, now_s - self._blocked_since)
            if stuck_for >= p.patience_s:
                return self._start(0, now_s, heading)
            return RecoveryAction.NONE
        if now_s - self._started_s >= p.settle_s:  # settled without progress: the next behaviour
            self._anchor = (x, y, now_s)
            return self._start(self._index + 1, now_s, heading)
        return RecoveryAction.NONE

    def _finish(self) -> None:
        self.active = None
        self.settling = False
        self._index = -1
