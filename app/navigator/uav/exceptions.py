"""Typed exceptions of the plan service (CONVENTIONS §10).

Every rejection of a plan or repair request is a :class:`PlanRequestInvalid` naming the request
field (``field``, a dotted path such as ``"start"`` or ``"params.k"``) and a stable machine-readable
``cause``; the API maps them to 422 with that field in ``loc``.

>>> err = ForbiddenEndpoint("goal", (3, 4))
>>> err.field, err.cause
('goal', 'goal_forbidden')
"""

from __future__ import annotations

__all__ = [
    "EndpointOutsideMap",
    "ForbiddenEndpoint",
    "NotRepairable",
    "ParameterOutOfRange",
    "PlanRequestInvalid",
    "PlanningServiceError",
    "QgcPlanError",
    "StateMissing",
    "UnknownMapVersion",
    "UnknownPlannerName",
]


class PlanningServiceError(Exception):
    """Base class of the plan service's expected failures."""


class PlanRequestInvalid(PlanningServiceError, ValueError):
    """A plan or repair request cannot be served; ``field`` says which part, ``cause`` why (stable id)."""

    cause: str = "invalid"

    def __init__(self, field: str, message: str, cause: str | None = None) -> None:
        self.field = field
        self.message = message
        self.reason = message
        if cause is not None:
            self.cause = cause
        super().__init__(f"{field}: {message}")

    def as_detail(self) -> dict[str, object]:
        """FastAPI/pydantic-style error entry: ``{"loc": ["body", ...], "msg": ..., "type": cause}``."""
        return {"loc": ["body", *self.field.split(".")], "msg": self.message, "type": self.cause}


class UnknownMapVersion(PlanRequestInvalid):
    """No stored risk map has this version id."""

    cause = "unknown_map_version"

    def __init__(self, version_id: str, field: str = "map_version") -> None:
        self.version_id = version_id
        super().__init__(field, f"no risk map with version '{version_id}'")


class EndpointOutsideMap(PlanRequestInvalid):
    """The start, goal or position (``which``) lies outside the risk map."""

    def __init__(self, which: str, lat_deg: float, lon_deg: float, cell: tuple[int, int],
                 shape: tuple[int, int]) -> None:
        self.which = which
        self.cell = cell
        self.cause = f"{which}_outside_map"
        super().__init__(
            which,
            f"{which} ({lat_deg:.7f}, {lon_deg:.7f}) is outside the risk map: cell {cell} not in the "
            f"{shape[0]}x{shape[1]} grid",
        )


class ForbiddenEndpoint(PlanRequestInvalid):
    """The start, goal or position (``which``) lies in a forbidden cell (no-fly, obstacle or R >= ELOS)."""

    def __init__(self, which: str, cell: tuple[int, int], risk_per_h: float | None = None) -> None:
        self.which = which
        self.cell = cell
        self.cause = f"{which}_forbidden"
        why = "marked forbidden (-1)" if risk_per_h is None or risk_per_h < 0 else (
            f"risk {risk_per_h:.3g} /h is not below the ELOS")
        super().__init__(which, f"{which} lies in a forbidden cell {cell}: {why}")


class UnknownPlannerName(PlanRequestInvalid):
    """No planner is registered under this name."""

    cause = "unknown_planner"

    def __init__(self, name: str, known: tuple[str, ...]) -> None:
        self.name = name
        super().__init__("planner", f"unknown planner '{name}'; known: {', '.join(known)}")


class ParameterOutOfRange(PlanRequestInvalid):
    """A planner parameter is unknown, of the wrong type or out of its range."""

    cause = "parameter_out_of_range"


class NotRepairable(PlanningServiceError):
    """The plan keeps no repair state (failed, or planned with a planner that has none)."""


class StateMissing(PlanningServiceError):
    """The kept repair state of a plan cannot be found on disk."""


class QgcPlanError(PlanningServiceError, ValueError):
    """A QGroundControl ``.plan`` (or QGC WPL) file MAVSDK would refuse (``FailedToParseQgcPlan``)."""

    result = "FailedToParseQgcPlan"
