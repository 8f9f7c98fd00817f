"""Typed exceptions of the navigation package (CONVENTIONS §3, §10).

Every expected planning failure is one of these. Each carries the :class:`PlanStatus` it maps to
(attribute ``status``), so a planner can turn an exception into a :class:`PlanResult` and a caller can
turn a failed result back into the exception with :meth:`PlanResult.raise_for_status`.

Examples
--------
>>> from app.navigation.exceptions import OutsideMap
>>> err = OutsideMap("goal", (5, 900), (100, 100))
>>> err.which, err.status.value
('goal', 'outside_map')
"""

from __future__ import annotations

from enum import StrEnum

__all__ = [
    "GoalBlocked",
    "InvalidParameter",
    "NavigationError",
    "NoPathFound",
    "OutsideMap",
    "PlanStatus",
    "PlannerTimedOut",
    "StartBlocked",
    "UnknownPlanner",
]


class PlanStatus(StrEnum):
    """Outcome of a planning call; the value is a stable lower-case string (for JSON)."""

    SUCCESS = "success"
    NO_PATH = "no_path"
    TIMEOUT = "timeout"
    START_BLOCKED = "start_blocked"
    GOAL_BLOCKED = "goal_blocked"
    OUTSIDE_MAP = "outside_map"
    INVALID_PARAMETER = "invalid_parameter"


class NavigationError(Exception):
    """Base class of every expected navigation failure."""

    status: PlanStatus = PlanStatus.NO_PATH
    #: the request field at fault (``"start"``, ``"goal"``, a parameter name), None when no one field is
    field: str | None = None


class StartBlocked(NavigationError):
    """The start cell is forbidden (r_c = 1, risk >= ELOS, or marked -1)."""

    status = PlanStatus.START_BLOCKED

    def __init__(self, cell: tuple[int, int]) -> None:
        self.cell = (int(cell[0]), int(cell[1]))
        self.field = "start"
        super().__init__(f"start cell {self.cell} is forbidden")


class GoalBlocked(NavigationError):
    """The goal cell is forbidden (r_c = 1, risk >= ELOS, or marked -1)."""

    status = PlanStatus.GOAL_BLOCKED

    def __init__(self, cell: tuple[int, int]) -> None:
        self.cell = (int(cell[0]), int(cell[1]))
        self.field = "goal"
        super().__init__(f"goal cell {self.cell} is forbidden")


class OutsideMap(NavigationError):
    """The start or the goal (``which``) lies outside the risk grid."""

    status = PlanStatus.OUTSIDE_MAP

    def __init__(self, which: str, cell: tuple[int, int], shape: tuple[int, int]) -> None:
        if which not in ("start", "goal"):
            raise ValueError(f"which must be 'start' or 'goal', got {which!r}")
        self.which = which
        self.field = which
        self.cell = (int(cell[0]), int(cell[1]))
        self.shape = (int(shape[0]), int(shape[1]))
        super().__init__(f"{which} cell {self.cell} is outside the {self.shape[0]}x{self.shape[1]} map")


class NoPathFound(NavigationError):
    """No flyable path joins start and goal (the goal is cut off)."""

    status = PlanStatus.NO_PATH

    def __init__(self, reason: str = "goal unreachable from start") -> None:
        self.reason = reason
        super().__init__(reason)


class PlannerTimedOut(NavigationError):
    """The deadline passed before a solution was found."""

    status = PlanStatus.TIMEOUT

    def __init__(self, deadline_s: float, elapsed_s: float) -> None:
        self.deadline_s = float(deadline_s)
        self.elapsed_s = float(elapsed_s)
        super().__init__(f"deadline {self.deadline_s:.3g} s passed after {self.elapsed_s:.3g} s")


class InvalidParameter(NavigationError, ValueError):
    """A problem field or planner parameter is out of range; ``name`` says which."""

    status = PlanStatus.INVALID_PARAMETER

    def __init__(self, name: str, reason: str) -> None:
        self.name = name
        self.field = name
        self.reason = reason
        super().__init__(f"invalid parameter {name!r}: {reason}")


class UnknownPlanner(InvalidParameter, KeyError):
    """No planner is registered under ``planner`` (a KeyError and an InvalidParameter)."""

    def __init__(self, planner: str, known: tuple[str, ...]) -> None:
        self.planner = planner
        self.known = known
        super().__init__("planner", f"unknown planner {planner!r}; registered: {', '.join(known) or 'none'}")

    def __str__(self) -> str:  # KeyError would quote the message otherwise
        return f"invalid parameter 'planner': {self.reason}"
