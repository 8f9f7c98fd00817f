"""No-fly zones F in {0, -1} (thesis §3.2.5, (3.1)): airspace zones with vertical limits, rasterised at the
flight altitude.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from shapely.geometry.base import BaseGeometry

from app.riskmap.exceptions import MapInputError
from app.riskmap.geometry import MapGeometry
from app.riskmap.layers.rasterise import coverage_fraction

__all__ = ["AirspaceZone", "VerticalLimit", "no_fly_layer"]


FloatArray = NDArray[np.float64]


_FT = 0.3048


@dataclass(frozen=True)
class VerticalLimit:
    """A vertical limit of an airspace zone (ED-269 ``lowerLimit``/``upperLimit``).

    ``value`` in ``unit`` (``"M"`` or ``"FT"``) above ``reference``: ``"AGL"`` (ground),
    ``"AMSL"`` (mean sea level) or ``"WGS84"`` (ellipsoid, treated like AMSL: pass the ground
    elevation in the same datum). ``value = inf`` means unlimited.
    """

    value: float
    reference: Literal["AGL", "AMSL", "WGS84"] = "AGL"
    unit: Literal["M", "FT"] = "M"

    def to_agl_m(self, ground_elevation_m: float = 0.0) -> float:
        """Height of the limit above ground [m], given the ground elevation in the limit's datum."""
        v = self.value * (_FT if self.unit == "FT" else 1.0)
        return v if self.reference == "AGL" else v - ground_elevation_m


@dataclass(frozen=True)
class AirspaceZone:
    """A no-fly / restricted zone: WGS84 (lon, lat) polygon plus vertical limits (§3.2.5).

    ``restriction`` follows ED-269: ``PROHIBITED``, ``REQ_AUTHORISATION``, ``CONDITIONAL``,
    ``NO_RESTRICTION``.
    """

    identifier: str
    polygon_lonlat: BaseGeometry
    lower: VerticalLimit = field(default_factory=lambda: VerticalLimit(0.0))
    upper: VerticalLimit = field(default_factory=lambda: VerticalLimit(math.inf))
    restriction: str = "PROHIBITED"
    name: str = ""

    def is_active(self, altitude_agl_m: float, ground_elevation_m: float = 0.0) -> bool:
        """True when ``lower <= altitude <= upper`` (both converted to metres above ground)."""
        lo = self.lower.to_agl_m(ground_elevation_m)
        hi = self.upper.to_agl_m(ground_elevation_m)
        return lo <= altitude_agl_m <= hi


def no_fly_layer(
    geometry: MapGeometry,
    zones: Sequence[AirspaceZone],
    altitude_agl_m: float,
    *,
    ground_elevation_m: float = 0.0,
    authorised_zone_ids: frozenset[str] = frozenset(),
) -> NDArray[np.float64]:
    """No-fly-zones layer ``F`` in {0, -1} (3.1) at a flight altitude above ground.

    A cell is -1 when it overlaps (any positive area) a zone that is active at ``altitude_agl_m``
    (:meth:`AirspaceZone.is_active`), whose restriction is not ``NO_RESTRICTION`` and whose
    identifier is not in ``authorised_zone_ids``.

    Examples
    --------
    >>> import shapely
    >>> g = MapGeometry(rows=1, cols=1, cell_size_m=10.0, anchor_lat_deg=0.0, anchor_lon_deg=0.0)
    >>> z = AirspaceZone("Z", shapely.box(-1, -1, 1, 1), upper=VerticalLimit(120.0))
    >>> no_fly_layer(g, [z], 50.0).tolist(), no_fly_layer(g, [z], 150.0).tolist()
    ([[-1.0]], [[0.0]])
    """
    if not math.isfinite(altitude_agl_m):
        raise MapInputError("altitude_agl_m", "must be finite")
    out = np.zeros(geometry.shape, dtype=np.float64)
    active = [
        z
        for z in zones
        if z.restriction != "NO_RESTRICTION"
        and z.identifier not in authorised_zone_ids
        and z.is_active(altitude_agl_m, ground_elevation_m)
    ]
    if not active:
        return out
    polys = [geometry.geometry_to_enu(z.polygon_lonlat) for z in active]
    frac = coverage_fraction(geometry, polys)
    out[frac > 0] = -1.0
    return out
