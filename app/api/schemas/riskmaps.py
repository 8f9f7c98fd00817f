"""Risk-map jobs: the request (the Map Manager's :class:`~app.navigator.maps.schema.RiskMapRequestIn`, with
the rules that depend on a ``kind`` made discriminated unions) and the job resource.

The unions narrow the Map Manager's models (each variant is a subclass of the model it narrows), so the
OpenAPI document says e.g. that a ``uniform`` population needs ``density_ppl_per_m2``; what needs the data
folder or parses documents (dataset names, inline GeoJSON / ED-269, limits) stays in
:func:`~app.navigator.maps.schema.validate_request`, which raises errors naming the field.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field

from app.api.schemas.common import PublicModel
from app.navigator.maps.jobs import JobState
from app.navigator.maps.schema import PopulationIn, RiskMapRequestIn, SourcesIn, ZoneSourceIn


# ----------------------------------------------------------------------------------- population (D)
class CensusPopulation(PopulationIn):
    """A census grid with a people count per cell: a ``dataset``, or an inline ``geojson``."""

    kind: Literal["census"]


class OsmBuildingsPopulation(PopulationIn):
    """Dasymetric population from OSM buildings (a ``dataset``; default: the buildings source's)."""

    kind: Literal["osm_buildings"]


class RasterPopulation(PopulationIn):
    """People per pixel from a GeoTIFF ``dataset``."""

    kind: Literal["raster"]


class UniformPopulation(PopulationIn):
    """The same density everywhere."""

    kind: Literal["uniform"]
    density_ppl_per_m2: float = Field(ge=0, allow_inf_nan=False, description="people per square metre")


PopulationCreate = Annotated[
    CensusPopulation | OsmBuildingsPopulation | RasterPopulation | UniformPopulation,
    Field(discriminator="kind"),
]
"""A population layer, by ``kind``: the body of ``PUT /riskmaps/{id}/population`` too."""


# ----------------------------------------------------------------------------------- no-fly zones (F)
class GeoJsonZones(ZoneSourceIn):
    """Polygons with optional ``lower_m`` / ``upper_m`` in an inline GeoJSON ``document``."""

    kind: Literal["geojson"]
    document: dict[str, Any]


class Ed269Zones(ZoneSourceIn):
    """A EUROCAE ED-269 zone list: an inline ``document`` or a ``dataset``."""

    kind: Literal["ed269"]


class DemoZones(ZoneSourceIn):
    """A dataset of fictitious zones (``helsinki_demo_zones``, ``milan_demo_zones``)."""

    kind: Literal["demo"]
    dataset: str


ZoneSourceCreate = Annotated[GeoJsonZones | Ed269Zones | DemoZones, Field(discriminator="kind")]


class SourcesCreate(SourcesIn):
    population: PopulationCreate = Field(
        default_factory=lambda: UniformPopulation(kind="uniform", density_ppl_per_m2=0.0)
    )
    no_fly: list[ZoneSourceCreate] = Field(default_factory=list)


class RiskMapCreate(RiskMapRequestIn):
    """``POST /api/v1/riskmaps``: what to assess. ``label`` is for people and does not change the map."""

    sources: SourcesCreate = Field(default_factory=SourcesCreate)


# ----------------------------------------------------------------------------------- the job
class RiskMapLinks(PublicModel):
    self: str
    raster: str
    preview: str
    stats: str


class RiskMapJobPublic(PublicModel):
    """A risk-map job (its id is the content hash of its inputs, and the id of the version it makes)."""

    id: str
    state: JobState
    percent: float
    phase: str
    seq: int = Field(description="increases with every state change (the stream's order)")
    attempt: int
    version_id: str | None
    base_version: str | None
    label: str
    error: dict[str, Any] | None
    stats: dict[str, Any] | None
    created_unix_s: float
    updated_unix_s: float
    heartbeat_unix_s: float | None
    links: RiskMapLinks
    # once succeeded
    geometry: dict[str, Any] | None = Field(default=None, description="MapGeometry (succeeded jobs)")
    bands: list[str] | None = Field(default=None, description="'total' and the stored bands")
    aircraft: dict[str, Any] | None = None
    previous_version: str | None = None
    differential: dict[str, Any] | None = None
    wgs84_bounds: list[float] | None = None


class RiskMapVersionPublic(PublicModel):
    """A stored map version."""

    version_id: str
    job_id: str
    label: str
    aircraft_id: str
    previous_version: str | None
    created_unix_s: float
    summary: dict[str, Any] | None


class RiskMapsPublic(PublicModel):
    """Jobs, newest first, and the stored versions."""

    jobs: list[RiskMapJobPublic]
    versions: list[RiskMapVersionPublic]
