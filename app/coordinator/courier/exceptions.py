"""Errors of the Courier Service Manager. Each is a Coordination Manager error class
(:mod:`app.coordinator.exceptions`), so the API answers it by the one table
:data:`app.api.errors.DOMAIN_ERRORS` (422 / 404 / 409, ``code`` the error's own), with the one error body.
:class:`NoRobotAvailable` is a 503: the Courier routes answer it (``reasons``: battery, link, busy ...)."""

from __future__ import annotations

from app.coordinator.exceptions import MissionError, MissionNotFound, MissionRefused, MissionRequestInvalid

__all__ = ["CourierActionRefused", "CourierError", "NoRobotAvailable", "RobotNotFound", "VisitInvalid",
           "VisitNotFound"]


class CourierError(MissionError):
    """Base of the Courier's errors: ``code``, ``field`` (or None), ``reason``."""

    code = "courier_error"


class VisitInvalid(MissionRequestInvalid):
    """A visit the kiosk cannot register (422): empty visitor name, receiver not in the directory."""

    code = "invalid_visit"


class VisitNotFound(MissionNotFound):
    """No visit with this id (404)."""

    code = "visit_not_found"


class RobotNotFound(MissionNotFound):
    """No Courier robot with this id (404)."""

    code = "courier_robot_not_found"


class CourierActionRefused(MissionRefused):
    """An action the current state does not take (409); ``state`` names it, ``allowed`` what it takes."""

    code = "courier_state_conflict"

    def __init__(self, reason: str, *, field: str | None = None, state: str = "",
                 allowed: list[str] | None = None) -> None:
        super().__init__(reason, field=field)
        self.state = state
        self.allowed = list(allowed or [])


class NoRobotAvailable(CourierError):
    """No robot can escort a visitor now (503): ``reasons`` lists why (``battery``, ``link``, ``busy``,
    ``blocked``, ``operator_hold``)."""

    code = "no_robot_available"

    def __init__(self, reason: str, *, field: str | None = None, code: str | None = None,
                 reasons: list[str] | None = None) -> None:
        super().__init__(reason, field=field, code=code)
        self.reasons = list(reasons or [])
