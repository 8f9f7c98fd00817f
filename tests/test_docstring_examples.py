"""Every runnable example in the docstrings of the project's modules stays true (degenerate cases included).

The modules are found by walking the packages, so a new module's examples are checked without a list to
keep up to date; a module without examples is simply not a test case.
"""

from __future__ import annotations

import doctest
import importlib
import pkgutil
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("protocol", "agents", "app", "sim", "workers", "cloudnav")


def _modules_with_examples() -> list[str]:
    names = []
    for pkg in PACKAGES:
        for info in pkgutil.walk_packages([str(REPO / pkg)], prefix=f"{pkg}."):
            path = REPO / (info.name.replace(".", "/") + ("/__init__.py" if info.ispkg else ".py"))
            if path.is_file() and ">>> " in path.read_text(encoding="utf-8"):
                names.append(info.name)
    return sorted(names)


MODULES = _modules_with_examples()


def test_examples_were_found() -> None:
    assert len(MODULES) > 40, MODULES  # the walk works (a broken walk would pass every case vacuously)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str) -> None:
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
