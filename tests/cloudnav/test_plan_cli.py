"""``cloudnav plan`` on local files: .npy + geometry JSON, a CloudNav GeoTIFF, a stored version folder."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.navigation import PlanningProblem, riskastar
from app.navigator.maps.formats.outputs import write_geotiff
from app.navigator.uav.qgc import import_plan
from cloudnav.cli import main
from tests.app.navigator.uav.conftest import GEOMETRY, base_risk


def _ll(r, c):
    lat, lon = GEOMETRY.cell_to_wgs84(r, c)
    return f"{float(lat)},{float(lon)}"


@pytest.fixture
def npy_map(tmp_path):
    p = tmp_path / "risk.npy"
    np.save(p, base_risk())
    g = tmp_path / "geometry.json"
    g.write_text(json.dumps({"geometry": GEOMETRY.to_dict(), "meta": {"elos_per_h": 1e-6}}))
    return p, g


def test_plan_on_npy_writes_geojson_plan_and_metrics(npy_map, tmp_path, capsys):
    p, g = npy_map
    out = tmp_path / "out"
    rc = main(["plan", "--map", str(p), "--geometry", str(g), "--start", _ll(30, 5), "--goal", _ll(30, 75),
               "--altitude", "35", "--out", str(out)])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    ref = riskastar(PlanningProblem(base_risk(), 10.0, (30, 5), (30, 75)), k=0.75, post_optimisation=True)
    assert summary["length_m"] == pytest.approx(ref.length_m, rel=1e-12)
    res = json.loads((out / "result.json").read_text())
    assert res["metrics"]["cost"] == pytest.approx(ref.cost, rel=1e-12)
    gj = json.loads((out / "path.geojson").read_text())
    assert gj["type"] == "FeatureCollection" and gj["features"][0]["geometry"]["type"] == "LineString"
    items = import_plan((out / "mission.plan").read_text())
    assert items[0].command == 22 and items[-1].command == 21 and items[1].z == 35.0


def test_plan_on_geotiff_and_errors(tmp_path, capsys):
    tif = tmp_path / "risk.tif"
    write_geotiff(tif, GEOMETRY, {"total": base_risk()}, tags={"version_id": "tifmap", "elos_per_h": 1e-6})
    out = tmp_path / "o"
    assert main(["plan", "--map", str(tif), "--start", _ll(30, 5), "--goal", _ll(30, 75), "--out", str(out),
                 "--quiet"]) == 0
    assert json.loads((out / "result.json").read_text())["map_version"] == "tifmap"
    capsys.readouterr()
    # errors are clear and name the field: start in the no-fly wall, goal off the map, a bad parameter
    for args, words in [
        (["--start", _ll(20, 40), "--goal", _ll(30, 75)], "start lies in a forbidden cell"),
        (["--start", _ll(30, 5), "--goal", _ll(30, 99)], "goal"),
        (["--start", _ll(30, 5), "--goal", _ll(30, 75), "--param", "k=-2"], "params.k"),
        (["--start", "1,2,3", "--goal", _ll(30, 75)], "--start must be 2"),
    ]:
        with pytest.raises(SystemExit) as ei:
            main(["plan", "--map", str(tif), "--out", str(out), "--quiet", *args])
        assert ei.value.code == 2
        assert words in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["plan", "--map", str(tmp_path / "missing.tif"), "--start", "0,0", "--goal", "0,0"])
    assert "does not exist" in capsys.readouterr().err


def test_plan_on_a_stored_version_folder(tmp_path, capsys):
    from app.navigator.maps.repository import RiskMapRepository, StoredRiskMap

    repo = RiskMapRepository(tmp_path / "riskmaps")
    repo.save(StoredRiskMap("v9", GEOMETRY, base_risk(), {}, {"elos_per_h": 1e-6}))
    out = tmp_path / "o"
    assert main(["plan", "--map", str(repo.path("v9")), "--start", _ll(30, 5), "--goal", _ll(30, 75),
                 "--out", str(out), "--quiet"]) == 0
    assert json.loads((out / "result.json").read_text())["map_version"] == "v9"
