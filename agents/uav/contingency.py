"""On-board contingency when the cloud is lost (thesis §2.2.2): pure decision logic.

After the link has been ``disconnected`` for ``timeout_s`` while the vehicle is airborne, the agent runs
the configured action once for that outage: ``continue`` (keep flying the uploaded mission), ``hold``,
``return`` (to launch) or ``land``. A recovered link ends the outage; the vehicle is not commanded back
automatically — the operator decides, and the action stays reported until the operator's next command.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from protocol import LinkState


class ContingencyAction(enum.StrEnum):
    """What the drone does on its own when the cloud is gone."""

    CONTINUE = "continue"
    HOLD = "hold"
    RETURN = "return"
    LAND = "land"


@dataclass(frozen=True)
class ContingencyPolicy:
    """The configured action and how long a loss must last before it runs.

    >>> ContingencyPolicy(ContingencyAction.LAND, timeout_s=5.0).timeout_s
    5.0
    """

    action: ContingencyAction = ContingencyAction.RETURN
    timeout_s: float = 5.0

    def __post_init__(self) -> None:
        if not self.timeout_s >= 0:
            raise ValueError(f"timeout_s must be non-negative, got {self.timeout_s!r}")


class ContingencyTracker:
    """Decides, tick by tick, when the contingency fires.

    >>> t = ContingencyTracker(ContingencyPolicy(ContingencyAction.HOLD, timeout_s=1.0))
    >>> t.update(LinkState.DISCONNECTED, now_s=0.0, airborne=True) is None
    True
    >>> t.update(LinkState.DISCONNECTED, now_s=1.5, airborne=True).value
    'hold'
    >>> t.update(LinkState.DISCONNECTED, now_s=2.0, airborne=True) is None   # once per outage
    True
    """

    def __init__(self, policy: ContingencyPolicy) -> None:
        self.policy = policy
        self._lost_since_s: float | None = None
        self._fired = False
        self._latched: ContingencyAction | None = None

    @property
    def active(self) -> ContingencyAction | None:
        """The last action run; still reported after the link recovers, until :meth:`clear`."""
        return self._latched

    def clear(self) -> None:
        """The operator commanded the vehicle: the contingency is over."""
        self._latched = None

    def update(self, link: LinkState, now_s: float, airborne: bool) -> ContingencyAction | None:
        """Feed the link state; returns the action to run now, or None."""
        if link != LinkState.DISCONNECTED:
            self._lost_since_s = None
            self._fired = False
            return None
        if self._lost_since_s is None:
            self._lost_since_s = now_s
        if self._fired or not airborne:
            return None
        if now_s - self._lost_since_s >= self.policy.timeout_s:
            self._fired = True
            self._latched = self.policy.action
            return self.policy.action
        return None
