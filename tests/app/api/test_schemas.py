"""The command unions name every command of the wire contract, and nothing else."""

from __future__ import annotations

import typing

from app.api.schemas import fleet
from protocol import RobotCommand, UavCommand


def _names(union) -> set[str]:
    members = typing.get_args(typing.get_args(union)[0])
    return {v for m in members for v in typing.get_args(m.model_fields["name"].annotation)}


def test_the_command_unions_are_the_protocol_commands():
    assert _names(fleet.UavCommandCreate) == {c.value for c in UavCommand}
    assert _names(fleet.RobotCommandCreate) == {c.value for c in RobotCommand}
