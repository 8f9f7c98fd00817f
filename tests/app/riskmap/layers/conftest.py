"""Shared inputs of the layer tests: a small map and random (multi)polygons over and around it."""

from __future__ import annotations

import numpy as np
import shapely
from shapely import affinity

from app.riskmap.geometry import MapGeometry

G = MapGeometry(rows=12, cols=15, cell_size_m=7.0, anchor_lat_deg=45.07, anchor_lon_deg=7.68)


def random_polygons(rng: np.random.Generator, n: int) -> list[shapely.Polygon | shapely.MultiPolygon]:
    w, s, e, nn = G.bounds_enu_m
    out: list[shapely.Polygon | shapely.MultiPolygon] = []
    for _ in range(n):
        cx, cy = rng.uniform(w - 10, e + 10), rng.uniform(s - 10, nn + 10)
        r = shapely.box(cx - rng.uniform(1, 25), cy - rng.uniform(1, 15), cx + rng.uniform(1, 25), cy + 3)
        out.append(affinity.rotate(r, rng.uniform(0, 180)))
    out.append(shapely.Polygon([(-40, -30), (30, -35), (0, 40)], holes=[[(-5, -5), (5, -5), (0, 5)]]))
    out.append(shapely.MultiPolygon([shapely.box(-52, -41, -45, -30), shapely.box(40, 30, 60, 50)]))
    return out
