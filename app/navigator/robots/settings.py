"""The robot navigator's settings are the ``robots`` group of the one cloud settings object:
:class:`app.settings.RobotNavSettings` (``settings.robots``). This name stays importable from here."""

from __future__ import annotations

from app.settings import RobotNavSettings

__all__ = ["RobotNavSettings"]
