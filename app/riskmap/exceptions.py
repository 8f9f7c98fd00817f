"""Typed exceptions of ``app.riskmap``.

Every input-validation error names the failing ``field`` (a dotted/indexed path such as
``features[0].geometry.layer.upperLimit`` or ``cell_size_m``) and the ``reason``, so an API can
return them as-is.
"""

from __future__ import annotations


class RiskMapError(Exception):
    """Base class of every error raised by ``app.riskmap``."""


# geometry and layers
class MapInputError(RiskMapError, ValueError):
    """An input of the map (geometry, layer, zone, file content) is invalid.

    Parameters
    ----------
    field : str
        Path of the failing field, e.g. ``"features[3].geometry.coordinates"``.
    reason : str
        Human-readable reason.
    """

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")


class InvalidGeometryError(MapInputError):
    """A polygon is empty, self-intersecting, of the wrong type, or a bbox is degenerate."""


class UnknownCRSError(MapInputError):
    """A coordinate reference system is not known to PROJ."""


class MapTooLargeError(MapInputError):
    """The requested map exceeds the maximum area or cell count passed in."""


class LayerShapeError(MapInputError):
    """A layer array does not have the map's shape, or holds values outside its range."""


# physics: aircraft, descent, assessment
class PhysicsInputError(RiskMapError, ValueError):
    """An input of the risk assessment (aircraft, mission, parameters, layers) is invalid.

    Parameters
    ----------
    field : str
        Name of the failing field, e.g. ``"mass_kg"`` or ``"layers.sheltering"``.
    reason : str
        Human-readable reason.
    """

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")


class InvalidAircraft(PhysicsInputError):
    """A user-defined aircraft has a missing, non-finite or out-of-range field."""


class UnknownAircraft(PhysicsInputError, KeyError):
    """No aircraft of the catalogue (Table 3.2) has the requested id."""

    def __str__(self) -> str:
        return f"{self.field}: {self.reason}"


class InvalidMission(PhysicsInputError):
    """A mission profile (altitude, wind, required coverage) is invalid."""


class InvalidRiskParams(PhysicsInputError):
    """A risk-assessment parameter (person size, alpha/beta, sample count, kernel size) is invalid."""
