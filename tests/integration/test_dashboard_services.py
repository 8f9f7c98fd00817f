"""The dashboard's Services panel in a real browser (Debian chromium via Playwright): the Courier's visits
today, mean waiting and escort times, failures by reason and the robots' states, as GET
/api/v1/courier/metrics computes them from the store. The visits are written to the API's store as another
replica would; only the API runs (no fleet). No CSP violation, no console error, nothing from another host."""

from __future__ import annotations

import datetime as dt
import time

import pytest

from tests.integration.conftest import TOKEN, System, chromium

pytestmark = [pytest.mark.integration, pytest.mark.browser]

CSP_PROBE = ("window.__csp = []; document.addEventListener('securitypolicyviolation', "
             "(e) => window.__csp.push(e.violatedDirective + ' ' + e.blockedURI));")


@pytest.fixture
def api_only(tmp_path):
    from cloudnav.services import start_embedded_redis

    proc, url = start_embedded_redis(tmp_path / "redis")  # the Courier leases are not namespaced
    s = System(tmp_path, url)
    try:
        s.start_api()
        yield s
    finally:
        s.shutdown()
        proc.terminate()
        proc.wait(timeout=5)


def test_the_services_panel_shows_todays_courier_metrics(api_only, tmp_path):
    from app.store import Store
    from app.store.courier import CourierEvent, CourierRobotRecord, CourierStore, VisitRecord

    s = api_only
    now = time.time()
    midnight = dt.datetime.now().replace(hour=0, minute=0, second=0, microsecond=0).timestamp()
    t0 = max(now - 300.0, midnight + 1.0)  # today, in the browser's (this machine's) time zone
    store = CourierStore(Store(f"sqlite:///{s.root / 'data' / 'cloudnav.sqlite3'}"))
    visits = [("a1", "arrived", None, {"robot.ready": 30, "visit.escorting": 40, "visit.arrived": 100}),
              ("a2", "arrived", None, {"robot.ready": 20, "visit.escorting": 50, "visit.arrived": 140}),
              ("f1", "failed", "no robot became available in time", {}),
              ("c1", "cancelled", "paused too long", {})]
    for i, (vid, state, reason, marks) in enumerate(visits):
        store.create_visit(VisitRecord(vid, "Visitor", "ada-lindqvist", False, state, now, t0 + i * 0.01,
                                       reason=reason))
        store.add_events([CourierEvent(name, "m", visit_id=vid, t_unix_s=t0 + i * 0.01 + d)
                          for name, d in marks.items()])
    store.update_robot("robot-9", lambda _r: (CourierRobotRecord("robot-9", "docked", now), []))
    yesterday = t0 - 86_400.0  # not today's: not counted
    store.create_visit(VisitRecord("old", "Visitor", "ada-lindqvist", False, "failed", yesterday, yesterday,
                                   reason="the robot is blocked"))

    with chromium() as browser:
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        requests: list[str] = []
        errors: list[str] = []
        page.on("request", lambda r: requests.append(r.url))
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.add_init_script(CSP_PROBE)
        page.goto(f"{s.base_url}/dashboard/#token={TOKEN}")
        page.wait_for_selector('[data-testid="svc-visits"][data-visits="4"]', timeout=15_000)
        text = {k: page.get_by_test_id(f"svc-{k}").inner_text()
                for k in ("visits", "wait-ready", "wait-start", "escort", "failures", "robots")}
        assert text["visits"] == "4 (4 ended, 0 open)"
        assert text["wait-ready"] == "25 s (2 visits)"  # (30 + 20) / 2
        assert text["wait-start"] == "45 s (2 visits)"  # (40 + 50) / 2
        assert text["escort"] == "75 s (2 visits)"  # (60 + 90) / 2
        assert text["failures"] in ("no robot 1, paused too long 1", "paused too long 1, no robot 1")
        assert text["robots"].startswith("robot-9: ")  # docked, or unavailable once the manager sees no link
        page.get_by_test_id("services").screenshot(path=str(tmp_path / "services-panel.png"))
        assert page.evaluate("() => window.__csp") == []
        assert errors == []
        assert all(u.startswith(s.base_url) or u.startswith("ws://127.0.0.1") for u in requests), requests
