"""Regenerate ``web/missions/helsinki_buildings.geojson``: the base layer of the mission page.

The building outlines of the OpenStreetMap extract of central Helsinki carried in ``data/osm/``
(``Helsinki.osm.pbf``, read with :func:`app.navigator.maps.formats.osm.read_osm_pbf`, the reader the risk
maps use), simplified (0.5 m tolerance, topology kept) and written with coordinates rounded to 1e-6 deg
(~0.1 m) and only the properties the page shows (``id``, ``name``, ``building``, ``height``/``levels``).

Run from the repository root (once, and again when ``data/osm`` changes)::

    .venv/bin/python web/missions/make_buildings.py

Data: © OpenStreetMap contributors, ODbL 1.0 (see ``web/missions/SOURCE.md``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import shapely

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from app.navigator.maps.formats.osm import read_osm_pbf  # noqa: E402

SOURCE = ROOT / "data" / "osm" / "Helsinki.osm.pbf"
OUT = Path(__file__).resolve().parent / "helsinki_buildings.geojson"
TOLERANCE_DEG = 0.5 / 111_000.0  # ~0.5 m
DIGITS = 6
KEEP = ("name", "building", "height", "building:levels")


def _round(coords: Any) -> Any:
    if isinstance(coords, (list, tuple)) and coords and isinstance(coords[0], (int, float)):
        return [round(float(c), DIGITS) for c in coords[:2]]
    return [_round(c) for c in coords]


def build(source: Path = SOURCE) -> dict[str, Any]:
    """The FeatureCollection of the simplified building outlines of ``source`` (lon-lat, EPSG:4326)."""
    features = []
    for geom, tags in read_osm_pbf(source).buildings:
        g = shapely.simplify(geom, TOLERANCE_DEG, preserve_topology=True)
        if g.is_empty:
            continue
        gj = shapely.geometry.mapping(g)
        props = {k: str(tags[k]) for k in KEEP if tags.get(k) not in (None, "")}
        features.append({"type": "Feature", "properties": props,
                         "geometry": {"type": gj["type"], "coordinates": _round(gj["coordinates"])}})
    return {"type": "FeatureCollection",
            "attribution": "© OpenStreetMap contributors, ODbL 1.0 (https://www.openstreetmap.org/copyright)",
            "features": features}


def main() -> None:
    fc = build()
    OUT.write_text(json.dumps(fc, separators=(",", ":"), ensure_ascii=False) + "\n", encoding="utf-8")
    print(f"{OUT.relative_to(ROOT)}: {len(fc['features'])} buildings, {OUT.stat().st_size} bytes")


if __name__ == "__main__":
    main()
