"""The plan service on the real system (API + Celery worker + Redis): plan jobs end to end, repairs on the
kept state, every 422 cause, the .plan download, and the plans view in headless Chromium."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from app.navigation import PlanningProblem, polyline_pieces, riskastar
from app.navigator.maps.repository import RiskMapRepository, StoredRiskMap
from app.navigator.uav.qgc import import_plan
from app.riskmap.geometry import MapGeometry
from tests.integration.conftest import TOKEN, wait_until

pytestmark = [pytest.mark.integration]

GEO = MapGeometry(rows=60, cols=80, cell_size_m=10.0, anchor_lat_deg=60.1699, anchor_lon_deg=24.9384)


def ll(row: float, col: float) -> dict[str, float]:
    lat, lon = GEO.cell_to_wgs84(row, col)
    return {"lat_deg": float(lat), "lon_deg": float(lon)}


@pytest.fixture(scope="module")
def maps(system):
    rng = np.random.default_rng(11)
    v1 = rng.uniform(1e-8, 4e-7, GEO.shape)
    v1[5:50, 40] = -1.0
    v2 = v1.copy()
    v2[25:60, 60] = -1.0
    repo = RiskMapRepository(system.root / "data" / "riskmaps")
    repo.save(StoredRiskMap("plantest-v1", GEO, v1, {}, {"elos_per_h": 1e-6}))
    repo.save(StoredRiskMap("plantest-v2", GEO, v2, {}, {"elos_per_h": 1e-6}))
    return {"v1": v1, "v2": v2}


def body(**kw):
    b = {"map_version": "plantest-v1", "start": ll(30, 5), "goal": ll(30, 75), "altitude_m": 40.0}
    b.update(kw)
    return b


def wait_done(system, url: str, timeout_s: float = 60.0) -> dict:
    def done():
        r = system.http.get(url)
        j = r.json()
        return j if j["status"] in ("succeeded", "failed") else None

    return wait_until(done, timeout_s, 0.2, f"job {url}")


@pytest.fixture(scope="module")
def planned(system, maps):
    r = system.http.post("/api/v1/plans", json=body(name="it-riskastar"))
    assert r.status_code == 202, r.text
    job = r.json()
    assert job["status"] == "queued" and r.headers["location"] == f"/api/v1/plans/{job['id']}"
    return wait_done(system, r.headers["location"])


def test_plan_job_end_to_end(system, maps, planned):
    assert planned["status"] == "succeeded", planned["error"]
    res = planned["result"]
    assert res["ok"] and res["repairable"] and planned["state_revision"] == "0"
    ref = riskastar(PlanningProblem(maps["v1"], 10.0, (30, 5), (30, 75)), k=0.75, post_optimisation=True)
    assert res["metrics"]["cost"] == pytest.approx(ref.cost, rel=1e-12)
    assert res["metrics"]["length_m"] == pytest.approx(ref.length_m, rel=1e-12)
    line = res["path"]["features"][0]
    assert line["geometry"]["type"] == "LineString"
    lon, lat, alt = np.array(line["geometry"]["coordinates"]).T
    r, c = GEO.wgs84_to_cell(lat, lon)
    assert np.array_equal(np.column_stack([r, c]), np.rint(ref.waypoints_cells).astype(int))
    assert np.all(alt == 40.0)
    assert sum(res["risk_profile"]["length_m"]) == pytest.approx(res["metrics"]["length_m"])


def test_mission_plan_download(system, planned):
    r = system.http.get(planned["links"]["mission_plan"])
    assert r.status_code == 200 and "attachment" in r.headers["content-disposition"]
    items = import_plan(r.text)
    coords = planned["result"]["path"]["features"][0]["geometry"]["coordinates"]
    assert [i.command for i in items] == [22] + [16] * (len(coords) - 1) + [21]
    assert all(i.frame == 3 for i in items) and [i.z for i in items[:-1]] == [40.0] * len(coords)
    for (lon, lat, _), it in zip(coords, items, strict=False):
        assert abs(it.x - lat * 1e7) <= 0.5 and abs(it.y - lon * 1e7) <= 0.5
    assert (items[-1].x, items[-1].y, items[-1].z) == (items[-2].x, items[-2].y, 0.0)


def test_repair_reuses_the_kept_state(system, maps, planned):
    first = planned["result"]["waypoints_cells"][0]
    b = {"map_version": "plantest-v2", "position": ll(*first), "compare_from_scratch": True}
    r = system.http.post(f"/api/v1/plans/{planned['id']}/repair", json=b)
    assert r.status_code == 202, r.text
    rep = wait_done(system, r.headers["location"])
    assert rep["status"] == "succeeded", rep["error"]
    res = rep["result"]
    assert rep["base_revision"] == "0" and res["report"]["method"] == "borderland"
    assert res["report"]["base_map_version"] == "plantest-v1" and res["report"]["cases"]
    for kind in ("repaired", "from_scratch"):
        wp = np.array(res[kind]["waypoints_cells"])
        cells, _ = polyline_pieces(wp)
        assert np.all(maps["v2"][cells[:, 0], cells[:, 1]] >= 0), kind
    # the offline path crossed the new zone; the from-scratch riskA* is optimal, so no better than the repair
    off_cells, _ = polyline_pieces(np.array(planned["result"]["waypoints_cells"]))
    assert np.any(maps["v2"][off_cells[:, 0], off_cells[:, 1]] < 0)
    assert res["from_scratch"]["metrics"]["cost"] <= res["repaired"]["metrics"]["cost"] * (1 + 1e-9)
    plan = system.http.get(f"/api/v1/plans/{planned['id']}").json()
    assert plan["state_revision"] == rep["id"] and [x["id"] for x in plan["repairs"]] == [rep["id"]]
    mp = system.http.get(rep["links"]["mission_plan"])
    assert mp.status_code == 200 and import_plan(mp.text)[-1].command == 21


def test_riskrrtx_plan_and_online_repair(system, maps):
    r = system.http.post("/api/v1/plans", json=body(planner="riskrrtx", params={"n_samples": 1500}, seed=4))
    assert r.status_code == 202, r.text
    plan = wait_done(system, r.headers["location"])
    assert plan["status"] == "succeeded", plan["error"]
    assert plan["result"]["seed"] == 4 and plan["result"]["repairable"]
    r = system.http.post(f"/api/v1/plans/{plan['id']}/repair",
                         json={"map_version": "plantest-v2", "position": ll(30, 5)})
    rep = wait_done(system, r.headers["location"])
    assert rep["status"] == "succeeded", rep["error"]
    assert rep["result"]["report"]["method"] == "online" and rep["result"]["from_scratch"] is None
    wp = np.array(rep["result"]["repaired"]["waypoints_cells"])
    cells, _ = polyline_pieces(wp)
    assert np.all(maps["v2"][cells[:, 0], cells[:, 1]] >= 0)


@pytest.mark.parametrize(
    ("kw", "loc", "cause"),
    [
        ({"map_version": "no-such-map"}, ["body", "map_version"], "unknown_map_version"),
        ({"planner": "dijkstra9"}, ["body", "planner"], "unknown_planner"),
        ({"params": {"k": -0.5}}, ["body", "params", "k"], "parameter_out_of_range"),
        ({"params": {"nope": 1}}, ["body", "params", "nope"], "parameter_out_of_range"),
        ({"start": ll(-5, 5)}, ["body", "start"], "start_outside_map"),
        ({"goal": ll(30, 90)}, ["body", "goal"], "goal_outside_map"),
        ({"start": ll(20, 40)}, ["body", "start"], "start_forbidden"),
        ({"goal": ll(10, 40)}, ["body", "goal"], "goal_forbidden"),
        ({"altitude_m": 0}, ["body", "altitude_m"], None),
        ({"cruise_speed_mps": -3}, ["body", "cruise_speed_mps"], None),
        ({"start": {"lat_deg": 91, "lon_deg": 0}}, ["body", "start", "lat_deg"], None),
    ],
)
def test_every_422(system, maps, kw, loc, cause):
    r = system.http.post("/api/v1/plans", json=body(**kw))
    assert r.status_code == 422, r.text
    err = r.json()["error"]
    assert err["field"] == ".".join(loc[1:]) and err["reason"]
    if cause is not None:
        assert err["code"] == cause
        if "start" in cause or "goal" in cause:
            assert loc[-1] in err["reason"]  # says which


def test_repair_422_and_404(system, maps, planned):
    url = f"/api/v1/plans/{planned['id']}/repair"
    cases = [
        ({"map_version": "plantest-v2", "position": ll(50, 60)}, "position_forbidden"),
        ({"map_version": "plantest-v2", "position": ll(2, 2)}, "position_off_path"),
        ({"map_version": "nothing-here", "position": ll(30, 5)}, "unknown_map_version"),
        ({"map_version": "plantest-v2", "position": ll(70, 5)}, "position_outside_map"),
    ]
    for b, cause in cases:
        r = system.http.post(url, json=b)
        assert r.status_code == 422 and r.json()["error"]["code"] == cause, (cause, r.text)
    assert system.http.get("/api/v1/plans/0123456789abcdef").status_code == 404
    assert system.http.post("/api/v1/plans/0123456789abcdef/repair",
                            json={"map_version": "plantest-v2", "position": ll(30, 5)}).status_code == 404


@pytest.mark.browser
def test_plans_view_draws_the_paths_and_the_profile(system, maps, planned, tmp_path, page):
    requests: list[str] = []
    page.on("request", lambda r: requests.append(r.url))
    page.goto(f"{system.base_url}/plans/#token={TOKEN}&plan={planned['id']}")
    page.wait_for_function(
        "() => JSON.parse(document.getElementById('plan-map').dataset.paths || '[]').length >= 2",
        timeout=20_000)
    paths = json.loads(page.locator("#plan-map").get_attribute("data-paths"))
    kinds = {p["kind"] for p in paths}
    assert {"offline", "repaired", "from_scratch"} <= kinds, kinds
    off = next(p for p in paths if p["kind"] == "offline")
    assert off["points"] == len(planned["result"]["waypoints_cells"])
    prof = json.loads(page.locator("#profile").get_attribute("data-series"))
    assert prof["elos_per_h"] == 1e-6 and prof["points"] > 2
    table = page.locator("#metrics-table").inner_text()
    assert "length" in table.lower() and f"{planned['result']['metrics']['length_m']:.1f}" in table
    shot = page.locator("#plan-map").screenshot(path=str(tmp_path / "plan.png"))
    page.screenshot(path=os.environ.get("CLOUDNAV_PLANS_SCREENSHOT", str(tmp_path / "page.png")))
    # the paths are drawn over the map: the pixels under the offline path's first leg are white
    from io import BytesIO

    from PIL import Image

    img = np.asarray(Image.open(BytesIO(shot)).convert("RGB")).astype(int)
    white = np.all(img > 235, axis=-1)
    assert white.sum() > 100, "no offline (white) path pixels on the map"
    # nothing was loaded from outside this server (no CDN); blob: URLs are images fetched from it
    assert all(u.startswith((system.base_url, f"blob:{system.base_url}")) for u in requests), requests


def test_planners_listing_matches_the_registry(system):
    from app.navigation import default_registry

    reg = default_registry()
    got = {p["name"]: p for p in system.http.get("/api/v1/plans/planners").json()}
    assert set(got) == set(reg.names())
    k = next(s for s in got["riskastar"]["params"] if s["name"] == "k")
    spec = next(s for s in reg.info("riskastar").params if s.name == "k")
    assert (k["default"], k["min"], k["max"]) == (spec.default, spec.low, spec.high)
    assert got["riskastar"]["repair"] == "borderland" and got["riskrrtx"]["repair"] == "online"
    assert got["rrtstar_ompl"]["repair"] is None


def test_a_plan_without_repair_state_is_refused_with_409(system, maps):
    r = system.http.post("/api/v1/plans", json=body(planner="rrtstar_ompl", params={"n_iterations": 3000}))
    assert r.status_code == 202, r.text
    plan = wait_done(system, r.headers["location"])
    assert plan["result"] is not None and plan["result"]["repairable"] is False
    r = system.http.post(f"/api/v1/plans/{plan['id']}/repair",
                         json={"map_version": "plantest-v2", "position": ll(30, 5)})
    assert r.status_code == 409 and "rrtstar_ompl" in r.json()["error"]["message"]


def test_worker_killed_mid_plan_is_redelivered_and_finishes(system, maps):
    """SIGKILL the worker while it plans; a new worker gets the unacked job back (late acks, visibility
    timeout 3 s here) and, the job being idempotent and seeded, finishes it."""
    import signal

    from cloudnav.cli import worker_argv
    from tests.integration.conftest import Proc

    env = {**system.env, "CLOUDNAV_VISIBILITY_TIMEOUT_S": "3"}
    system.procs["worker"].stop()
    mine = Proc("worker-plan-a", worker_argv(1), env, system.logs)
    try:
        long_plan = body(planner="riskrrtx", params={"n_samples": 30000}, seed=9)
        r = system.http.post("/api/v1/plans", json=long_plan)
        assert r.status_code == 202, r.text
        url = r.headers["location"]
        wait_until(lambda: system.http.get(url).json()["status"] == "running", 60, 0.02, "the plan running")
        os.killpg(mine.popen.pid, signal.SIGKILL)
        mine.popen.wait(timeout=10)
        assert system.http.get(url).json()["status"] == "running"  # left behind by the dead worker
        mine = Proc("worker-plan-b", worker_argv(1), env, system.logs)
        done = wait_done(system, url, timeout_s=90)
        assert done["status"] == "succeeded", done["error"]
        assert done["result"]["seed"] == 9 and done["result"]["repairable"]
    finally:
        mine.stop()
        system.start_worker()
