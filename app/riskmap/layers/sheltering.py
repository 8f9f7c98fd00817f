"""Sheltering S in [0, 10] (thesis §3.2.4, Table 3.1): OSM tags to Table 3.1 values and the layer.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from shapely.geometry.base import BaseGeometry

from app.riskmap.exceptions import LayerShapeError
from app.riskmap.geometry import MapGeometry
from app.riskmap.layers.rasterise import _as_polygon_array, polygon_cell_overlaps

__all__ = ["SHELTERING_BY_TAG", "building_sheltering_value", "sheltering_layer", "sheltering_value_for_tags"]


FloatArray = NDArray[np.float64]


#: OSM tag -> Table 3.1 sheltering value. 0 "no obstacles", 2.5 "sparse trees", 5 "vehicles and low
#: buildings", 7.5 "high buildings", 10 "industrial buildings". Open ground (grass, pitches, water,
#: bare rock) -> 0; parks, gardens, scrub, single trees and tree rows -> 2.5; woods/forest (dense
#: canopy) and built-up land use (streets with parked vehicles, low structures) -> 5.
SHELTERING_BY_TAG: Mapping[tuple[str, str], float] = MappingProxyType(
    {
        ("landuse", "grass"): 0.0,
        ("landuse", "meadow"): 0.0,
        ("landuse", "farmland"): 0.0,
        ("landuse", "railway"): 0.0,
        ("landuse", "basin"): 0.0,
        ("landuse", "reservoir"): 0.0,
        ("landuse", "brownfield"): 0.0,
        ("landuse", "construction"): 2.5,
        ("leisure", "pitch"): 0.0,
        ("leisure", "playground"): 2.5,
        ("leisure", "park"): 2.5,
        ("leisure", "garden"): 2.5,
        ("leisure", "track"): 0.0,
        ("leisure", "stadium"): 0.0,
        ("natural", "water"): 0.0,
        ("natural", "bay"): 0.0,
        ("natural", "wetland"): 0.0,
        ("natural", "bare_rock"): 0.0,
        ("natural", "scree"): 0.0,
        ("natural", "beach"): 0.0,
        ("natural", "sand"): 0.0,
        ("natural", "heath"): 0.0,
        ("natural", "grassland"): 0.0,
        ("natural", "scrub"): 2.5,
        ("natural", "tree"): 2.5,
        ("natural", "tree_row"): 2.5,
        ("natural", "wood"): 5.0,
        ("landuse", "forest"): 5.0,
        ("landuse", "residential"): 5.0,
        ("landuse", "commercial"): 5.0,
        ("landuse", "retail"): 5.0,
        ("landuse", "civil"): 5.0,
        ("landuse", "industrial"): 5.0,
    }
)


_INDUSTRIAL_BUILDINGS = frozenset({"industrial", "warehouse", "manufacture", "factory", "hangar"})


def sheltering_value_for_tags(tags: Mapping[str, Any]) -> float | None:
    """Table 3.1 value of a land-cover feature from its OSM tags, or None if unmapped.

    Examples
    --------
    >>> sheltering_value_for_tags({"leisure": "park"}), sheltering_value_for_tags({"amenity": "x"})
    (2.5, None)
    """
    for key in ("natural", "leisure", "landuse"):
        v = tags.get(key)
        if v is not None and (key, str(v)) in SHELTERING_BY_TAG:
            return SHELTERING_BY_TAG[(key, str(v))]
    return None


def building_sheltering_value(
    tags: Mapping[str, Any], height_m: float, *, refined: bool = False, low_building_max_m: float = 10.0
) -> float:
    """Sheltering of a building cell: 7.5 (thesis §3.4.1), or by Table 3.1 class when ``refined``.

    Refined: industrial/warehouse -> 10, height < ``low_building_max_m`` -> 5 (low building),
    else 7.5 (high building).

    Examples
    --------
    >>> building_sheltering_value({"building": "yes"}, 6.0), building_sheltering_value({}, 6.0, refined=True)
    (7.5, 5.0)
    """
    if not refined:
        return 7.5
    if str(tags.get("building", "")).lower() in _INDUSTRIAL_BUILDINGS:
        return 10.0
    return 5.0 if height_m < low_building_max_m else 7.5


def sheltering_layer(
    geometry: MapGeometry,
    covers_enu: Sequence[BaseGeometry],
    values: ArrayLike,
    *,
    priorities: ArrayLike | None = None,
    default: float = 2.5,
    min_fraction: float = 0.5,
) -> FloatArray:
    """Sheltering layer ``S`` in [0, 10] (§3.2.4, Table 3.1) by priority painting.

    Every cell starts at ``default`` (2.5, §3.4.1). Covers are grouped by ``priority`` (default:
    each polygon its own group, in order); a group claims a cell when its polygons together cover
    at least ``min_fraction`` of it, the highest-priority claiming group wins, and the cell takes the
    value of that group's polygon with the largest overlap. Pass e.g. land use at priority 0, trees
    at 1, buildings at 2. Thesis default (§3.4.1): buildings at 7.5 over 2.5.

    Examples
    --------
    >>> import shapely
    >>> g = MapGeometry(rows=1, cols=2, cell_size_m=10.0, anchor_lat_deg=0.0, anchor_lon_deg=0.0)
    >>> sheltering_layer(g, [shapely.box(-10, -5, 10, 5), shapely.box(-10, -5, -2, 5)], [0.0, 7.5]).tolist()
    [[7.5, 0.0]]
    >>> two = [shapely.box(-10, -5, -6, 5), shapely.box(-6, -5, -3, 5)]   # 40% + 30% of one cell
    >>> sheltering_layer(g, two, [7.5, 7.5], priorities=[1, 1]).tolist()
    [[7.5, 2.5]]
    """
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    polys = _as_polygon_array(covers_enu, "covers")
    if v.size != polys.size:
        raise LayerShapeError("values", f"has {v.size} values for {polys.size} polygons")
    if not (0.0 <= default <= 10.0) or (v.size and not np.all((v >= 0) & (v <= 10))):
        raise LayerShapeError("values", "sheltering values must lie in [0, 10]")
    prio_of = np.arange(v.size, dtype=np.int64) if priorities is None else np.asarray(priorities).reshape(-1)
    if prio_of.size != v.size or (
        prio_of.size and (prio_of.min() < 0 or not np.all(prio_of == np.round(prio_of)))
    ):
        raise LayerShapeError("priorities", "must be one integer >= 0 per cover")
    prio_of = prio_of.astype(np.int64)
    out = np.full(geometry.shape, float(default), dtype=np.float64)
    if polys.size == 0:
        return out
    ov = polygon_cell_overlaps(geometry, polys)
    if ov.area_m2.size == 0:
        return out
    n_prio = int(prio_of.max()) + 1
    key = ov.flat(geometry) * n_prio + prio_of[ov.poly_index]
    ukey, inv = np.unique(key, return_inverse=True)
    group_area = np.bincount(inv, weights=ov.area_m2)
    # the largest-overlap polygon of each (cell, priority) group
    order = np.lexsort((ov.area_m2, inv))
    last = order[np.searchsorted(inv[order], np.arange(ukey.size), side="right") - 1]
    group_value = v[ov.poly_index[last]]
    cell = ukey // n_prio
    prio = ukey % n_prio
    claims = group_area >= min_fraction * geometry.cell_area_m2 * (1 - 1e-9)
    best = np.full(geometry.rows * geometry.cols, -1, dtype=np.int64)
    np.maximum.at(best, cell[claims], prio[claims])
    win = claims & (prio == best[cell])
    out.reshape(-1)[cell[win]] = group_value[win]
    return out
