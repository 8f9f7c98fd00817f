"""Two ready-made demo areas built from the real data carried in ``data/`` (:mod:`app.resources`).

* :func:`helsinki_layers`: central Helsinki (OSM extract ~1 x 1.66 km): obstacles and sheltering
  from OSM buildings / land use / trees, population estimated from the buildings (dasymetric),
  varying with the hour of day.
* :func:`milan_layers`: central Milan, a 4.05 x 3.52 km box on the Duomo (the size of the thesis'
  Turin map, §3.4.1), population from the ISTAT 2021 500 m census grid. No building data for Milan
  is shipped: obstacles are 0 and sheltering is the thesis' no-information value 2.5 (§3.4.1).

No-fly zones are *fictitious*, like the thesis' two squares of Turin (§3.4.1): two main squares of
each city, 0-120 m AGL; ED-269 / GeoJSON zones can be added with ``zones``. Coverage comes from
fictitious antenna sites (30 m masts on a regular grid, :class:`CoverageModel` defaults) unless a
list of sites is given.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import shapely

from app.navigator.maps.formats.osm import osm_layers, read_osm_geojson_dir, read_osm_pbf
from app.navigator.maps.formats.population import population_from_census, read_census_grid
from app.resources import default_datasets_dir
from app.riskmap.exceptions import MapInputError
from app.riskmap.geometry import MapGeometry
from app.riskmap.layers import (
    AirspaceZone,
    AntennaSite,
    CoverageModel,
    DasymetricParams,
    Layers,
    VerticalLimit,
    coverage_from_antennas,
    no_fly_layer,
    population_at_hour,
)

__all__ = [
    "HELSINKI_BBOX",
    "MILAN_BBOX",
    "demo_antennas",
    "helsinki_layers",
    "helsinki_no_fly_zones",
    "milan_layers",
    "milan_no_fly_zones",
]

#: (min_lon, min_lat, max_lon, max_lat) of the Helsinki OSM extract.
HELSINKI_BBOX = (24.93518, 60.16416, 24.95341, 60.17911)
#: 4.05 x 3.52 km centred on Milan's Duomo (45.4642 N, 9.1900 E).
MILAN_BBOX = (9.16405, 45.44836, 9.21595, 45.48004)


def _box_zone(ident: str, name: str, lon0: float, lat0: float, lon1: float, lat1: float) -> AirspaceZone:
    return AirspaceZone(
        ident,
        shapely.box(lon0, lat0, lon1, lat1),
        VerticalLimit(0.0),
        VerticalLimit(120.0),
        "PROHIBITED",
        name,
    )


def helsinki_no_fly_zones() -> list[AirspaceZone]:
    """Fictitious zones over Senate Square and Railway Square, 0-120 m AGL."""
    return [
        _box_zone("HEL-FICT-1", "Senaatintori (fictitious)", 24.9510, 60.1686, 24.9536, 60.1698),
        _box_zone("HEL-FICT-2", "Rautatientori (fictitious)", 24.9424, 60.1703, 24.9448, 60.1716),
    ]


def milan_no_fly_zones() -> list[AirspaceZone]:
    """Fictitious zones over Piazza del Duomo and Piazza Castello, 0-120 m AGL."""
    return [
        _box_zone("MIL-FICT-1", "Piazza del Duomo (fictitious)", 9.1893, 45.4634, 9.1925, 45.4648),
        _box_zone("MIL-FICT-2", "Piazza Castello (fictitious)", 9.1780, 45.4689, 9.1830, 45.4716),
    ]


def demo_antennas(
    geometry: MapGeometry, spacing_m: float = 1200.0, height_m: float = 30.0
) -> list[AntennaSite]:
    """Fictitious antenna sites on a square grid of ``spacing_m`` over the map (offset by half a step)."""
    if not spacing_m > 0:
        raise MapInputError("spacing_m", "must be > 0")
    w, s, e, n = geometry.bounds_enu_m
    xs = np.arange(w + spacing_m / 2, e + 1e-9, spacing_m)
    ys = np.arange(s + spacing_m / 2, n + 1e-9, spacing_m)
    if xs.size == 0:
        xs = np.array([0.0])
    if ys.size == 0:
        ys = np.array([0.0])
    E, N = np.meshgrid(xs, ys)
    lat, lon = geometry.enu_to_wgs84(E.ravel(), N.ravel())
    return [AntennaSite(float(a), float(o), height_m) for a, o in zip(lat, lon, strict=True)]


def helsinki_layers(
    cell_size_m: float = 10.0,
    altitude_agl_m: float = 50.0,
    *,
    hour: float = 10.0,
    data_dir: str | Path | None = None,
    source: str = "pbf",
    zones: Sequence[AirspaceZone] | None = None,
    antennas: Sequence[AntennaSite] | None = None,
    coverage_model: CoverageModel | None = None,
    refined_sheltering: bool = True,
    dasymetric: DasymetricParams | None = None,
    max_cells: int | None = 4_000_000,
) -> Layers:
    """Layers of central Helsinki at ``cell_size_m`` for a flight at ``altitude_agl_m``.

    ``source``: ``"pbf"`` (``osm/Helsinki.osm.pbf`` via osmium) or ``"geojson"``
    (``osm/helsinki_geojson/``). ``zones`` default: :func:`helsinki_no_fly_zones`; ``antennas``
    default: :func:`demo_antennas` (600 m grid). Population: residents and workplace occupants from
    the buildings, combined for local ``hour`` with :data:`DEFAULT_DAY_PROFILE`.
    """
    d = Path(data_dir) if data_dir is not None else default_datasets_dir()
    g = MapGeometry.from_wgs84_bbox(*HELSINKI_BBOX, cell_size_m, max_cells=max_cells)
    if source == "pbf":
        feats = read_osm_pbf(d / "osm" / "Helsinki.osm.pbf")
    elif source == "geojson":
        feats = read_osm_geojson_dir(d / "osm" / "helsinki_geojson")
    else:
        raise MapInputError("source", f"must be 'pbf' or 'geojson', got {source!r}")
    osm = osm_layers(g, feats, refined_sheltering=refined_sheltering, dasymetric=dasymetric)
    D = population_at_hour(osm.resident_density_ppl_per_m2, osm.workplace_density_ppl_per_m2, hour)
    zl = list(helsinki_no_fly_zones() if zones is None else zones)
    F = no_fly_layer(g, zl, altitude_agl_m)
    sites = list(demo_antennas(g, 600.0) if antennas is None else antennas)
    C = coverage_from_antennas(g, sites, altitude_agl_m, coverage_model)
    return Layers(
        g,
        D,
        osm.obstacle_height_m,
        osm.sheltering,
        F,
        C,
        altitude_agl_m,
        {
            "population_density_ppl_per_m2": f"dasymetric from OSM buildings ({source}), hour {hour:g}",
            "obstacle_height_m": f"OSM buildings, heights {dict(osm.height_sources)}",
            "sheltering": "Table 3.1 from OSM land use/trees/buildings"
            + (" (refined)" if refined_sheltering else ""),
            "no_fly": ", ".join(z.identifier for z in zl) or "none",
            "coverage": f"log-distance model, {len(sites)} antenna sites",
        },
    )


def milan_layers(
    cell_size_m: float = 50.0,
    altitude_agl_m: float = 50.0,
    *,
    hour: float | None = None,
    data_dir: str | Path | None = None,
    bbox: tuple[float, float, float, float] = MILAN_BBOX,
    zones: Sequence[AirspaceZone] | None = None,
    antennas: Sequence[AntennaSite] | None = None,
    coverage_model: CoverageModel | None = None,
    sheltering: float = 2.5,
    max_cells: int | None = 4_000_000,
) -> Layers:
    """Layers of central Milan from the ISTAT 2021 census grid.

    ``hour`` None keeps the census (resident) population; an hour scales it by the resident share
    of :data:`DEFAULT_DAY_PROFILE` (no workplace data for Milan). ``zones`` default:
    :func:`milan_no_fly_zones`; ``antennas`` default: :func:`demo_antennas` (1200 m grid).
    """
    d = Path(data_dir) if data_dir is not None else default_datasets_dir()
    g = MapGeometry.from_wgs84_bbox(*bbox, cell_size_m, max_cells=max_cells)
    census = read_census_grid(d / "population" / "milan_istat2021_500m.geojson")
    D = population_from_census(g, census)
    if hour is not None:
        D = population_at_hour(D, np.zeros_like(D), hour)
    zl = list(milan_no_fly_zones() if zones is None else zones)
    F = no_fly_layer(g, zl, altitude_agl_m)
    sites = list(demo_antennas(g, 1200.0) if antennas is None else antennas)
    C = coverage_from_antennas(g, sites, altitude_agl_m, coverage_model)
    zeros = np.zeros(g.shape)
    return Layers(
        g,
        D,
        zeros,
        np.full(g.shape, float(sheltering)),
        F,
        C,
        altitude_agl_m,
        {
            "population_density_ppl_per_m2": "ISTAT 2021 census 500 m grid, area-weighted"
            + ("" if hour is None else f", resident share at hour {hour:g}"),
            "obstacle_height_m": "none (no building data shipped for Milan)",
            "sheltering": f"uniform {sheltering:g} (no information, §3.4.1)",
            "no_fly": ", ".join(z.identifier for z in zl) or "none",
            "coverage": f"log-distance model, {len(sites)} antenna sites",
        },
    )
