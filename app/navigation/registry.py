"""Planner registry: name -> factory, with parameter validation (CONVENTIONS §3).

No module-level mutable state: :func:`default_registry` builds a fresh :class:`PlannerRegistry` each call
(cache it in the caller if you like). It registers the grid planners of this package, then asks every
module of :data:`PLUGIN_MODULES` that exists to add its own: such a module defines
``register_planners(registry: PlannerRegistry) -> None``. The riskRRT^X / OMPL planners join through
``app/navigation/rrt_planners.py`` this way, without editing this file.

Examples
--------
>>> reg = default_registry()
>>> "riskastar" in reg.names()
True
>>> reg.make("riskastar", k=0.5).params["k"]
0.5
>>> reg.make("riskastar", k=-1.0)
Traceback (most recent call last):
...
app.navigation.exceptions.InvalidParameter: invalid parameter 'k': must be >= 0.0, got -1.0
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.navigation.contract import ParamValue, Planner
from app.navigation.exceptions import InvalidParameter, UnknownPlanner

__all__ = [
    "PLUGIN_MODULES",
    "ParamSpec",
    "PlannerFactory",
    "PlannerInfo",
    "PlannerRegistry",
    "default_registry",
]

#: modules that may add planners (they need not exist)
PLUGIN_MODULES: tuple[str, ...] = ("app.navigation.rrt_planners",)

#: factory(validated params, rng) -> Planner. ``rng`` is None for deterministic planners.
PlannerFactory = Callable[[dict[str, ParamValue], np.random.Generator | None], Planner]


@dataclass(frozen=True)
class ParamSpec:
    """One planner parameter: type, default, inclusive range or choices."""

    name: str
    kind: type
    default: ParamValue
    low: float | None = None
    high: float | None = None
    choices: tuple[ParamValue, ...] | None = None
    doc: str = ""

    def validate(self, value: Any) -> ParamValue:
        """Return the value coerced to ``kind`` or raise :class:`InvalidParameter` naming it."""
        if value is None and self.default is None:
            return None
        if self.kind is bool:
            if not isinstance(value, bool | np.bool_):
                raise InvalidParameter(self.name, f"must be a bool, got {value!r}")
            return bool(value)
        if self.kind in (int, float):
            if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
                raise InvalidParameter(self.name, f"must be a number, got {value!r}")
            if self.kind is int and float(value) != int(value):
                raise InvalidParameter(self.name, f"must be an integer, got {value!r}")
            v: float | int = int(value) if self.kind is int else float(value)
            if not math.isfinite(float(v)):
                raise InvalidParameter(self.name, f"must be finite, got {value!r}")
            if self.low is not None and v < self.low:
                raise InvalidParameter(self.name, f"must be >= {self.low}, got {v}")
            if self.high is not None and v > self.high:
                raise InvalidParameter(self.name, f"must be <= {self.high}, got {v}")
            return v
        if self.kind is str and not isinstance(value, str):
            raise InvalidParameter(self.name, f"must be a string, got {value!r}")
        if self.choices is not None and value not in self.choices:
            raise InvalidParameter(self.name, f"must be one of {self.choices}, got {value!r}")
        return value  # type: ignore[no-any-return]


@dataclass(frozen=True)
class PlannerInfo:
    """A registered planner: its factory, parameters and whether it is randomised."""

    name: str
    factory: PlannerFactory
    params: tuple[ParamSpec, ...]
    randomised: bool = False
    doc: str = ""
    quick_params: Mapping[str, ParamValue] = field(default_factory=dict)


@dataclass
class PlannerRegistry:
    """Named planners. ``make(name, rng=None, **params)`` validates and builds one."""

    _planners: dict[str, PlannerInfo] = field(default_factory=dict)

    def register(
        self,
        name: str,
        factory: PlannerFactory,
        params: tuple[ParamSpec, ...] = (),
        *,
        randomised: bool = False,
        doc: str = "",
        quick_params: Mapping[str, ParamValue] | None = None,
    ) -> None:
        """Add a planner; a second registration under the same name raises :class:`InvalidParameter`.

        ``quick_params`` are the settings the conformance test uses on its small maps (e.g. fewer
        samples); they are validated here.
        """
        if not name or name in self._planners:
            raise InvalidParameter("planner", f"name {name!r} empty or already registered")
        info = PlannerInfo(name, factory, tuple(params), randomised, doc, dict(quick_params or {}))
        self._planners[name] = info
        self.validate(name, info.quick_params)

    def names(self) -> tuple[str, ...]:
        """Registered names, sorted."""
        return tuple(sorted(self._planners))

    def info(self, name: str) -> PlannerInfo:
        """The :class:`PlannerInfo` of ``name`` or :class:`UnknownPlanner`."""
        try:
            return self._planners[name]
        except KeyError:
            raise UnknownPlanner(name, self.names()) from None

    def validate(self, name: str, params: Mapping[str, Any]) -> dict[str, ParamValue]:
        """Defaults filled, every value checked; unknown parameter names raise :class:`InvalidParameter`."""
        info = self.info(name)
        specs = {s.name: s for s in info.params}
        unknown = sorted(set(params) - set(specs))
        if unknown:
            raise InvalidParameter(unknown[0], f"not a parameter of {name!r} (known: {', '.join(specs)})")
        out: dict[str, ParamValue] = {}
        for s in info.params:
            out[s.name] = s.validate(params[s.name]) if s.name in params else s.default
        return out

    def make(self, name: str, rng: np.random.Generator | None = None, **params: Any) -> Planner:
        """Build planner ``name``; randomised planners need ``rng``."""
        info = self.info(name)
        valid = self.validate(name, params)
        if info.randomised and rng is None:
            raise InvalidParameter("rng", f"planner {name!r} is randomised: pass rng=np.random.Generator")
        return info.factory(valid, rng)


def default_registry() -> PlannerRegistry:
    """A fresh registry with the grid planners and every available plugin module's planners."""
    from app.navigation.baselines.grid import register_planners as reg_grid

    reg = PlannerRegistry()
    reg_grid(reg)
    for mod_name in PLUGIN_MODULES:
        try:
            mod = importlib.import_module(mod_name)
        except ModuleNotFoundError as e:
            if e.name == mod_name:
                continue
            raise
        mod.register_planners(reg)
    return reg
