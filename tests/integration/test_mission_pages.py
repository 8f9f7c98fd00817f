"""The drone missions page (/missions/) in a real browser (Debian chromium via Playwright) on the live system:
the OSM buildings base layer draws, the drones appear, a mission requested from the form (goal: a tap on the
map) shows in the list, its path is drawn, the drone marker moves along it, Emergency raises the priority;
no console error, nothing asked of any host but the server; it fits a 390 px phone."""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import numpy as np
import pytest

from app.navigator.maps.repository import RiskMapRepository, StoredRiskMap
from app.riskmap.geometry import MapGeometry
from tests.integration.conftest import TOKEN, wait_until

pytestmark = [pytest.mark.integration, pytest.mark.browser]

# a small synthetic risk map around uav-1's home (60.1690, 24.9415), stored as the test_missions map is
GEO = MapGeometry(rows=80, cols=100, cell_size_m=10.0, anchor_lat_deg=60.1700, anchor_lon_deg=24.9420)
MAP_VERSION = "mission-page-map"


@pytest.fixture(scope="module")
def page_map(system):
    rng = np.random.default_rng(7)
    risk = rng.uniform(1e-8, 3e-7, GEO.shape)
    RiskMapRepository(system.root / "data" / "riskmaps").save(
        StoredRiskMap(MAP_VERSION, GEO, risk, {}, {"elos_per_h": 1e-6}))
    return GEO


@pytest.fixture
def shots(tmp_path) -> Path:
    """Screenshots go to ``CLOUDNAV_PAGES_SCREENSHOTS`` (a folder) if set, else to the test's tmp_path."""
    folder = Path(os.environ.get("CLOUDNAV_PAGES_SCREENSHOTS") or tmp_path)
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def watch(page, system) -> tuple[list[str], list[str]]:
    """Every request URL the page makes and every console error / page error."""
    requests: list[str] = []
    errors: list[str] = []
    page.on("request", lambda r: requests.append(r.url))
    page.on("console", lambda m: errors.append(f"console.{m.type}: {m.text}") if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(f"pageerror: {e}"))
    return requests, errors


def only_the_server(requests: list[str], system) -> None:
    ws = system.base_url.replace("http://", "ws://")
    foreign = [u for u in requests if not (u.startswith(system.base_url) or u.startswith(ws)
                                           or u.startswith("blob:") or u.startswith("data:"))]
    assert not foreign, foreign


def open_page(page, system) -> None:
    page.goto(f"{system.base_url}/missions/#token={TOKEN}")
    page.wait_for_function("() => Number(document.getElementById('map').dataset.buildings || 0) > 400",
                           timeout=15_000)
    page.wait_for_selector('[data-testid="stream-state"]:has-text("live")', timeout=15_000)


def end_and_land(system, mission_id: str, vehicle_id: str) -> None:
    """Abort the mission (if still open) and wait until the drone is back on the ground, disarmed: the
    session's other tests find the fleet as it was."""
    system.http.post(f"/api/v1/missions/{mission_id}/abort")
    wait_until(lambda: system.http.get(f"/api/v1/missions/{mission_id}").json()["state"] in
               ("aborted", "completed", "failed"), 60, 0.5, "the mission ended")

    def landed():
        t = (system.agent("uav", vehicle_id) or {}).get("telemetry") or {}
        return not t.get("armed") and (t.get("alt_rel_m") or 0.0) < 1.0

    wait_until(landed, 120, 0.5, f"{vehicle_id} landed and disarmed")


def drones(page) -> dict[str, list[float]]:
    return json.loads(page.locator("#map").get_attribute("data-drones") or "{}")


def test_page_draws_the_buildings_and_the_drones(system, page):
    requests, errors = watch(page, system)
    open_page(page, system)
    # the buildings are SVG paths in Leaflet's overlay pane (no tiles anywhere)
    n_paths = page.locator(".leaflet-overlay-pane svg path").count()
    assert n_paths > 400, n_paths
    assert page.locator(".leaflet-tile").count() == 0
    page.wait_for_function("() => Object.keys(JSON.parse(document.getElementById('map').dataset.drones"
                           " || '{}')).length >= 2", timeout=15_000)
    assert {"uav-1", "uav-2"} <= set(drones(page))
    label = page.locator(".drone .label", has_text="uav-1").inner_text()
    assert "uav-1" in label and " m" in label and "%" in label
    assert page.locator('#f-vehicle option[value="uav-1"]').count() == 1
    assert page.locator("#f-type option").count() >= 5
    assert page.locator('[data-testid="priority-legend"] li').count() >= 5
    assert "OpenStreetMap" in page.locator("footer").inner_text()
    assert not errors, errors
    only_the_server(requests, system)


def test_page_fits_a_phone(system, shots):
    from tests.integration.conftest import chromium

    with chromium() as browser:
        page = browser.new_page(viewport={"width": 390, "height": 844}, has_touch=True, is_mobile=True)
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        open_page(page, system)
        width = page.evaluate("() => document.documentElement.scrollWidth")
        assert width <= 390, f"the page scrolls sideways: {width} px"
        box = page.locator("#map").bounding_box()
        assert box and box["width"] >= 350 and box["height"] >= 250, box
        for sel in ("#f-submit", "#f-vehicle", "#f-alt"):
            assert page.locator(sel).bounding_box()["height"] >= 40, sel
        page.screenshot(path=str(shots / "missions-390.png"), full_page=True)
        assert not errors, errors


def test_form_errors_are_shown_from_the_error_body(system, page):
    requests, errors = watch(page, system)
    open_page(page, system)
    page.click("#f-submit")
    assert "goal" in page.locator('[data-testid="form-result"]').inner_text()
    page.locator("#map").click(position={"x": 200, "y": 200})
    page.wait_for_function("() => document.getElementById('f-goal').dataset.lat !== undefined")
    page.fill("#f-alt", "900")  # above the maximum altitude: a 422 naming the field
    page.wait_for_selector('#f-vehicle option[value="uav-1"]', state="attached", timeout=15_000)
    page.select_option("#f-vehicle", "uav-1")
    page.click("#f-submit")
    result = page.locator('[data-testid="form-result"].error')
    result.wait_for(timeout=10_000)
    text = result.inner_text()
    assert "422" in text and "altitude_m" in text, text
    # a 422 answer is an expected refusal; the browser still logs its status as a failed resource
    assert not [e for e in errors if "422" not in e], errors
    only_the_server(requests, system)


def test_mission_requested_from_the_form_is_drawn_flown_and_raised_to_emergency(
        system, page, page_map, shots):
    requests, errors = watch(page, system)
    open_page(page, system)
    page.wait_for_selector('#f-vehicle option[value="uav-1"]', state="attached", timeout=15_000)
    page.select_option("#f-vehicle", "uav-1")
    page.select_option("#f-type", "inspection")
    page.fill("#f-alt", "30")
    page.click("#advanced summary")
    page.fill("#f-map-version", MAP_VERSION)
    page.fill("#f-planner", "riskastar")
    # the goal: a tap on the map ~250 m east-north-east of the home, inside the synthetic map
    goal_lat, goal_lon = GEO.cell_to_wgs84(40, 80)
    # Leaflet's map object is private to the page's module: calibrate the map's scale with two taps (the
    # centre, then 40 px east), then tap the goal's pixel
    box = page.locator("#map").bounding_box()
    page.locator("#map").click(position={"x": box["width"] / 2, "y": box["height"] / 2})
    g = page.locator("#f-goal")
    lat0, lon0 = float(g.get_attribute("data-lat")), float(g.get_attribute("data-lon"))
    page.locator("#map").click(position={"x": box["width"] / 2 + 40, "y": box["height"] / 2})
    lon1 = float(g.get_attribute("data-lon"))
    deg_per_px = (lon1 - lon0) / 40.0
    k = math.cos(math.radians(lat0))
    dx = (goal_lon - lon0) / deg_per_px
    dy = -(goal_lat - lat0) / (deg_per_px * k)
    x, y = box["width"] / 2 + dx, box["height"] / 2 + dy
    assert 0 < x < box["width"] and 0 < y < box["height"], (x, y, box)
    page.locator("#map").click(position={"x": x, "y": y})
    lat, lon = float(g.get_attribute("data-lat")), float(g.get_attribute("data-lon"))
    assert abs(lat - goal_lat) < 5 * abs(deg_per_px) and abs(lon - goal_lon) < 5 * abs(deg_per_px)

    page.click("#f-submit")
    ok = page.locator('[data-testid="form-result"].ok')
    ok.wait_for(timeout=15_000)
    mission_id = ok.inner_text().split()[1]
    row = page.locator(f'tr[data-mission="{mission_id}"]')
    row.wait_for(timeout=10_000)
    assert "uav-1" in row.inner_text() and "inspection" in row.inner_text()
    assert page.locator('[data-testid="d-priority"]').get_attribute("data-priority") == "30"

    # planned, then flown: the path is drawn and the drone marker moves along it
    page.wait_for_function(
        f"() => (JSON.parse(document.getElementById('map').dataset.paths || '{{}}')['{mission_id}'] || 0)"
        " > 1",
        timeout=90_000)
    assert page.locator("path.mission-path").count() >= 1
    wait_until(lambda: page.locator('[data-testid="d-state"]').get_attribute("data-state") == "active",
               90, 0.3, "the mission active on the page")
    first = drones(page)["uav-1"]
    time.sleep(10)
    second = drones(page)["uav-1"]
    moved_m = math.hypot((second[0] - first[0]) * 111_195, (second[1] - first[1]) * 111_195 * math.cos(
        math.radians(first[0])))
    assert moved_m > 10.0, f"the drone marker moved {moved_m:.1f} m in 10 s"
    m = system.http.get(f"/api/v1/missions/{mission_id}").json()
    path = m["plan"]["path"]
    near = min(math.hypot((second[0] - a) * 111_195, (second[1] - b) * 111_195 * math.cos(math.radians(a)))
               for a, b in path)
    assert near < 60.0, f"the drone is {near:.0f} m from its planned path's vertices"
    page.screenshot(path=str(shots / "missions-flying.png"))
    # a stored version made without a job of this server has no picture: the page says so
    assert "no picture" in page.locator('[data-testid="riskmap-state"]').inner_text()
    # the timeline follows the mission's WebSocket
    assert page.locator('#timeline li[data-name="mission.planned"]').count() == 1

    page.click("#d-emergency")
    page.wait_for_function(
        "() => document.querySelector('[data-testid=\"d-priority\"]').dataset.priority === '1000'",
        timeout=10_000)
    assert "EMERGENCY" in page.locator('[data-testid="d-priority"]').inner_text()
    page.locator('#timeline li[data-name="mission.emergency"]').wait_for(timeout=10_000)
    page.click("#d-abort")
    page.wait_for_function(
        "() => ['aborted', 'completed']"
        ".includes(document.querySelector('[data-testid=\"d-state\"]').dataset.state)",
        timeout=30_000)
    end_and_land(system, mission_id, "uav-1")
    assert not errors, errors
    only_the_server(requests, system)


HELSINKI_MAP = {
    "area": {"bbox": [24.9380, 60.1665, 24.9500, 60.1725]},
    "cell_size_m": 10,
    "aircraft": "phantom4",
    "altitude_m": {"mean": 40, "std": 5},
    "sources": {"population": {"kind": "uniform", "density_ppl_per_m2": 0.00002}},
    "params": {"n_samples": 2000, "seed": 5},
    "label": "mission page test (uniform population)",
}


def test_the_risk_map_of_a_mission_is_overlaid_and_toggles(system, page, shots):
    r = system.http.post("/api/v1/riskmaps", json=HELSINKI_MAP)
    assert r.status_code in (200, 202), r.text
    job = r.json()

    def built():
        j = system.http.get(f"/api/v1/riskmaps/{job['id']}").json()
        assert j["state"] != "failed", j
        return j if j["state"] == "succeeded" else None

    done = wait_until(built, 240, 0.5, "the Helsinki risk map")
    assert done["wgs84_bounds"]
    requests, errors = watch(page, system)
    open_page(page, system)
    page.wait_for_selector(f'#f-riskmap option[value="{job["id"]}"]', state="attached", timeout=10_000)
    page.wait_for_selector('#f-vehicle option[value="uav-2"]', state="attached", timeout=15_000)
    page.select_option("#f-vehicle", "uav-2")
    page.select_option("#f-riskmap", job["id"])
    page.click("#advanced summary")
    page.fill("#f-planner", "riskastar")
    box = page.locator("#map").bounding_box()
    page.locator("#map").click(position={"x": box["width"] / 2 + 120, "y": box["height"] / 2 - 60})
    page.click("#f-submit")
    ok = page.locator('[data-testid="form-result"].ok')
    ok.wait_for(timeout=15_000)
    mission_id = ok.inner_text().split()[1]
    overlay = page.locator("img.riskmap-overlay")
    overlay.wait_for(timeout=30_000)
    assert overlay.get_attribute("src").startswith("blob:")
    assert job["id"] in page.locator('[data-testid="riskmap-state"]').inner_text()
    page.screenshot(path=str(shots / "missions-riskmap.png"))
    page.uncheck("#show-riskmap")
    assert page.locator("img.riskmap-overlay").count() == 0
    page.check("#show-riskmap")
    assert page.locator("img.riskmap-overlay").count() == 1
    page.uncheck("#show-buildings")
    assert page.locator(".leaflet-overlay-pane svg path").count() < 50
    page.check("#show-buildings")
    end_and_land(system, mission_id, "uav-2")
    assert not errors, errors
    only_the_server(requests, system)
