"""Build a risk map from a validated request: the layers from their sources, then the assessment.

Shared by the Celery task (:mod:`workers.riskmap_tasks`) and the CLI (``cloudnav riskmap``), so
both make the same map from the same inputs. Progress is reported as ``(percent, phase)``:
layers 0-15 %, assessment 15-95 % (the phases of :func:`app.riskmap.assess_risk`), writing 95-100 %.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from app.navigator.maps.repository import LAYER_BANDS, StoredRiskMap
from app.navigator.maps.schema import DATASETS, RiskMapSpec
from app.riskmap import (
    EVENTS,
    AirspaceZone,
    Layers,
    assess_risk,
    coverage_from_antennas,
    differential_map,
    no_fly_layer,
    population_at_hour,
)

__all__ = ["ProgressFn", "build_layers", "build_layers_and_coverage", "compute_map"]

ProgressFn = Callable[[float, str], None]

_LAYER_KEYS = ("obstacle_height_m", "sheltering", "no_fly", "coverage")


def _src_path(src: dict[str, Any], data_dir: Path) -> Path:
    if src.get("path"):
        return Path(src["path"]).expanduser()
    return data_dir / DATASETS[src["dataset"]][1]


def _osm_features(src: dict[str, Any], data_dir: Path) -> Any:
    from app.navigator.maps.formats import read_osm_geojson_dir, read_osm_pbf

    p = _src_path(src, data_dir)
    return read_osm_geojson_dir(p) if p.is_dir() else read_osm_pbf(p)


def _zones(srcs: list[dict[str, Any]], data_dir: Path) -> list[AirspaceZone]:
    from app.navigator.maps.formats import parse_ed269, read_ed269, zones_from_geojson
    from app.navigator.maps.formats.demo import helsinki_no_fly_zones, milan_no_fly_zones
    from app.navigator.maps.formats.geojson import load_json

    zones: list[AirspaceZone] = []
    for z in srcs:
        if z["kind"] == "demo":
            city = DATASETS[z["dataset"]][1]
            zones += helsinki_no_fly_zones() if city == "helsinki" else milan_no_fly_zones()
        elif z["kind"] == "geojson":
            doc = z["document"] if z.get("document") is not None else load_json(Path(z["path"]))
            zones += zones_from_geojson(doc)
        elif z.get("document") is not None:
            zones += parse_ed269(z["document"])
        else:
            zones += read_ed269(_src_path(z, data_dir))
    return zones


def build_layers(spec: RiskMapSpec, data_dir: Path) -> Layers:
    """The five layers of §3.2 on the request's geometry, from the request's sources.

    Raises
    ------
    SourceOutsideAreaError
        If a census grid, raster or OSM extract covers none of the map's cells (e.g. a file in
        another CRS than the one it declares), or a census or raster file whose extent leaves part of
        the area out, naming the source and both extents.
    """
    return build_layers_and_coverage(spec, data_dir)[0]


def build_layers_and_coverage(spec: RiskMapSpec, data_dir: Path) -> tuple[Layers, dict[str, float]]:
    """:func:`build_layers` and, per layer, the share of the map's cells its source covers (0-1).

    Uniform values, the no-fly zones and the coverage model are defined on every cell (1.0).
    """
    from app.navigator.maps.formats import (
        osm_layers,
        population_from_census,
        population_from_raster,
        read_census_grid,
        read_raster,
    )
    from app.navigator.maps.formats.coverage import (
        census_coverage,
        extent_coverage,
        osm_coverage,
        raster_coverage,
        require_cover,
        require_overlap,
    )
    from app.navigator.maps.formats.demo import demo_antennas
    from app.navigator.maps.formats.geojson import load_json

    g = spec.geometry
    share = dict.fromkeys(("population_density_ppl_per_m2", *_LAYER_KEYS), 1.0)

    def osm_checked(s: dict[str, Any], field: str, keys: tuple[str, ...]) -> Any:
        feats = _osm_features(s, data_dir)
        c = osm_coverage(g, feats)
        require_overlap(g, feats, c, field=field, label=f"OSM {s.get('dataset') or s.get('path')}")
        share.update(dict.fromkeys(keys, c))
        return feats

    req = spec.request
    src = req["sources"]
    altitude = float(spec.mission.altitude_m.mean)
    sources: dict[str, str] = {}
    b = src["buildings"]
    pop = src["population"]
    osm = None
    if b["kind"] == "osm":
        osm = osm_layers(g, osm_checked(b, "sources.buildings", ("obstacle_height_m", "sheltering")))
        obstacles, sheltering = osm.obstacle_height_m, osm.sheltering
        sources["obstacle_height_m"] = sources["sheltering"] = f"OSM {b.get('dataset') or b.get('path')}"
    else:
        obstacles = np.zeros(g.shape)
        sheltering = np.full(g.shape, float(b["sheltering"]))
        sources["obstacle_height_m"] = "none"
        sources["sheltering"] = f"uniform {b['sheltering']:g}"
    hour = pop.get("hour")
    if pop["kind"] == "uniform":
        D = np.full(g.shape, float(pop["density_ppl_per_m2"]))
        sources["population_density_ppl_per_m2"] = f"uniform {pop['density_ppl_per_m2']:g} /m2"
    elif pop["kind"] == "census":
        if pop.get("geojson") is not None:
            census = read_census_grid(pop["geojson"], population_field=pop["field"])
            label = "inline census grid"
        else:
            p = _src_path(pop, data_dir)
            census = read_census_grid(load_json(p, str(p)), population_field=pop["field"])
            label = f"census {pop.get('dataset') or p.name}"
        c = census_coverage(g, census)
        require_overlap(g, census, c, field="sources.population", label=label)
        if pop.get("geojson") is None:  # a file: it must hold the whole area
            require_cover(g, census, extent_coverage(g, census), field="sources.population", label=label)
        share["population_density_ppl_per_m2"] = c
        D = population_from_census(g, census)
        if hour is not None:
            D = population_at_hour(D, np.zeros_like(D), float(hour))
        sources["population_density_ppl_per_m2"] = label
    elif pop["kind"] == "raster":
        raster = read_raster(_src_path(pop, data_dir))
        c = raster_coverage(g, raster)
        label = f"raster {pop.get('dataset') or pop.get('path')}"
        require_overlap(g, raster, c, field="sources.population", label=label)
        require_cover(g, raster, extent_coverage(g, raster), field="sources.population", label=label)
        share["population_density_ppl_per_m2"] = c
        D = population_from_raster(g, raster, kind="count")
        sources["population_density_ppl_per_m2"] = f"raster {pop.get('dataset') or pop.get('path')}"
    else:  # osm_buildings (dasymetric)
        if pop.get("dataset") or pop.get("path"):
            same = b["kind"] == "osm" and (pop.get("dataset"), pop.get("path")) == (
                b.get("dataset"),
                b.get("path"),
            )
            if same and osm is not None:
                o: Any = osm
                share["population_density_ppl_per_m2"] = share["obstacle_height_m"]
            else:
                o = osm_layers(g, osm_checked(pop, "sources.population", ("population_density_ppl_per_m2",)))
        else:
            o = osm
            share["population_density_ppl_per_m2"] = share["obstacle_height_m"]
        assert o is not None  # validated: buildings are osm when no dataset is given
        D = population_at_hour(
            o.resident_density_ppl_per_m2,
            o.workplace_density_ppl_per_m2,
            10.0 if hour is None else float(hour),
        )
        sources["population_density_ppl_per_m2"] = f"dasymetric from OSM buildings, hour {hour or 10.0:g}"
    zones = _zones(src["no_fly"], data_dir)
    F = no_fly_layer(g, zones, altitude)
    if "polygon" in req["area"]:
        # cells whose centre lies outside the requested polygon are outside the operation: forbidden
        e, n = g.cell_centres_enu()
        lat, lon = g.enu_to_wgs84(e, n)
        inside = shapely.contains_xy(spec.area_lonlat, lon, lat)
        F = np.where(inside, F, -1.0)
    sources["no_fly"] = ", ".join(z.identifier for z in zones) or "none"
    cov = src["coverage"]
    if cov["kind"] == "uniform":
        C = np.full(g.shape, float(cov["value"]))
        sources["coverage"] = f"uniform {cov['value']:g}"
    else:
        sites = demo_antennas(g, float(cov["spacing_m"]))
        C = coverage_from_antennas(g, sites, altitude)
        sources["coverage"] = f"log-distance model, {len(sites)} antenna sites every {cov['spacing_m']:g} m"
    return Layers(g, D, obstacles, sheltering, F, C, altitude, sources), share


def compute_map(
    spec: RiskMapSpec,
    data_dir: Path,
    progress: ProgressFn | None = None,
    previous: StoredRiskMap | None = None,
) -> StoredRiskMap:
    """Layers, assessment (3.2)-(3.17) with ``np.random.default_rng(spec.seed)``, and the stored form.

    ``previous``: the version this one updates; its total gives the differential map (4.10).
    """

    def report(pct: float, phase: str) -> None:
        if progress is not None:
            progress(pct, phase)

    t0 = time.time()
    report(1.0, "building layers")
    layers, layer_coverage = build_layers_and_coverage(spec, data_dir)
    report(15.0, "layers built")
    rng = np.random.default_rng(spec.seed)
    result = assess_risk(
        layers.as_risk_layers(),
        spec.aircraft,
        spec.mission,
        spec.params,
        rng,
        lambda frac, phase: report(15.0 + 80.0 * frac, phase),
    )
    bands: dict[str, np.ndarray] = {}
    for e in EVENTS:
        r = result.events.get(e)
        bands[e] = np.asarray(r.p_casualty_per_h if r is not None else np.zeros(spec.geometry.shape))
    arrays = layers.arrays()
    for k in LAYER_BANDS:
        bands[k] = np.asarray(arrays[k], dtype=np.float64)
    meta: dict[str, Any] = {
        "inputs": spec.request,
        "label": spec.label,
        "aircraft": {"id": spec.aircraft.id, "name": spec.aircraft.name, "kind": spec.aircraft.kind.value},
        "altitude": {"mean_m": spec.mission.altitude_m.mean, "std_m": spec.mission.altitude_m.std},
        "layer_sources": dict(layers.sources),
        "layer_coverage": layer_coverage,
        "skipped_events": dict(result.skipped_events),
        "events": {
            e: {
                "rate_per_h": r.rate_per_h,
                "expected_energy_j": r.stats.expected_energy_j,
                "expected_lethal_area_m2": r.stats.expected_lethal_area_m2,
                "kernel_lost_mass": r.stats.kernel_lost_mass,
                "mean_drop_time_s": r.stats.mean_drop_time_s,
            }
            for e, r in result.events.items()
        },
        "elos_per_h": spec.params.elos_per_h,
        "previous_version": previous.version_id if previous is not None else None,
        "compute_s": None,
    }
    if previous is not None:
        bands["differential"] = differential_map(previous.total_per_h, result.total_per_h).astype(np.float64)
        meta["differential"] = {"cells_increased": int(bands["differential"].sum())}  # (4.10)
    meta["compute_s"] = round(time.time() - t0, 3)
    return StoredRiskMap(spec.key, spec.geometry, np.asarray(result.total_per_h), bands, meta)
