"""Exact polygon/cell rasterisation behind every layer (thesis §3.2), and raster resampling.

Polygons are in the map's local ENU metres (``MapGeometry.geometry_to_enu``). :func:`polygon_cell_overlaps`
computes exact polygon/cell intersection areas: candidate cells from vectorised bounding-box windows,
areas by a numba Sutherland-Hodgman kernel (or vectorised shapely 2 calls);
:func:`polygon_cell_overlaps_reference` is the plain per-cell loop kept as the test oracle
(``bench/riskmap_layers.py`` prints the speed ratios). :func:`resample_raster` resamples a raster of any
CRS onto the map (population and coverage rasters).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numba
import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry.base import BaseGeometry

from app.riskmap.exceptions import InvalidGeometryError, LayerShapeError, MapInputError
from app.riskmap.geometry import MapGeometry

__all__ = [
    "CellOverlaps",
    "coverage_fraction",
    "polygon_cell_overlaps",
    "polygon_cell_overlaps_reference",
    "resample_raster",
]


FloatArray = NDArray[np.float64]


_CHUNK_PAIRS = 262_144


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
