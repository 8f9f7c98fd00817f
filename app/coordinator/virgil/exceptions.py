"""Typed errors of the Virgil service manager (turned into HTTP once, by :mod:`app.api.routes.virgil`'s
``_call``: 404, 409, 422, 504)."""

from __future__ import annotations

from app.coordinator.errors import DomainError

__all__ = ["CatalogueInvalid", "RobotOffline", "UnknownMedia", "UnknownStop", "VirgilError"]


class VirgilError(DomainError):
    """Base of the Virgil errors: ``code``, ``field`` (the request field at fault, or None), ``reason``
    (:class:`~app.coordinator.errors.DomainError`)."""

    code = "virgil_error"


class UnknownStop(VirgilError):
    """No stop of the museum has this id (404)."""

    code = "unknown_stop"


class UnknownMedia(VirgilError):
    """No multimedia item has this id (404)."""

    code = "unknown_media"


class RobotOffline(VirgilError):
    """The robot is not connected: the command cannot reach it (409)."""

    code = "robot_offline"


class CatalogueInvalid(VirgilError):
    """The museum's stops file is malformed (a configuration error, raised at start)."""

    code = "catalogue_invalid"
