"""Risk maps as a service on the real system (API, Celery worker, Redis): progress in order, results,
idempotent submission, every 422, population update (new version + differential map), roles, a worker
killed mid-job, and the viewer in headless Chromium."""

from __future__ import annotations

import copy
import io
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import rasterio
import shapely
from websockets.sync.client import connect

from tests.integration.conftest import TOKEN, Proc, wait_until

pytestmark = pytest.mark.integration

# ~780 x 780 m around Milan's Duomo at 10 m: 78 x 78 cells; ISTAT census population; the fictitious
# no-fly square over Piazza del Duomo (app.navigator.maps.formats.demo.milan_no_fly_zones)
SMALL = {
    "area": {"bbox": [9.185, 45.461, 9.195, 45.468]},
    "cell_size_m": 10,
    "aircraft": "phantom4",
    "altitude_m": {"mean": 50, "std": 5},
    "sources": {
        "population": {"kind": "census", "dataset": "milan_istat2021"},
        "no_fly": [{"kind": "demo", "dataset": "milan_demo_zones"}],
    },
    "params": {"n_samples": 5000, "seed": 3},
    "label": "test small Milan",
}
DUOMO_BOX = (9.1893, 45.4634, 9.1925, 45.4648)


def ws_url(system, job_id: str) -> str:
    return f"ws://127.0.0.1:{system.api_port}/api/v1/riskmaps/{job_id}?token={TOKEN}"


def wait_done(system, job_id: str, timeout_s: float = 60.0) -> dict:
    def done():
        j = system.http.get(f"/api/v1/riskmaps/{job_id}").json()
        return j if j["state"] in ("succeeded", "failed") else None

    return wait_until(done, timeout_s, 0.1, f"risk-map job {job_id} finished")


def band(system, job_id: str, name: str, shape) -> np.ndarray:
    r = system.http.get(f"/api/v1/riskmaps/{job_id}/bands/{name}")
    assert r.status_code == 200, r.text
    assert (int(r.headers["x-rows"]), int(r.headers["x-cols"])) == tuple(shape)
    return np.frombuffer(r.content, dtype="<f4").reshape(shape)


@pytest.fixture(scope="module")
def small_job(system):
    """Submit SMALL, follow its WebSocket from the start, return (job resource, stream messages)."""
    r = system.http.post("/api/v1/riskmaps", json=SMALL)
    assert r.status_code == 202, r.text
    job = r.json()
    assert job["state"] in ("queued", "running") and r.headers["location"] == f"/api/v1/riskmaps/{job['id']}"
    messages = []
    with connect(ws_url(system, job["id"]), open_timeout=10) as ws:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                msg = json.loads(ws.recv(timeout=deadline - time.monotonic()))
            except Exception:  # closed by the server after the final state
                break
            messages.append(msg)
            if msg.get("job", {}).get("state") in ("succeeded", "failed"):
                break
    return wait_done(system, job["id"]), messages


def test_progress_events_arrive_in_order(small_job):
    job, msgs = small_job
    assert job["state"] == "succeeded", job
    assert msgs[0]["type"] == "snapshot"
    progress = [m["job"] for m in msgs[1:] if m["type"] == "progress"]
    assert progress, msgs
    seqs = [msgs[0]["job"]["seq"]] + [p["seq"] for p in progress]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs), seqs
    running = [p for p in progress if p["state"] == "running"]
    pct = [p["percent"] for p in running]
    assert pct == sorted(pct), pct
    phases = [p["phase"] for p in running]
    assert any("ballistic" in ph for ph in phases), phases
    assert progress[-1]["state"] == "succeeded" and progress[-1]["percent"] == 100


def test_results_geotiff_stats_preview(system, small_job):
    from app.navigator.maps.build import compute_map
    from app.navigator.maps.schema import validate_request
    from app.resources import default_datasets_dir
    from app.riskmap import MapGeometry

    job, _ = small_job
    jid = job["id"]
    assert job["version_id"] == jid
    g = MapGeometry(**job["geometry"])
    assert g.shape == (78, 78) or abs(g.rows - 78) <= 1
    r = system.http.get(f"/api/v1/riskmaps/{jid}/raster.tif")
    assert r.status_code == 200 and r.headers["content-type"] == "image/tiff"
    with rasterio.MemoryFile(r.content) as mem, mem.open() as ds:
        assert ds.count == 5 and ds.descriptions[0] == "total"
        assert tuple(ds.transform)[:6] == pytest.approx(g.geotransform())
        from pyproj import CRS, Transformer

        assert CRS.from_wkt(ds.crs.to_wkt()).equals(g.local_crs)
        # the raster centre is the map's WGS84 anchor
        cx, cy = ds.transform @ (ds.width / 2, ds.height / 2)
        lon, lat = Transformer.from_crs(ds.crs.to_wkt(), "EPSG:4326", always_xy=True).transform(cx, cy)
        assert (lat, lon) == pytest.approx((g.anchor_lat_deg, g.anchor_lon_deg), abs=1e-9)
        total = ds.read(1)
    # the same request computed here with the same seed gives the same map (the service moved it intact)
    ref = compute_map(validate_request(SMALL), default_datasets_dir())
    np.testing.assert_allclose(total, ref.total_per_h, rtol=1e-12, atol=0)
    np.testing.assert_allclose(band(system, jid, "total", g.shape), ref.total_per_h.astype("<f4"))
    # forbidden cells (3.16): the cells overlapping the Piazza del Duomo zone (an independent shapely
    # intersection of each cell square with the zone) or with coverage below c* = 4
    zone = g.geometry_to_enu(shapely.box(*DUOMO_BOX))
    e, n = g.cell_centres_enu()
    h = g.cell_size_m / 2
    cells = shapely.box(e - h, n - h, e + h, n + h)
    in_zone = shapely.area(shapely.intersection(cells, zone)) > 1e-6
    assert in_zone.sum() > 10
    np.testing.assert_array_equal(band(system, jid, "no_fly", g.shape) == -1, in_zone)
    coverage = band(system, jid, "coverage", g.shape)
    np.testing.assert_array_equal(total < 0, in_zone | (coverage < 4.0))
    inside = total < 0
    # statistics agree with the raster
    st = system.http.get(f"/api/v1/riskmaps/{jid}/stats").json()
    allowed = total >= 0
    assert st["bands"]["total"]["max"] == pytest.approx(total[allowed].max(), rel=1e-12)
    assert st["bands"]["total"]["mean"] == pytest.approx(total[allowed].mean(), rel=1e-9)
    assert st["forbidden_share"] == pytest.approx(inside.mean())
    assert job["stats"]["bands"]["total"]["max"] == pytest.approx(total[allowed].max(), rel=1e-12)
    png = system.http.get(f"/api/v1/riskmaps/{jid}/preview.png")
    from PIL import Image

    assert png.status_code == 200 and Image.open(io.BytesIO(png.content)).size[1] >= 256


def test_duplicate_submission_is_served_from_the_store(system, small_job):
    job, _ = small_job
    folder = system.root / "data" / "riskmaps" / job["id"]
    mtime = (folder / "meta.json").stat().st_mtime_ns
    again = copy.deepcopy(SMALL)
    again["label"] = "another label, same inputs"
    again["cell_size_m"] = 10.0  # 10 and 10.0 are the same input
    again["sources"] = dict(reversed(list(again["sources"].items())))
    r = system.http.post("/api/v1/riskmaps", json=again)
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["id"] == job["id"] and body["state"] == "succeeded" and body["attempt"] == job["attempt"]
    time.sleep(0.5)
    assert (folder / "meta.json").stat().st_mtime_ns == mtime  # not recomputed
    listed = system.http.get("/api/v1/riskmaps").json()
    assert [v["version_id"] for v in listed["versions"]].count(job["id"]) == 1


def _bad(**changes):
    body = copy.deepcopy(SMALL)
    for path, value in changes.items():
        parts = path.split("__")
        d = body
        for p in parts[:-1]:
            d = d[p]
        d[parts[-1]] = value
    return body


ED269_BAD = {
    "title": "x",
    "UASZoneList": [{"identifier": "Z1", "geometry": [{"horizontalProjection": {"type": "Polygon"}}]}],
}

BAD_CASES = [
    ("unknown aircraft", _bad(aircraft="zeppelin"), "aircraft"),
    (
        "empty polygon",
        _bad(area={"polygon": {"type": "Polygon", "coordinates": []}}),
        "area.polygon",
    ),
    (
        "self-intersecting polygon",
        _bad(
            area={
                "polygon": {
                    "type": "Polygon",
                    "coordinates": [
                        [[9.18, 45.46], [9.19, 45.47], [9.19, 45.46], [9.18, 45.47], [9.18, 45.46]]
                    ],
                }
            }
        ),
        "area.polygon",
    ),
    ("area too large", _bad(area={"bbox": [8.0, 44.0, 10.0, 46.0]}, cell_size_m=100), "area.area_m2"),
    ("too many cells", _bad(cell_size_m=0.3), "area.cell_count"),
    ("non-positive altitude", _bad(altitude_m={"mean": 0, "std": 5}), "altitude_m.mean"),
    ("negative altitude", _bad(altitude_m={"mean": -20, "std": 5}), "altitude_m.mean"),
    ("negative wind speed", _bad(wind={"speed_mps": {"mean": -3, "std": 1}}), "wind.speed_mps.mean"),
    ("non-positive cell size", _bad(cell_size_m=0), "cell_size_m"),
    (
        "user aircraft with a non-positive speed",
        _bad(
            aircraft={
                "id": "mine",
                "name": "Mine",
                "kind": "multirotor",
                "mass_kg": 1.0,
                "frontal_area_m2": 0.02,
                "radius_m": 0.2,
                "max_flight_time_s": 900,
                "ballistic_drag_coefficient": {"mean": 0.7, "std": 0.2},
                "horizontal_speed_mps": {"low": 0, "high": 12},
                "vertical_speed_mps": {"mean": 0, "std": 1},
                "glide_speed_mps": 0.0,
                "glide_ratio": {"mean": 2.7, "std": 0.8},
            }
        ),
        "aircraft.glide_speed_mps",
    ),
    (
        "malformed GeoJSON zone",
        _bad(
            sources__no_fly=[
                {
                    "kind": "geojson",
                    "document": {
                        "type": "FeatureCollection",
                        "features": [
                            {
                                "type": "Feature",
                                "geometry": {"type": "Polygon", "coordinates": [[[9.1, "x"]]]},
                            }
                        ],
                    },
                }
            ]
        ),
        "sources.no_fly[0].document.features[0].geometry.coordinates",
    ),
    (
        "malformed ED-269",
        _bad(sources__no_fly=[{"kind": "ed269", "document": ED269_BAD}]),
        "sources.no_fly[0].document.UASZoneList[0]",
    ),
    (
        "unknown CRS",
        _bad(
            area={
                "polygon": {
                    "type": "Polygon",
                    "crs": {"type": "name", "properties": {"name": "EPSG:999999"}},
                    "coordinates": [[[0, 0], [100, 0], [100, 100], [0, 0]]],
                }
            }
        ),
        "area.polygon.crs.properties.name",
    ),
    (
        "local path from the API",
        _bad(sources__population={"kind": "census", "path": "/etc/passwd"}),
        "sources.population.path",
    ),
    (
        "unknown dataset",
        _bad(sources__population={"kind": "census", "dataset": "atlantis"}),
        "sources.population.dataset",
    ),
]


@pytest.mark.parametrize(("name", "body", "field"), BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_requests_get_422_naming_the_field(system, name, body, field):
    r = system.http.post("/api/v1/riskmaps", json=body)
    assert r.status_code == 422, (name, r.status_code, r.text)
    err = r.json()["error"]
    assert err["field"].startswith(field), (name, err)
    assert err["reason"] and err["message"] and err["code"]


def test_population_update_makes_a_new_version_with_the_differential_map(system, small_job):
    from app.riskmap import differential_map

    job, _ = small_job
    r = system.http.put(
        f"/api/v1/riskmaps/{job['id']}/population", json={"kind": "uniform", "density_ppl_per_m2": 0.01}
    )
    assert r.status_code == 202, r.text
    new = r.json()
    assert new["id"] != job["id"] and new["base_version"] == job["id"]
    done = wait_done(system, new["id"])
    assert done["state"] == "succeeded", done
    assert done["previous_version"] == job["id"]
    shape = tuple(done["geometry"][k] for k in ("rows", "cols"))
    old_total = band(system, job["id"], "total", shape)
    new_total = band(system, new["id"], "total", shape)
    diff = band(system, new["id"], "differential", shape)
    np.testing.assert_array_equal(diff, differential_map(old_total, new_total))
    assert done["differential"]["cells_increased"] == int(diff.sum()) > 0
    # a uniform population: the population band is that constant everywhere
    pop = band(system, new["id"], "population_density_ppl_per_m2", shape)
    assert np.all(pop == np.float32(0.01))
    bad = system.http.put(
        f"/api/v1/riskmaps/{job['id']}/population", json={"kind": "uniform", "density_ppl_per_m2": -1}
    )
    assert bad.status_code == 422 and bad.json()["error"]["field"] == "density_ppl_per_m2"  # of the body
    assert system.http.put("/api/v1/riskmaps/nope/population", json={"kind": "uniform"}).status_code == 422
    r = system.http.put("/api/v1/riskmaps/nope/population", json={"kind": "uniform", "density_ppl_per_m2": 0})
    assert r.status_code == 404 and r.json()["error"]["code"] == "riskmap_not_found"


def test_roles_viewer_reads_operator_submits(system, small_job):
    out = subprocess.run(
        [sys.executable, "-m", "cloudnav", "token", "create", "--role", "viewer", "--name", "rm-viewer"],
        env=system.env,
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    viewer = out.stdout.split()[0]
    h = {"Authorization": f"Bearer {viewer}"}
    job, _ = small_job
    assert system.http.get(f"/api/v1/riskmaps/{job['id']}", headers=h).status_code == 200
    assert system.http.get(f"/api/v1/riskmaps/{job['id']}/stats", headers=h).status_code == 200
    r = system.http.post("/api/v1/riskmaps", json=SMALL, headers=h)
    assert r.status_code == 403, r.text
    import httpx

    assert httpx.get(f"{system.base_url}/api/v1/riskmaps/{job['id']}").status_code == 401


def test_worker_killed_mid_job_is_redelivered_and_finishes(system):
    """SIGKILL a worker while it runs a job; a restarted worker gets the unacked message back after the
    visibility timeout (CLOUDNAV_VISIBILITY_TIMEOUT_S, small here) and completes it."""
    env = {**system.env, "CLOUDNAV_VISIBILITY_TIMEOUT_S": "3"}
    from cloudnav.cli import worker_argv

    session_worker = system.procs["worker"]
    session_worker.stop()
    mine = Proc("worker-rm-a", worker_argv(1), env, system.logs)
    try:
        body = copy.deepcopy(SMALL)
        body.update(area={"bbox": [9.16405, 45.44836, 9.21595, 45.48004]}, cell_size_m=8, aircraft="talon")
        body["params"] = {"n_samples": 1_000_000, "seed": 11}
        r = system.http.post("/api/v1/riskmaps", json=body)
        assert r.status_code == 202, r.text
        jid = r.json()["id"]
        running = wait_until(
            lambda: (j := system.http.get(f"/api/v1/riskmaps/{jid}").json())["state"] == "running" and j,
            60,
            0.02,
            "the job running on the first worker",
        )
        os.killpg(mine.popen.pid, signal.SIGKILL)
        mine.popen.wait(timeout=10)
        assert running["attempt"] == 1
        assert system.http.get(f"/api/v1/riskmaps/{jid}").json()["state"] == "running"  # left behind
        mine = Proc("worker-rm-b", worker_argv(1), env, system.logs)
        done = wait_done(system, jid, timeout_s=90)
        assert done["state"] == "succeeded", done
        assert done["attempt"] >= 2, done
        st = system.http.get(f"/api/v1/riskmaps/{jid}/stats").json()
        assert st["bands"]["total"]["max"] > 0
    finally:
        mine.stop()
        system.start_worker()


# ------------------------------------------------------------------------------------ the viewer


@pytest.mark.browser
def test_viewer_layer_toggle_changes_the_picture_and_hover_reads_values(system, small_job, page):
    job, _ = small_job
    jid = job["id"]
    requests: list[str] = []
    page.on("request", lambda r: requests.append(r.url))
    page.goto(f"{system.base_url}/riskmap/#token={TOKEN}&version={jid}")
    page.wait_for_function(
        "(id) => { const c = document.getElementById('map');"
        " return c.dataset.ready === '1' && c.dataset.version === id; }",
        arg=jid,
        timeout=20_000,
    )
    assert page.locator("#version").input_value() == jid
    assert page.locator("#scale").get_attribute("data-elos") == "shown"  # the ELOS on the colour scale
    canvas = page.locator("#map")
    first = canvas.screenshot()
    page.locator('[data-testid="band-population_density_ppl_per_m2"]').check()
    page.wait_for_function(
        "() => document.getElementById('map').dataset.band === 'population_density_ppl_per_m2'"
    )
    second = canvas.screenshot()
    assert first != second, "toggling to the population layer did not change the picture"
    page.locator('[data-testid="band-ballistic"]').check()
    page.wait_for_function("() => document.getElementById('map').dataset.band === 'ballistic'")
    assert canvas.screenshot() not in (first, second)
    # hover a cell: the readout shows its values; compare with the band served by the API
    box = canvas.bounding_box()
    page.mouse.move(box["x"] + box["width"] * 0.3, box["y"] + box["height"] * 0.6)
    page.wait_for_function("() => document.getElementById('readout').dataset.cell !== undefined")
    text = page.locator("#readout").inner_text()
    assert "ballistic" in text and "/h" in text and "population" in text, text
    r, c = (int(v) for v in page.locator("#readout").get_attribute("data-cell").split(","))
    shape = (job["geometry"]["rows"], job["geometry"]["cols"])
    expected = band(system, jid, "ballistic", shape)[r, c]
    assert float(page.locator("#readout").get_attribute("data-value")) == pytest.approx(
        float(expected), rel=1e-6
    )
    assert all(u.startswith(system.base_url) for u in requests), requests
