"""The planner protocol of the contract (CONVENTIONS §3) and the type of planner parameters.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:
    from app.navigation.contract.problem import PlanningProblem
    from app.navigation.contract.result import PlanResult

__all__ = ["ParamValue", "Planner"]


ParamValue = float | int | str | bool | None


@runtime_checkable
class Planner(Protocol):
    """A planner (CONVENTIONS §3). Build one with :func:`app.navigation.registry.make_planner`.

    ``plan`` never raises for expected failures: it returns a :class:`PlanResult` whose ``status`` says
    what happened (``raise_for_status()`` turns it into the typed exception). ``deadline_s`` is a time
    budget in seconds from the call. Randomised planners get their ``rng`` at construction.
    """

    @property
    def name(self) -> str:
        """Registered name."""
        ...

    @property
    def randomised(self) -> bool:
        """True if results depend on the rng given at construction."""
        ...

    @property
    def params(self) -> Mapping[str, ParamValue]:
        """Validated parameters."""
        ...

    def plan(self, problem: PlanningProblem, deadline_s: float) -> PlanResult:
        """Solve ``problem`` within ``deadline_s`` seconds."""
        ...
