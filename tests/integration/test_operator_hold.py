"""Stop must mean stop, end to end: the real API (its Zenoh router, Redis), the navigator process and a real
simulated robot agent on the G4S office map. An operator's Stop holds the robot: an automatic client's goal
(a ``service`` token, as the demo errands of ``cloudnav up`` have) is refused with 409 ``operator_hold`` and
the robot stays where it is; after the operator's release the same automatic goal is accepted and the robot
drives off. The dashboard and the /robots/ page show the hold; the page's Release button releases it."""

from __future__ import annotations

import math
import time

import pytest

from cloudnav.demo_robots import OFFICE_ERRANDS
from tests.integration.conftest import TOKEN, System, wait_until

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]

RID = "robot-hold"
START, GOAL = OFFICE_ERRANDS[0], OFFICE_ERRANDS[1]  # free poses of the office map, ~6 m apart


#: the simulated robot's pose is its localisation estimate: it wanders a few cm while standing still
STILL_M = 0.25


def _telemetry(s: System) -> dict:
    return (s.agent("robot", RID) or {}).get("telemetry") or {}


def _pose(s: System) -> tuple[float, float]:
    t = _telemetry(s)
    return float(t["x_m"]), float(t["y_m"])


@pytest.fixture
def small_system(tmp_path, redis_url, datasets):
    """The API, the navigator and one real simulated robot on the office map (no worker, no drones)."""
    s = System(tmp_path, redis_url)
    try:
        s.identity("robot", RID)  # enrolled before the router opens
        s.start_api()
        s.start("navigator", "navigator", "--seed", "3")
        office = datasets / "maps" / "g4s_office" / "g4s_y2.yaml"
        s.start_robot(RID, f"--map={office}", "--map-id=g4s_office", "--people=none",
                      f"--pose={START[0]},{START[1]},0")
        s.wait_connected("robot", RID)
        yield s
    except BaseException:
        for p in s.procs.values():
            print(f"----- {p.name} -----\n{p.tail()}")
        raise
    finally:
        s.shutdown()


def test_operator_stop_holds_the_robot_against_automatic_goals_until_released(small_system, page):
    s = small_system
    r = s.http.post("/api/v1/tokens", json={"name": "errands (automatic)", "role": "service"})
    assert r.status_code == 201, r.text
    auto = {"Authorization": f"Bearer {r.json()['token']}"}
    goal = {"x_m": GOAL[0], "y_m": GOAL[1]}

    assert s.http.post(f"/api/v1/robots/{RID}/stop").status_code == 202  # the operator's Stop
    hold = s.agent("robot", RID)["hold"]
    assert hold is not None and hold["holder"] == "bootstrap operator" and hold["command"] == "stop"

    x0, y0 = _pose(s)
    r = s.http.post(f"/api/v1/robots/{RID}/goal", json=goal, headers=auto)
    assert r.status_code == 409, r.text
    err = r.json()["error"]
    assert err["code"] == "operator_hold" and "bootstrap operator" in err["message"]
    t_end = time.monotonic() + 4.0
    while time.monotonic() < t_end:  # the robot does not move: no speed commanded, the pose stays
        t = _telemetry(s)
        x, y = float(t["x_m"]), float(t["y_m"])
        assert math.hypot(x - x0, y - y0) < STILL_M, f"held robot at ({x:.2f}, {y:.2f})"
        assert t["cmd_v_mps"] == 0.0 and t["v_mps"] == 0.0, t
        time.sleep(0.25)
    nav = s.http.get(f"/api/v1/robots/{RID}/nav").json()
    assert (nav.get("goal") or {}).get("action") != "goal"  # no goal ever reached the navigator

    page.goto(f"{s.base_url}/dashboard/#token={TOKEN}")  # the dashboard shows the hold of the selected robot
    page.locator(f'tr[data-agent="robot/{RID}"]').click()
    page.get_by_test_id("hold").wait_for(state="visible", timeout=10_000)
    assert "held by bootstrap operator" in page.locator("#hold-text").text_content()
    page.goto(f"{s.base_url}/robots/?robot={RID}#token={TOKEN}")  # the operator's page shows the hold
    pill = page.get_by_test_id("hold")
    pill.wait_for(state="visible", timeout=10_000)
    assert "held by bootstrap operator" in pill.text_content() and "(stop)" in pill.text_content()
    page.get_by_test_id("release").click()  # and releases it
    pill.wait_for(state="hidden", timeout=10_000)
    assert page.get_by_test_id("robot-map").get_attribute("data-last-release-status") == "200"
    assert s.agent("robot", RID)["hold"] is None
    r = s.http.post(f"/api/v1/robots/{RID}/goal", json=goal, headers=auto)
    assert r.status_code == 202, r.text
    wait_until(lambda: math.hypot(_pose(s)[0] - x0, _pose(s)[1] - y0) > 4 * STILL_M, 30, 0.25,
               "the robot to drive off on the automatic goal after the release")

    audit = [(e["command"], e["role"], e["status_code"]) for e in s.http.get("/api/v1/audit").json()]
    for entry in [("hold.set", "operator", 200), ("goal", "service", 409), ("hold.release", "operator", 200),
                  ("goal", "service", 202)]:
        assert entry in audit
