"""Map outputs: GeoTIFF (CRS + transform, one band per event/layer), PNG preview with a log colour
bar and the ELOS marked, JSON statistics, version id and the differential map (4.10).

Functions take numpy arrays and a :class:`MapGeometry` (not a result class), so they serve the
event risk maps, the merged map and the layers alike. Risk convention: P_casualty per flight hour,
``-1`` on forbidden cells (3.16).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rasterio
from numpy.typing import ArrayLike, NDArray
from PIL import Image, ImageDraw, ImageFont
from rasterio.crs import CRS as RIO_CRS
from rasterio.transform import Affine

from app.riskmap.assessment import ELOS_PER_H  # 1e-6 casualties per flight hour [39, 74]
from app.riskmap.exceptions import LayerShapeError, MapInputError
from app.riskmap.geometry import MapGeometry
from app.riskmap.layers import differential_map, map_version_id

__all__ = [
    "ELOS_PER_H",
    "MapBundle",
    "compute_statistics",
    "differential_map",
    "map_version_id",
    "render_preview",
    "write_geotiff",
    "write_map_bundle",
    "write_png_preview",
    "write_statistics_json",
]


def _check_bands(geometry: MapGeometry, bands: Mapping[str, ArrayLike]) -> dict[str, NDArray[np.float64]]:
    if not bands:
        raise MapInputError("bands", "at least one band is needed")
    out: dict[str, NDArray[np.float64]] = {}
    for name, arr in bands.items():
        a = np.asarray(arr, dtype=np.float64)
        if a.shape != geometry.shape:
            raise LayerShapeError(f"bands.{name}", f"shape {a.shape} != map shape {geometry.shape}")
        out[str(name)] = a
    return out


def write_geotiff(
    path: str | Path,
    geometry: MapGeometry,
    bands: Mapping[str, ArrayLike],
    *,
    dtype: str = "float64",
    tags: Mapping[str, Any] | None = None,
) -> Path:
    """Write named bands (e.g. ``ballistic, glide, parachute, flyaway, total`` and the layers) to a
    tiled, deflate-compressed GeoTIFF in the map's local transverse-Mercator CRS.

    Band descriptions carry the names (QGIS shows them); dataset tags carry ``tags`` plus the
    anchor and cell size. ``-1`` (forbidden) is a value, not nodata.
    """
    arrs = _check_bands(geometry, bands)
    p = Path(path)
    crs = RIO_CRS.from_wkt(geometry.local_crs.to_wkt())
    profile = {
        "driver": "GTiff",
        "height": geometry.rows,
        "width": geometry.cols,
        "count": len(arrs),
        "dtype": dtype,
        "crs": crs,
        "transform": Affine(*geometry.geotransform()),
        "compress": "deflate",
    }
    if geometry.rows >= 16 and geometry.cols >= 16:
        profile.update(
            tiled=True,
            blockxsize=256 if geometry.cols >= 256 else 16,
            blockysize=256 if geometry.rows >= 256 else 16,
        )
    with rasterio.open(p, "w", **profile) as ds:
        for i, (name, a) in enumerate(arrs.items(), start=1):
            ds.write(a.astype(dtype), i)
            ds.set_band_description(i, name)
        meta = {k: json.dumps(v) if not isinstance(v, str) else v for k, v in (tags or {}).items()}
        ds.update_tags(**meta, cloudnav_geometry=json.dumps(geometry.to_dict()))
    return p


# ---------------------------------------------------------------------- PNG preview
# viridis-like anchors (t, r, g, b)
_CMAP = np.array(
    [
        (0.00, 68, 1, 84),
        (0.13, 71, 44, 122),
        (0.25, 59, 81, 139),
        (0.38, 44, 113, 142),
        (0.50, 33, 144, 141),
        (0.63, 39, 173, 129),
        (0.75, 92, 200, 99),
        (0.88, 170, 220, 50),
        (1.00, 253, 231, 37),
    ],
    dtype=np.float64,
)


def _colour(t: NDArray[np.float64]) -> NDArray[np.uint8]:
    t = np.clip(t, 0.0, 1.0)
    rgb = np.stack([np.interp(t, _CMAP[:, 0], _CMAP[:, k]) for k in (1, 2, 3)], axis=-1)
    return np.asarray(np.round(rgb), dtype=np.uint8)


def render_preview(
    values: ArrayLike,
    *,
    log_scale: bool = True,
    vmin: float | None = None,
    vmax: float | None = None,
    elos: float | None = ELOS_PER_H,
    scale: int | None = None,
    title: str = "P_casualty [1/h]",
) -> Image.Image:
    """RGB preview: the map (one block of ``scale`` pixels per cell, row 0 at the top = north), then a
    colour bar at the right with decade ticks and, for risk maps, the ELOS as a red line.

    Forbidden cells (values < 0) are black, NaN cells grey. Default range: 1e-10..1e-4 /h in log
    scale, the finite min..max in linear scale. ``scale`` defaults to the smallest integer making the
    map at least 256 pixels tall. Image size: ``(cols*scale + 110, max(rows*scale, 256))``.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2 or v.size == 0:
        raise LayerShapeError("values", f"must be a non-empty 2-D array, got shape {v.shape}")
    rows, cols = v.shape
    s = scale if scale is not None else max(1, math.ceil(256 / rows))
    if s < 1:
        raise MapInputError("scale", "must be >= 1")
    forbidden = v < 0
    nan = ~np.isfinite(v)
    ok = ~forbidden & ~nan
    if log_scale:
        lo = 1e-10 if vmin is None else vmin
        hi = 1e-4 if vmax is None else vmax
        if not (0 < lo < hi):
            raise MapInputError("vmin", "log scale needs 0 < vmin < vmax")

        def norm(x: NDArray[np.float64]) -> NDArray[np.float64]:
            with np.errstate(divide="ignore", invalid="ignore"):
                return (np.log10(np.maximum(x, lo)) - math.log10(lo)) / (math.log10(hi) - math.log10(lo))
    else:
        finite = v[ok]
        lo = float(finite.min()) if vmin is None and finite.size else (0.0 if vmin is None else vmin)
        hi = float(finite.max()) if vmax is None and finite.size else (1.0 if vmax is None else vmax)
        if hi <= lo:
            hi = lo + 1.0

        def norm(x: NDArray[np.float64]) -> NDArray[np.float64]:
            return (x - lo) / (hi - lo)

    rgb = _colour(norm(np.where(ok, v, lo)))
    rgb[forbidden] = (0, 0, 0)
    rgb[nan] = (128, 128, 128)
    map_img = Image.fromarray(np.ascontiguousarray(rgb), "RGB")
    if s > 1:
        map_img = map_img.resize((cols * s, rows * s), Image.Resampling.NEAREST)
    H = max(rows * s, 256)
    W = cols * s + 110
    img = Image.new("RGB", (W, H), (255, 255, 255))
    img.paste(map_img, (0, 0))
    draw = ImageDraw.Draw(img)
    font = ImageFont.load_default()
    x0, top, bottom = cols * s + 10, 18, H - 10
    ys = np.arange(top, bottom)
    tbar = 1.0 - (ys - top) / max(1, bottom - top - 1)
    bar = _colour(tbar)
    for y, c in zip(ys, bar, strict=True):
        draw.line([(x0, int(y)), (x0 + 16, int(y))], fill=tuple(int(k) for k in c))
    draw.text((x0 - 6, 2), title, fill=(0, 0, 0), font=font)

    def ypos(val: float) -> int:
        t = float(norm(np.array([val]))[0])
        return int(np.rint(top + (1.0 - t) * (bottom - top - 1)))

    if log_scale:
        ticks = [10.0**k for k in range(math.ceil(math.log10(lo)), math.floor(math.log10(hi)) + 1)]
    else:
        ticks = list(np.linspace(lo, hi, 5))
    for tv in ticks:
        y = ypos(tv)
        draw.line([(x0 + 16, y), (x0 + 20, y)], fill=(0, 0, 0))
        draw.text((x0 + 23, y - 5), f"{tv:.0e}" if log_scale else f"{tv:.3g}", fill=(0, 0, 0), font=font)
    if elos is not None and log_scale and lo < elos < hi:
        y = ypos(elos)
        draw.line([(x0 - 3, y), (x0 + 19, y)], fill=(255, 0, 0), width=2)
        draw.text((x0 + 23, y + 4), "ELOS", fill=(255, 0, 0), font=font)
    return img


def write_png_preview(path: str | Path, values: ArrayLike, **kwargs: Any) -> tuple[int, int]:
    """Write :func:`render_preview` as PNG; returns the image size ``(width, height)``."""
    img = render_preview(values, **kwargs)
    img.save(Path(path), format="PNG")
    return img.size


# ---------------------------------------------------------------------- statistics
def compute_statistics(
    geometry: MapGeometry,
    risk_bands: Mapping[str, ArrayLike],
    *,
    layers: Mapping[str, ArrayLike] | None = None,
    elos_per_h: float = ELOS_PER_H,
    forbidden_mask: ArrayLike | None = None,
    version_id: str | None = None,
    layer_coverage: Mapping[str, float] | None = None,
) -> dict[str, Any]:
    """JSON-able statistics of risk bands (per flight hour) and layers.

    Forbidden cells are ``forbidden_mask`` if given, else the cells < 0 of a band named ``total``
    (else of any risk band). For every risk band over the allowed cells: ``min``, ``max``, ``mean``,
    ``cells_above_elos``, ``share_above_elos`` and ``area_above_elos_m2`` (> ``elos_per_h``). For
    every layer: ``min``, ``max``, ``mean`` over all cells. Plus ``forbidden_share``, cell counts,
    the geometry and its WGS84 bounds, and ``layer_coverage``: per layer, the share of the map's
    cells its source covers (``layer_coverage`` as given, ``{}`` when unknown), so that a layer
    that is zero because its data miss the map cannot pass for a safe one.

    Examples
    --------
    >>> g = MapGeometry(rows=1, cols=4, cell_size_m=10.0, anchor_lat_deg=0.0, anchor_lon_deg=0.0)
    >>> st = compute_statistics(g, {"total": [[-1.0, 1e-7, 2e-6, 3e-6]]})
    >>> st["forbidden_share"], st["bands"]["total"]["share_above_elos"]
    (0.25, 0.6666666666666666)
    """
    risk = _check_bands(geometry, risk_bands)
    if forbidden_mask is not None:
        forb = np.asarray(forbidden_mask, dtype=bool)
        if forb.shape != geometry.shape:
            raise LayerShapeError("forbidden_mask", f"shape {forb.shape} != map shape {geometry.shape}")
    elif "total" in risk:
        forb = risk["total"] < 0
    else:
        forb = np.zeros(geometry.shape, dtype=bool)
        for a in risk.values():
            forb |= a < 0
    allowed = ~forb
    out_bands: dict[str, Any] = {}
    for name, a in risk.items():
        sel = allowed & np.isfinite(a) & (a >= 0)
        vals = a[sel]
        n_above = int(np.count_nonzero(vals > elos_per_h))
        out_bands[name] = {
            "min": float(vals.min()) if vals.size else None,
            "max": float(vals.max()) if vals.size else None,
            "mean": float(vals.mean()) if vals.size else None,
            "cells": int(vals.size),
            "cells_above_elos": n_above,
            "share_above_elos": n_above / vals.size if vals.size else 0.0,
            "area_above_elos_m2": n_above * geometry.cell_area_m2,
        }
    out_layers: dict[str, Any] = {}
    for name, a in _check_bands(geometry, layers).items() if layers else []:
        fin = a[np.isfinite(a)]
        out_layers[name] = {
            "min": float(fin.min()) if fin.size else None,
            "max": float(fin.max()) if fin.size else None,
            "mean": float(fin.mean()) if fin.size else None,
        }
    n = geometry.rows * geometry.cols
    return {
        "version_id": version_id,
        "elos_per_h": elos_per_h,
        "geometry": geometry.to_dict(),
        "wgs84_bounds": list(geometry.wgs84_bounds()),
        "cells": n,
        "forbidden_cells": int(np.count_nonzero(forb)),
        "forbidden_share": float(np.count_nonzero(forb)) / n,
        "bands": out_bands,
        "layers": out_layers,
        "layer_coverage": {k: float(v) for k, v in (layer_coverage or {}).items()},
    }


def write_statistics_json(path: str | Path, statistics: Mapping[str, Any]) -> Path:
    """Write :func:`compute_statistics` output as indented JSON."""
    p = Path(path)
    p.write_text(json.dumps(statistics, indent=2, sort_keys=True), encoding="utf-8")
    return p


@dataclass(frozen=True)
class MapBundle:
    """Paths and version id of one written risk-map version (see :func:`write_map_bundle`)."""

    version_id: str
    risk_geotiff: Path
    layers_geotiff: Path | None
    preview_png: Path
    statistics_json: Path
    differential_geotiff: Path | None


def write_map_bundle(
    out_dir: str | Path,
    geometry: MapGeometry,
    risk_bands: Mapping[str, ArrayLike],
    *,
    layers: Mapping[str, ArrayLike] | None = None,
    params: Mapping[str, Any] | None = None,
    previous_total: ArrayLike | None = None,
    elos_per_h: float = ELOS_PER_H,
    version_id: str | None = None,
) -> MapBundle:
    """Write one map version: ``risk_<id>.tif`` (the event bands + ``total``), ``layers_<id>.tif``,
    ``risk_<id>.png`` (preview of ``total``), ``stats_<id>.json`` and, given the previous version's
    total, ``diff_<id>.tif`` (the differential map (4.10), uint8).

    The version id is ``version_id`` if given (e.g. ``Layers.content_id(params)``, known before the
    assessment runs: a job's deterministic key), else :func:`map_version_id` of the risk bands, the
    layers, the geometry and ``params`` (aircraft, mission, model parameters: anything JSON-able),
    so equal inputs give the same files and any change gives a new id.
    """
    risk = _check_bands(geometry, risk_bands)
    if "total" not in risk:
        raise MapInputError("risk_bands", "needs a 'total' band")
    lay = _check_bands(geometry, layers) if layers else {}
    if version_id is not None and not re.fullmatch(r"[0-9A-Za-z_-]{1,64}", version_id):
        raise MapInputError("version_id", "must be 1-64 characters of [0-9A-Za-z_-]")
    vid = version_id or map_version_id(
        {**{f"risk/{k}": v for k, v in risk.items()}, **{f"layer/{k}": v for k, v in lay.items()}},
        {"params": dict(params or {}), "geometry": geometry.to_dict()},
    )
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    tags = {"version_id": vid, "elos_per_h": elos_per_h, "units": "casualties per flight hour; -1 forbidden"}
    risk_tif = write_geotiff(d / f"risk_{vid}.tif", geometry, risk, tags=tags)
    layers_tif = (
        write_geotiff(d / f"layers_{vid}.tif", geometry, lay, tags={"version_id": vid}) if lay else None
    )
    png = d / f"risk_{vid}.png"
    write_png_preview(png, risk["total"], elos=elos_per_h)
    stats = compute_statistics(geometry, risk, layers=lay or None, elos_per_h=elos_per_h, version_id=vid)
    stats_json = write_statistics_json(d / f"stats_{vid}.json", stats)
    diff_tif = None
    if previous_total is not None:
        diff = differential_map(previous_total, risk["total"])
        diff_tif = write_geotiff(
            d / f"diff_{vid}.tif", geometry, {"diff": diff}, dtype="uint8", tags={"version_id": vid}
        )
    return MapBundle(vid, risk_tif, layers_tif, png, stats_json, diff_tif)
