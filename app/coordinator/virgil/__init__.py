"""Virgil, the museum guide's remote tour robot (thesis §9.3): the pure parts of its service manager.

:mod:`~app.coordinator.virgil.catalogue` (the museum's stops and multimedia items),
:mod:`~app.coordinator.virgil.session` (a guide session per robot: the guide's commands as pure
transitions), :mod:`~app.coordinator.virgil.obstacles` (the obstacle panel from a scan). The service that
wires them to the store, the bus and the apps is :mod:`app.coordinator.virgil.service`.
"""

from app.coordinator.virgil.catalogue import Catalogue, MediaItem, Stop, parse_catalogue
from app.coordinator.virgil.exceptions import (
    CatalogueInvalid,
    RobotOffline,
    UnknownMedia,
    UnknownStop,
    VirgilError,
)
from app.coordinator.virgil.obstacles import ObstacleReading, obstacle_panel
from app.coordinator.virgil.session import GuideSession, Mode, Screen, SessionEvent

__all__ = [
    "Catalogue",
    "CatalogueInvalid",
    "GuideSession",
    "MediaItem",
    "Mode",
    "ObstacleReading",
    "RobotOffline",
    "Screen",
    "SessionEvent",
    "Stop",
    "UnknownMedia",
    "UnknownStop",
    "VirgilError",
    "obstacle_panel",
    "parse_catalogue",
]
