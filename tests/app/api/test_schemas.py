"""The command unions name every command of the wire contract, and nothing else."""

from __future__ import annotations

import typing

from app.api.schemas import fleet
from protocol import RobotCommand, UavCommand


def _names(union) -> set[str]:
    members = typing.get_args(typing.get_args(union)[0])
    return {v for m in members for v in typing.get_args(m.model_fields["name"].annotation)}


def test_the_command_unions_are_the_protocol_commands():
    # the mission transfers (mission_upload, mission_start ...) are the Coordination Manager's, sent when a
    # mission of /api/v1/missions is uploaded: an operator flies a mission through that API, not by hand
    manual = {c.value for c in UavCommand if not c.value.startswith("mission_")}
    assert len(manual) < len(UavCommand)
    assert _names(fleet.UavCommandCreate) == manual
    assert _names(fleet.RobotCommandCreate) == {c.value for c in RobotCommand}
