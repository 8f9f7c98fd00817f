"""Typed exceptions of ``app.navigator.maps``. Validation errors name the failing ``field`` and the
``reason``."""

from __future__ import annotations

from app.navigator.jobs import InvalidTransition  # the one job state machine's (every kind of job)

__all__ = ["InvalidJobRequest", "InvalidTransition", "RiskJobError"]


class RiskJobError(Exception):
    """Base class of every error raised by ``app.navigator.maps``."""


class InvalidJobRequest(RiskJobError, ValueError):
    """A risk-map request is invalid.

    Parameters
    ----------
    field : str
        Dotted path of the failing field in the request body, e.g. ``"area.polygon.coordinates"``.
    reason : str
        Human-readable reason.
    """

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")
