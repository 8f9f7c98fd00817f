"""Typed errors of the UAS agent's autopilot client (``agents.uav.autopilot``).

Every failure a caller is expected to handle has its own class; all derive from
:class:`AutopilotError` so an agent loop can catch the family at once.
"""

from __future__ import annotations

__all__ = [
    "AutopilotError",
    "AutopilotTimeout",
    "CommandRejected",
    "CommandTimeout",
    "MissionError",
    "MissionRejected",
    "MissionTimeout",
    "NotConnected",
]


class AutopilotError(Exception):
    """Base class of every error raised by :class:`agents.uav.autopilot.Autopilot`."""


class AutopilotTimeout(AutopilotError):
    """No autopilot heartbeat arrived within the connect timeout.

    Parameters
    ----------
    url : str
        The pymavlink connection string that was listened on.
    timeout_s : float
        How long the client waited, in seconds.
    """

    def __init__(self, url: str, timeout_s: float) -> None:
        super().__init__(f"no autopilot heartbeat on {url!r} within {timeout_s:.1f} s")
        self.url = url
        self.timeout_s = timeout_s


class NotConnected(AutopilotError):
    """The client is not connected (``connect()`` not called yet, failed, or ``close()`` was called)."""


class CommandRejected(AutopilotError):
    """The autopilot answered a COMMAND_LONG with a result other than MAV_RESULT_ACCEPTED.

    Parameters
    ----------
    command : int
        MAV_CMD id of the rejected command.
    result_name : str
        Name of the MAV_RESULT, e.g. ``"MAV_RESULT_DENIED"``.
    """

    def __init__(self, command: int, result_name: str) -> None:
        super().__init__(f"command {_command_name(command)} rejected: {result_name}")
        self.command = command
        self.result_name = result_name


class CommandTimeout(AutopilotError):
    """No COMMAND_ACK for a command arrived within its timeout (after retransmissions).

    Parameters
    ----------
    command : int
        MAV_CMD id of the unanswered command.
    timeout_s : float
        The total time waited, in seconds.
    """

    def __init__(self, command: int, timeout_s: float) -> None:
        super().__init__(f"no COMMAND_ACK for {_command_name(command)} within {timeout_s:.1f} s")
        self.command = command
        self.timeout_s = timeout_s


class MissionError(AutopilotError):
    """Base class of the failures of a mission-protocol transaction (``agents.uav.mission``)."""


class MissionRejected(MissionError):
    """The autopilot ended a mission transaction with a MISSION_ACK other than MAV_MISSION_ACCEPTED.

    Parameters
    ----------
    operation : str
        The transaction: ``"upload"``, ``"download"`` or ``"clear"``.
    result_name : str
        Name of the MAV_MISSION_RESULT, e.g. ``"MAV_MISSION_NO_SPACE"``.

    >>> str(MissionRejected("upload", "MAV_MISSION_NO_SPACE"))
    'mission upload rejected by the autopilot: MAV_MISSION_NO_SPACE'
    """

    def __init__(self, operation: str, result_name: str) -> None:
        super().__init__(f"mission {operation} rejected by the autopilot: {result_name}")
        self.operation = operation
        self.result_name = result_name


class MissionTimeout(MissionError):
    """A mission transaction got no answer in time (after its retries) and was abandoned.

    Parameters
    ----------
    operation : str
        The transaction: ``"upload"``, ``"download"``, ``"clear"`` or ``"set_current"``.
    stage : str
        What was awaited, e.g. ``"MISSION_REQUEST for item 3"``.
    timeout_s : float
        The time waited, in seconds (the per-item wait times the retries, or the total budget).

    >>> str(MissionTimeout("upload", "MISSION_ACK", 2.5))
    'mission upload timed out waiting for MISSION_ACK (2.5 s)'
    """

    def __init__(self, operation: str, stage: str, timeout_s: float) -> None:
        super().__init__(f"mission {operation} timed out waiting for {stage} ({timeout_s:.1f} s)")
        self.operation = operation
        self.stage = stage
        self.timeout_s = timeout_s


def _command_name(command: int) -> str:
    """Readable name of a MAV_CMD id (``"MAV_CMD_NAV_TAKEOFF (22)"``), the bare id when unknown."""
    try:
        from pymavlink.dialects.v20 import common

        entry = common.enums["MAV_CMD"].get(command)
    except Exception:  # pragma: no cover - pymavlink missing or broken: the id alone is still useful
        entry = None
    return f"{entry.name} ({command})" if entry is not None else str(command)
