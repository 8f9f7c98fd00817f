"""The five layers together (:class:`Layers`, validated against their ranges), the content hash of a map
(:func:`map_version_id`) and the differential map of (4.10) (:func:`differential_map`).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.riskmap.exceptions import LayerShapeError
from app.riskmap.geometry import MapGeometry

__all__ = ["Layers", "differential_map", "map_version_id"]


FloatArray = NDArray[np.float64]


_RANGES: dict[str, tuple[float, float]] = {
    "population_density_ppl_per_m2": (0.0, math.inf),
    "obstacle_height_m": (0.0, math.inf),
    "sheltering": (0.0, 10.0),
    "coverage": (0.0, 10.0),
}


@dataclass(frozen=True)
class Layers:
    """The five layers of §3.2 on one geometry (arrays of shape ``geometry.shape``).

    ``no_fly`` holds 0 (allowed) or -1 (forbidden), (3.1). ``altitude_agl_m`` is the flight altitude
    the no-fly and coverage layers were built for. ``sources`` documents where each layer came from.
    """

    geometry: MapGeometry
    population_density_ppl_per_m2: FloatArray
    obstacle_height_m: FloatArray
    sheltering: FloatArray
    no_fly: FloatArray
    coverage: FloatArray
    altitude_agl_m: float = 50.0
    sources: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in (*_RANGES, "no_fly"):
            a = np.asarray(getattr(self, name))
            if a.shape != self.geometry.shape:
                raise LayerShapeError(name, f"shape {a.shape} != map shape {self.geometry.shape}")
            if not np.all(np.isfinite(a)):
                raise LayerShapeError(name, "holds non-finite values")
            if name == "no_fly":
                if not np.all((a == 0) | (a == -1)):
                    raise LayerShapeError(name, "must hold only 0 and -1")
            else:
                lo, hi = _RANGES[name]
                if a.size and (a.min() < lo or a.max() > hi):
                    raise LayerShapeError(name, f"values must lie in [{lo}, {hi}]")

    def arrays(self) -> dict[str, FloatArray]:
        """The five layers by name (the names used for GeoTIFF bands and statistics)."""
        return {
            "population_density_ppl_per_m2": self.population_density_ppl_per_m2,
            "obstacle_height_m": self.obstacle_height_m,
            "sheltering": self.sheltering,
            "no_fly": self.no_fly,
            "coverage": self.coverage,
        }

    def content_id(self, params: Mapping[str, Any] | None = None) -> str:
        """:func:`map_version_id` of the five layers, the geometry, the altitude and ``params``.

        Computable before the assessment: a deterministic cache key for a risk-map job.
        """
        return map_version_id(
            self.arrays(),
            {
                "geometry": self.geometry.to_dict(),
                "altitude_agl_m": self.altitude_agl_m,
                "params": dict(params or {}),
            },
        )

    def as_risk_layers(self) -> Any:
        """The same arrays as :class:`app.riskmap.assessment.RiskLayers` (the assessment's input)."""
        from app.riskmap.assessment import RiskLayers

        return RiskLayers(
            population_per_m2=self.population_density_ppl_per_m2,
            obstacle_height_m=self.obstacle_height_m,
            sheltering=self.sheltering,
            no_fly=self.no_fly,
            coverage=self.coverage,
            cell_size_m=float(self.geometry.cell_size_m),
        )

    def with_population(self, population_density_ppl_per_m2: FloatArray, source: str = "") -> Layers:
        """A copy with a replaced population layer (the dynamic map of §2.2.2)."""
        src = dict(self.sources)
        if source:
            src["population_density_ppl_per_m2"] = source
        return Layers(
            self.geometry,
            population_density_ppl_per_m2,
            self.obstacle_height_m,
            self.sheltering,
            self.no_fly,
            self.coverage,
            self.altitude_agl_m,
            src,
        )


def map_version_id(arrays: Mapping[str, ArrayLike], params: Mapping[str, Any] | None = None) -> str:
    """Content hash (SHA-256 hex, 16 chars) of named arrays plus JSON-able parameters.

    Identical inputs and parameters give the same id; any changed value, name, shape or dtype gives
    another, so a planner knows which map version it used.

    Examples
    --------
    >>> a = map_version_id({"x": np.zeros(3)}, {"h": 50}); a == map_version_id({"x": np.zeros(3)}, {"h": 50})
    True
    >>> a == map_version_id({"x": np.zeros(3)}, {"h": 60})
    False
    """
    h = hashlib.sha256()
    h.update(json.dumps(params or {}, sort_keys=True, default=str).encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(np.asarray(arrays[name]))
        h.update(f"|{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def differential_map(previous_risk: ArrayLike, current_risk: ArrayLike) -> NDArray[np.uint8]:
    """Differential map (4.10): 1 where the risk cost increased from ``k-1`` to ``k``, else 0.

    The risk cost ``r_c`` is increasing in the risk (4.4) and maximal (1) on forbidden cells (-1 in
    the risk map), so ``Δr_c > 0`` (4.11) iff the cell became forbidden, or stayed allowed with a
    higher risk. NaNs compare as no change.

    Examples
    --------
    >>> differential_map([[1e-7, 1e-7, -1.0, 2e-7]], [[2e-7, -1.0, 1e-7, 2e-7]]).tolist()
    [[1, 1, 0, 0]]
    """
    prev = np.asarray(previous_risk, dtype=np.float64)
    cur = np.asarray(current_risk, dtype=np.float64)
    if prev.shape != cur.shape:
        raise LayerShapeError("current_risk", f"shape {cur.shape} != previous shape {prev.shape}")
    cost_prev = np.where(prev < 0, np.inf, prev)
    cost_cur = np.where(cur < 0, np.inf, cur)
    with np.errstate(invalid="ignore"):
        inc = cost_cur > cost_prev
    return inc.astype(np.uint8)  # (4.10)
