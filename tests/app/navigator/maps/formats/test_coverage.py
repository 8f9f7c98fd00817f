"""Coverage of the map by each source, and the refusal of a source that misses the map (a census file
in another CRS than it declares gives an all-zero layer, a map that says "safe everywhere")."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely

from app.navigator.maps.formats.coverage import (
    census_coverage,
    osm_coverage,
    raster_coverage,
    require_overlap,
)
from app.navigator.maps.formats.exceptions import MapDataError, SourceOutsideAreaError
from app.navigator.maps.formats.osm import OsmFeatures
from app.navigator.maps.formats.population import CensusGrid, Raster, read_census_grid
from app.riskmap.geometry import MapGeometry, parse_crs

MILAN = (9.188, 45.463, 9.192, 45.466)


@pytest.fixture(scope="module")
def milan() -> MapGeometry:
    return MapGeometry.from_wgs84_bbox(*MILAN, 20.0)


def relabelled(datasets: Path, tmp_path: Path, crs: str) -> Path:
    """The Milan census (EPSG:32632 metres) with its CRS member saying ``crs``: valid, but wrong."""
    doc = json.loads((datasets / "population" / "milan_istat2021_500m.geojson").read_text(encoding="utf-8"))
    doc["crs"]["properties"]["name"] = crs
    p = tmp_path / f"milan_as_{crs.replace(':', '_')}.geojson"
    p.write_text(json.dumps(doc), encoding="utf-8")
    return p


def test_right_crs_covers_every_cell(datasets: Path, milan: MapGeometry) -> None:
    census = read_census_grid(datasets / "population" / "milan_istat2021_500m.geojson")
    assert census_coverage(milan, census) == 1.0
    require_overlap(milan, census, 1.0, field="sources.population", label="census")  # no error


@pytest.mark.parametrize("crs", ["EPSG:4326", "EPSG:3857"])
def test_wrong_crs_covers_nothing_and_is_refused(
    datasets: Path, tmp_path: Path, milan: MapGeometry, crs: str
) -> None:
    census = read_census_grid(relabelled(datasets, tmp_path, crs))
    assert census.crs == parse_crs(crs)
    cov = census_coverage(milan, census)
    assert cov == 0.0
    with pytest.raises(SourceOutsideAreaError) as err:
        require_overlap(milan, census, cov, field="sources.population", label="census milan_as.geojson")
    e = err.value
    assert isinstance(e, MapDataError) and e.field == "sources.population"
    assert e.reason.startswith("census milan_as.geojson does not overlap the requested area")
    assert f"x 477000..543500, y 5.001e+06..5.0545e+06 in {crs}" in e.reason  # the source's extent
    area = "the area's is E -160..160 m, N -170..170 m (lon 9.18795..9.19205, lat 45.46297..45.46603)"
    assert area in e.reason
    if crs == "EPSG:3857":  # a valid position, hundreds of km south-west of the map
        assert "its extent in the map's CRS is E -413238..-360903 m, N -495593..-452699 m" in e.reason
    else:  # lat 5e6 degrees: no position at all
        assert "has no position in the map's CRS: outside the valid range of EPSG:4326" in e.reason


def test_partial_coverage_is_the_share_of_cells(milan: MapGeometry) -> None:
    lon_mid = (MILAN[0] + MILAN[2]) / 2
    west = shapely.box(MILAN[0] - 0.01, MILAN[1] - 0.01, lon_mid, MILAN[3] + 0.01)
    census = CensusGrid(np.array([west]), np.array([100.0]), parse_crs("OGC:CRS84"))
    cov = census_coverage(milan, census)
    assert cov == pytest.approx(0.5, abs=1.0 / milan.cols)  # half the columns, give or take one
    e, n = milan.cell_centres_enu()
    _lat, lon = milan.enu_to_wgs84(e, n)
    assert cov == np.count_nonzero(lon < lon_mid) / lon.size  # the independent count


def test_raster_coverage_counts_pixels_holding_data(milan: MapGeometry) -> None:
    crs = parse_crs("OGC:CRS84")
    # two pixels side by side over the map, the east one nodata
    lon_mid = (MILAN[0] + MILAN[2]) / 2
    w = lon_mid - (MILAN[0] - 0.01)
    t = (w, 0.0, MILAN[0] - 0.01, 0.0, -0.05, MILAN[3] + 0.02)
    r = Raster(np.array([[3.0, -9.0]]), t, crs, -9.0)
    e, n = milan.cell_centres_enu()
    _lat, lon = milan.enu_to_wgs84(e, n)
    assert raster_coverage(milan, r) == np.count_nonzero(lon < lon_mid) / lon.size
    far = Raster(np.ones((2, 2)), (0.01, 0.0, 20.0, 0.0, -0.01, 50.0), crs, None)
    assert raster_coverage(milan, far) == 0.0
    with pytest.raises(SourceOutsideAreaError, match=r"raster x\.tif does not overlap"):
        require_overlap(milan, far, 0.0, field="sources.population", label="raster x.tif")


def test_osm_extent(milan: MapGeometry) -> None:
    inside = OsmFeatures(buildings=[(shapely.box(9.1, 45.4, 9.3, 45.5), {})])
    assert osm_coverage(milan, inside) == 1.0
    helsinki = OsmFeatures(buildings=[(shapely.box(24.9, 60.1, 25.0, 60.2), {})])
    assert osm_coverage(milan, helsinki) == 0.0
    with pytest.raises(SourceOutsideAreaError, match="its extent in the map's CRS is E"):
        require_overlap(milan, helsinki, 0.0, field="sources.buildings", label="OSM helsinki")
    with pytest.raises(SourceOutsideAreaError, match="it holds no features"):
        require_overlap(milan, OsmFeatures(), 0.0, field="sources.buildings", label="OSM empty")


def test_a_file_must_hold_the_whole_area_in_its_extent(milan: MapGeometry) -> None:
    from app.navigator.maps.formats.coverage import extent_coverage, require_cover

    crs = parse_crs("OGC:CRS84")
    lon_mid = (MILAN[0] + MILAN[2]) / 2
    west = CensusGrid(np.array([shapely.box(MILAN[0] - 0.01, MILAN[1] - 0.01, lon_mid, MILAN[3] + 0.01)]),
                      np.array([100.0]), crs)
    share = extent_coverage(milan, west)
    assert share == census_coverage(milan, west)  # one cell: its extent is the cell
    with pytest.raises(SourceOutsideAreaError) as err:
        require_cover(milan, west, share, field="sources.population", label="census west.geojson")
    reason = err.value.reason
    head = f"census west.geojson does not cover the requested area ({100 * (1 - share):.0f} % of its cells"
    assert reason.startswith(head)
    assert "its extent in the map's CRS is E " in reason and "the area's is E -160..160 m" in reason
    # a nodata pixel inside the extent is the file's own word about that place: accepted
    t = (0.02, 0.0, MILAN[0] - 0.01, 0.0, -0.02, MILAN[3] + 0.01)
    holey = Raster(np.array([[-9.0]]), t, crs, -9.0)
    assert raster_coverage(milan, holey) == 0.0 and extent_coverage(milan, holey) == 1.0
    require_cover(milan, holey, 1.0, field="sources.population", label="raster")
    # none of it: the reason of require_overlap (the wrong-CRS hint)
    far = CensusGrid(np.array([shapely.box(20.0, 50.0, 20.1, 50.1)]), np.ones(1), crs)
    assert extent_coverage(milan, far) == 0.0
    with pytest.raises(SourceOutsideAreaError, match="does not overlap the requested area"):
        require_cover(milan, far, 0.0, field="sources.population", label="census far")
