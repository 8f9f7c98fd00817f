"""The numpydoc examples of the physics modules run and hold."""

from __future__ import annotations

import doctest
import importlib

import pytest


@pytest.mark.parametrize("name", ["aircraft", "descent", "kernels", "correlate", "assessment"])
def test_docstring_examples(name):
    module = importlib.import_module(f"app.riskmap.{name}")
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0
    assert result.failed == 0
