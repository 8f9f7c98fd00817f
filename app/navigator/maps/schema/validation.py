"""Validation of a risk-map request against its limits and the carried data (every error names its field),
and the content hash that makes a submission idempotent (:func:`request_key`).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyproj
import shapely
from pydantic import ValidationError
from shapely.geometry import mapping
from shapely.geometry.base import BaseGeometry

from app.navigator.maps.exceptions import InvalidJobRequest
from app.navigator.maps.schema.datasets import DATASETS
from app.navigator.maps.schema.models import AreaIn, PopulationIn, RiskMapRequestIn
from app.riskmap import (
    Aircraft,
    MapGeometry,
    MapInputError,
    MissionProfile,
    Normal,
    PhysicsInputError,
    RiskParams,
    aircraft_from_dict,
    get_aircraft,
)

__all__ = ["MODEL_VERSION", "JobLimits", "RiskMapSpec", "request_key", "validate_request", "with_population"]


MODEL_VERSION = "cloudnav-riskmap/1"
"""Salt of the content hash: bump it when the physics changes so old results are not reused."""


@dataclass(frozen=True)
class JobLimits:
    """Limits of a request (422 above them). The deployment's values come from the settings
    (``settings.riskmap.limits()``, :mod:`app.settings`)."""

    max_cells: int = 4_000_000
    max_area_m2: float = 400e6
    max_samples: int = 1_000_000


@dataclass(frozen=True)
class RiskMapSpec:
    """A validated request: the objects the assessment needs and the canonical request (JSON)."""

    key: str
    request: dict[str, Any]
    geometry: MapGeometry
    area_lonlat: BaseGeometry
    aircraft: Aircraft
    mission: MissionProfile
    params: RiskParams
    seed: int
    label: str
    base_version: str | None


def _loc(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _prefixed(prefix: str, exc: MapInputError | PhysicsInputError) -> InvalidJobRequest:
    return InvalidJobRequest(f"{prefix}.{exc.field}" if prefix else exc.field, exc.reason)


def _canonical(v: Any) -> Any:
    """JSON values with ints turned into floats (so 50 and 50.0 hash alike) and keys sorted."""
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    if isinstance(v, int | float):
        return float(v)
    if isinstance(v, Mapping):
        return {str(k): _canonical(v[k]) for k in sorted(v)}
    if isinstance(v, list | tuple):
        return [_canonical(x) for x in v]
    return v


def request_key(canonical_request: Mapping[str, Any]) -> str:
    """Content hash of a canonical request (20 hex characters): the job id and the map version id.

    Examples
    --------
    >>> request_key({"a": 1}) == request_key({"a": 1.0})
    True
    >>> request_key({"a": 1}) == request_key({"a": 2})
    False
    """
    text = json.dumps(
        {"model": MODEL_VERSION, "request": _canonical(canonical_request)},
        sort_keys=True,
        separators=(",", ":"),
        allow_nan=False,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _area(area: AreaIn, cell_size_m: float, limits: JobLimits) -> tuple[MapGeometry, BaseGeometry, Any]:
    from app.navigator.maps.formats.geojson import CRS84, parse_geojson

    try:
        if area.bbox is not None:
            lon0, lat0, lon1, lat1 = area.bbox
            g = MapGeometry.from_wgs84_bbox(
                lon0,
                lat0,
                lon1,
                lat1,
                cell_size_m,
                max_cells=limits.max_cells,
                max_area_m2=limits.max_area_m2,
            )
            poly = shapely.box(lon0, lat0, lon1, lat1)
            return g, poly, {"bbox": [float(x) for x in area.bbox]}
    except MapInputError as exc:
        if exc.field in ("cell_count", "area_m2", "cell_size_m"):
            raise InvalidJobRequest(
                "cell_size_m" if exc.field == "cell_size_m" else f"area.{exc.field}", exc.reason
            ) from exc
        raise InvalidJobRequest("area.bbox", exc.reason) from exc
    doc = area.polygon or {}
    try:
        feats, crs = parse_geojson(doc)
    except MapInputError as exc:
        raise _prefixed("area.polygon", exc) from exc
    polys = [f.geometry for f in feats if f.geometry.geom_type in ("Polygon", "MultiPolygon")]
    if not feats:
        raise InvalidJobRequest("area.polygon", "holds no geometry")
    if len(polys) != len(feats):
        raise InvalidJobRequest("area.polygon.type", "must be a Polygon or MultiPolygon")
    poly = shapely.union_all(polys)
    if not crs.equals(CRS84):
        to_ll = pyproj.Transformer.from_crs(crs, CRS84, always_xy=True)

        def _f(xy: Any) -> Any:
            x, y = to_ll.transform(xy[:, 0], xy[:, 1])
            return shapely.get_coordinates(shapely.points(x, y))

        poly = shapely.transform(poly, _f)
    try:
        g = MapGeometry.from_wgs84_polygon(
            poly, cell_size_m, max_cells=limits.max_cells, max_area_m2=limits.max_area_m2
        )
    except MapInputError as exc:
        if exc.field in ("cell_count", "area_m2"):
            raise InvalidJobRequest(f"area.{exc.field}", exc.reason) from exc
        if exc.field == "cell_size_m":
            raise InvalidJobRequest("cell_size_m", exc.reason) from exc
        raise InvalidJobRequest("area.polygon", exc.reason) from exc
    return g, poly, {"polygon": mapping(shapely.set_precision(poly, 1e-9))}


def _dataset(name: str | None, kinds: tuple[str, ...], field: str, data_dir: Path) -> tuple[str, Path | str]:
    if name is None:
        raise InvalidJobRequest(field, "is required for this kind")
    if name not in DATASETS:
        raise InvalidJobRequest(field, f"unknown dataset {name!r}; known: {', '.join(DATASETS)}")
    kind, rel = DATASETS[name]
    if kind not in kinds:
        usable = [n for n, (k, _) in DATASETS.items() if k in kinds]
        raise InvalidJobRequest(field, f"dataset {name!r} is a {kind}; usable here: {', '.join(usable)}")
    if kind == "demo_zones":
        return kind, rel
    return kind, data_dir / rel


def _path(p: str, field: str, allow_paths: bool) -> Path:
    if not allow_paths:
        raise InvalidJobRequest(
            field, "local paths are accepted only by the CLI; use a dataset or an inline document"
        )
    path = Path(p).expanduser()
    if not path.exists():
        raise InvalidJobRequest(field, f"{p} not found")
    return path


def _check_sources(req: RiskMapRequestIn, data_dir: Path, allow_paths: bool, geometry: MapGeometry) -> None:
    """Check the sources cheaply: dataset names, paths, and parse inline documents (naming the field);
    an inline census grid must overlap the map (files are checked when the layers are built)."""
    from app.navigator.maps.formats import parse_ed269, read_census_grid, zones_from_geojson
    from app.navigator.maps.formats.coverage import census_coverage, require_overlap

    pop = req.sources.population
    if pop.kind == "uniform":
        if pop.density_ppl_per_m2 is None:
            raise InvalidJobRequest("sources.population.density_ppl_per_m2", "is required for kind 'uniform'")
    elif pop.kind == "census":
        if pop.geojson is not None:
            try:
                census = read_census_grid(pop.geojson, population_field=pop.field)
            except MapInputError as exc:
                raise _prefixed("sources.population.geojson", exc) from exc
            try:
                cov = census_coverage(geometry, census)
                require_overlap(
                    geometry, census, cov, field="sources.population.geojson", label="the census grid"
                )
            except MapInputError as exc:
                raise InvalidJobRequest(exc.field, exc.reason) from exc
        elif pop.path is not None:
            _path(pop.path, "sources.population.path", allow_paths)
        else:
            _dataset(pop.dataset, ("census",), "sources.population.dataset", data_dir)
    elif pop.kind == "raster":
        if pop.path is not None:
            _path(pop.path, "sources.population.path", allow_paths)
        else:
            _dataset(pop.dataset, ("raster",), "sources.population.dataset", data_dir)
    elif pop.kind == "osm_buildings":
        b = req.sources.buildings
        if pop.path is not None:
            _path(pop.path, "sources.population.path", allow_paths)
        elif pop.dataset is not None:
            _dataset(pop.dataset, ("osm_pbf", "osm_geojson"), "sources.population.dataset", data_dir)
        elif b.kind != "osm":
            raise InvalidJobRequest(
                "sources.population.dataset", "is required unless sources.buildings is osm"
            )
    b = req.sources.buildings
    if b.kind == "osm":
        if b.path is not None:
            _path(b.path, "sources.buildings.path", allow_paths)
        else:
            _dataset(b.dataset, ("osm_pbf", "osm_geojson"), "sources.buildings.dataset", data_dir)
    for i, z in enumerate(req.sources.no_fly):
        where = f"sources.no_fly[{i}]"
        if z.kind == "demo":
            _dataset(z.dataset, ("demo_zones",), f"{where}.dataset", data_dir)
            continue
        if z.document is not None:
            try:
                if z.kind == "geojson":
                    zones_from_geojson(z.document)
                else:
                    parse_ed269(z.document)
            except MapInputError as exc:
                raise _prefixed(f"{where}.document", exc) from exc
        elif z.path is not None:
            _path(z.path, f"{where}.path", allow_paths)
        elif z.kind == "ed269":
            _dataset(z.dataset, ("ed269",), f"{where}.dataset", data_dir)
        else:
            raise InvalidJobRequest(f"{where}.document", "is required for kind 'geojson'")


def _mission(req: RiskMapRequestIn) -> MissionProfile:
    names = {
        "altitude_m": "altitude_m",
        "wind_speed_mps": "wind.speed_mps",
        "wind_direction_rad": "wind.direction_rad",
    }
    try:
        return MissionProfile(
            altitude_m=Normal(req.altitude_m.mean, req.altitude_m.std),
            wind_speed_mps=Normal(req.wind.speed_mps.mean, req.wind.speed_mps.std),
            wind_direction_rad=Normal(req.wind.direction_rad.mean, req.wind.direction_rad.std),
            required_coverage=req.required_coverage,
        )
    except PhysicsInputError as exc:
        head, _, rest = exc.field.partition(".")
        field = names.get(head, head) + (f".{rest}" if rest else "")
        raise InvalidJobRequest(field, exc.reason) from exc


def validate_request(
    body: Any,
    limits: JobLimits | None = None,
    *,
    data_dir: Path | None = None,
    allow_paths: bool = False,
) -> RiskMapSpec:
    """Validate a request body (JSON-like) into a :class:`RiskMapSpec`.

    Raises
    ------
    InvalidJobRequest
        Naming the first failing field (``area.polygon``, ``aircraft``, ``aircraft.glide_speed_mps``,
        ``altitude_m.mean``, ``area.cell_count``, ``sources.no_fly[0].document.UASZoneList``, ...).

    Examples
    --------
    >>> s = validate_request({"area": {"bbox": [9.18, 45.46, 9.19, 45.47]}, "aircraft": "phantom4",
    ...                       "cell_size_m": 50})
    >>> s.geometry.shape, s.aircraft.id, s.key == validate_request(s.request).key
    ((23, 16), 'phantom4', True)
    >>> validate_request({"area": {"bbox": [9.18, 45.46, 9.19, 45.47]}, "aircraft": "zeppelin"})
    Traceback (most recent call last):
    ...
    app.navigator.maps.exceptions.InvalidJobRequest: aircraft: unknown aircraft 'zeppelin'; ...
    """
    from app.resources import default_datasets_dir

    limits = limits or JobLimits()
    data_dir = data_dir or default_datasets_dir()
    if not isinstance(body, Mapping):
        raise InvalidJobRequest("body", "must be a JSON object")
    try:
        req = RiskMapRequestIn.model_validate(body)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and p.startswith(("str", "dict["))))
        raise InvalidJobRequest(_loc(loc) or "body", err["msg"]) from None
    if req.params.n_samples > limits.max_samples:
        raise InvalidJobRequest("params.n_samples", f"must be <= {limits.max_samples}")
    geometry, area_ll, area_canon = _area(req.area, req.cell_size_m, limits)
    try:
        if isinstance(req.aircraft, str):
            aircraft = get_aircraft(req.aircraft)
        else:
            aircraft = aircraft_from_dict(req.aircraft)
    except PhysicsInputError as exc:
        if isinstance(req.aircraft, str):
            raise InvalidJobRequest("aircraft", exc.reason) from exc
        raise _prefixed("aircraft", exc) from exc
    mission = _mission(req)
    try:
        params = RiskParams(
            n_samples=req.params.n_samples,
            person_radius_m=req.params.person_radius_m,
            person_height_m=req.params.person_height_m,
            alpha_j=req.params.alpha_j,
            beta_j=req.params.beta_j,
            max_kernel_radius_m=req.params.max_kernel_radius_m,
            events=tuple(req.params.events),
            fft_workers=1,
        )
    except PhysicsInputError as exc:
        raise _prefixed("params", exc) from exc
    _check_sources(req, data_dir, allow_paths, geometry)
    canon = req.model_dump(mode="json", exclude={"label"})
    canon["area"] = area_canon
    if req.base_version is None:
        canon.pop("base_version")
    key = request_key(canon)
    return RiskMapSpec(
        key=key,
        request={**canon, "label": req.label},
        geometry=geometry,
        area_lonlat=area_ll,
        aircraft=aircraft,
        mission=mission,
        params=params,
        seed=req.params.seed,
        label=req.label,
        base_version=req.base_version,
    )


def with_population(request: Mapping[str, Any], population: Any, base_version: str) -> dict[str, Any]:
    """A request like ``request`` with a new population layer, recording the version it updates.

    ``population`` is validated as :class:`PopulationIn`; errors name ``population.<field>``.
    """
    if not isinstance(population, Mapping):
        raise InvalidJobRequest("population", "must be a JSON object")
    try:
        pop = PopulationIn.model_validate(population)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise InvalidJobRequest(_loc(("population", *err["loc"])), err["msg"]) from None
    out: dict[str, Any] = json.loads(json.dumps(dict(request)))
    out.setdefault("sources", {})["population"] = pop.model_dump(mode="json")
    out["base_version"] = base_version
    return out
