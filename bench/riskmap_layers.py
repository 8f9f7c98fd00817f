"""Benchmark of the polygon/cell rasteriser behind every layer (app.riskmap.layers).

Prints, for the same inputs, the time of the compiled (numba Sutherland-Hodgman) kernel, the
vectorised shapely path and, on a subset, the plain per-cell loop kept as the test oracle, with the
ratios against the compiled kernel, and checks that all of them agree.

Run: .venv/bin/python bench/riskmap_layers.py
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import shapely

from app.navigator.maps.formats.demo import HELSINKI_BBOX, helsinki_layers, milan_layers
from app.navigator.maps.formats.osm import read_osm_pbf
from app.navigator.maps.formats.population import population_from_raster, read_raster
from app.resources import default_datasets_dir
from app.riskmap.geometry import MapGeometry
from app.riskmap.layers import polygon_cell_overlaps, polygon_cell_overlaps_reference

DATA = default_datasets_dir()


def best_of(fn: Callable[[], Any], n: int = 3) -> tuple[float, Any]:
    best, out = float("inf"), None
    for _ in range(n):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main() -> None:
    feats = read_osm_pbf(DATA / "osm" / "Helsinki.osm.pbf")
    g0 = MapGeometry(rows=2, cols=2, cell_size_m=1.0, anchor_lat_deg=0.0, anchor_lon_deg=0.0)
    t = time.perf_counter()
    polygon_cell_overlaps(g0, [shapely.box(0, 0, 1, 1)])
    print(f"numba compile (once per process): {time.perf_counter() - t:.2f} s")
    print(f"{'case':42s} {'pairs':>8s} {'compiled':>10s} {'shapely':>10s} {'ratio':>7s}")
    for cell in (10.0, 5.0, 2.0):
        g = MapGeometry.from_wgs84_bbox(*HELSINKI_BBOX, cell)
        polys = np.asarray(g.geometry_to_enu(np.array([b for b, _ in feats.buildings], dtype=object)))
        tc, a = best_of(lambda g=g, polys=polys: polygon_cell_overlaps(g, polys, method="compiled"))
        ts, b = best_of(lambda g=g, polys=polys: polygon_cell_overlaps(g, polys, method="shapely"), 1)
        assert np.allclose(np.sort(a.area_m2), np.sort(b.area_m2), rtol=1e-9, atol=1e-9)
        name = f"Helsinki {len(polys)} buildings, {cell:g} m ({g.rows}x{g.cols})"
        print(f"{name:42s} {a.area_m2.size:8d} {tc * 1e3:8.1f}ms {ts * 1e3:8.1f}ms {ts / tc:6.1f}x")
    # the plain per-cell oracle on a subset it can afford
    g = MapGeometry.from_wgs84_bbox(24.9440, 60.1680, 24.9480, 60.1700, 10.0)
    polys = [
        p
        for p in g.geometry_to_enu(np.array([b for b, _ in feats.buildings], dtype=object))
        if p.intersects(g.footprint_enu())
    ]
    tc, a = best_of(lambda: polygon_cell_overlaps(g, polys))
    tr, ref = best_of(lambda: polygon_cell_overlaps_reference(g, polys), 1)
    assert np.isclose(a.area_m2.sum(), sum(ref.values()), rtol=1e-9)
    name = f"plain loop oracle: {len(polys)} bldgs, {g.rows}x{g.cols}"
    print(f"{name:42s} {a.area_m2.size:8d} {tc * 1e3:8.1f}ms {tr * 1e3:8.1f}ms {tr / tc:6.0f}x")
    # whole layers
    r = read_raster(DATA / "population" / "burundi_worldpop.tif")
    gw = MapGeometry.from_wgs84_bbox(29.02, -4.50, 30.86, -2.34, 2000.0)
    tw, _ = best_of(lambda: population_from_raster(gw, r), 2)
    print(f"WorldPop Burundi whole raster -> 2 km grid ({gw.rows}x{gw.cols}): {tw:.2f} s")
    th, _ = best_of(lambda: helsinki_layers(10.0, 50.0, data_dir=DATA), 2)
    print(f"helsinki_layers(10 m): {th:.2f} s")
    tm, _ = best_of(lambda: milan_layers(20.0, 50.0, data_dir=DATA), 2)
    print(f"milan_layers(20 m): {tm:.2f} s")


if __name__ == "__main__":
    main()
