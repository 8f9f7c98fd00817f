"""The operator dashboard in a real browser (Debian chromium driven by Playwright), fed by the live system."""

from __future__ import annotations

import json
import signal
import time

import pytest

from tests.integration.conftest import TOKEN

pytestmark = [pytest.mark.integration, pytest.mark.browser]



def markers(page) -> dict[str, dict]:
    return {m["key"]: m for m in json.loads(page.locator("#map").get_attribute("data-markers") or "[]")}


def test_fleet_table_lists_vehicles_and_a_marker_moves(system, page, tmp_path):
    requests: list[str] = []
    page.on("request", lambda r: requests.append(r.url))
    page.goto(f"{system.base_url}/dashboard/#token={TOKEN}")
    for key in ("uav/uav-1", "uav/uav-2", "robot/robot-1"):
        page.wait_for_selector(f'tr[data-agent="{key}"]', timeout=15_000)
    page.wait_for_selector('[data-testid="stream-state"]:has-text("live")')
    row = page.locator('tr[data-agent="uav/uav-1"]')
    assert "uav-1" in row.inner_text() and "%" in row.locator("td.battery").inner_text()
    page.wait_for_function(
        "() => JSON.parse(document.getElementById('map').dataset.markers || '[]').length > 2"
    )
    first_png = page.locator("#map").screenshot(path=str(tmp_path / "map-1.png"))
    a = markers(page)["robot/robot-1"]
    # the robot drives slowly (0.4 m/s at most) and a loaded machine slows the simulation: wait for a move
    # of more than a pixel rather than a fixed time
    deadline = time.monotonic() + 15.0
    while True:
        time.sleep(0.5)
        b = markers(page)["robot/robot-1"]
        if abs(a["x"] - b["x"]) + abs(a["y"] - b["y"]) > 1.0 or time.monotonic() > deadline:
            break
    assert abs(a["x"] - b["x"]) + abs(a["y"] - b["y"]) > 1.0, f"robot marker did not move in 15 s: {a} -> {b}"
    second_png = page.locator("#map").screenshot(path=str(tmp_path / "map-2.png"))
    assert first_png != second_png, "the map did not change between two screenshots"
    # nothing was loaded from outside this server (no CDN)
    assert all(u.startswith(system.base_url) or u.startswith("ws://127.0.0.1") for u in requests), requests


def test_dropped_link_shows_as_disconnected_on_the_page(system, page):
    system.start_robot("robot-d", "--pose=-3,-3,0")
    system.wait_connected("robot", "robot-d")
    page.goto(f"{system.base_url}/dashboard/#token={TOKEN}")
    page.wait_for_selector('tr[data-agent="robot/robot-d"] td.link[data-state="connected"]', timeout=15_000)
    system.procs["agent-robot-d"].stop(signal.SIGKILL)
    page.wait_for_selector('tr[data-agent="robot/robot-d"] td.link[data-state="disconnected"]', timeout=5_000)
    banner = page.locator('[data-testid="alert-banner"]')
    assert banner.is_visible() and "robot-d: link disconnected" in banner.inner_text()
    page.wait_for_selector('#alerts li.critical:has-text("robot-d link.disconnected")', timeout=5_000)


def test_dashboard_without_token_asks_for_one(system, page):
    page.goto(f"{system.base_url}/dashboard/")
    page.wait_for_selector("#token-form:not([hidden])", timeout=5_000)
    page.fill("#token-input", TOKEN)
    page.click("#token-form button")
    page.wait_for_selector('tr[data-agent="uav/uav-1"]', timeout=15_000)
