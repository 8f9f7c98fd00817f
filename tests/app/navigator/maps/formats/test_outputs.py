"""Outputs: GeoTIFF georeferencing checked through rasterio, PNG preview, JSON statistics."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyproj
import pytest
import rasterio
import rasterio.warp
from PIL import Image

from app.navigator.maps.formats.outputs import (
    compute_statistics,
    map_version_id,
    render_preview,
    write_geotiff,
    write_map_bundle,
    write_png_preview,
    write_statistics_json,
)
from app.riskmap.exceptions import LayerShapeError
from app.riskmap.geometry import MapGeometry

G = MapGeometry(rows=45, cols=70, cell_size_m=20.0, anchor_lat_deg=45.4642, anchor_lon_deg=9.19)


def _risk(seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    events = {k: 10 ** rng.uniform(-10, -5, G.shape) for k in ("ballistic", "glide", "parachute", "flyaway")}
    total = sum(events.values())
    total[3:8, 10:20] = -1.0
    return {**events, "total": total}


def test_geotiff_crs_transform_values(tmp_path: Path) -> None:
    bands = _risk() | {"sheltering": np.full(G.shape, 2.5)}
    p = write_geotiff(tmp_path / "risk.tif", G, bands, tags={"version_id": "abc"})
    with rasterio.open(p) as ds:
        assert ds.count == len(bands) and ds.shape == G.shape
        assert ds.descriptions == tuple(bands)
        assert pyproj.CRS.from_wkt(ds.crs.to_wkt()).equals(G.local_crs)
        assert tuple(ds.transform)[:6] == pytest.approx(G.geotransform())
        for i, a in enumerate(bands.values(), start=1):
            np.testing.assert_array_equal(ds.read(i), a)
        assert ds.tags()["version_id"] == "abc"
        # georeferencing: pixel centres reprojected by GDAL/PROJ land on our cell centres
        rows = np.array([0, 22, 44])
        cols = np.array([0, 35, 69])
        xs, ys = rasterio.transform.xy(ds.transform, rows, cols)
        lon, lat = rasterio.warp.transform(ds.crs, "EPSG:4326", xs, ys)
    lat_ref, lon_ref = G.cell_to_wgs84(rows, cols)
    np.testing.assert_allclose(lat, lat_ref, atol=1e-9)
    np.testing.assert_allclose(lon, lon_ref, atol=1e-9)


def test_geotiff_rejects_wrong_shape(tmp_path: Path) -> None:
    with pytest.raises(LayerShapeError, match=r"bands\.total"):
        write_geotiff(tmp_path / "x.tif", G, {"total": np.zeros((3, 3))})


def test_png_preview_size_colours_and_elos(tmp_path: Path) -> None:
    risk = _risk()["total"]
    size = write_png_preview(tmp_path / "risk.png", risk, scale=4)
    with Image.open(tmp_path / "risk.png") as img:
        assert img.format == "PNG" and img.mode == "RGB"
        assert img.size == size == (G.cols * 4 + 110, max(G.rows * 4, 256))
        a = np.asarray(img)
    assert (a[3 * 4 + 1, 10 * 4 + 1] == 0).all()  # forbidden cell is black
    # cell colours increase monotonically in the colour bar's "green+red" for a rising risk
    ramp = np.logspace(-10, -4, 61)[None, :]
    r = np.asarray(render_preview(ramp, scale=1, elos=None))[0, :61].astype(int)
    assert (np.diff(r[:, 1]) >= -1).all()
    # the ELOS line: pure red pixels in the colour-bar column, at the 1e-6 height of the bar
    bar = a[:, G.cols * 4 + 10 : G.cols * 4 + 27]
    red_rows = np.flatnonzero(((bar[..., 0] > 200) & (bar[..., 1] < 50) & (bar[..., 2] < 50)).any(axis=1))
    H = a.shape[0]
    expected_y = 18 + (1 - 4 / 6) * (H - 10 - 18 - 1)  # 1e-6 sits 4 decades above 1e-10 of 6
    assert red_rows.size and abs(red_rows.mean() - expected_y) < 2


def test_png_default_scale_reaches_256_rows(tmp_path: Path) -> None:
    w, h = write_png_preview(tmp_path / "small.png", np.full((10, 20), 1e-7))
    assert (w, h) == (20 * 26 + 110, 260)


def test_statistics_against_numpy(tmp_path: Path) -> None:
    bands = _risk(1)
    forb = bands["total"] < 0
    st = compute_statistics(G, bands, layers={"sheltering": np.full(G.shape, 2.5)}, version_id="v1")
    assert st["forbidden_share"] == pytest.approx(forb.mean())
    for name, a in bands.items():
        ok = a[~forb]
        b = st["bands"][name]
        assert b["min"] == pytest.approx(ok.min()) and b["max"] == pytest.approx(ok.max())
        assert b["mean"] == pytest.approx(ok.mean())
        assert b["share_above_elos"] == pytest.approx((ok > 1e-6).mean())
        assert b["area_above_elos_m2"] == pytest.approx((ok > 1e-6).sum() * 400.0)
    assert st["layers"]["sheltering"] == {"min": 2.5, "max": 2.5, "mean": 2.5}
    p = write_statistics_json(tmp_path / "stats.json", st)
    assert json.loads(p.read_text()) == json.loads(json.dumps(st))


def test_version_id_in_outputs_tracks_content() -> None:
    a, b = _risk(0), _risk(0)
    assert map_version_id(a, {"alt": 50}) == map_version_id(b, {"alt": 50})
    b["glide"][0, 0] *= 1.0000001
    assert map_version_id(a, {"alt": 50}) != map_version_id(b, {"alt": 50})


def test_map_bundle_versions_and_differential(tmp_path: Path) -> None:
    risk = _risk(2)
    layers = {"sheltering": np.full(G.shape, 2.5), "no_fly": np.where(risk["total"] < 0, -1.0, 0.0)}
    b1 = write_map_bundle(tmp_path, G, risk, layers=layers, params={"aircraft": "phantom4", "alt_m": 50})
    b1_again = write_map_bundle(
        tmp_path, G, risk, layers=layers, params={"aircraft": "phantom4", "alt_m": 50}
    )
    assert b1.version_id == b1_again.version_id and b1.differential_geotiff is None
    risk2 = {k: v.copy() for k, v in risk.items()}
    risk2["total"][30:35, 40:50] *= 3.0
    b2 = write_map_bundle(
        tmp_path,
        G,
        risk2,
        layers=layers,
        params={"aircraft": "phantom4", "alt_m": 50},
        previous_total=risk["total"],
    )
    assert b2.version_id != b1.version_id
    with rasterio.open(b2.differential_geotiff) as ds:
        diff = ds.read(1)
    expected = np.zeros(G.shape, np.uint8)
    expected[30:35, 40:50] = 1
    np.testing.assert_array_equal(diff, expected)
    st = json.loads(b2.statistics_json.read_text())
    assert st["version_id"] == b2.version_id and set(st["bands"]) == set(risk)
    with rasterio.open(b2.risk_geotiff) as ds:
        assert ds.tags()["version_id"] == b2.version_id and ds.count == 5
    with Image.open(b2.preview_png) as img:
        assert img.size == (G.cols * 6 + 110, G.rows * 6)  # scale ceil(256/45)
