"""The three Courier apps (thesis §9.2) in a real browser (Debian chromium via Playwright) on the live system:
the API with its Courier Service Manager, the navigator and one real simulated robot docked on the G4S office
map.

Each page loads with no Content-Security-Policy violation, no console error and no request to any host but the
server, and fits a phone (390x844) and a tablet (1024x768) without sideways scrolling; the kiosk wizard's
errors are the API's (empty name, a receiver not in the directory) shown next to their field; and the story
across the pages: a visitor registers on the kiosk -> the receiver's phone shows the visitor with the answer's
time-out counting down -> Accept -> the kiosk says a robot will come and where to wait -> the tablet shows the
robot coming, then Start enabled when it is ready at the reception -> Start -> escorting (Pause and Home
enabled), the kiosk and the receiver follow; Home ends it. Screenshots of every page at both sizes go to
``CLOUDNAV_PAGES_SCREENSHOTS`` (a folder) if set, else to the test's tmp_path."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from tests.integration.conftest import System, chromium, wait_until

pytestmark = [pytest.mark.integration, pytest.mark.browser, pytest.mark.timeout(300)]

RID = "robot-courier"
DOCK = (-1.1, 7.3, 0.0)  # dock-1 of data/courier/directory.json
RECEIVER = "ada-lindqvist"
SIZES = {"phone": {"width": 390, "height": 844}, "tablet": {"width": 1024, "height": 768}}
#: CSP violations are recorded by the page itself (they are also console errors)
CSP_PROBE = ("window.__csp = []; document.addEventListener('securitypolicyviolation', "
             "(e) => window.__csp.push(e.violatedDirective + ' ' + e.blockedURI));")


@pytest.fixture(scope="module")
def own_redis(tmp_path_factory):
    """A Redis of this module's own: the Courier manager's leases (``cloudnav:courier:lease:dispatch``) are
    not namespaced, so an API of another test session on a shared Redis would hold the dispatcher's lease and
    no visit here would get a robot."""
    from cloudnav.services import start_embedded_redis

    proc, url = start_embedded_redis(tmp_path_factory.mktemp("courier-redis"))
    yield url
    proc.terminate()
    proc.wait(timeout=5)


@pytest.fixture(scope="module")
def courier_system(tmp_path_factory, own_redis, datasets):
    """The API (with the Courier manager), the navigator and one simulated robot docked on the office map."""
    s = System(tmp_path_factory.mktemp("courier"), own_redis)
    try:
        s.identity("robot", RID)  # enrolled before the router opens
        s.start_api()
        s.start("navigator", "navigator", "--seed", "3")
        office = datasets / "maps" / "g4s_office" / "g4s_y2.yaml"
        pose = ",".join(str(v) for v in DOCK)
        s.start_robot(RID, f"--map={office}", "--map-id=g4s_office", "--people=none", f"--pose={pose}",
                      f"--dock={pose}")
        s.wait_connected("robot", RID, timeout_s=90)  # the agent starts slowly on a loaded machine
        wait_until(lambda: any(r["robot_id"] == RID and r["state"] == "docked" and r["available"]
                               for r in s.http.get("/api/v1/courier/robots").json()),
                   30, 0.3, f"{RID} docked and available in the Courier service")
        yield s
    except BaseException:
        for p in s.procs.values():
            print(f"----- {p.name} -----\n{p.tail()}")
        raise
    finally:
        s.shutdown()


@pytest.fixture(scope="module")
def tokens(courier_system) -> dict[str, str]:
    """Device tokens (role ``service``): the kiosk's, Ada's phone's (bound to her), the robot's tablet's."""
    out = {}
    for app, name in [("kiosk", "courier-kiosk"), ("receiver", f"courier-receiver:{RECEIVER}"),
                      ("tablet", f"courier-tablet:{RID}")]:
        r = courier_system.http.post("/api/v1/tokens", json={"name": name, "role": "service"})
        assert r.status_code == 201, r.text
        out[app] = r.json()["token"]
    return out


@pytest.fixture(scope="module")
def browser():
    with chromium() as b:
        yield b


@pytest.fixture
def shots(tmp_path) -> Path:
    folder = Path(os.environ.get("CLOUDNAV_PAGES_SCREENSHOTS") or tmp_path)
    folder.mkdir(parents=True, exist_ok=True)
    return folder


class Watched:
    """A page with every request URL and every console error / page error it made."""

    def __init__(self, browser, system: System, size: str = "tablet") -> None:
        self.system = system
        mobile = size == "phone"
        self.context = browser.new_context(viewport=SIZES[size], has_touch=True, is_mobile=mobile)
        self.page = self.context.new_page()
        self.page.add_init_script(CSP_PROBE)
        self.requests: list[str] = []
        self.errors: list[str] = []
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.page.on("console", lambda m: self.errors.append(f"console.{m.type}: {m.text}")
                     if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(f"pageerror: {e}"))

    def open(self, path: str, token: str, extra: str = "") -> None:
        self.page.goto(f"{self.system.base_url}{path}#token={token}{extra}")
        self.page.wait_for_selector('body[data-live="1"]', timeout=15_000)

    def clean(self, expected: tuple[str, ...] = ()) -> None:
        """No CSP violation, no console error but the ``expected`` statuses, nothing asked of another host."""
        assert self.page.evaluate("() => window.__csp") == []
        errors = [e for e in self.errors if not any(x in e for x in expected)]
        assert not errors, errors
        ws = self.system.base_url.replace("http://", "ws://")
        foreign = [u for u in self.requests if not (u.startswith(self.system.base_url) or u.startswith(ws)
                                                    or u.startswith("blob:") or u.startswith("data:"))]
        assert not foreign, foreign

    def fits(self) -> None:
        width = self.page.evaluate("() => document.documentElement.scrollWidth")
        assert width <= self.page.viewport_size["width"], f"the page scrolls sideways: {width} px"

    def close(self) -> None:
        self.context.close()


def robot(s: System) -> dict:
    return s.http.get(f"/api/v1/courier/robots/{RID}").json()


def back_home(s: System) -> None:
    """End any visit of the robot and wait until it is docked again (the next test finds it as it was)."""
    for v in s.http.get("/api/v1/courier/visits", params={"open": "true"}).json():
        s.http.post(f"/api/v1/courier/visits/{v['id']}/cancel")
    if "home" in robot(s)["commands"]:
        s.http.post(f"/api/v1/courier/robots/{RID}/home")
    wait_until(lambda: robot(s)["state"] == "docked", 120, 0.5, f"{RID} docked again")


# ------------------------------------------------------------------------------------------------ tests
@pytest.mark.parametrize("size", list(SIZES))
def test_pages_load_clean_and_fit(courier_system, tokens, browser, shots, size):
    s = courier_system
    kiosk = Watched(browser, s, size)
    kiosk.open("/courier/kiosk/", tokens["kiosk"])
    p = kiosk.page
    p.get_by_test_id("service").filter(has_text="available").wait_for(timeout=10_000)
    assert p.get_by_test_id("service").get_attribute("data-available") == "1"
    assert p.locator("#visitor-name").bounding_box()["height"] >= 56
    kiosk.fits()
    p.screenshot(path=str(shots / f"courier-kiosk-{size}.png"), full_page=True)
    p.fill("#visitor-name", "Grace Hopper")
    p.get_by_test_id("name-next").click()
    p.get_by_test_id("receiver-list").locator("button.person").first.wait_for(timeout=10_000)
    assert p.get_by_test_id("receiver-list").locator("button.person").count() == 10
    p.fill("#receiver-search", "room 1.0")  # searchable by the room too
    assert p.get_by_test_id("receiver-list").locator("button.person").count() == 5
    for b in p.get_by_test_id("receiver-list").locator("button.person").all():
        assert b.bounding_box()["height"] >= 64
    kiosk.fits()
    p.screenshot(path=str(shots / f"courier-kiosk-receiver-{size}.png"), full_page=True)
    p.get_by_test_id("receiver-list").locator(f'button[data-person="{RECEIVER}"]').click()
    p.get_by_test_id("step-alone").wait_for(timeout=5_000)
    assert "Room 1.01" in p.get_by_test_id("step-alone").inner_text()
    assert p.get_by_test_id("alone-no").is_enabled()
    kiosk.fits()
    p.screenshot(path=str(shots / f"courier-kiosk-alone-{size}.png"), full_page=True)
    kiosk.clean()
    kiosk.close()

    receiver = Watched(browser, s, size)
    receiver.open("/courier/receiver/", tokens["receiver"], f"&receiver={RECEIVER}")
    rp = receiver.page
    rp.get_by_test_id("no-visits").wait_for(timeout=10_000)
    assert "Ada Lindqvist" in rp.get_by_test_id("me").inner_text()
    receiver.fits()
    rp.screenshot(path=str(shots / f"courier-receiver-{size}.png"), full_page=True)
    receiver.clean()
    receiver.close()

    picker = Watched(browser, s, size)  # no #receiver=: who are you?
    picker.page.goto(f"{s.base_url}/courier/receiver/#token={tokens['kiosk']}")
    picker.page.get_by_test_id("me-list").locator("button.person").first.wait_for(timeout=10_000)
    picker.fits()
    picker.clean()
    picker.close()

    tablet = Watched(browser, s, size)
    tablet.open("/courier/tablet/", tokens["tablet"], f"&robot={RID}")
    tp = tablet.page
    tp.locator('[data-testid="state"][data-state="docked"]').wait_for(timeout=10_000)
    for c in ("start", "pause", "resume", "home"):
        assert tp.get_by_test_id(f"cmd-{c}").is_disabled(), c  # docked: nothing to press
        assert tp.get_by_test_id(f"cmd-{c}").bounding_box()["height"] >= 72
    assert "battery" in tp.get_by_test_id("battery").inner_text()
    tablet.fits()
    tp.screenshot(path=str(shots / f"courier-tablet-{size}.png"), full_page=True)
    tablet.clean()
    tablet.close()


def test_kiosk_errors_are_the_apis_next_to_their_field(courier_system, tokens, browser, shots):
    s = courier_system
    kiosk = Watched(browser, s, "tablet")
    kiosk.open("/courier/kiosk/", tokens["kiosk"])
    p = kiosk.page
    # an empty name (spaces only) goes through the wizard: the API refuses it, the kiosk goes back to the name
    p.fill("#visitor-name", "   ")
    p.get_by_test_id("name-next").click()
    p.locator(f'button[data-person="{RECEIVER}"]').click()
    p.get_by_test_id("alone-yes").click()
    err = p.get_by_test_id("err-visitor-name")
    err.wait_for(state="visible", timeout=10_000)
    assert "type your name" in err.inner_text(), err.inner_text()  # the API's code in the visitor's words
    assert err.get_attribute("data-code") == "empty_name"
    assert p.get_by_test_id("step-name").is_visible()
    assert p.locator("#visitor-name").get_attribute("aria-describedby") == "err-visitor-name"
    p.screenshot(path=str(shots / "courier-kiosk-error-name-tablet.png"))

    # a person who left the directory after the kiosk loaded it: the API's 422 names receiver_id
    def stale(route):
        body = route.request.post_data_json
        body["receiver_id"] = "someone-who-left"
        route.continue_(post_data=json.dumps(body))

    p.route("**/api/v1/courier/visits", stale)
    p.fill("#visitor-name", "Alan Turing")
    p.get_by_test_id("name-next").click()
    p.locator(f'button[data-person="{RECEIVER}"]').click()
    p.get_by_test_id("alone-yes").click()
    err = p.get_by_test_id("err-receiver-id")
    err.wait_for(state="visible", timeout=10_000)
    assert "no longer in the directory" in err.inner_text(), err.inner_text()
    assert err.get_attribute("data-code") == "unknown_receiver"
    assert p.get_by_test_id("step-receiver").is_visible()
    p.screenshot(path=str(shots / "courier-kiosk-error-receiver-tablet.png"))
    assert s.http.get("/api/v1/courier/visits", params={"open": "true"}).json() == []  # nothing registered
    kiosk.clean(expected=("422",))  # the browser logs a refused request's status as a failed resource
    kiosk.close()


def test_visit_story_across_kiosk_receiver_and_tablet(courier_system, tokens, browser, shots):
    s = courier_system
    kiosk = Watched(browser, s, "tablet")
    receiver = Watched(browser, s, "phone")
    tablet = Watched(browser, s, "tablet")
    kiosk.open("/courier/kiosk/", tokens["kiosk"])
    receiver.open("/courier/receiver/", tokens["receiver"], f"&receiver={RECEIVER}")
    tablet.open("/courier/tablet/", tokens["tablet"], f"&robot={RID}")
    k, r, t = kiosk.page, receiver.page, tablet.page
    t.locator('[data-testid="state"][data-state="docked"]').wait_for(timeout=10_000)
    # what the tablet showed over time: its service states and its lights
    t.evaluate("""() => {
      window.__states = []; window.__lights = new Set();
      new MutationObserver(() => window.__states.push(document.getElementById('state').dataset.state))
        .observe(document.getElementById('state'), { attributes: true, attributeFilter: ['data-state'] });
      new MutationObserver(() => { const v = document.getElementById('robot-top').dataset.lights;
                                   if (v) window.__lights.add(v); })
        .observe(document.getElementById('robot-top'),
                 { attributes: true, attributeFilter: ['data-lights'] });
    }""")

    # the visitor registers, asking for the robot
    k.fill("#visitor-name", "Grace Hopper")
    k.get_by_test_id("name-next").click()
    k.fill("#receiver-search", "lind")
    assert k.get_by_test_id("receiver-list").locator("button.person").count() == 1
    k.locator(f'button[data-person="{RECEIVER}"]').click()
    k.get_by_test_id("alone-no").click()
    wait = k.locator('[data-testid="step-wait"][data-state="awaiting_receiver"]')
    wait.wait_for(timeout=10_000)
    assert "Ada Lindqvist" in k.get_by_test_id("wait-title").inner_text()
    left = int(k.get_by_test_id("wait-countdown").get_attribute("data-left"))
    assert 100 <= left <= 120, left  # the receiver's time-out (courier.answer_s 120 s) counting down
    k.screenshot(path=str(shots / "courier-kiosk-waiting-tablet.png"))

    # Ada's phone shows the visitor with Accept / Decline and the time-out
    visit_card = r.locator('li.card[data-state="awaiting_receiver"]')
    visit_card.wait_for(timeout=10_000)
    assert "Grace Hopper asks for you and would like the robot to bring them" in visit_card.inner_text()
    assert int(visit_card.get_by_test_id("answer-countdown").get_attribute("data-left")) > 90
    assert visit_card.get_by_test_id("accept").bounding_box()["height"] >= 56
    r.screenshot(path=str(shots / "courier-receiver-notified-phone.png"), full_page=True)
    receiver.fits()
    visit_card.get_by_test_id("accept").click()

    # the kiosk: a robot will come, wait at the reception
    k.locator('[data-testid="step-wait"][data-state="waiting_for_robot"]').wait_for(timeout=10_000)
    assert "reception" in k.get_by_test_id("wait-text").inner_text()
    k.get_by_test_id("wait-robot").wait_for(timeout=10_000)
    k.screenshot(path=str(shots / "courier-kiosk-robot-coming-tablet.png"))

    # the tablet: coming to the reception, then ready with Start enabled
    def coming():
        shown = t.get_by_test_id("state").get_attribute("data-state")
        assert shown in ("docked", "going_to_ready", "ready"), (shown, robot(s),
                                                                 t.evaluate("() => window.__states"))
        return shown in ("going_to_ready", "ready")

    try:
        wait_until(coming, 30, 0.2, "the tablet showing the robot coming")
    except AssertionError:
        print("robot:", robot(s), "\nvisits:", s.http.get("/api/v1/courier/visits").json()[:2],
              "\nevents:", [f"{e['name']} {e['message']}"
                            for e in s.http.get("/api/v1/courier/events").json()][-15:],
              "\ntablet states:", t.evaluate("() => window.__states"))
        raise
    assert "going_to_ready" in t.evaluate("() => window.__states"), "the tablet never showed the robot coming"
    t.locator('[data-testid="state"][data-state="ready"]').wait_for(timeout=90_000)
    assert t.get_by_test_id("cmd-start").is_enabled()
    assert t.get_by_test_id("cmd-home").is_enabled()
    assert t.get_by_test_id("cmd-pause").is_disabled() and t.get_by_test_id("cmd-resume").is_disabled()
    assert "Ada Lindqvist" in t.get_by_test_id("dest").inner_text() and "Room 1.01" in t.get_by_test_id(
        "dest").inner_text()
    assert "Grace Hopper" in t.get_by_test_id("dest-sub").inner_text()
    t.screenshot(path=str(shots / "courier-tablet-ready-tablet.png"))
    k.locator('[data-testid="wait-robot"][data-robot-state="ready"]').wait_for(timeout=10_000)
    assert "Start" in k.get_by_test_id("wait-robot").inner_text()

    # Start: escorting; the kiosk and the phone follow
    t.get_by_test_id("cmd-start").click()
    t.locator('[data-testid="state"][data-state="escorting"]').wait_for(timeout=10_000)
    assert t.get_by_test_id("cmd-pause").is_enabled() and t.get_by_test_id("cmd-home").is_enabled()
    assert t.get_by_test_id("cmd-start").is_disabled()
    k.locator('[data-testid="step-wait"][data-state="escorting"]').wait_for(timeout=10_000)
    assert "Follow the robot" in k.get_by_test_id("wait-title").inner_text()
    r.locator('li.card[data-state="escorting"]').wait_for(timeout=10_000)
    r.screenshot(path=str(shots / "courier-receiver-escorting-phone.png"), full_page=True)
    k.screenshot(path=str(shots / "courier-kiosk-escorting-tablet.png"))
    t.wait_for_timeout(3000)
    t.screenshot(path=str(shots / "courier-tablet-escorting-tablet.png"))

    # Pause, then Resume (each enabled only where the state takes it)
    t.get_by_test_id("cmd-pause").click()
    t.locator('[data-testid="state"][data-state="paused"]').wait_for(timeout=10_000)
    assert t.get_by_test_id("cmd-resume").is_enabled() and t.get_by_test_id("cmd-pause").is_disabled()
    t.screenshot(path=str(shots / "courier-tablet-paused-tablet.png"))
    t.get_by_test_id("cmd-resume").click()
    t.locator('[data-testid="state"][data-state="escorting"]').wait_for(timeout=10_000)
    # the robot's lights (computed on board, §9.2.1) were drawn: it brakes on Pause and before Ready, turns
    seen = t.evaluate("() => [...(window.__lights || [])]")
    assert seen, "no light signal drawn on the tablet while the robot started, paused and resumed"

    # Home: the visit is cancelled, the robot goes back
    t.get_by_test_id("cmd-home").click()
    t.locator('[data-testid="state"][data-state="returning"]').wait_for(timeout=10_000)
    k.locator('[data-testid="step-wait"][data-state="cancelled"]').wait_for(timeout=10_000)
    for w in (kiosk, receiver, tablet):
        w.clean()
        w.close()
    back_home(s)


def test_declined_no_robot_and_an_alert(courier_system, tokens, browser, shots):
    """Declined -> the kiosk says so and starts again; a robot held by an operator -> the escort shown
    unavailable with the reason; an alert for the receiver (as the manager writes one for a blocked robot)."""
    from app.store import Store
    from app.store.courier import CourierEvent, CourierStore

    s = courier_system
    kiosk, receiver = Watched(browser, s, "tablet"), Watched(browser, s, "phone")
    kiosk.open("/courier/kiosk/", tokens["kiosk"])
    receiver.open("/courier/receiver/", tokens["receiver"], f"&receiver={RECEIVER}")
    k, r = kiosk.page, receiver.page
    k.fill("#visitor-name", "Ada Lovelace")
    k.get_by_test_id("name-next").click()
    k.locator(f'button[data-person="{RECEIVER}"]').click()
    k.get_by_test_id("alone-yes").click()
    k.locator('[data-testid="step-wait"][data-state="awaiting_receiver"]').wait_for(timeout=10_000)
    visit_id = k.get_by_test_id("step-wait").get_attribute("data-visit")
    card = r.locator(f'li.card[data-visit="{visit_id}"][data-state="awaiting_receiver"]')
    card.wait_for(timeout=10_000)
    assert "can walk to your office alone" in card.inner_text()
    card.get_by_test_id("decline").click()
    k.locator('[data-testid="step-wait"][data-state="declined"]').wait_for(timeout=10_000)
    assert "not available" in k.get_by_test_id("wait-title").inner_text()
    k.screenshot(path=str(shots / "courier-kiosk-declined-tablet.png"))
    k.get_by_test_id("wait-done").click()
    k.get_by_test_id("step-name").wait_for(timeout=5_000)
    assert k.locator("#visitor-name").input_value() == ""

    # the receiver is alerted (the manager writes this alert when the robot escorting their visitor is
    # blocked; here it is written to the store as another API replica would: the channel polls it every 1 s)
    store = CourierStore(Store(f"sqlite:///{s.root / 'data' / 'cloudnav.sqlite3'}"))
    store.add_events([CourierEvent("courier.alert", "the robot is blocked: please come to meet your visitor",
                                   "warning", robot_id=RID, visit_id=visit_id, receiver_id=RECEIVER,
                                   audience="receiver")])
    alert = r.get_by_test_id("alert")
    alert.wait_for(timeout=10_000)
    assert "please come to meet your visitor" in alert.inner_text()
    assert "Help needed — Ada Lovelace" in alert.inner_text()  # whose visitor it is about
    assert "declined" in r.locator(f'li.card[data-visit="{visit_id}"]').inner_text()
    r.screenshot(path=str(shots / "courier-receiver-alert-phone.png"), full_page=True)
    receiver.fits()
    alert.get_by_role("button", name="dismiss this alert").click()
    assert r.get_by_test_id("alert").count() == 0

    # an operator holds the robot: no escort, with the reason, before the visitor asks and if they ask
    assert s.http.post(f"/api/v1/robots/{RID}/stop").status_code == 202
    try:
        wait_until(lambda: robot(s)["unavailable_reason"] == "operator_hold", 10, 0.2, "the hold seen")
        k.reload()
        k.wait_for_selector('body[data-live="1"]', timeout=15_000)
        k.get_by_test_id("service").filter(has_text="unavailable").wait_for(timeout=10_000)
        assert "operator is holding it" in k.get_by_test_id("service").inner_text()
        k.fill("#visitor-name", "Ada Lovelace")
        k.get_by_test_id("name-next").click()
        k.locator(f'button[data-person="{RECEIVER}"]').click()
        assert k.get_by_test_id("alone-no").is_disabled()
        assert "go on your own" in k.get_by_test_id("escort-why").inner_text()
        assert k.get_by_test_id("alone-yes").is_enabled()
        k.screenshot(path=str(shots / "courier-kiosk-no-robot-tablet.png"))
    finally:
        assert s.http.post(f"/api/v1/robots/{RID}/release").status_code == 200
    kiosk.clean()
    receiver.clean()
    kiosk.close()
    receiver.close()


def test_pages_say_connection_lost_and_reconnect_by_themselves(courier_system, tokens, browser, shots):
    """The API stops (the WebSockets drop): each page says so plainly, and when the API is back it reconnects
    by itself and shows the service again from a fresh snapshot. Last of the module: it restarts the API."""
    s = courier_system
    pages = [Watched(browser, s, "tablet"), Watched(browser, s, "phone")]
    pages[0].open("/courier/tablet/", tokens["tablet"], f"&robot={RID}")
    pages[1].open("/courier/kiosk/", tokens["kiosk"])
    t, k = pages[0].page, pages[1].page
    t.locator('[data-testid="state"][data-state="docked"]').wait_for(timeout=10_000)
    s.procs["api"].stop()
    for p in (t, k):
        p.get_by_test_id("conn").filter(has_text="Connection lost").wait_for(timeout=15_000)
    assert "not connected" in k.get_by_test_id("service").inner_text()  # not "available" from before
    t.screenshot(path=str(shots / "courier-tablet-connection-lost-tablet.png"))
    k.screenshot(path=str(shots / "courier-kiosk-connection-lost-phone.png"))
    s.start_api()
    for p in (t, k):
        p.wait_for_selector('body[data-live="1"]', timeout=60_000)
        assert p.get_by_test_id("conn").is_hidden()
    t.locator('[data-testid="state"][data-state]').wait_for(timeout=10_000)
    k.get_by_test_id("service").filter(has_text="Escort robot").wait_for(timeout=30_000)
    for w in pages:
        # while the API was down the browser logged the refused reconnections; nothing else
        w.clean(expected=("WebSocket", "ERR_CONNECTION_REFUSED", "Failed to load resource"))
        w.close()
