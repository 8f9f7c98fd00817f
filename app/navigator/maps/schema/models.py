"""The public schema of a risk-map request (pydantic): area, aircraft, altitude, wind, sources, parameters.
Unknown fields are refused; cross-field rules live in :mod:`.validation`.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

__all__ = [
    "AreaIn",
    "BuildingsIn",
    "CoverageIn",
    "NormalIn",
    "ParamsIn",
    "PopulationIn",
    "RiskMapRequestIn",
    "SourcesIn",
    "WindIn",
    "ZoneSourceIn",
]


class _In(BaseModel):
    model_config = ConfigDict(extra="forbid")


class NormalIn(_In):
    """A normal distribution N(mean, std)."""

    mean: float
    std: float = Field(default=0.0, ge=0)


class AreaIn(_In):
    """Exactly one of ``bbox`` ([min_lon, min_lat, max_lon, max_lat], WGS84) or ``polygon`` (a GeoJSON
    Polygon/MultiPolygon geometry or Feature; a legacy ``crs`` member selects its CRS, default WGS84).
    Cells outside a polygon are forbidden."""

    bbox: list[float] | None = Field(default=None, min_length=4, max_length=4)
    polygon: dict[str, Any] | None = None

    @model_validator(mode="after")
    def _one(self) -> AreaIn:
        if (self.bbox is None) == (self.polygon is None):
            raise ValueError("give exactly one of bbox or polygon")
        return self


class WindIn(_In):
    """Wind speed and the NED direction it blows towards (0 = north, pi/2 = east), §3.3.5."""

    speed_mps: NormalIn = Field(default_factory=lambda: NormalIn(mean=5.0, std=1.0))
    direction_rad: NormalIn = Field(default_factory=lambda: NormalIn(mean=-0.52, std=0.0))


class PopulationIn(_In):
    """Population layer D: ``census`` (dataset or inline GeoJSON grid with a people count per cell),
    ``osm_buildings`` (dasymetric from OSM buildings: dataset), ``raster`` (people per pixel GeoTIFF:
    dataset), ``uniform`` (``density_ppl_per_m2``). ``hour``: local hour of day (time-varying
    population, §3.2.2)."""

    kind: Literal["census", "osm_buildings", "raster", "uniform"]
    dataset: str | None = None
    geojson: dict[str, Any] | None = None
    path: str | None = None
    field: str = "population"
    density_ppl_per_m2: float | None = Field(default=None, ge=0)
    hour: float | None = Field(default=None, ge=0, lt=24)


class BuildingsIn(_In):
    """Obstacles O and sheltering S: ``osm`` (dataset or path: heights and Table 3.1 sheltering) or
    ``none`` (no obstacles, uniform ``sheltering``, 2.5 = no information, §3.4.1)."""

    kind: Literal["osm", "none"] = "none"
    dataset: str | None = None
    path: str | None = None
    sheltering: float = Field(default=2.5, ge=0, le=10)


class ZoneSourceIn(_In):
    """No-fly zones F with their vertical limits: ``geojson`` (inline ``document``: polygons with
    optional ``lower_m``/``upper_m``), ``ed269`` (inline EUROCAE ED-269 ``document``, or dataset),
    ``demo`` (a dataset of fictitious zones)."""

    kind: Literal["geojson", "ed269", "demo"]
    document: dict[str, Any] | None = None
    dataset: str | None = None
    path: str | None = None


class CoverageIn(_In):
    """Coverage C: ``antennas`` (log-distance model of antenna sites on a grid of ``spacing_m``) or
    ``uniform`` (``value`` in [0, 10])."""

    kind: Literal["antennas", "uniform"] = "antennas"
    spacing_m: float = Field(default=1200.0, gt=0)
    value: float = Field(default=10.0, ge=0, le=10)


class SourcesIn(_In):
    population: PopulationIn = Field(
        default_factory=lambda: PopulationIn(kind="uniform", density_ppl_per_m2=0.0)
    )
    buildings: BuildingsIn = Field(default_factory=BuildingsIn)
    no_fly: list[ZoneSourceIn] = Field(default_factory=list)
    coverage: CoverageIn = Field(default_factory=CoverageIn)


class ParamsIn(_In):
    """Model parameters (RiskParams) and the seed of the Monte Carlo."""

    n_samples: int = Field(default=100_000, ge=100)
    seed: int = Field(default=0, ge=0)
    person_radius_m: float = Field(default=0.25, gt=0)
    person_height_m: float = Field(default=1.75, gt=0)
    alpha_j: float = Field(default=1e6, gt=0)
    beta_j: float = Field(default=34.0, gt=0)
    max_kernel_radius_m: float | None = Field(default=None, ge=0)
    events: list[Literal["ballistic", "glide", "parachute", "flyaway"]] = Field(
        default_factory=lambda: ["ballistic", "glide", "parachute", "flyaway"]  # type: ignore[arg-type]
    )


class RiskMapRequestIn(_In):
    """``POST /api/v1/riskmaps``: what to assess. ``label`` is for people and does not change the map."""

    area: AreaIn
    cell_size_m: float = Field(default=10.0, gt=0)
    aircraft: str | dict[str, Any]
    altitude_m: NormalIn = Field(default_factory=lambda: NormalIn(mean=50.0, std=5.0))
    wind: WindIn = Field(default_factory=WindIn)
    required_coverage: float = Field(default=4.0, ge=0, le=10)
    sources: SourcesIn = Field(default_factory=SourcesIn)
    params: ParamsIn = Field(default_factory=ParamsIn)
    label: str = Field(default="", max_length=200)
    base_version: str | None = Field(
        default=None, description="the version this one updates (its differential map (4.10) is recorded)"
    )

    @field_validator("aircraft")
    @classmethod
    def _aircraft_not_empty(cls, v: str | dict[str, Any]) -> str | dict[str, Any]:
        if isinstance(v, str) and not v.strip():
            raise ValueError("must be an aircraft id or an aircraft object")
        return v
