"""The five layers of the risk-based map (thesis §3.2) as arrays on a :class:`MapGeometry`.

Layers (each an array of shape ``geometry.shape``, row 0 = north edge):

* population density ``D`` [people/m2] (§3.2.2): area-weighted resampling of a census polygon grid
  or a raster (:func:`area_weighted_density`, :func:`resample_raster`), or a dasymetric estimate from
  building footprints (:func:`dasymetric_population`), varying by hour (:func:`population_at_hour`);
* obstacles ``O`` [m] (§3.2.3): maximum obstacle height per cell (:func:`obstacle_layer`), heights
  from OSM tags (:func:`building_height_from_tags`);
* sheltering ``S`` in [0, 10] (§3.2.4, Table 3.1): :func:`sheltering_layer`, tag mapping
  :data:`SHELTERING_BY_TAG`;
* no-fly zones ``F`` in {0, -1} (§3.2.5, (3.1)): :func:`no_fly_layer` over :class:`AirspaceZone`
  with vertical limits;
* coverage ``C`` in [0, 10] (§3.2.6): :func:`coverage_from_antennas`, :func:`resample_raster`,
  :func:`update_coverage`.

Plus the differential map of (4.10) (:func:`differential_map`) and a content hash
(:func:`map_version_id`). All pure: arrays and shapely geometries in, arrays out; no file I/O.
Polygons passed to the rasterisers are in the map's local ENU metres (use
``MapGeometry.geometry_to_enu``). Rasterisation computes exact polygon/cell intersection areas:
candidate cells from vectorised bounding-box windows, areas by a numba Sutherland-Hodgman kernel
(or vectorised shapely 2 calls); :func:`polygon_cell_overlaps_reference` is the plain per-cell loop
kept as the test oracle (``bench/riskmap_layers.py`` prints the speed ratios).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal

import numba
import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry.base import BaseGeometry

from app.riskmap.exceptions import InvalidGeometryError, LayerShapeError, MapInputError
from app.riskmap.geometry import MapGeometry

__all__ = [
    "DEFAULT_DAY_PROFILE",
    "SHELTERING_BY_TAG",
    "AirspaceZone",
    "AntennaSite",
    "CellOverlaps",
    "CoverageModel",
    "DasymetricParams",
    "DayProfile",
    "Layers",
    "VerticalLimit",
    "area_weighted_density",
    "building_height_from_tags",
    "building_sheltering_value",
    "building_use",
    "coverage_fraction",
    "coverage_from_antennas",
    "dasymetric_population",
    "differential_map",
    "map_version_id",
    "no_fly_layer",
    "obstacle_layer",
    "polygon_cell_overlaps",
    "polygon_cell_overlaps_reference",
    "population_at_hour",
    "resample_raster",
    "sheltering_layer",
    "sheltering_value_for_tags",
    "update_coverage",
]

FloatArray = NDArray[np.float64]
_CHUNK_PAIRS = 262_144


# ====================================================================== rasterisation core
@dataclass(frozen=True)
class CellOverlaps:
    """Sparse polygon x cell intersection areas: one entry per (polygon, cell) with area > 0."""

    poly_index: NDArray[np.int64]
    row: NDArray[np.int64]
    col: NDArray[np.int64]
    area_m2: FloatArray

    def flat(self, geometry: MapGeometry) -> NDArray[np.int64]:
        """Flat (C-order) cell index ``row * cols + col``."""
        return self.row * geometry.cols + self.col


def _as_polygon_array(polygons: Sequence[BaseGeometry] | NDArray[Any], field_name: str) -> NDArray[Any]:
    arr = np.asarray(polygons, dtype=object).reshape(-1)
    if arr.size == 0:
        return arr
    if not all(isinstance(p, BaseGeometry) for p in arr):
        raise InvalidGeometryError(field_name, "must be shapely geometries")
    types = shapely.get_type_id(arr)
    bad = np.flatnonzero((types != 3) & (types != 6))  # Polygon, MultiPolygon
    if bad.size:
        raise InvalidGeometryError(f"{field_name}[{bad[0]}]", "is not a Polygon or MultiPolygon")
    return arr


def _window(geometry: MapGeometry, bounds: FloatArray) -> tuple[NDArray[np.int64], ...]:
    w, _, _, n = geometry.bounds_enu_m
    cs = geometry.cell_size_m
    c0 = np.floor((bounds[:, 0] - w) / cs).astype(np.int64)
    c1 = np.ceil((bounds[:, 2] - w) / cs).astype(np.int64) - 1
    r0 = np.floor((n - bounds[:, 3]) / cs).astype(np.int64)
    r1 = np.ceil((n - bounds[:, 1]) / cs).astype(np.int64) - 1
    c0 = np.clip(c0, 0, geometry.cols - 1)
    r0 = np.clip(r0, 0, geometry.rows - 1)
    c1 = np.minimum(c1, geometry.cols - 1)
    r1 = np.minimum(r1, geometry.rows - 1)
    return r0, r1, c0, c1


# ---------------------------------------------------------------------- compiled clipping kernel
@numba.njit(cache=False, nogil=True)
def _clip_ring_area(
    xs: FloatArray,
    ys: FloatArray,
    start: int,
    n: int,
    xmin: float,
    ymin: float,
    xmax: float,
    ymax: float,
    ax: FloatArray,
    ay: FloatArray,
    bx: FloatArray,
    by: FloatArray,
) -> float:  # pragma: no cover - compiled
    """|area| of (ring ∩ rectangle) by Sutherland-Hodgman clipping of the ring (any simple ring,
    convex or not: the clipped ring may hold zero-width bridges, its shoelace area is exact)."""
    m = n
    for i in range(n):
        ax[i] = xs[start + i]
        ay[i] = ys[start + i]
    for edge in range(4):
        if m == 0:
            return 0.0
        k = 0
        px = ax[m - 1]
        py = ay[m - 1]
        if edge == 0:
            pin = px >= xmin
        elif edge == 1:
            pin = px <= xmax
        elif edge == 2:
            pin = py >= ymin
        else:
            pin = py <= ymax
        for i in range(m):
            cx = ax[i]
            cy = ay[i]
            if edge == 0:
                cin = cx >= xmin
            elif edge == 1:
                cin = cx <= xmax
            elif edge == 2:
                cin = cy >= ymin
            else:
                cin = cy <= ymax
            if cin != pin:
                if edge <= 1:
                    X = xmin if edge == 0 else xmax
                    t = (X - px) / (cx - px)
                    bx[k] = X
                    by[k] = py + t * (cy - py)
                else:
                    Y = ymin if edge == 2 else ymax
                    t = (Y - py) / (cy - py)
                    bx[k] = px + t * (cx - px)
                    by[k] = Y
                k += 1
            if cin:
                bx[k] = cx
                by[k] = cy
                k += 1
            px = cx
            py = cy
            pin = cin
        for i in range(k):
            ax[i] = bx[i]
            ay[i] = by[i]
        m = k
    if m < 3:
        return 0.0
    acc = 0.0
    for i in range(m):
        j = i + 1 if i + 1 < m else 0
        acc += ax[i] * ay[j] - ax[j] * ay[i]
    return abs(0.5 * acc)


@numba.njit(cache=False, nogil=True)
def _pair_areas(
    xs: FloatArray,
    ys: FloatArray,
    ring_start: NDArray[np.int64],
    ring_len: NDArray[np.int64],
    ring_sign: FloatArray,
    geom_first_ring: NDArray[np.int64],
    geom_end_ring: NDArray[np.int64],
    pair_geom: NDArray[np.int64],
    x0: FloatArray,
    y0: FloatArray,
    cs: float,
    cap: int,
) -> FloatArray:  # pragma: no cover - compiled
    out = np.zeros(pair_geom.size)
    ax = np.empty(cap)
    ay = np.empty(cap)
    bx = np.empty(cap)
    by = np.empty(cap)
    for p in range(pair_geom.size):
        g = pair_geom[p]
        a = 0.0
        for r in range(geom_first_ring[g], geom_end_ring[g]):
            a += ring_sign[r] * _clip_ring_area(
                xs, ys, ring_start[r], ring_len[r], x0[p], y0[p], x0[p] + cs, y0[p] + cs, ax, ay, bx, by
            )
        out[p] = a if a > 0.0 else 0.0
    return out


@dataclass(frozen=True)
class _Rings:
    xs: FloatArray
    ys: FloatArray
    ring_start: NDArray[np.int64]
    ring_len: NDArray[np.int64]
    ring_sign: FloatArray
    geom_first_ring: NDArray[np.int64]
    geom_end_ring: NDArray[np.int64]
    cap: int


def _flatten_rings(polys: NDArray[Any]) -> _Rings:
    """Rings of (Multi)Polygons as flat coordinate arrays; exterior rings +1, holes -1."""
    parts, part_geom = shapely.get_parts(polys, return_index=True)
    rings, ring_part = shapely.get_rings(parts, return_index=True)
    coords, coord_ring = shapely.get_coordinates(rings, return_index=True)
    nr = rings.size
    counts = np.bincount(coord_ring, minlength=nr).astype(np.int64)
    starts = (np.cumsum(counts) - counts).astype(np.int64)
    first_of_part = np.ones(nr, dtype=bool)
    first_of_part[1:] = ring_part[1:] != ring_part[:-1]
    ring_geom = part_geom[ring_part]
    first = np.full(polys.size, 0, dtype=np.int64)
    end = np.full(polys.size, 0, dtype=np.int64)
    if nr:
        gi = np.arange(polys.size)
        first = np.searchsorted(ring_geom, gi, side="left").astype(np.int64)
        end = np.searchsorted(ring_geom, gi, side="right").astype(np.int64)
    ring_len = np.maximum(counts - 1, 0)  # drop the closing vertex
    cap = int(16 * (ring_len.max() + 4)) if nr else 16
    return _Rings(
        np.ascontiguousarray(coords[:, 0], dtype=np.float64),
        np.ascontiguousarray(coords[:, 1], dtype=np.float64),
        starts,
        ring_len.astype(np.int64),
        np.where(first_of_part, 1.0, -1.0),
        first,
        end,
        cap,
    )


def polygon_cell_overlaps(
    geometry: MapGeometry,
    polygons_enu: Sequence[BaseGeometry] | NDArray[Any],
    *,
    method: Literal["compiled", "shapely"] = "compiled",
) -> CellOverlaps:
    """Intersection area of every polygon with every cell it touches (vectorised shapely 2).

    Candidate cells come from each polygon's bounding-box window. ``method="compiled"`` (default)
    clips every polygon ring against each candidate cell with a numba Sutherland-Hodgman kernel;
    ``"shapely"`` gives cells inside the prepared polygon the full cell area and intersects only the
    boundary cells with GEOS. Both are exact (to rounding) for valid polygons.

    Parameters
    ----------
    geometry : MapGeometry
    polygons_enu : sequence of shapely Polygon/MultiPolygon in local ENU metres.

    Returns
    -------
    CellOverlaps

    Examples
    --------
    >>> g = MapGeometry(rows=2, cols=2, cell_size_m=10.0, anchor_lat_deg=0.0, anchor_lon_deg=0.0)
    >>> ov = polygon_cell_overlaps(g, [shapely.box(-5.0, -5.0, 5.0, 5.0)])
    >>> sorted(ov.area_m2.tolist())
    [25.0, 25.0, 25.0, 25.0]
    >>> polygon_cell_overlaps(g, []).area_m2.size   # degenerate: no polygons
    0
    """
    polys = _as_polygon_array(polygons_enu, "polygons")
    empty = CellOverlaps(
        np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.float64)
    )
    if polys.size == 0:
        return empty
    valid = ~shapely.is_empty(polys)
    bounds = np.asarray(shapely.bounds(polys), dtype=np.float64)
    w, s, e, n = geometry.bounds_enu_m
    valid &= (bounds[:, 2] > w) & (bounds[:, 0] < e) & (bounds[:, 3] > s) & (bounds[:, 1] < n)
    idx = np.flatnonzero(valid)
    if idx.size == 0:
        return empty
    r0, r1, c0, c1 = _window(geometry, bounds[idx])
    nr = np.maximum(r1 - r0 + 1, 0)
    nc = np.maximum(c1 - c0 + 1, 0)
    counts = nr * nc
    keep = counts > 0
    idx, r0, c0, nc, counts = idx[keep], r0[keep], c0[keep], nc[keep], counts[keep]
    if method == "shapely":
        shapely.prepare(polys[idx])
    elif method == "compiled":
        rings = _flatten_rings(polys[idx])
    else:
        raise MapInputError("method", f"must be 'compiled' or 'shapely', got {method!r}")
    total = int(counts.sum())
    starts = np.cumsum(counts) - counts
    cs = geometry.cell_size_m
    out_p: list[NDArray[np.int64]] = []
    out_r: list[NDArray[np.int64]] = []
    out_c: list[NDArray[np.int64]] = []
    out_a: list[FloatArray] = []
    which = np.repeat(np.arange(idx.size), counts)
    for lo in range(0, total, _CHUNK_PAIRS):
        hi = min(total, lo + _CHUNK_PAIRS)
        k = which[lo:hi]
        off = np.arange(lo, hi) - starts[k]
        rr = r0[k] + off // nc[k]
        cc = c0[k] + off % nc[k]
        x0 = w + cc * cs
        y1 = n - rr * cs
        if method == "compiled":
            area = _pair_areas(
                rings.xs,
                rings.ys,
                rings.ring_start,
                rings.ring_len,
                rings.ring_sign,
                rings.geom_first_ring,
                rings.geom_end_ring,
                k.astype(np.int64),
                x0.astype(np.float64),
                (y1 - cs).astype(np.float64),
                float(cs),
                rings.cap,
            )
        else:
            boxes = shapely.box(x0, y1 - cs, x0 + cs, y1)
            pg = polys[idx[k]]
            area = np.zeros(hi - lo, dtype=np.float64)
            inside = shapely.contains_properly(pg, boxes)
            area[inside] = cs * cs
            edge = ~inside & shapely.intersects(pg, boxes)
            if edge.any():
                area[edge] = shapely.area(shapely.intersection(pg[edge], boxes[edge]))
        pos = area > 1e-12 * cs * cs
        out_p.append(idx[k][pos])
        out_r.append(rr[pos])
        out_c.append(cc[pos])
        out_a.append(area[pos])
    return CellOverlaps(
        np.concatenate(out_p).astype(np.int64),
        np.concatenate(out_r).astype(np.int64),
        np.concatenate(out_c).astype(np.int64),
        np.concatenate(out_a),
    )


def polygon_cell_overlaps_reference(
    geometry: MapGeometry, polygons_enu: Sequence[BaseGeometry]
) -> dict[tuple[int, int, int], float]:
    """Plain per-cell loop version of :func:`polygon_cell_overlaps` (test oracle; slow).

    Returns ``{(poly_index, row, col): area_m2}`` for every positive intersection.
    """
    out: dict[tuple[int, int, int], float] = {}
    w, _, _, n = geometry.bounds_enu_m
    cs = geometry.cell_size_m
    for k, poly in enumerate(polygons_enu):
        for r in range(geometry.rows):
            for c in range(geometry.cols):
                cell = shapely.box(w + c * cs, n - (r + 1) * cs, w + (c + 1) * cs, n - r * cs)
                a = poly.intersection(cell).area
                if a > 1e-12 * cs * cs:
                    out[(k, r, c)] = a
    return out


def coverage_fraction(geometry: MapGeometry, polygons_enu: Sequence[BaseGeometry]) -> FloatArray:
    """Fraction in [0, 1] of each cell covered by the union of the polygons.

    Examples
    --------
    >>> g = MapGeometry(rows=1, cols=2, cell_size_m=10.0, anchor_lat_deg=0.0, anchor_lon_deg=0.0)
    >>> coverage_fraction(g, [shapely.box(-10, -5, 0, 0), shapely.box(-10, -5, 0, 5)]).tolist()
    [[1.0, 0.0]]
    """
    polys = _as_polygon_array(polygons_enu, "polygons")
    frac = np.zeros(geometry.shape, dtype=np.float64)
    if polys.size == 0:
        return frac
    union = shapely.union_all(shapely.make_valid(polys))
    parts = shapely.get_parts(union)
    parts = parts[np.isin(shapely.get_type_id(parts), (3, 6))]
    ov = polygon_cell_overlaps(geometry, parts)
    np.add.at(frac.reshape(-1), ov.flat(geometry), ov.area_m2 / geometry.cell_area_m2)
    return np.asarray(np.clip(frac, 0.0, 1.0), dtype=np.float64)


# ====================================================================== population density D
def area_weighted_density(
    geometry: MapGeometry, polygons_enu: Sequence[BaseGeometry], density_per_m2: ArrayLike
) -> FloatArray:
    """Area-weighted resampling of per-polygon densities onto the map (§3.2.2).

    ``D[cell] = sum_j area(cell ∩ P_j) * d_j / cell_area``: the number of people
    ``sum D * cell_area`` equals ``sum_j d_j * area(P_j ∩ map)`` (conservation). Polygons should not
    overlap (a census grid does not).

    Examples
    --------
    >>> g = MapGeometry(rows=1, cols=1, cell_size_m=10.0, anchor_lat_deg=0.0, anchor_lon_deg=0.0)
    >>> area_weighted_density(g, [shapely.box(-5, -5, 0, 5)], [0.02]).tolist()
    [[0.01]]
    """
    d = np.asarray(density_per_m2, dtype=np.float64).reshape(-1)
    polys = _as_polygon_array(polygons_enu, "polygons")
    if d.size != polys.size:
        raise LayerShapeError("density_per_m2", f"has {d.size} values for {polys.size} polygons")
    if d.size and not (np.all(np.isfinite(d)) and np.all(d >= 0)):
        raise LayerShapeError("density_per_m2", "must be finite and >= 0")
    out = np.zeros(geometry.shape, dtype=np.float64)
    if polys.size == 0:
        return out
    ov = polygon_cell_overlaps(geometry, polys)
    np.add.at(out.reshape(-1), ov.flat(geometry), ov.area_m2 * d[ov.poly_index])
    out /= geometry.cell_area_m2
    return out


def _pixel_polygons(
    transform: Sequence[float], r0: int, r1: int, c0: int, c1: int
) -> tuple[NDArray[Any], NDArray[np.int64], NDArray[np.int64]]:
    a, b, c, d, e, f = (float(v) for v in transform[:6])
    rr2, cc2 = np.meshgrid(np.arange(r0, r1), np.arange(c0, c1), indexing="ij")
    rr, cc = rr2.reshape(-1), cc2.reshape(-1)
    corners_c = np.stack([cc, cc + 1, cc + 1, cc, cc], axis=1).astype(np.float64)
    corners_r = np.stack([rr, rr, rr + 1, rr + 1, rr], axis=1).astype(np.float64)
    x = a * corners_c + b * corners_r + c
    y = d * corners_c + e * corners_r + f
    rings = np.stack([x, y], axis=2)
    return shapely.polygons(rings), rr, cc


def resample_raster(
    geometry: MapGeometry,
    values: ArrayLike,
    transform: Sequence[float],
    crs: Any,
    *,
    kind: Literal["count", "density", "mean"] = "count",
    nodata: float | None = None,
) -> FloatArray:
    """Resample a georeferenced raster onto the map by exact pixel/cell overlap areas.

    Each pixel is the quadrilateral of its four corners reprojected to local ENU.

    Parameters
    ----------
    values : (H, W) array, row 0 at the raster's top (``transform`` maps (col, row) corners to CRS x, y,
        rasterio/GDAL affine order ``a, b, c, d, e, f``).
    crs : the raster's CRS (anything pyproj accepts).
    kind : ``"count"`` (people per pixel, e.g. WorldPop): returns people/m2, conserving the count;
        ``"density"`` (a per-m2 value): area-weighted density; ``"mean"`` (e.g. a coverage raster):
        area-weighted mean of the values, NaN where no pixel overlaps.
    nodata : pixels equal to it (and NaN pixels) count as 0 people / are left out of the mean.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2:
        raise LayerShapeError("values", f"must be a 2-D raster, got shape {v.shape}")
    if len(transform) < 6:
        raise MapInputError("transform", "needs 6 affine coefficients")
    a, b, c, d, e, f = (float(t) for t in transform[:6])
    det = a * e - b * d
    if det == 0 or not math.isfinite(det):
        raise MapInputError("transform", "is singular")
    # map outline in raster pixel coordinates -> window
    outline = shapely.segmentize(geometry.footprint_enu(), max_segment_length=geometry.cell_size_m * 4)
    xy = shapely.get_coordinates(outline)
    X, Y = geometry.to_crs(xy[:, 0], xy[:, 1], crs)
    col_f = (e * (X - c) - b * (Y - f)) / det
    row_f = (-d * (X - c) + a * (Y - f)) / det
    H, W = v.shape
    c0 = int(np.clip(np.floor(col_f.min()) - 1, 0, W))
    c1 = int(np.clip(np.ceil(col_f.max()) + 1, 0, W))
    r0 = int(np.clip(np.floor(row_f.min()) - 1, 0, H))
    r1 = int(np.clip(np.ceil(row_f.max()) + 1, 0, H))
    out = np.zeros(geometry.shape, dtype=np.float64)
    if r1 <= r0 or c1 <= c0:
        return out if kind != "mean" else np.full(geometry.shape, np.nan)
    polys, rr, cc = _pixel_polygons((a, b, c, d, e, f), r0, r1, c0, c1)
    vals = v[rr, cc]
    good = np.isfinite(vals)
    if nodata is not None:
        good &= vals != nodata
    polys_enu = geometry.geometry_to_enu(polys[good], crs)
    vals = vals[good]
    ov = polygon_cell_overlaps(geometry, polys_enu)
    flat = ov.flat(geometry)
    if kind == "count":
        pix_area = shapely.area(polys_enu)
        np.add.at(out.reshape(-1), flat, vals[ov.poly_index] * ov.area_m2 / pix_area[ov.poly_index])
        return out / geometry.cell_area_m2
    if kind == "density":
        np.add.at(out.reshape(-1), flat, vals[ov.poly_index] * ov.area_m2)
        return out / geometry.cell_area_m2
    if kind == "mean":
        wsum = np.zeros(geometry.shape, dtype=np.float64)
        np.add.at(out.reshape(-1), flat, vals[ov.poly_index] * ov.area_m2)
        np.add.at(wsum.reshape(-1), flat, ov.area_m2)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(wsum > 0, out / np.where(wsum > 0, wsum, 1.0), np.nan)
    raise MapInputError("kind", f"must be 'count', 'density' or 'mean', got {kind!r}")


# ---------------------------------------------------------------------- buildings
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


# ---------------------------------------------------------------------- dasymetric population
_RESIDENTIAL = frozenset(
    {
        "apartments",
        "residential",
        "house",
        "detached",
        "semidetached_house",
        "terrace",
        "dormitory",
        "bungalow",
        "farm",
        "houseboat",
    }
)
_WORKPLACE = frozenset(
    {
        "office",
        "commercial",
        "retail",
        "industrial",
        "warehouse",
        "public",
        "civic",
        "government",
        "school",
        "university",
        "college",
        "kindergarten",
        "hospital",
        "hotel",
        "train_station",
        "transportation",
        "church",
        "cathedral",
        "chapel",
        "museum",
        "theatre",
        "sports_hall",
        "supermarket",
        "manufacture",
        "bank",
        "parliament",
        "townhall",
        "library",
    }
)
_NON_HABITABLE = frozenset(
    {
        "roof",
        "shed",
        "garage",
        "garages",
        "carport",
        "kiosk",
        "hut",
        "bunker",
        "ruins",
        "service",
        "transformer_tower",
        "construction",
        "toilets",
        "bridge",
        "container",
        "tent",
        "parking",
    }
)


def building_use(tags: Mapping[str, Any]) -> Literal["residential", "workplace", "mixed", "none"]:
    """Use class of an OSM building from its ``building`` tag (used by :func:`dasymetric_population`).

    ``apartments``/``residential``/``house``... -> residential; ``office``/``retail``/``public``/
    ``school``/``church``... -> workplace; ``roof``/``shed``/``garage``/``kiosk``... -> none; anything
    else (chiefly ``yes``, 70% of central Helsinki) -> mixed.

    Examples
    --------
    >>> building_use({"building": "apartments"}), building_use({"building": "yes"})
    ('residential', 'mixed')
    """
    kind = str(tags.get("building") or "yes").strip().lower()
    if kind in _RESIDENTIAL:
        return "residential"
    if kind in _WORKPLACE:
        return "workplace"
    if kind in _NON_HABITABLE:
        return "none"
    return "mixed"


@dataclass(frozen=True)
class DasymetricParams:
    """Parameters of the building-based population estimate.

    Attributes
    ----------
    floor_area_per_resident_m2 : float
        Gross residential floor area per resident: 40 m2 (Statistics Finland 2022, dwelling floor
        area per person ~40 m2; EU-SILC averages are 35-45 m2).
    floor_area_per_worker_m2 : float
        Gross floor area per person present in a workplace building at peak: 25 m2 (offices are
        planned at 10-20 m2/workstation net; retail, schools and public buildings vary widely).
    mixed_residential_share : float
        Share of a ``mixed`` (untyped) building's floor area that is residential (0.5: central
        mixed-use blocks; the rest counts as workplace).
    storey_height_m : float
        Converts a known height to storeys when ``building:levels`` is missing.
    default_levels : float
        Storeys assumed when neither height nor levels is tagged.
    """

    floor_area_per_resident_m2: float = 40.0
    floor_area_per_worker_m2: float = 25.0
    mixed_residential_share: float = 0.5
    storey_height_m: float = 3.0
    default_levels: float = 4.0

    def __post_init__(self) -> None:
        for name in (
            "floor_area_per_resident_m2",
            "floor_area_per_worker_m2",
            "storey_height_m",
            "default_levels",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise MapInputError(name, f"must be > 0, got {v!r}")
        if not 0.0 <= self.mixed_residential_share <= 1.0:
            raise MapInputError("mixed_residential_share", "must be in [0, 1]")


def _levels(tags: Mapping[str, Any], params: DasymetricParams) -> float:
    lv = _parse_number(tags.get("building:levels"))
    if lv is not None and lv[0] > 0 and lv[1] == "":
        return lv[0]
    h, src = building_height_from_tags(tags, storey_height_m=params.storey_height_m)
    if src == "height":
        return max(1.0, round(h / params.storey_height_m))
    return params.default_levels


def dasymetric_population(
    geometry: MapGeometry,
    polygons_enu: Sequence[BaseGeometry],
    tags: Sequence[Mapping[str, Any]],
    params: DasymetricParams | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Residents and workplace occupants [people/m2] estimated from building footprints (§3.2.2).

    For each building: floor area = footprint area x storeys; residents = residential floor area /
    ``floor_area_per_resident_m2``, workers = workplace floor area / ``floor_area_per_worker_m2``
    (split by :func:`building_use`); each building's people spread over its footprint cells in
    proportion to overlap area. Combine the two with :func:`population_at_hour`.

    Returns
    -------
    (resident_density, workplace_density) in people/m2.
    """
    p = params or DasymetricParams()
    polys = _as_polygon_array(polygons_enu, "polygons")
    if len(tags) != polys.size:
        raise LayerShapeError("tags", f"has {len(tags)} entries for {polys.size} polygons")
    res = np.zeros(geometry.shape, dtype=np.float64)
    work = np.zeros(geometry.shape, dtype=np.float64)
    if polys.size == 0:
        return res, work
    share = {"residential": 1.0, "workplace": 0.0, "mixed": p.mixed_residential_share, "none": 0.0}
    use = [building_use(t) for t in tags]
    floors = np.array([_levels(t, p) for t in tags], dtype=np.float64)
    res_share = np.array([share[u] for u in use])
    work_share = np.array([0.0 if u == "none" else 1.0 - share[u] for u in use])
    footprint = shapely.area(polys)
    # people per m2 of footprint
    res_per_m2 = floors * res_share / p.floor_area_per_resident_m2
    work_per_m2 = floors * work_share / p.floor_area_per_worker_m2
    ok = footprint > 0
    ov = polygon_cell_overlaps(geometry, polys[ok])
    kk = np.flatnonzero(ok)[ov.poly_index]
    flat = ov.flat(geometry)
    np.add.at(res.reshape(-1), flat, ov.area_m2 * res_per_m2[kk])
    np.add.at(work.reshape(-1), flat, ov.area_m2 * work_per_m2[kk])
    return res / geometry.cell_area_m2, work / geometry.cell_area_m2


@dataclass(frozen=True)
class DayProfile:
    """Hourly multipliers (index = hour 0..23 local time) of resident and workplace populations.

    ``D(h) = resident * resident_share[h] + workplace * workplace_share[h]``, linearly interpolated
    between whole hours (cyclic).
    """

    resident_share: tuple[float, ...]
    workplace_share: tuple[float, ...]

    def __post_init__(self) -> None:
        for name in ("resident_share", "workplace_share"):
            v = np.asarray(getattr(self, name), dtype=np.float64)
            if v.shape != (24,) or not (np.all(np.isfinite(v)) and np.all(v >= 0)):
                raise MapInputError(name, "must be 24 finite values >= 0")


#: Illustrative weekday profile (not calibrated to a city): residents are home at night (0.95),
#: ~40% at home 9-16 h; workplaces ~3% occupied at night, ~95% in office hours with a lunch dip.
#: Shapes follow typical time-use surveys (Eurostat HETUS): replace with local data when available.
DEFAULT_DAY_PROFILE = DayProfile(
    resident_share=(
        0.95,
        0.95,
        0.95,
        0.95,
        0.95,
        0.95,
        0.9,
        0.8,
        0.55,
        0.4,
        0.4,
        0.4,
        0.42,
        0.4,
        0.4,
        0.4,
        0.45,
        0.55,
        0.7,
        0.8,
        0.85,
        0.88,
        0.92,
        0.95,
    ),
    workplace_share=(
        0.03,
        0.03,
        0.03,
        0.03,
        0.03,
        0.03,
        0.08,
        0.2,
        0.6,
        0.9,
        0.95,
        0.95,
        0.8,
        0.9,
        0.95,
        0.95,
        0.85,
        0.6,
        0.3,
        0.15,
        0.08,
        0.05,
        0.04,
        0.03,
    ),
)


def population_at_hour(
    resident_density: ArrayLike,
    workplace_density: ArrayLike,
    hour: float,
    profile: DayProfile = DEFAULT_DAY_PROFILE,
) -> FloatArray:
    """Population density [people/m2] at local hour ``hour`` in [0, 24) (time-varying D, §3.2.2).

    Examples
    --------
    >>> population_at_hour([[1.0]], [[0.0]], 3.0).tolist()
    [[0.95]]
    >>> population_at_hour([[0.0]], [[1.0]], 10.5).tolist()
    [[0.95]]
    """
    if not (math.isfinite(hour) and 0.0 <= hour < 24.0):
        raise MapInputError("hour", f"must be in [0, 24), got {hour!r}")
    res = np.asarray(resident_density, dtype=np.float64)
    work = np.asarray(workplace_density, dtype=np.float64)
    if res.shape != work.shape:
        raise LayerShapeError("workplace_density", f"shape {work.shape} != resident shape {res.shape}")
    h0 = math.floor(hour)
    t = hour - h0
    h1 = (h0 + 1) % 24
    rs = (1 - t) * profile.resident_share[h0] + t * profile.resident_share[h1]
    ws = (1 - t) * profile.workplace_share[h0] + t * profile.workplace_share[h1]
    return np.asarray(res * rs + work * ws, dtype=np.float64)


# ====================================================================== sheltering S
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


# ====================================================================== no-fly zones F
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


# ====================================================================== coverage C
@dataclass(frozen=True)
class AntennaSite:
    """A mobile-network antenna site (WGS84 position, height above ground, EIRP per resource element)."""

    lat_deg: float
    lon_deg: float
    height_m: float = 30.0
    eirp_dbm: float = 30.0


@dataclass(frozen=True)
class CoverageModel:
    """Log-distance path-loss model mapped to a 0..10 coverage level.

    ``PL(d) = 20 log10(4 pi f d0 / c) + 10 n log10(d / d0)`` (d0 = 1 m, free space to d0, exponent
    ``n`` beyond), ``RSRP = EIRP - PL`` with d the 3-D distance from the antenna to the aircraft.
    ``C = 10 (RSRP - rsrp_min) / (rsrp_max - rsrp_min)`` clipped to [0, 10] (-120 dBm: no service,
    -80 dBm: excellent, the usual LTE RSRP quality bands); the best server wins. n = 2.7 suits the
    mostly line-of-sight air-to-ground link at low altitude (ground users see 3-4).
    """

    frequency_hz: float = 1.8e9
    path_loss_exponent: float = 2.7
    rsrp_min_dbm: float = -120.0
    rsrp_max_dbm: float = -80.0

    def __post_init__(self) -> None:
        if not (self.frequency_hz > 0 and self.path_loss_exponent > 0):
            raise MapInputError("frequency_hz", "frequency and exponent must be > 0")
        if not self.rsrp_max_dbm > self.rsrp_min_dbm:
            raise MapInputError("rsrp_max_dbm", "must be > rsrp_min_dbm")

    def rsrp_dbm(self, distance_m: ArrayLike, eirp_dbm: float) -> FloatArray:
        """Received power [dBm] at 3-D distance ``distance_m`` (clamped to >= 1 m)."""
        d = np.maximum(np.asarray(distance_m, dtype=np.float64), 1.0)
        pl0 = 20.0 * math.log10(4.0 * math.pi * self.frequency_hz / 299_792_458.0)
        return np.asarray(eirp_dbm - (pl0 + 10.0 * self.path_loss_exponent * np.log10(d)), np.float64)

    def level(self, rsrp_dbm: ArrayLike) -> FloatArray:
        """Coverage level in [0, 10] for an RSRP [dBm]."""
        r = np.asarray(rsrp_dbm, dtype=np.float64)
        lv = 10.0 * (r - self.rsrp_min_dbm) / (self.rsrp_max_dbm - self.rsrp_min_dbm)
        return np.asarray(np.clip(lv, 0.0, 10.0), dtype=np.float64)


def coverage_from_antennas(
    geometry: MapGeometry,
    sites: Sequence[AntennaSite],
    altitude_agl_m: float,
    model: CoverageModel | None = None,
) -> FloatArray:
    """Coverage layer ``C`` in [0, 10] at a flight altitude from antenna sites (§3.2.6).

    Examples
    --------
    >>> g = MapGeometry(rows=1, cols=1, cell_size_m=10.0, anchor_lat_deg=0.0, anchor_lon_deg=0.0)
    >>> coverage_from_antennas(g, [], 50.0).tolist()   # degenerate: no antenna, no signal
    [[0.0]]
    """
    m = model or CoverageModel()
    best = np.full(geometry.shape, -np.inf)
    if sites:
        east, north = geometry.cell_centres_enu()
        se, sn = geometry.wgs84_to_enu([s.lat_deg for s in sites], [s.lon_deg for s in sites])
        for k, s in enumerate(sites):
            d = np.sqrt((east - se[k]) ** 2 + (north - sn[k]) ** 2 + (altitude_agl_m - s.height_m) ** 2)
            best = np.maximum(best, m.rsrp_dbm(d, s.eirp_dbm))
    return m.level(best)


def update_coverage(
    coverage: ArrayLike, rows: ArrayLike, cols: ArrayLike, reported: ArrayLike, *, weight: float = 1.0
) -> FloatArray:
    """Blend coverage levels reported by vehicles into the layer (§3.2.6: updated by UAS data).

    ``C[r, c] = (1 - weight) C[r, c] + weight * mean(reports in that cell)``; returns a new array.

    Examples
    --------
    >>> update_coverage([[5.0, 5.0]], [0, 0], [1, 1], [1.0, 3.0]).tolist()
    [[5.0, 2.0]]
    """
    C = np.array(coverage, dtype=np.float64)
    r = np.asarray(rows, dtype=np.int64).reshape(-1)
    c = np.asarray(cols, dtype=np.int64).reshape(-1)
    v = np.asarray(reported, dtype=np.float64).reshape(-1)
    if not (r.size == c.size == v.size):
        raise LayerShapeError("reported", "rows, cols and reported must have the same length")
    if not 0.0 <= weight <= 1.0:
        raise MapInputError("weight", "must be in [0, 1]")
    if r.size == 0:
        return C
    if np.any((r < 0) | (r >= C.shape[0]) | (c < 0) | (c >= C.shape[1])):
        raise LayerShapeError("rows", "report outside the map")
    if not np.all((v >= 0) & (v <= 10)):
        raise LayerShapeError("reported", "coverage levels must lie in [0, 10]")
    flat = r * C.shape[1] + c
    s = np.bincount(flat, weights=v, minlength=C.size)
    n = np.bincount(flat, minlength=C.size)
    hit = n > 0
    Cf = C.reshape(-1)
    Cf[hit] = (1 - weight) * Cf[hit] + weight * s[hit] / n[hit]
    return C


# ====================================================================== container, versions, diff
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
