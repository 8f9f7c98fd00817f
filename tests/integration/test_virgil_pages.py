"""The Virgil web apps (issue 11, thesis §9.3, Fig. 9.15) in a real browser (Debian chromium via Playwright)
on a live system of their own: the API with its router, the navigator, and a simulated robot (``virgil-1``) on
the museum map (``data/maps/collection_museum``) with its camera, standing at the tour's entrance hall.

* each page (the guide device ``/virgil/guide/``, the wide screen ``/virgil/screen/`` with a service token)
  loads under the server's Content-Security-Policy with no violation, no console error and no request
  outside the server, fits a phone (390x844) and a tablet (1024x768) with no sideways scrolling; screenshots
  of both sizes go to ``CLOUDNAV_PAGES_SCREENSHOTS`` (a folder) if set, else to the test's tmp_path;
* the guide page shows camera frames that change (their capture times increase) and how old they are;
* a tap on the map sends a goal and the robot reaches it; a tap on a wall shows the API's 422;
* holding "left" turns the robot, releasing stops it; STOP stops a robot on its way to a stop;
* multimedia chosen on the guide page appears on the screen page (both open at once) and switches.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from app.api.middleware import CONTENT_SECURITY_POLICY
from tests.integration.conftest import TOKEN, System, chromium, wait_until

pytestmark = [pytest.mark.integration, pytest.mark.browser]

ROBOT = "virgil-1"
MUSEUM = Path(__file__).resolve().parents[2] / "data" / "maps" / "collection_museum"
START = (-22.8, 0.9, math.pi / 2)   # the stop 'entrance_hall' of data/virgil/stops.json
CSP_INIT = """
window.__csp = [];
document.addEventListener('securitypolicyviolation',
  (e) => window.__csp.push(`${e.violatedDirective} ${e.blockedURI} ${e.sourceFile}:${e.lineNumber}`));
"""


@pytest.fixture(scope="module")
def museum(tmp_path_factory, redis_url) -> Iterator[System]:
    s = System(tmp_path_factory.mktemp("virgil"), redis_url)
    try:
        s.identity("robot", ROBOT)  # enrolled before the router opens
        s.start_api()
        s.start("navigator", "navigator", "--rate", "2", "--seed", "3")
        s.start_robot(ROBOT, "--map", str(MUSEUM / "collection1-cropped.yaml"),
                      "--pose=" + ",".join(str(v) for v in START), "--camera-rate", "4")
        s.wait_connected("robot", ROBOT, 60)
        wait_until(lambda: s.http.get(f"/api/v1/robots/{ROBOT}/camera.jpg").status_code == 200, 30, 0.2,
                   "a camera frame")
        wait_until(lambda: s.http.get(f"/api/v1/robots/{ROBOT}/nav").json().get("scan"), 30, 0.2, "a scan")
        yield s
    except BaseException:
        for p in s.procs.values():
            print(f"----- {p.name} -----\n{p.tail()}")
        raise
    finally:
        s.shutdown()


@pytest.fixture(scope="module")
def service_token(museum) -> str:
    r = museum.http.post("/api/v1/tokens", json={"name": "virgil wide screen (test)", "role": "service"})
    assert r.status_code == 201, r.text
    return r.json()["token"]


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    with chromium() as b:
        yield b


@pytest.fixture
def shots(tmp_path) -> Path:
    folder = Path(os.environ.get("CLOUDNAV_PAGES_SCREENSHOTS") or tmp_path)
    folder.mkdir(parents=True, exist_ok=True)
    return folder


class Watched:
    """A page with its requests, console errors and CSP violations collected."""

    def __init__(self, browser, width: int = 1024, height: int = 768) -> None:
        touch = width < 1100
        self.ctx = browser.new_context(viewport={"width": width, "height": height}, has_touch=touch,
                                       is_mobile=width < 500)
        self.page = self.ctx.new_page()
        self.requests: list[str] = []
        self.errors: list[str] = []
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.page.on("console", lambda m: self.errors.append(f"console.{m.type}: {m.text}")
                     if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(f"pageerror: {e}"))
        self.page.add_init_script(CSP_INIT)

    def check(self, system: System, allow: tuple[str, ...] = ()) -> None:
        ws = system.base_url.replace("http://", "ws://")
        foreign = [u for u in self.requests if not u.startswith((system.base_url + "/", ws + "/",
                                                                 f"blob:{system.base_url}/", "data:"))]
        assert not foreign, f"asked outside the server: {foreign}"
        assert self.page.evaluate("() => window.__csp") == [], "Content-Security-Policy violations"
        errors = [e for e in self.errors if not any(a in e for a in allow)]
        assert not errors, errors
        assert TOKEN not in self.page.url and "#token=" not in self.page.url, self.page.url

    def close(self) -> None:
        self.ctx.close()


def open_guide(w: Watched, system: System) -> Any:
    page = w.page
    response = page.goto(f"{system.base_url}/virgil/guide/#robot={ROBOT}&token={TOKEN}")
    assert response is not None and response.headers["content-security-policy"] == CONTENT_SECURITY_POLICY
    page.wait_for_selector('[data-testid="link"]:has-text("live")', timeout=20_000)
    page.wait_for_function("() => document.getElementById('camera').dataset.seq !== undefined",
                           timeout=15_000)
    page.wait_for_function("() => document.getElementById('map').dataset.mapLoaded === '1' && "
                           "document.getElementById('map').dataset.x !== undefined", timeout=15_000)
    page.wait_for_selector('#stops button[data-stop="entrance_hall"]', timeout=10_000)
    return page


def open_screen(w: Watched, system: System, token: str) -> Any:
    page = w.page
    response = page.goto(f"{system.base_url}/virgil/screen/#robot={ROBOT}&token={token}")
    assert response is not None and response.headers["content-security-policy"] == CONTENT_SECURITY_POLICY
    page.wait_for_function("() => document.body.dataset.links === 'live'", timeout=20_000)
    page.wait_for_function("() => document.getElementById('camera').dataset.seq !== undefined",
                           timeout=15_000)
    return page


def pose(system: System) -> tuple[float, float, float]:
    p = system.http.get(f"/api/v1/robots/{ROBOT}/nav").json()["scan"]["pose"]
    return p["x_m"], p["y_m"], p["theta_rad"]


def session(system: System) -> dict[str, Any]:
    r = system.http.get(f"/api/v1/virgil/sessions/{ROBOT}")
    assert r.status_code == 200, r.text
    return r.json()


def tap_map(page, x_m: float, y_m: float) -> None:
    u, v = page.evaluate(f"() => window.virgilGuide.toPx({x_m}, {y_m})")
    box = page.locator("#map").bounding_box()
    assert 0 < u < box["width"] and 0 < v < box["height"], (u, v, box)
    page.locator("#map").click(position={"x": u, "y": v})


def back_to_start(system: System) -> None:
    """Leave the robot stopped and released near the entrance hall for the next test."""
    system.http.post(f"/api/v1/virgil/sessions/{ROBOT}/stop")
    system.http.post(f"/api/v1/robots/{ROBOT}/release")


# ---------------------------------------------------------------------------------------------- tests
@pytest.mark.parametrize("size", [(390, 844), (1024, 768)], ids=["phone", "tablet"])
def test_guide_page_loads_under_the_csp_fits_and_shows_changing_camera_frames(museum, browser, shots, size):
    w, h = size
    watched = Watched(browser, w, h)
    try:
        page = open_guide(watched, museum)
        t0 = float(page.locator("#camera").get_attribute("data-t"))
        seq0 = int(page.locator("#camera").get_attribute("data-seq"))
        page.wait_for_function(f"() => +document.getElementById('camera').dataset.t > {t0}", timeout=10_000)
        time.sleep(1.0)
        t1 = float(page.locator("#camera").get_attribute("data-t"))
        seq1 = int(page.locator("#camera").get_attribute("data-seq"))
        assert t1 > t0 and seq1 > seq0, (t0, t1, seq0, seq1)
        assert "s old" in page.locator('[data-testid="camera-age"]').inner_text()
        assert float(page.locator('[data-testid="camera-age"]').get_attribute("data-age-s")) < 3.0
        assert page.locator("#camera").evaluate("(e) => e.naturalWidth") > 0
        # the laser view, the obstacle panel, the stops and the media buttons are there
        page.wait_for_function("() => +document.getElementById('laser').dataset.scanPoints > 10",
                               timeout=10_000)
        assert page.locator("#obstacles li").count() == 4
        # the panel is the Virgil channel's (the service's sectors), as the API has it
        page.wait_for_function("() => document.getElementById('obstacles').dataset.source === 'channel'",
                               timeout=10_000)
        api_front = next(s for s in session(museum)["obstacles"]["sectors"] if s["sector"] == "front")
        shown = page.locator('#obstacles li[data-sector="front"]').inner_text()
        if api_front["clearance_m"] is not None:
            assert abs(float(shown.split(":")[1].split("m")[0]) - api_front["clearance_m"]) < 0.3, shown
        assert page.locator('[data-testid="blocked"]').inner_text() != "–"
        assert page.locator("#stops button[data-stop]").count() == 5
        assert page.locator("#media button[data-media]").count() >= 2
        page.screenshot(path=str(shots / f"virgil-guide-{w}x{h}.png"), full_page=True)
        page.screenshot(path=str(shots / f"virgil-guide-{w}x{h}-top.png"))
        sw = page.evaluate("() => document.documentElement.scrollWidth")
        assert sw <= w, f"the guide page scrolls sideways at {w} px: {sw}"
        # a finger can hit the controls
        for sel in ('[data-testid="stop"]', '[data-testid="teleop-forward"]', '#stops button[data-stop]',
                    '#media button[data-media]'):
            box = page.locator(sel).first.bounding_box()
            assert box and box["height"] >= 44 and box["width"] >= 44, (sel, box)
        assert page.locator('[data-testid="stop"]').get_attribute("aria-label")
        watched.check(museum)
    finally:
        watched.close()


@pytest.mark.parametrize("size", [(390, 844), (1024, 768)], ids=["phone", "tablet"])
def test_screen_page_loads_with_a_service_token_under_the_csp_and_fits(museum, browser, shots, service_token,
                                                                      size):
    w, h = size
    watched = Watched(browser, w, h)
    try:
        page = open_screen(watched, museum, service_token)
        t0 = float(page.locator("#camera").get_attribute("data-t"))
        page.wait_for_function(f"() => +document.getElementById('camera').dataset.t > {t0}", timeout=10_000)
        box = page.locator("#camera").bounding_box()
        assert box and box["width"] >= 0.9 * w, box  # the video fills the screen's width
        page.screenshot(path=str(shots / f"virgil-screen-{w}x{h}.png"))
        assert page.evaluate("() => document.documentElement.scrollWidth") <= w
        assert page.evaluate("() => sessionStorage.getItem('cloudnav.token')") == service_token
        watched.check(museum)
    finally:
        watched.close()


def test_a_tap_on_the_map_sends_a_goal_the_robot_reaches_and_a_wall_is_refused(museum, browser, shots):
    from app.navigator.robots.maps import load_map

    grid = load_map(MUSEUM.parent, "collection_museum")
    x0, y0, _ = pose(museum)
    goal = (x0 + 2.4, y0)  # the east end of the hall (stop 'hall_east')
    assert grid.classify(*goal) == "free"
    wall = next((x0 + dx * 0.1, y0 + dy * 0.1) for dy in range(-30, 31) for dx in range(-30, 31)
                if grid.classify(x0 + dx * 0.1, y0 + dy * 0.1) == "occupied")
    watched = Watched(browser, 1024, 768)
    try:
        page = open_guide(watched, museum)
        tap_map(page, *wall)
        page.wait_for_function("() => document.body.dataset.lastGoalStatus === '422'", timeout=10_000)
        err = page.locator('[data-testid="error"]')
        assert err.is_visible()
        assert "422" in err.inner_text() and "goal_not_free" in err.inner_text(), err.inner_text()
        tap_map(page, *goal)
        page.wait_for_function("() => document.body.dataset.lastGoalStatus === '200'", timeout=10_000)
        g = session(museum)["goal"]
        assert math.hypot(g["x_m"] - goal[0], g["y_m"] - goal[1]) < 0.15, g  # the tap landed on the goal
        page.wait_for_function("() => document.getElementById('mode').dataset.mode === 'autonomous'",
                               timeout=5_000)
        page.wait_for_function("() => +document.getElementById('map').dataset.pathPoints > 1", timeout=20_000)
        page.screenshot(path=str(shots / "virgil-guide-goal.png"))

        def there() -> bool:
            x, y, _ = pose(museum)
            return math.hypot(x - goal[0], y - goal[1]) < 0.5

        wait_until(there, 90, 0.3, f"the robot at the tapped goal {goal}")
        page.wait_for_function("() => document.getElementById('goal').dataset.status === 'reached'",
                               timeout=30_000)
        assert "arrived" in page.locator('[data-testid="goal"]').inner_text()
        # the browser logs the refused request (422) as a failed resource: that is the expected refusal
        watched.check(museum, allow=("422",))
    finally:
        watched.close()
        back_to_start(museum)


def test_hold_left_turns_the_robot_and_release_stops_it(museum, browser):
    watched = Watched(browser, 1024, 768)
    try:
        page = open_guide(watched, museum)
        _, _, th0 = pose(museum)
        btn = page.locator('[data-testid="teleop-left"]')
        btn.scroll_into_view_if_needed()
        box = btn.bounding_box()
        page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        n0 = len(watched.requests)
        page.mouse.down()
        time.sleep(3.0)
        assert page.evaluate("() => document.body.dataset.teleop") == "held"
        assert session(museum)["mode"] == "teleop"
        page.mouse.up()
        steps = [u for u in watched.requests[n0:] if u.endswith(f"/virgil/sessions/{ROBOT}/teleop")]
        # repeated while held, but slower than the API's rate limit refills (120/min): a long hold must not
        # leave STOP refused with 429
        assert 3 <= len(steps) <= 6, f"{len(steps)} teleop steps in 3 s"
        page.wait_for_function("() => document.body.dataset.lastStopStatus === '200'", timeout=10_000)
        _, _, th1 = pose(museum)
        turned = abs(math.remainder(th1 - th0, 2 * math.pi))
        assert turned > 0.2, f"the robot turned {turned:.2f} rad in 2 s of 'left'"
        assert session(museum)["mode"] == "stopped"
        time.sleep(0.8)
        _, _, th2 = pose(museum)
        time.sleep(1.5)
        _, _, th3 = pose(museum)
        assert abs(math.remainder(th3 - th2, 2 * math.pi)) < 0.1, "still turning after the release"
        watched.check(museum)
    finally:
        watched.close()
        back_to_start(museum)


def test_stop_stops_the_robot_on_its_way_to_a_stop(museum, browser):
    watched = Watched(browser, 1024, 768)
    try:
        page = open_guide(watched, museum)
        x0, y0, _ = pose(museum)
        page.click('#stops button[data-stop="long_gallery"]')
        page.wait_for_function("() => document.body.dataset.lastGoalStatus === '200'", timeout=10_000)
        assert session(museum)["goal"]["stop_id"] == "long_gallery"

        def moving() -> bool:
            x, y, _ = pose(museum)
            return math.hypot(x - x0, y - y0) > 0.4

        wait_until(moving, 60, 0.2, "the robot on its way to the long gallery")
        page.click('[data-testid="stop"]')
        page.wait_for_function("() => document.body.dataset.lastStopStatus === '200'", timeout=10_000)
        page.wait_for_function("() => document.getElementById('mode').dataset.mode === 'stopped'",
                               timeout=5_000)
        s = session(museum)
        assert s["mode"] == "stopped" and s["goal"]["status"] == "cancelled", s
        time.sleep(1.0)  # braking
        xa, ya, _ = pose(museum)
        time.sleep(3.0)
        xb, yb, _ = pose(museum)
        assert math.hypot(xb - xa, yb - ya) < 0.25, f"moved {math.hypot(xb - xa, yb - ya):.2f} m after STOP"
        watched.check(museum)
    finally:
        watched.close()
        back_to_start(museum)


def test_multimedia_chosen_on_the_guide_appears_on_the_screen(museum, browser, shots, service_token):
    guide_w, screen_w = Watched(browser, 1024, 768), Watched(browser, 1280, 720)
    try:
        guide = open_guide(guide_w, museum)
        screen = open_screen(screen_w, museum, service_token)
        assert screen.locator('[data-testid="screen-media"]').is_hidden()
        guide.click('#stops button[data-stop="entrance_hall"]')  # this stop's items: welcome, floor plan
        guide.wait_for_selector('#media button[data-media="welcome"]', timeout=5_000)
        guide.click('#media button[data-media="welcome"]')
        screen.wait_for_function("() => document.getElementById('media').dataset.media === 'welcome'",
                                 timeout=10_000)
        img = screen.locator("#media img.media-img")
        assert img.get_attribute("src").startswith("blob:")
        screen.wait_for_function("() => document.querySelector('#media img').naturalWidth > 0", timeout=5_000)
        assert "Welcome" in screen.locator("#media .media-title").inner_text()
        assert guide.locator('#media button[data-media="welcome"]').get_attribute("aria-pressed") == "true"
        screen.screenshot(path=str(shots / "virgil-screen-media-1280x720.png"))
        # the guide switches to a text item of another stop
        guide.click('#stops button[data-stop="hall_east"]')
        guide.wait_for_selector('#media button[data-media="display_cases"]', timeout=5_000)
        guide.click('#media button[data-media="display_cases"]')
        screen.wait_for_function("() => document.getElementById('media').dataset.media === 'display_cases'",
                                 timeout=10_000)
        assert screen.locator("#media .media-text").count() >= 1
        assert "display cases" in screen.locator("#media .media-title").inner_text().lower()
        screen.screenshot(path=str(shots / "virgil-screen-text-1280x720.png"))
        guide.click('#media button[data-media=""]')  # live video only
        screen.wait_for_function("() => document.getElementById('media').hidden", timeout=10_000)
        assert session(museum)["screen"]["media_id"] is None
        guide_w.check(museum)
        screen_w.check(museum)
    finally:
        guide_w.close()
        screen_w.close()
        back_to_start(museum)


def test_a_dropped_channel_shows_connection_lost_and_reconnects_by_itself(museum, browser, shots):
    import re

    watched = Watched(browser, 1024, 768)
    routes: list[Any] = []
    allow = {"connect": True}

    def channel(ws) -> None:  # the page's WebSocket to the Virgil channel, through the test
        if allow["connect"]:
            ws.connect_to_server()
            routes.append(ws)
        else:
            ws.close(code=1011, reason="the test drops the link")

    try:
        page = watched.page
        page.route_web_socket(re.compile(r".*/api/v1/virgil/channel.*"), channel)
        open_guide(watched, museum)
        lost = page.locator('[data-testid="connection-lost"]')
        assert lost.is_hidden()
        allow["connect"] = False
        routes[-1].close(code=1011, reason="the test drops the link")
        lost.wait_for(state="visible", timeout=10_000)
        assert "Connection lost" in lost.inner_text() and "guide channel" in lost.inner_text()
        assert page.locator('[data-testid="link"]').inner_text() == "offline"
        page.screenshot(path=str(shots / "virgil-guide-connection-lost.png"))
        allow["connect"] = True
        lost.wait_for(state="hidden", timeout=20_000)
        page.wait_for_selector('[data-testid="link"]:has-text("live")', timeout=5_000)
        assert len(routes) >= 2  # it opened the channel again by itself
        # what the browser logs about the dropped WebSocket is the point of this test
        watched.check(museum, allow=("WebSocket",))
    finally:
        watched.close()


def test_holding_a_teleop_button_by_touch_moves_and_lifting_the_finger_stops(museum, browser):
    watched = Watched(browser, 390, 844)  # a phone: touch events, no mouse
    try:
        page = open_guide(watched, museum)
        _, _, th0 = pose(museum)
        btn = page.locator('[data-testid="teleop-left"]')
        btn.scroll_into_view_if_needed()
        box = btn.bounding_box()
        x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        cdp = watched.ctx.new_cdp_session(page)
        cdp.send("Input.dispatchTouchEvent", {"type": "touchStart", "touchPoints": [{"x": x, "y": y}]})
        time.sleep(2.0)
        assert page.evaluate("() => document.body.dataset.teleop") == "held"
        assert session(museum)["mode"] == "teleop"
        cdp.send("Input.dispatchTouchEvent", {"type": "touchEnd", "touchPoints": []})
        page.wait_for_function("() => document.body.dataset.teleop === 'released' && "
                               "document.body.dataset.lastStopStatus === '200'", timeout=10_000)
        _, _, th1 = pose(museum)
        assert abs(math.remainder(th1 - th0, 2 * math.pi)) > 0.2, "the robot did not turn while touched"
        time.sleep(0.8)
        _, _, th2 = pose(museum)
        time.sleep(1.5)
        _, _, th3 = pose(museum)
        assert abs(math.remainder(th3 - th2, 2 * math.pi)) < 0.1, "still turning after the finger lifted"
        assert session(museum)["mode"] == "stopped"
        watched.check(museum)
    finally:
        watched.close()
        back_to_start(museum)


def test_initial_pose_by_press_and_drag_and_the_camera_pan(museum, browser):
    watched = Watched(browser, 1024, 768)
    try:
        page = open_guide(watched, museum)
        x, y, th = pose(museum)  # where the robot believes it is: re-initialising there is harmless
        page.click('[data-testid="pose-mode"]')
        assert page.locator('[data-testid="pose-mode"]').get_attribute("aria-pressed") == "true"
        box = page.locator("#map").bounding_box()
        u0, v0 = page.evaluate(f"() => window.virgilGuide.toPx({x}, {y})")
        x1, y1 = x + 2 * math.cos(th), y + 2 * math.sin(th)
        u1, v1 = page.evaluate(f"() => window.virgilGuide.toPx({x1}, {y1})")
        page.mouse.move(box["x"] + u0, box["y"] + v0)
        page.mouse.down()
        page.mouse.move(box["x"] + u1, box["y"] + v1, steps=8)
        page.mouse.up()
        page.wait_for_function("() => document.body.dataset.lastInitialPoseStatus === '200'", timeout=10_000)
        ip = session(museum)["initial_pose"]
        assert math.hypot(ip[0] - x, ip[1] - y) < 0.2, (ip, (x, y))
        assert abs(math.remainder(ip[2] - th, 2 * math.pi)) < 0.15, (ip, th)
        assert page.locator('[data-testid="pose-mode"]').get_attribute("aria-pressed") == "false"
        # pan the camera left: the session and then the frames say so
        page.click('button[aria-label="Turn the camera left"]')
        page.wait_for_function("() => document.body.dataset.lastCameraStatus === '200'", timeout=10_000)
        assert abs(session(museum)["pan_rad"] - 0.3) < 1e-6

        def panned() -> bool:
            r = museum.http.get(f"/api/v1/robots/{ROBOT}/camera.jpg")
            return r.status_code == 200 and abs(float(r.headers["X-Frame-Pan"]) - 0.3) < 0.01

        wait_until(panned, 10, 0.2, "a camera frame panned 0.3 rad")
        page.click('button[aria-label="Point the camera straight ahead"]')
        page.wait_for_function("() => document.body.dataset.lastCameraStatus === '200'", timeout=10_000)
        wait_until(lambda: abs(session(museum)["pan_rad"]) < 1e-6, 5, 0.1, "the camera centred")
        watched.check(museum)
    finally:
        watched.close()
        back_to_start(museum)


@pytest.mark.parametrize("app", ["guide", "screen"])
def test_without_a_robot_in_the_address_the_page_offers_the_robots(museum, browser, service_token, app):
    watched = Watched(browser, 390, 844)
    try:
        page = watched.page
        token = TOKEN if app == "guide" else service_token
        page.goto(f"{museum.base_url}/virgil/{app}/#token={token}")
        link = page.locator(f'[data-testid="pick"] a[data-robot="{ROBOT}"]')
        link.wait_for(timeout=10_000)
        assert link.bounding_box()["height"] >= 44
        link.click()
        page.wait_for_function("() => document.getElementById('camera').dataset.seq !== undefined",
                               timeout=20_000)
        assert page.locator('[data-testid="pick"]').is_hidden()
        watched.check(museum)
    finally:
        watched.close()
