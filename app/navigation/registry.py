"""Planner registry: name -> factory, with parameter validation and capabilities (CONVENTIONS §3).

No module-level mutable state: :func:`default_registry` builds a fresh :class:`PlannerRegistry` each call
(cache it in the caller if you like). It imports the planner modules and registers every planner here,
explicitly; the planner modules do not know the registry. What a planner can do beyond planning is a
property of its registration: :attr:`PlannerInfo.repair` says whether and how its plans are repaired on
a new map version (``"borderland"``: the kept 8-connected cell path is repaired by Borderland, §4.3.2;
``"online"``: the kept tree is repaired by the online phase, Alg. 8 / [62]; ``None``: not repairable).

Examples
--------
>>> reg = default_registry()
>>> "riskastar" in reg.names()
True
>>> reg.make("riskastar", k=0.5).params["k"]
0.5
>>> reg.info("riskastar").repair, reg.info("riskrrtx").repair, reg.info("rrtstar_ompl").repair
('borderland', 'online', None)
>>> reg.make("riskastar", k=-1.0)
Traceback (most recent call last):
...
app.navigation.exceptions.InvalidParameter: invalid parameter 'k': must be >= 0.0, got -1.0
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

import numpy as np

from app.navigation.contract import ParamValue, Planner
from app.navigation.exceptions import InvalidParameter, UnknownPlanner
from app.navigation.grid import EdgeWeights
from app.navigation.riskastar import RISKASTAR, GridPlanner
from app.navigation.rrt_planners import OBJECTIVES, SamplingPlanner

__all__ = [
    "ParamSpec",
    "PlannerFactory",
    "PlannerInfo",
    "PlannerRegistry",
    "RepairKind",
    "default_registry",
]

#: How a planner's plans are repaired on a new map version (module docstring).
RepairKind = Literal["borderland", "online"]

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
    """A registered planner: its factory, parameters and capabilities.

    ``randomised``: results depend on the ``rng`` given to the factory. ``repair``: how its plans are
    repaired (:data:`RepairKind`, module docstring), ``None`` if they are not.
    """

    name: str
    factory: PlannerFactory
    params: tuple[ParamSpec, ...]
    randomised: bool = False
    doc: str = ""
    quick_params: Mapping[str, ParamValue] = field(default_factory=dict)
    repair: RepairKind | None = None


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
        repair: RepairKind | None = None,
    ) -> None:
        """Add a planner; a second registration under the same name raises :class:`InvalidParameter`.

        ``quick_params`` are the settings the conformance test uses on its small maps (e.g. fewer
        samples); they are validated here. ``repair`` is :attr:`PlannerInfo.repair`.
        """
        if not name or name in self._planners:
            raise InvalidParameter("planner", f"name {name!r} empty or already registered")
        if repair is not None and repair not in get_args(RepairKind):
            raise InvalidParameter("repair", f"must be one of {get_args(RepairKind)} or None, got {repair!r}")
        info = PlannerInfo(name, factory, tuple(params), randomised, doc, dict(quick_params or {}), repair)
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
    """A fresh registry with every CloudNav planner: the grid planners, then the sampling planners."""
    reg = PlannerRegistry()
    _register_grid_planners(reg)
    _register_sampling_planners(reg)
    return reg


def _register_grid_planners(registry: PlannerRegistry) -> None:
    """riskA* (Alg. 1) and the baselines A* and RA* of Tables 4.2-4.3, each with a ``post_optimisation``
    flag; their kept cell path is repaired by Borderland."""
    po = ParamSpec("post_optimisation", bool, True, doc="apply Alg. 2 line-of-sight shortcuts")

    def make_riskastar(p: dict[str, ParamValue], rng: np.random.Generator | None) -> GridPlanner:
        k = float(p["k"] or 0.0)
        return GridPlanner("riskastar", RISKASTAR, k, bool(p["post_optimisation"]), dict(p))

    def make_astar(p: dict[str, ParamValue], rng: np.random.Generator | None) -> GridPlanner:
        return GridPlanner("astar", EdgeWeights(0.0, 1.0, 0.0), 1.0, bool(p["post_optimisation"]), dict(p))

    def make_rastar(p: dict[str, ParamValue], rng: np.random.Generator | None) -> GridPlanner:
        w = EdgeWeights(0.0, 1.0, float(p["w_risk"] or 0.0))
        return GridPlanner("rastar", w, 1.0, bool(p["post_optimisation"]), dict(p))

    registry.register(
        "riskastar", make_riskastar,
        (ParamSpec("k", float, 0.75, 0.0, 10.0, doc="heuristic weight of (4.3)"), po),
        doc="riskA* (Alg. 1) on the trapezoidal risk cost (4.7)", repair="borderland",
    )
    registry.register("astar", make_astar, (po,), doc="A* on length", repair="borderland")
    registry.register(
        "rastar", make_rastar,
        (ParamSpec("w_risk", float, 1.0, 0.0, 1e6, doc="weight of the additive risk term"), po),
        doc="RA* [74]: length + additive risk term", repair="borderland",
    )


def _register_sampling_planners(registry: PlannerRegistry) -> None:
    """riskRRT^X (Algs. 4-8), dynamic RRT* [62] and OMPL's RRT* (randomised: they need ``rng``).

    The trees of riskRRT^X and dynamic RRT* are repaired online; OMPL's RRT* keeps nothing to repair.
    """
    obj = ParamSpec("objective", str, "risk_cost", choices=OBJECTIVES,
                    doc="field integrated over time (4.16): r_c of §4.3.1 or the risk per hour")
    rng_ = ParamSpec("max_range_m", float, 30.0, 1e-3, 1e6, doc="planner range δ (Table 4.6: 30 m)")
    ball = ParamSpec("ball_radius_m", float, 30.0, 1e-3, 1e6, doc="neighbourhood radius r_ball")
    ns = ParamSpec("n_samples", int, 10000, 1, 10**7, doc="offline samples (Table 4.6: 10,000)")

    def make(kind: str) -> PlannerFactory:
        def factory(p: dict[str, ParamValue], rng: np.random.Generator | None) -> SamplingPlanner:
            if rng is None:  # pragma: no cover - the registry refuses this first
                raise InvalidParameter("rng", "randomised planner needs rng")
            return SamplingPlanner(kind, kind, rng, dict(p))

        return factory

    registry.register(
        "riskrrtx", make("riskrrtx"),
        (ns, rng_, ball, ParamSpec("epsilon_casualties", float, 0.0, 0.0, 1e6,
                                   doc="ε of the rewiring cascade, objective units"), obj),
        randomised=True, doc="riskRRT^X (Algs. 4-8): goal-rooted tree, invalid set, ε-consistent cascade",
        repair="online",
    )
    registry.register(
        "dynamic_rrtstar", make("dynamic_rrtstar"),
        (ns, rng_, ball, ParamSpec("regrow_samples", int, 4000, 0, 10**7, doc="samples after a prune"), obj),
        randomised=True, doc="dynamic RRT* [62]: prune invalid branches and regrow", repair="online",
    )
    registry.register(
        "rrtstar_ompl", make("rrtstar_ompl"),
        (ParamSpec("n_iterations", int, 10000, 1, 10**8, doc="RRT* iterations"), rng_, obj,
         ParamSpec("isolate", bool, False, doc="solve in a spawn subprocess (seeded, killable)")),
        randomised=True, doc="RRT* of OMPL 2.0.1 with the risk objective as motionCost",
    )
