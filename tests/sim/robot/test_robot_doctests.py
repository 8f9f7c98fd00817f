"""The runnable examples in the sim.robot docstrings (degenerate cases included) stay true."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["base", "maps", "lidar", "people", "social_force", "localisation", "world"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(f"sim.robot.{name}")
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0
    assert result.failed == 0
