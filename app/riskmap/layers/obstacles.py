"""Obstacles O [m] (thesis §3.2.3): building heights from OSM tags and the maximum obstacle height per cell.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from shapely.geometry.base import BaseGeometry

from app.riskmap.exceptions import LayerShapeError
from app.riskmap.geometry import MapGeometry
from app.riskmap.layers.rasterise import _as_polygon_array, polygon_cell_overlaps

__all__ = ["building_height_from_tags", "obstacle_layer"]


FloatArray = NDArray[np.float64]


_NUM = re.compile(r"^\s*([-+]?\d+(?:[.,]\d+)?)\s*(m|meters?|metres?|ft|feet|')?\s*$", re.IGNORECASE)


def _parse_number(text: Any) -> tuple[float, str] | None:
    if text is None:
        return None
    if isinstance(text, int | float) and not isinstance(text, bool):
        return (float(text), "") if math.isfinite(float(text)) else None
    m = _NUM.match(str(text))
    if not m:
        return None
    return float(m.group(1).replace(",", ".")), (m.group(2) or "").lower()


def building_height_from_tags(
    tags: Mapping[str, Any], *, storey_height_m: float = 3.0, default_height_m: float = 10.0
) -> tuple[float, str]:
    """Height of an OSM building [m] and where it came from (§3.2.3).

    ``height`` (``"12.13 m"``, ``"12,5"``, ``"40 ft"``) if it parses to a positive value, else
    ``building:levels`` (+ ``roof:levels``) x ``storey_height_m``, else ``default_height_m``.

    Returns
    -------
    (height_m, source) with source in ``{"height", "levels", "default"}``.

    Examples
    --------
    >>> building_height_from_tags({"height": "12.13 m"})
    (12.13, 'height')
    >>> building_height_from_tags({"building:levels": "3.5"})
    (10.5, 'levels')
    >>> building_height_from_tags({})
    (10.0, 'default')
    """
    h = _parse_number(tags.get("height"))
    if h is not None and h[0] > 0:
        value, unit = h
        if unit in ("ft", "feet", "'"):
            value *= 0.3048
        return float(value), "height"
    lv = _parse_number(tags.get("building:levels"))
    if lv is not None and lv[0] > 0 and lv[1] == "":
        roof = _parse_number(tags.get("roof:levels"))
        roof_levels = roof[0] if roof is not None and roof[0] > 0 and roof[1] == "" else 0.0
        return float((lv[0] + roof_levels) * storey_height_m), "levels"
    return float(default_height_m), "default"


def obstacle_layer(
    geometry: MapGeometry,
    polygons_enu: Sequence[BaseGeometry],
    heights_m: ArrayLike,
    *,
    min_overlap_fraction: float = 0.0,
) -> FloatArray:
    """Obstacles layer ``O`` [m]: the maximum height of the obstacles touching each cell (§3.2.3).

    A cell takes an obstacle's height as soon as their overlap exceeds ``min_overlap_fraction`` of
    the cell (0: any positive overlap, the conservative choice for the merging rule ``O >= h``).

    Examples
    --------
    >>> import shapely
    >>> g = MapGeometry(rows=1, cols=2, cell_size_m=10.0, anchor_lat_deg=0.0, anchor_lon_deg=0.0)
    >>> obstacle_layer(g, [shapely.box(-10, -5, 1, 5), shapely.box(-3, -1, -2, 1)], [6.0, 20.0]).tolist()
    [[20.0, 6.0]]
    """
    h = np.asarray(heights_m, dtype=np.float64).reshape(-1)
    polys = _as_polygon_array(polygons_enu, "polygons")
    if h.size != polys.size:
        raise LayerShapeError("heights_m", f"has {h.size} values for {polys.size} polygons")
    if h.size and not (np.all(np.isfinite(h)) and np.all(h >= 0)):
        raise LayerShapeError("heights_m", "must be finite and >= 0")
    out = np.zeros(geometry.shape, dtype=np.float64)
    if polys.size == 0:
        return out
    ov = polygon_cell_overlaps(geometry, polys)
    sel = ov.area_m2 > min_overlap_fraction * geometry.cell_area_m2
    np.maximum.at(out.reshape(-1), ov.flat(geometry)[sel], h[ov.poly_index[sel]])
    return out
