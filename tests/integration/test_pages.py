"""The four web pages (dashboard, robots, plans, risk maps) as a person and an attacker see them.

* strings sent by an agent or a user are shown as text (a fake, enrolled drone on the bus sends HTML as its
  mode);
* each page fits a 390 px phone (no sideways scrolling of the page, the fleet map has a real size);
* nothing is loaded from outside the server, and the pages keep working under the server's own strict
  Content-Security-Policy (no inline script, no inline handler);
* a refused token brings up the token form instead of endless reconnects;
* a static check of web/ (no browser): no innerHTML & co., no inline <script>, no on*= attribute.

Screenshots of every page at 390x844 and 1024x768 go to ``CLOUDNAV_PAGES_SCREENSHOTS`` (a folder) if set,
else to the test's tmp_path.
"""

from __future__ import annotations

import os
import re
import threading
import time
from html.parser import HTMLParser
from pathlib import Path

import pytest

from app.api.middleware import CONTENT_SECURITY_POLICY
from tests.integration.conftest import TOKEN, chromium, wait_until

WEB = Path(__file__).resolve().parents[2] / "web"
# a response handed over by Playwright (page.route) has no IP address, so Chromium would treat the page as
# public and block its WebSocket to 127.0.0.1 (Local Network Access)
NO_LNA = "--disable-features=LocalNetworkAccessChecks"
XSS = '<img src=x onerror="window.__xss=1">'
PAGES = ["dashboard", "robots", "plans", "riskmap"]
PAGES_MAP = {
    "area": {"bbox": [9.185, 45.461, 9.195, 45.468]},
    "cell_size_m": 10,
    "aircraft": "phantom4",
    "altitude_m": {"mean": 50, "std": 5},
    "sources": {
        "population": {"kind": "uniform", "density_ppl_per_m2": 0.0005},
        "no_fly": [{"kind": "demo", "dataset": "milan_demo_zones"}],
    },
    "params": {"n_samples": 3000, "seed": 5},
    "label": "web pages test (uniform population)",
}


# ------------------------------------------------------------------------------ static check of web/
class _Scan(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.problems: list[str] = []
        self.links: list[dict[str, str | None]] = []
        self.metas: list[dict[str, str | None]] = []
        self._in_inline_script = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        for name, value in attrs:
            if name.startswith("on"):
                self.problems.append(f"<{tag} {name}=...> (inline event handler)")
            if value and value.strip().lower().startswith("javascript:"):
                self.problems.append(f"<{tag} {name}={value!r}> (javascript: URL)")
        if tag == "script" and not a.get("src"):
            self._in_inline_script = True
            self.problems.append("<script> without src (inline script)")
        if tag == "style":
            self.problems.append("<style> element (inline style)")
        if tag == "link":
            self.links.append(a)
        if tag == "meta":
            self.metas.append(a)

    def handle_endtag(self, tag: str) -> None:
        if tag == "script":
            self._in_inline_script = False


def test_web_files_write_no_html_and_have_no_inline_script():
    # the project's own pages; web/static/vendor/ holds third-party code carried as it is (with its licence)
    ours = [p for p in WEB.rglob("*") if "vendor" not in p.relative_to(WEB).parts]
    js = sorted(p for p in ours if p.suffix == ".js")
    html = sorted(p for p in ours if p.suffix == ".html")
    assert {p.parent.name for p in html} >= set(PAGES) and js
    sink = re.compile(r"\b(innerHTML|outerHTML|insertAdjacentHTML|document\.write|srcdoc)\b")
    bad = [f"{p.relative_to(WEB)}:{i}: {line.strip()[:160]}"
           for p in js for i, line in enumerate(p.read_text().splitlines(), 1) if sink.search(line)]
    assert not bad, "HTML parsed from strings:\n" + "\n".join(bad)
    logs = [f"{p.relative_to(WEB)}:{i}" for p in js
            for i, line in enumerate(p.read_text().splitlines(), 1) if re.search(r"\bconsole\.\w+\(", line)]
    assert not logs, f"console output (could print a URL with the token): {logs}"
    for p in html:
        scan = _Scan()
        scan.feed(p.read_text())
        assert not scan.problems, f"{p.relative_to(WEB)}: {scan.problems}"
        assert any(m.get("name") == "viewport" and "width=device-width" in (m.get("content") or "")
                   for m in scan.metas), f"{p.relative_to(WEB)}: no viewport meta"
        icon = {"rel": "icon", "href": "/static/favicon.svg", "type": "image/svg+xml"}
        assert any(icon.items() <= lk.items() for lk in scan.links), f"{p.relative_to(WEB)}: no favicon"
    assert (WEB / "static" / "favicon.svg").read_text().lstrip().startswith("<svg")


# ------------------------------------------------------------------------------------ browser side
@pytest.fixture(scope="module")
def browser():
    with chromium(NO_LNA) as b:
        yield b


@pytest.fixture
def shots(tmp_path) -> Path:
    folder = Path(os.environ.get("CLOUDNAV_PAGES_SCREENSHOTS") or tmp_path)
    folder.mkdir(parents=True, exist_ok=True)
    return folder


class FakeDrone:
    """A drone agent that is only a Zenoh client (enrolled, as an agent is): telemetry (its mode is ``mode``)
    at 5 Hz, one event."""

    def __init__(self, system, vid: str, mode: str, event_message: str) -> None:
        import zenoh

        from protocol import (
            Event,
            LinkReport,
            LinkState,
            Severity,
            UavTelemetry,
            encode,
            event_key,
            telemetry_key,
        )

        self.session = zenoh.open(system.client_config("uav", vid))
        self.stop_ev = threading.Event()

        def telemetry() -> bytes:
            return encode(UavTelemetry(
                vehicle_id=vid, t_unix_s=time.time(), lat_deg=60.1692, lon_deg=24.9418, alt_rel_m=12.0,
                alt_amsl_m=27.0, vn_mps=0.0, ve_mps=0.0, vd_mps=0.0, heading_deg=90.0, armed=False, mode=mode,
                landed=True, battery_pct=77.0, battery_v=15.8, link=LinkReport(state=LinkState.CONNECTED),
                contingency=mode))

        self.event = lambda: encode(Event(source_kind="uav", source_id=vid, t_unix_s=time.time(),
                                          name="fake.xss", severity=Severity.WARNING, message=event_message))
        self.event_key = event_key("uav", vid)

        def run() -> None:
            key = telemetry_key("uav", vid)
            while not self.stop_ev.wait(0.2):
                self.session.put(key, telemetry())

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()

    def send_event(self) -> None:
        self.session.put(self.event_key, self.event())

    def close(self) -> None:
        self.stop_ev.set()
        self.thread.join(timeout=2)
        self.session.close()


class FakeRobot:
    """A robot that is only a Zenoh client (enrolled), with what the robots page shows: telemetry, a scan with
    people on a known map, the controller in a recovery; and a path, published here by a session with the
    cloud's identity (the bus lets only the cloud send paths)."""

    def __init__(self, system, rid: str, map_id: str, xy: tuple[float, float]) -> None:
        import math
        import uuid

        import zenoh

        from protocol import (
            LinkReport,
            LinkState,
            Pose,
            RobotControl,
            RobotPath,
            RobotScan,
            RobotTelemetry,
            TrackedPerson,
            encode,
            robot_key,
            telemetry_key,
        )

        self.session = zenoh.open(system.client_config("robot", rid))
        self.cloud = zenoh.open(system.client_config(cloud=True))
        self.stop_ev = threading.Event()
        x0, y0 = xy
        path = [(x0 + 0.1 * i, y0 + 0.02 * i) for i in range(60)]
        path_id = uuid.uuid4().hex[:12]

        def run() -> None:
            k = 0
            while not self.stop_ev.wait(0.2):
                now = time.time()
                pose = Pose(x_m=x0, y_m=y0, theta_rad=0.2)
                if k % 5 == 0:
                    self.session.put(telemetry_key("robot", rid), encode(RobotTelemetry(
                        robot_id=rid, t_unix_s=now, map_id=map_id, x_m=x0, y_m=y0, theta_rad=0.2, v_mps=0.0,
                        w_radps=0.0, cmd_v_mps=0.0, cmd_w_radps=0.0, mode="recovering", battery_pct=64.0,
                        link=LinkReport(state=LinkState.CONNECTED))))
                    self.cloud.put(robot_key(rid, "path"), encode(RobotPath(
                        robot_id=rid, path_id=path_id, seq=k // 5, t_unix_s=now,
                        goal=Pose(x_m=path[-1][0], y_m=path[-1][1], theta_rad=0.0), waypoints_xy_m=path,
                        status="active", planner="dynamic", invalid_ratio=0.12)))
                ranges = [None if i % 7 == 0 else 2.5 + 0.5 * math.sin(i / 5) for i in range(120)]
                people = [TrackedPerson(x_m=x0 + 1.5, y_m=y0 + 0.8 * math.sin(k / 10), vy_mps=0.4),
                          TrackedPerson(x_m=x0 - 1.0, y_m=y0 - 1.2, vx_mps=0.3)]
                self.session.put(robot_key(rid, "scan"), encode(RobotScan(
                    robot_id=rid, t_unix_s=now, map_id=map_id, pose=pose, angle_min_rad=-math.pi,
                    angle_increment_rad=2 * math.pi / 120, range_max_m=8.0, ranges_m=ranges, people=people)))
                self.session.put(robot_key(rid, "control"), encode(RobotControl(
                    robot_id=rid, t_unix_s=now, planner="pfmpepc", state="recovering", path_id=path_id,
                    predicted_xy_m=[(x0 + 0.08 * i, y0 + 0.004 * i * i) for i in range(15)],
                    recovery="clear_outside")))
                k += 1

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.stop_ev.set()
        self.thread.join(timeout=2)
        self.session.close()
        self.cloud.close()


@pytest.fixture(scope="module")
def robot(system):
    """A fake robot on the office map, if the server knows that map; else the system's own robot-1."""
    r = system.http.get("/api/v1/maps/g4s_office")
    if r.status_code != 200:
        yield "robot-1"
        return
    corners = r.json()["corners_xy_m"]
    xy = (sum(c[0] for c in corners) / len(corners), sum(c[1] for c in corners) / len(corners))
    bot = FakeRobot(system, "pages-bot", "g4s_office", xy)
    try:
        wait_until(lambda: (system.agent("robot", "pages-bot") or {}).get("telemetry"), 15, 0.1, "fake robot")
        yield "pages-bot"
    finally:
        bot.close()


@pytest.fixture(scope="module")
def content(system, robot):
    """Something on every page: a small risk map (central Milan, a thin uniform population, so that most cells
    are below the ELOS and a plan can cross it) and a plan on it whose name, given by a user, is HTML."""
    r = system.http.post("/api/v1/riskmaps", json=PAGES_MAP)
    assert r.status_code in (200, 202), r.text
    jid = r.json()["id"]
    job = wait_until(lambda: (lambda j: j if j["state"] in ("succeeded", "failed") else None)(
        system.http.get(f"/api/v1/riskmaps/{jid}").json()), 120, 0.2, "the small risk map")
    assert job["state"] == "succeeded", job
    # start and goal: two allowed cells (risk below the ELOS) far apart in one connected region, one cell
    # away from its border (the cell -> WGS84 conversion below is a local equirectangular one)
    import numpy as np
    from scipy.ndimage import binary_erosion, label

    g = job["geometry"]
    rows, cols, cell_m = g["rows"], g["cols"], g["cell_size_m"]
    raw = system.http.get(f"/api/v1/riskmaps/{jid}/bands/total").content
    total = np.frombuffer(raw, "<f4").reshape(rows, cols)
    allowed = binary_erosion((total >= 0) & (total < 0.9e-6))
    assert allowed.sum() > 10, f"only {allowed.sum()} cells well below the ELOS"
    regions, _ = label(allowed)
    cells = np.argwhere(regions == np.bincount(regions.ravel())[1:].argmax() + 1)
    diagonals = (cells.sum(axis=1), cells[:, 0] - cells[:, 1])
    ends = [cells[f(d)] for d in diagonals for f in (np.argmin, np.argmax)]
    a, b = max(((p, q) for p in ends for q in ends), key=lambda pq: np.hypot(*(pq[0] - pq[1])))

    def ll(cell):   # MapGeometry: the anchor is the grid's centre, row 0 is the north edge
        east = (cell[1] + 0.5 - cols / 2) * cell_m
        north = (rows / 2 - cell[0] - 0.5) * cell_m
        lat = g["anchor_lat_deg"] + north / 111_320.0
        lon = g["anchor_lon_deg"] + east / (111_320.0 * np.cos(np.radians(g["anchor_lat_deg"])))
        return {"lat_deg": float(lat), "lon_deg": float(lon)}

    body = {"map_version": jid, "name": XSS, "start": ll(a), "goal": ll(b), "altitude_m": 40.0}
    r = system.http.post("/api/v1/plans", json=body)
    assert r.status_code == 202, r.text
    plan = wait_until(lambda: (lambda j: j if j["status"] in ("succeeded", "failed") else None)(
        system.http.get(r.headers["location"]).json()), 60, 0.2, "the plan")
    assert plan["status"] == "succeeded", plan["error"]
    return {"riskmap": jid, "plan": plan["id"], "robot": robot}


def url_of(system, name: str, content: dict) -> str:
    extra = {"plans": f"&plan={content['plan']}", "riskmap": f"&version={content['riskmap']}"}.get(name, "")
    query = f"?robot={content['robot']}" if name == "robots" else ""
    return f"{system.base_url}/{name}/{query}#token={TOKEN}{extra}"


def ready(page, name: str) -> None:
    """Wait until the page shows its data."""
    if name == "dashboard":
        page.wait_for_selector('tr[data-agent="uav/uav-1"]', timeout=15_000)
        page.wait_for_function(
            "() => JSON.parse(document.getElementById('map').dataset.markers || '[]').length > 1")
    elif name == "robots":
        page.wait_for_selector('[data-testid="stream-state"]:has-text("live")', timeout=15_000)
        if "bot" in page.url:   # the fake robot: its map, scan and path are drawn
            page.wait_for_function(
                "() => { const d = document.getElementById('robot-map').dataset;"
                " return d.mapLoaded === '1' && +d.scanPoints > 10 && +d.pathPoints > 10; }", timeout=15_000)
    elif name == "plans":
        page.wait_for_function(
            "() => JSON.parse(document.getElementById('plan-map').dataset.paths || '[]').length >= 1",
            timeout=20_000)
    elif name == "riskmap":
        page.wait_for_function("() => document.getElementById('map').dataset.ready === '1'", timeout=20_000)
    page.wait_for_timeout(300)   # one more frame or two


CSP_INIT = """
window.__csp = [];
document.addEventListener('securitypolicyviolation',
  (e) => window.__csp.push(`${e.violatedDirective} ${e.blockedURI} ${e.sourceFile}:${e.lineNumber}`));
"""


def open_page(browser, system, width: int, height: int, csp: bool = False):
    ctx = browser.new_context(viewport={"width": width, "height": height})
    requests: list[str] = []
    console: list[str] = []
    page = ctx.new_page()
    page.on("request", lambda r: requests.append(r.url))
    page.on("console", lambda m: console.append(f"{m.type}: {m.text}"))
    page.on("pageerror", lambda e: console.append(f"pageerror: {e}"))
    if csp:  # the server's own Content-Security-Policy (app.api.middleware): collect its violations
        page.add_init_script(CSP_INIT)
    return ctx, page, requests, console


@pytest.mark.parametrize("size", [(390, 844), (1024, 768)], ids=["phone", "laptop"])
@pytest.mark.parametrize("name", PAGES)
@pytest.mark.integration
@pytest.mark.browser
def test_page_fits_the_screen_loads_only_from_the_server_and_runs_under_a_csp(
        system, content, browser, shots, name, size):
    w, h = size
    ctx, page, requests, console = open_page(browser, system, w, h, csp=True)
    try:
        response = page.goto(url_of(system, name, content))
        assert response is not None and response.headers["content-security-policy"] == CONTENT_SECURITY_POLICY
        ready(page, name)
        page.screenshot(path=str(shots / f"{name}-{w}x{h}.png"), full_page=True)
        page.screenshot(path=str(shots / f"{name}-{w}x{h}-top.png"))
        sw = page.evaluate("() => document.documentElement.scrollWidth")
        assert sw <= w, f"{name} at {w} px scrolls sideways: scrollWidth {sw}"
        wide = page.evaluate("""(w) => [...document.querySelectorAll('body *')]
            .filter((e) => { const r = e.getBoundingClientRect(); return r.width > 0 && r.right > w + 1
                             && !e.closest('.table-wrap'); })
            .map((e) => `${e.tagName}#${e.id}.${e.className} right=${e.getBoundingClientRect().right}`)
            .slice(0, 5)""", w)
        assert not wide, f"{name} at {w} px: elements past the right edge: {wide}"
        if name == "dashboard":
            cw, ch = page.evaluate("() => { const r = document.getElementById('map').getBoundingClientRect();"
                                   " return [r.width, r.height]; }")
            assert cw >= min(0.8 * (w - 40), 400) and ch >= 0.5 * cw, f"fleet map is {cw}x{ch} at {w} px"
        assert "#token=" not in page.url and TOKEN not in page.url, page.url
        assert page.evaluate("() => sessionStorage.getItem('cloudnav.token')") == TOKEN
        assert page.evaluate("() => window.__csp") == [], "Content-Security-Policy violations"
        ws = f"ws://127.0.0.1:{system.api_port}/"
        ours = (f"{system.base_url}/", ws, f"blob:{system.base_url}/")
        foreign = [u for u in requests if not u.startswith(ours)]
        assert not foreign, f"{name} asked outside the server: {foreign}"
        assert not [c for c in console if TOKEN in c], "the token was printed on the console"
        errors = [c for c in console if c.startswith(("error", "pageerror"))]
        assert not errors, errors
    finally:
        ctx.close()


@pytest.mark.integration
@pytest.mark.browser
def test_html_sent_by_an_agent_or_a_user_is_shown_as_text(system, content, browser, shots):
    drone = FakeDrone(system, "xss-1", XSS, f"message {XSS}")
    ctx, page, _requests, _console = open_page(browser, system, 1024, 768)
    try:
        wait_until(lambda: (system.agent("uav", "xss-1") or {}).get("telemetry"), 15, 0.1, "the fake drone")
        page.goto(url_of(system, "dashboard", content))
        row = page.locator('tr[data-agent="uav/xss-1"]')
        row.wait_for(timeout=15_000)
        drone.send_event()
        page.wait_for_selector('#alerts li:has-text("fake.xss")', timeout=10_000)
        mode = row.locator("td.mode").inner_text()
        assert XSS in mode, mode
        assert XSS in page.locator("#alerts").inner_text()
        row.click()   # the command panel names the selected agent
        assert page.locator("#selected").inner_text() == "xss-1"
        page.screenshot(path=str(shots / "dashboard-xss.png"), full_page=True)
        assert page.evaluate("() => window.__xss") is None
        assert page.evaluate("() => document.querySelectorAll('img').length") == 0
        assert page.evaluate("() => document.querySelectorAll('#fleet img, #alerts img').length") == 0

        # a plan named with HTML by its user
        page.goto(url_of(system, "plans", content))
        ready(page, "plans")
        assert XSS in page.locator("#plan-select").inner_text()
        assert page.evaluate("() => window.__xss") is None
        assert page.evaluate("() => document.querySelectorAll('img').length") == 0
    finally:
        ctx.close()
        drone.close()


@pytest.mark.integration
@pytest.mark.browser
def test_a_refused_token_brings_up_the_token_form(system, content, browser, shots):
    """A bad token (REST: 401; WebSocket: closed with 4401, or a refused handshake, 1006, which the page
    checks over REST) brings up the token form instead of endless reconnects; the good token connects."""
    for name in PAGES:
        ctx, page, requests, _console = open_page(browser, system, 390, 844)
        try:
            page.goto(url_of(system, name, content).replace(TOKEN, "cn_not-a-valid-token"))
            page.wait_for_selector("#token-form:not([hidden])", timeout=10_000)
            assert page.locator("#token-form").is_visible()
            page.screenshot(path=str(shots / f"{name}-refused-token-390x844.png"))
            assert page.evaluate("() => sessionStorage.getItem('cloudnav.token')") is None
            if name in ("dashboard", "robots"):
                page.wait_for_timeout(3000)   # no reconnect loop with the bad token
                attempts = [u for u in requests if u.startswith("ws://") and "cn_not-a-valid-token" in u]
                assert len(attempts) <= 1, attempts   # robots: the REST call refuses it before any stream
            page.fill("#token-input", TOKEN)
            page.click("#token-form button")
            assert page.locator("#token-form").is_hidden()
            ready(page, name)
        finally:
            ctx.close()
