"""The five layers of the risk-based map (thesis §3.2) as arrays on a :class:`MapGeometry`.

Layers (each an array of shape ``geometry.shape``, row 0 = north edge), one module each:

* population density ``D`` [people/m2] (§3.2.2, :mod:`.population`): area-weighted resampling of a
  census polygon grid or a raster (:func:`area_weighted_density`, :func:`resample_raster`), or a
  dasymetric estimate from building footprints (:func:`dasymetric_population`), varying by hour
  (:func:`population_at_hour`);
* obstacles ``O`` [m] (§3.2.3, :mod:`.obstacles`): maximum obstacle height per cell
  (:func:`obstacle_layer`), heights from OSM tags (:func:`building_height_from_tags`);
* sheltering ``S`` in [0, 10] (§3.2.4, Table 3.1, :mod:`.sheltering`): :func:`sheltering_layer`, tag
  mapping :data:`SHELTERING_BY_TAG`;
* no-fly zones ``F`` in {0, -1} (§3.2.5, (3.1), :mod:`.no_fly`): :func:`no_fly_layer` over
  :class:`AirspaceZone` with vertical limits;
* coverage ``C`` in [0, 10] (§3.2.6, :mod:`.coverage`): :func:`coverage_from_antennas`,
  :func:`resample_raster`, :func:`update_coverage`.

Plus, in :mod:`.container`, the five together (:class:`Layers`), the differential map of (4.10)
(:func:`differential_map`) and a content hash (:func:`map_version_id`); and, in :mod:`.rasterise`, the
exact polygon/cell rasterisation they all use. All pure: arrays and shapely geometries in, arrays out;
no file I/O. Polygons passed to the rasterisers are in the map's local ENU metres (use
``MapGeometry.geometry_to_enu``).
"""

from app.riskmap.layers.container import Layers, differential_map, map_version_id
from app.riskmap.layers.coverage import AntennaSite, CoverageModel, coverage_from_antennas, update_coverage
from app.riskmap.layers.no_fly import AirspaceZone, VerticalLimit, no_fly_layer
from app.riskmap.layers.obstacles import building_height_from_tags, obstacle_layer
from app.riskmap.layers.population import (
    DEFAULT_DAY_PROFILE,
    DasymetricParams,
    DayProfile,
    area_weighted_density,
    building_use,
    dasymetric_population,
    population_at_hour,
)
from app.riskmap.layers.rasterise import (
    CellOverlaps,
    coverage_fraction,
    polygon_cell_overlaps,
    polygon_cell_overlaps_reference,
    resample_raster,
)
from app.riskmap.layers.sheltering import (
    SHELTERING_BY_TAG,
    building_sheltering_value,
    sheltering_layer,
    sheltering_value_for_tags,
)

__all__ = [
    "DEFAULT_DAY_PROFILE",
    "SHELTERING_BY_TAG",
    "AirspaceZone",
    "AntennaSite",
    "CellOverlaps",
    "CoverageModel",
    "DasymetricParams",
    "DayProfile",
    "Layers",
    "VerticalLimit",
    "area_weighted_density",
    "building_height_from_tags",
    "building_sheltering_value",
    "building_use",
    "coverage_fraction",
    "coverage_from_antennas",
    "dasymetric_population",
    "differential_map",
    "map_version_id",
    "no_fly_layer",
    "obstacle_layer",
    "polygon_cell_overlaps",
    "polygon_cell_overlaps_reference",
    "population_at_hour",
    "resample_raster",
    "sheltering_layer",
    "sheltering_value_for_tags",
    "update_coverage",
]
