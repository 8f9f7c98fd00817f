"""The planner registry (app.navigation.registry): parameter validation and registration.
"""

from __future__ import annotations

import importlib
import inspect
import math

import pytest

from app.navigation.exceptions import InvalidParameter
from app.navigation.registry import ParamSpec, PlannerRegistry, default_registry


def test_param_spec_validation() -> None:
    reg = PlannerRegistry()
    reg.register("p", lambda prm, rng: None, (ParamSpec("n", int, 3, 1, 10), ParamSpec("f", bool, False)))  # type: ignore[arg-type,return-value]
    assert reg.validate("p", {}) == {"n": 3, "f": False}
    for bad in ({"n": 0}, {"n": 11}, {"n": 2.5}, {"n": True}, {"f": 1}, {"g": 1}):
        with pytest.raises(InvalidParameter):
            reg.validate("p", bad)
    with pytest.raises(InvalidParameter):
        reg.register("p", lambda prm, rng: None)  # type: ignore[arg-type,return-value]
    assert math.isfinite(reg.validate("p", {"n": 10})["n"])  # type: ignore[arg-type]


def test_repair_is_a_registered_capability() -> None:
    reg = default_registry()
    assert {n: reg.info(n).repair for n in reg.names()} == {
        "astar": "borderland", "rastar": "borderland", "riskastar": "borderland",
        "riskrrtx": "online", "dynamic_rrtstar": "online", "rrtstar_ompl": None,
    }
    own = PlannerRegistry()
    with pytest.raises(InvalidParameter) as e:
        own.register("q", lambda prm, rng: None, repair="teleport")  # type: ignore[arg-type,return-value]
    assert e.value.name == "repair"
    own.register("q", lambda prm, rng: None)  # type: ignore[arg-type,return-value]
    assert own.info("q").repair is None


def test_the_planner_modules_do_not_know_the_registry() -> None:
    """The registry imports the planner modules and registers them; never the reverse (no cycle)."""
    for name in ("app.navigation.baselines.grid", "app.navigation.riskastar", "app.navigation.rrt_planners"):
        code_after_docstring = inspect.getsource(importlib.import_module(name)).split('"""', 2)[-1]
        assert "registry" not in code_after_docstring, name
