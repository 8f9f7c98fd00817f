"""Population layers from the ISTAT census grid and the WorldPop raster: conservation and an
independent point-sampling reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import rasterio
import shapely

from app.navigator.maps.formats.exceptions import MalformedGeoJSONError, MapDataError, RasterFormatError
from app.navigator.maps.formats.population import (
    CensusGrid,
    census_population_in,
    population_from_census,
    population_from_raster,
    read_census_grid,
    read_raster,
)
from app.riskmap.geometry import MapGeometry


@pytest.fixture(scope="module")
def census(datasets: Path) -> CensusGrid:
    return read_census_grid(datasets / "population" / "milan_istat2021_500m.geojson")


def test_census_file_is_read_whole(census: CensusGrid) -> None:
    assert census.crs.to_epsg() == 32632
    assert census.polygons.size == 6687  # README: 6,687 cells
    # the file's pop_density (people/km2) is population / 0.25 km2: our areas agree
    areas = shapely.area(census.polygons)
    np.testing.assert_allclose(areas, 250_000.0)


@pytest.mark.parametrize(
    ("cell", "lat", "lon"), [(50.0, 45.4642, 9.19), (37.0, 45.50, 9.25), (10.0, 45.47, 9.18)]
)
def test_census_resampling_conserves_people(census: CensusGrid, cell: float, lat: float, lon: float) -> None:
    size = 2000.0 if cell > 20 else 800.0
    n = int(size / cell)
    g = MapGeometry(rows=n, cols=n + 3, cell_size_m=cell, anchor_lat_deg=lat, anchor_lon_deg=lon)
    D = population_from_census(g, census)
    assert D.shape == g.shape and D.min() >= 0
    total = float((D * g.cell_area_m2).sum())
    expected = census_population_in(g, census)
    assert expected > 1000
    assert total == pytest.approx(expected, rel=1e-6)  # stated tolerance: 1e-6 relative


def test_census_whole_metro_total(census: CensusGrid) -> None:
    # a map covering the whole metropolitan grid holds every person of the census
    g = MapGeometry.from_wgs84_bbox(8.65, 45.15, 9.60, 45.70, 500.0)
    D = population_from_census(g, census)
    assert (D * g.cell_area_m2).sum() == pytest.approx(census.population.sum(), rel=1e-9)


def test_census_resampling_matches_point_sampling(census: CensusGrid) -> None:
    # independent reference: 10 x 10 sample points per cell, each takes the density of the census
    # polygon that contains it
    g = MapGeometry(rows=30, cols=30, cell_size_m=100.0, anchor_lat_deg=45.4642, anchor_lon_deg=9.19)
    D = population_from_census(g, census)
    k = 10
    sub = (np.arange(k) + 0.5) / k - 0.5
    r, c = np.meshgrid(np.arange(g.rows), np.arange(g.cols), indexing="ij")
    zero = np.zeros((k, k))
    rr = (r[..., None, None] + sub[:, None] + zero).reshape(g.rows, g.cols, -1)
    cc = (c[..., None, None] + sub[None, :] + zero).reshape(g.rows, g.cols, -1)
    e, n = g.cell_to_enu(rr, cc)
    x, y = g.to_crs(e.ravel(), n.ravel(), census.crs)
    tree = shapely.STRtree(census.polygons)
    pts = shapely.points(x, y)
    pi, ci = tree.query(pts, predicate="within")
    dens = np.zeros(pts.size)
    dens[pi] = census.population[ci] / shapely.area(census.polygons[ci])
    ref = dens.reshape(g.rows, g.cols, -1).mean(axis=2)
    assert np.abs(D - ref).max() < 0.08 * D.max()
    assert D.sum() == pytest.approx(ref.sum(), rel=5e-3)


def test_census_bad_field(tmp_path: Path) -> None:
    doc = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {"population": -3},
                "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [1, 1], [0, 0]]]},
            }
        ],
    }
    with pytest.raises(MalformedGeoJSONError) as ei:
        read_census_grid(doc)
    assert ei.value.field == "features[0].properties.population"


def test_worldpop_resampling_conserves_people(datasets: Path) -> None:
    path = datasets / "population" / "burundi_worldpop.tif"
    r = read_raster(path)
    assert r.crs.to_epsg() == 4326 and r.nodata == 65535
    g = MapGeometry(rows=40, cols=50, cell_size_m=500.0, anchor_lat_deg=-3.38, anchor_lon_deg=29.36)
    D = population_from_raster(g, r)
    # independent reference in the raster's own lon/lat frame: people x (share of pixel in the map)
    outline = g.enu_geometry_to_crs(shapely.segmentize(g.footprint_enu(), 50.0), "EPSG:4326")
    with rasterio.open(path) as ds:
        vals = ds.read(1).astype(float)
        rows, cols = np.nonzero(vals != ds.nodata)
        xs0, ys0 = rasterio.transform.xy(ds.transform, rows, cols, offset="ul")
        xs1, ys1 = rasterio.transform.xy(ds.transform, rows, cols, offset="lr")
    boxes = shapely.box(
        np.minimum(xs0, xs1), np.minimum(ys0, ys1), np.maximum(xs0, xs1), np.maximum(ys0, ys1)
    )
    share = shapely.area(shapely.intersection(boxes, outline)) / shapely.area(boxes)
    expected = float(np.sum(vals[rows, cols] * share))
    assert expected > 10_000
    # lon/lat-area shares vs metric shares differ by the variation of cos(lat) across one pixel only
    assert (D * g.cell_area_m2).sum() == pytest.approx(expected, rel=1e-4)


def test_worldpop_nodata_is_not_people(datasets: Path) -> None:
    r = read_raster(datasets / "population" / "burundi_worldpop.tif")
    g = MapGeometry.from_wgs84_bbox(29.02, -4.50, 30.86, -2.34, 2000.0)
    D = population_from_raster(g, r)
    valid = r.values[r.values != r.nodata]
    assert (D * g.cell_area_m2).sum() == pytest.approx(valid.sum(), rel=1e-6)


def test_raster_errors(tmp_path: Path) -> None:
    bad = tmp_path / "x.tif"
    bad.write_bytes(b"not a tiff")
    with pytest.raises(RasterFormatError):
        read_raster(bad)


def _latin1_census(tmp_path: Path) -> Path:
    doc = (
        '{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": '
        '{"comune": "Città di Milano", "population": 12.0}, "geometry": {"type": "Polygon", '
        '"coordinates": [[[9.18, 45.46], [9.19, 45.46], [9.19, 45.47], [9.18, 45.46]]]}}]}'
    )
    p = tmp_path / "census_latin1.geojson"
    p.write_bytes(doc.encode("latin-1"))
    return p


def test_census_that_is_not_utf8_is_refused_naming_the_file(tmp_path: Path) -> None:
    """A Latin-1 census file: a typed error naming the file and the bad byte, not UnicodeDecodeError."""
    p = _latin1_census(tmp_path)
    with pytest.raises(MapDataError) as err:
        read_census_grid(p)
    assert err.value.field == str(p)
    assert err.value.reason.startswith("is not UTF-8 text (byte 0xe0 at offset")
    assert not isinstance(err.value, UnicodeDecodeError)


def test_every_text_reader_refuses_non_utf8(tmp_path: Path, datasets: Path) -> None:
    """GeoJSON zones, ED-269 and the OSM GeoJSON directory decode through the same checked path."""
    from app.navigator.maps.formats import read_ed269, read_geojson, read_osm_geojson_dir

    p = _latin1_census(tmp_path)
    for read in (read_geojson, read_ed269):
        with pytest.raises(MapDataError, match="is not UTF-8 text") as err:
            read(p)
        assert err.value.field == str(p)
    osm = tmp_path / "osm"
    osm.mkdir()
    (osm / "buildings.geojson").write_bytes(p.read_bytes())
    with pytest.raises(MapDataError, match="is not UTF-8 text") as err:
        read_osm_geojson_dir(osm)
    assert err.value.field == str(osm / "buildings.geojson")
