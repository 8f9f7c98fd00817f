"""The runnable examples in the on-board modules' docstrings (degenerate cases included) stay true."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["navigation", "recovery", "lights", "docking", "velocity_manager", "waypoints"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str) -> None:
    module = importlib.import_module(f"agents.ground_robot.{name}")
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0
    assert result.failed == 0
