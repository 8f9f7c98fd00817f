"""Errors of the Coordination Manager; the API answers each with the status and code of
:data:`app.api.errors.DOMAIN_ERRORS` (``code`` below is the error body's ``code``)."""

from __future__ import annotations

from app.coordinator.errors import DomainError

__all__ = ["MissionError", "MissionNotFound", "MissionRefused", "MissionRequestInvalid", "VehicleUnavailable"]


class MissionError(DomainError):
    """Base of the Coordination Manager's errors: ``code``, ``field`` (or None), ``reason``
    (:class:`~app.coordinator.errors.DomainError`)."""

    code = "mission_error"


class MissionRequestInvalid(MissionError):
    """A mission request the managers refuse (422): an unknown mission type, planner or aircraft, a start or
    goal outside the map or forbidden (the reason names the layer), a departure in the past."""

    code = "invalid_mission_request"


class MissionNotFound(MissionError):
    """No mission with this id (404)."""

    code = "mission_not_found"


class VehicleUnavailable(MissionError):
    """The vehicle cannot take the mission now (409): unknown, offline (``vehicle_offline``) or flying
    another mission (``vehicle_busy``)."""

    code = "vehicle_unavailable"


class MissionRefused(MissionError):
    """An action the mission's state does not allow (409), e.g. aborting a completed mission."""

    code = "mission_state_conflict"
