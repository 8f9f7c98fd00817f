"""RiskMapRepository: round trip, files readable by independent readers, atomicity under a crash."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest
import rasterio
from PIL import Image

from app.navigator.maps import LAYER_BANDS, RiskMapRepository, StoredRiskMap
from app.navigator.maps import repository as repo_mod
from app.riskmap import EVENTS, MapGeometry, differential_map

G = MapGeometry(rows=12, cols=20, cell_size_m=10.0, anchor_lat_deg=45.4642, anchor_lon_deg=9.19)


def _stored(vid: str = "abc123", seed: int = 0, previous: StoredRiskMap | None = None) -> StoredRiskMap:
    rng = np.random.default_rng(seed)
    total = rng.uniform(1e-9, 1e-5, G.shape)
    total[0, :3] = -1.0
    bands = {e: rng.uniform(0, 1e-6, G.shape) for e in EVENTS}
    bands |= {k: rng.uniform(0, 1, G.shape) for k in LAYER_BANDS}
    bands["no_fly"] = np.where(total < 0, -1.0, 0.0)
    meta = {"inputs": {"seed": seed}, "aircraft": {"id": "phantom4"}, "altitude": {"mean": 50, "std": 5}}
    if previous is not None:
        bands["differential"] = differential_map(previous.total_per_h, total).astype(float)
        meta["previous_version"] = previous.version_id
    return StoredRiskMap(vid, G, total, bands, meta)


def test_round_trip_is_exact(tmp_path):
    repo = RiskMapRepository(tmp_path / "riskmaps")
    s = _stored()
    assert not repo.exists(s.version_id)
    with pytest.raises(KeyError) as ei:
        repo.load(s.version_id)
    assert ei.value.args == (s.version_id,)
    repo.save(s)
    back = repo.load(s.version_id)
    assert back.geometry == G
    np.testing.assert_array_equal(back.total_per_h, s.total_per_h)
    assert set(back.bands) == set(s.bands)
    for k, v in s.bands.items():
        np.testing.assert_array_equal(back.bands[k], v)
    assert back.meta["inputs"] == {"seed": 0} and back.meta["aircraft"] == {"id": "phantom4"}
    assert back.meta["created_unix_s"] > 0
    assert repo.list_versions() == [s.version_id]
    assert repo.path(s.version_id) == tmp_path / "riskmaps" / s.version_id


def test_files_open_with_independent_readers(tmp_path):
    repo = RiskMapRepository(tmp_path)
    s = _stored()
    repo.save(s)
    d = repo.path(s.version_id)
    with rasterio.open(d / "raster.tif") as ds:
        assert ds.count == 5 and list(ds.descriptions) == ["total", *EVENTS]
        np.testing.assert_array_equal(ds.read(1), s.total_per_h)
        np.testing.assert_array_equal(ds.read(2), s.bands["ballistic"])
        a = ds.transform
        assert (a.a, a.e, a.c, a.f) == (10.0, -10.0, -100.0, 60.0)
        # the CRS is the map's local transverse Mercator: the raster centre is the anchor
        from pyproj import Transformer

        lon, lat = Transformer.from_crs(ds.crs.to_wkt(), "EPSG:4326", always_xy=True).transform(0.0, 0.0)
        assert lat == pytest.approx(45.4642, abs=1e-9) and lon == pytest.approx(9.19, abs=1e-9)
    with rasterio.open(d / "layers.tif") as ds:
        assert list(ds.descriptions) == list(LAYER_BANDS)
    stats = json.loads((d / "stats.json").read_text())
    allowed = s.total_per_h >= 0
    assert stats["bands"]["total"]["max"] == pytest.approx(s.total_per_h[allowed].max())
    assert stats["forbidden_share"] == pytest.approx(3 / G.rows / G.cols)
    with Image.open(d / "preview.png") as img:
        assert img.size[1] >= 256


def test_differential_band_and_files_from(tmp_path):
    repo = RiskMapRepository(tmp_path)
    first = _stored("v1", 0)
    repo.save(first)
    extra = tmp_path / "extra"
    extra.mkdir()
    (extra / "note.txt").write_text("from the bundle")
    second = _stored("v2", 1, previous=first)
    repo.save(second, files_from=extra)
    back = repo.load("v2")
    assert back.meta["previous_version"] == "v1"
    expected = np.where(second.total_per_h < 0, np.inf, second.total_per_h) > np.where(
        first.total_per_h < 0, np.inf, first.total_per_h
    )
    np.testing.assert_array_equal(back.bands["differential"], expected.astype(float))
    assert (repo.path("v2") / "note.txt").read_text() == "from the bundle"
    with rasterio.open(repo.path("v2") / "diff.tif") as ds:
        np.testing.assert_array_equal(ds.read(1), expected.astype(np.uint8))


def test_crash_mid_save_leaves_nothing_visible(tmp_path, monkeypatch):
    repo = RiskMapRepository(tmp_path)
    s = _stored("crashy")

    def boom(*a, **k):
        raise RuntimeError("disk died")

    monkeypatch.setattr(repo_mod.np, "savez", boom)
    with pytest.raises(RuntimeError):
        repo.save(s)
    assert not repo.exists("crashy")
    assert repo.list_versions() == []
    assert list(tmp_path.iterdir()) == []  # the temporary folder was removed too
    monkeypatch.undo()
    repo.save(s)
    assert repo.exists("crashy")


def test_half_written_folder_is_not_a_version(tmp_path):
    """A folder without meta.json (e.g. a process killed before the rename) is invisible."""
    repo = RiskMapRepository(tmp_path)
    (tmp_path / ".tmp-x-1234").mkdir()
    (tmp_path / "half").mkdir()
    np.savez(tmp_path / "half" / "bands.npz", total=np.zeros(G.shape))
    assert repo.list_versions() == [] and not repo.exists("half")
    with pytest.raises(KeyError):
        repo.load("half")


def test_concurrent_writers_of_one_version(tmp_path):
    repo = RiskMapRepository(tmp_path)
    s = _stored("same")
    errors: list[BaseException] = []

    def write():
        try:
            repo.save(s)
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=write) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert repo.list_versions() == ["same"]
    assert [p.name for p in tmp_path.iterdir()] == ["same"]
    np.testing.assert_array_equal(repo.load("same").total_per_h, s.total_per_h)


def test_bad_inputs(tmp_path):
    repo = RiskMapRepository(tmp_path)
    with pytest.raises(ValueError, match="version_id"):
        repo.save(_stored("../escape"))
    bad = StoredRiskMap("ok", G, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="shape"):
        repo.save(bad)
    assert repo.list_versions() == []
    assert not repo.exists("../x")
