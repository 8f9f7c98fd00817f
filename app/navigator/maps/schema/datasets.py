"""The named datasets of the carried data folder (:mod:`app.resources`) a risk-map request may use.
"""

from __future__ import annotations

from collections.abc import Mapping

__all__ = ["DATASETS"]


#: Named datasets of the carried data folder (:mod:`app.resources`): name -> (kind, relative path).
DATASETS: Mapping[str, tuple[str, str]] = {
    "helsinki_osm": ("osm_pbf", "osm/Helsinki.osm.pbf"),
    "helsinki_osm_geojson": ("osm_geojson", "osm/helsinki_geojson"),
    "milan_istat2021": ("census", "population/milan_istat2021_500m.geojson"),
    "burundi_worldpop": ("raster", "population/burundi_worldpop.tif"),
    "interuss_ed269_sample": ("ed269", "geozones/interuss_cis_source_sample_ed269.json"),
    "helsinki_demo_zones": ("demo_zones", "helsinki"),
    "milan_demo_zones": ("demo_zones", "milan"),
}
