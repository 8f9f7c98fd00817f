"""Typed errors of the Virgil service manager (turned into HTTP once, by :mod:`app.api.errors`)."""

from __future__ import annotations

__all__ = ["CatalogueInvalid", "RobotOffline", "UnknownMedia", "UnknownStop", "VirgilError"]


class VirgilError(Exception):
    """Base of the Virgil errors; ``field`` names the request field at fault (None: none)."""

    code = "virgil_error"

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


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
