"""``cloudnav riskmap``: the same map as the service from local files, clear errors, exit status 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import rasterio

from app.navigator.maps.build import compute_map
from app.navigator.maps.repository import LAYER_BANDS
from app.navigator.maps.schema import validate_request

ARGS = [
    "--bbox",
    "9.188,45.463,9.192,45.466",
    "--aircraft",
    "evo",
    "--demo-zones",
    "milan",
    "--samples",
    "3000",
]


def run(*args: str):
    return subprocess.run(
        [sys.executable, "-m", "cloudnav", "riskmap", *args], capture_output=True, text=True, timeout=120
    )


def test_cli_writes_the_same_map_as_the_service(tmp_path, datasets):
    census = datasets / "population" / "milan_istat2021_500m.geojson"
    out = tmp_path / "out"
    r = run(*ARGS, "--population", f"census:{census}", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "risk map" in r.stderr and "100%" in r.stderr  # the progress bar
    meta = json.loads((out / "meta.json").read_text())
    # the service's request for the same inputs, with the named dataset instead of the path
    body = meta["inputs"]
    assert Path(body["sources"]["population"]["path"]).resolve() == census.resolve()
    body["sources"]["population"] = {"kind": "census", "dataset": "milan_istat2021"}
    ref = compute_map(validate_request(body), datasets)
    with rasterio.open(out / "raster.tif") as ds:
        np.testing.assert_array_equal(ds.read(1), ref.total_per_h)
        assert ds.crs is not None and ds.descriptions[0] == "total"
    assert (out / "preview.png").stat().st_size > 1000
    stats = json.loads((out / "stats.json").read_text())
    assert stats["bands"]["total"]["max"] > 0
    # every layer's coverage of the map's cells: the census covers this area whole
    assert stats["layer_coverage"] == dict.fromkeys(LAYER_BANDS, 1.0)
    assert meta["stats"]["layer_coverage"] == stats["layer_coverage"]


def test_cli_errors_name_the_field(tmp_path):
    r = run(*ARGS, "--aircraft", "zeppelin", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "aircraft: unknown aircraft 'zeppelin'" in r.stderr
    r = run(*ARGS, "--altitude", "-5", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "altitude_m.mean" in r.stderr
    r = run(*ARGS, "--altitude", "5000", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "altitude_m.mean: must be <= 2000 m" in r.stderr
    assert "Traceback" not in r.stderr
    r = run("--bbox", "1,2,3", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "--bbox" in r.stderr
    assert not (tmp_path / "x").exists()


def test_cli_refuses_a_population_file_that_is_not_utf8(tmp_path, datasets):
    """A Latin-1 census: ``cloudnav: error: <file>: is not UTF-8 text ...``, exit 2, no traceback."""
    census = (datasets / "population" / "milan_istat2021_500m.geojson").read_text(encoding="utf-8")
    bad = tmp_path / "census_latin1.geojson"
    latin1 = census.replace('"name": "population_grid"', '"name": "popolazione città"').encode("latin-1")
    bad.write_bytes(latin1)
    r = run(*ARGS, "--population", f"census:{bad}", "--out", str(tmp_path / "x"))
    assert r.returncode == 2, r.stderr
    assert f"cloudnav: error: {bad}: is not UTF-8 text (byte 0xe0" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "x").exists()


def test_cli_refuses_a_census_in_the_wrong_crs(tmp_path, datasets):
    """The Milan census relabelled EPSG:4326 / EPSG:3857 used to give an all-zero map, exit 0."""
    doc = json.loads((datasets / "population" / "milan_istat2021_500m.geojson").read_text(encoding="utf-8"))
    for crs in ("EPSG:4326", "EPSG:3857"):
        doc["crs"]["properties"]["name"] = crs
        bad = tmp_path / f"census_{crs.replace(':', '_')}.geojson"
        bad.write_text(json.dumps(doc), encoding="utf-8")
        r = run(*ARGS, "--population", f"census:{bad}", "--out", str(tmp_path / "x"))
        assert r.returncode == 2, r.stderr
        head = f"cloudnav: error: sources.population: census {bad.name} does not overlap the requested area"
        assert head in r.stderr
        assert f"in {crs}" in r.stderr and "the area's is E " in r.stderr
        assert "Traceback" not in r.stderr and not (tmp_path / "x").exists()
