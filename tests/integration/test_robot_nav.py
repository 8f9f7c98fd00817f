"""Cloud side of robot navigation, end to end: API -> NavGoal -> navigator process -> RobotPath over Zenoh to
a robot; the path kept valid while a person steps across it; stop; the /robots/ page in headless Chromium.

The robot here is a small publisher in the test process (a Zenoh client with a liveliness token, telemetry
and 10 Hz RobotScan on the real g4s office map, ranges cast on the map's occupied cells) so the test does
not depend on the on-board agent's features.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
import zenoh
from scipy.ndimage import label
from shapely.geometry import LineString, Point

from app.navigation.crowd.occupancy import SearchSpace
from app.navigator.robots.maps import load_map
from protocol import (
    LinkReport,
    LinkState,
    Pose,
    RobotPath,
    RobotScan,
    RobotTelemetry,
    TrackedPerson,
    alive_key,
    decode,
    encode,
    robot_key,
    telemetry_key,
)
from tests.integration.conftest import TOKEN, wait_until

pytestmark = [pytest.mark.integration]

RATE_HZ = 5.0
PERIOD_S = 1.0 / RATE_HZ
R_ROBOT, R_PERSON = 0.3, 0.25
MAP_ID = "g4s_office"


class FakeRobot:
    """Liveliness, telemetry, scans (pose + ranges + people) and the paths it receives."""

    def __init__(self, config: zenoh.Config, robot_id: str, grid, pose: tuple[float, float, float]) -> None:
        self.robot_id = robot_id
        self.grid = grid
        self.pose = pose
        self.people: list[tuple[float, float]] = []
        self.paths: list[tuple[float, RobotPath]] = []
        self.lock = threading.Lock()
        self.session = zenoh.open(config)  # an enrolled robot's identity on the system's TLS bus
        self.token = self.session.liveliness().declare_token(alive_key("robot", robot_id))
        self.sub = self.session.declare_subscriber(robot_key(robot_id, "path"), self._on_path)
        self.stop_ev = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _on_path(self, sample) -> None:
        msg = decode(sample.payload.to_bytes(), RobotPath)
        with self.lock:
            self.paths.append((time.monotonic(), msg))

    def latest(self) -> tuple[float, RobotPath] | None:
        with self.lock:
            return self.paths[-1] if self.paths else None

    def ranges(self) -> list[float | None]:
        x, y, th = self.pose
        g = self.grid
        steps = np.arange(0.05, 8.0, 0.05)
        ang = th + np.linspace(-math.pi, math.pi, 120, endpoint=False)
        px = x + np.cos(ang)[:, None] * steps[None]
        py = y + np.sin(ang)[:, None] * steps[None]
        col = np.floor((px - g.origin.x_m) / g.resolution_m).astype(int)
        row = np.floor((py - g.origin.y_m) / g.resolution_m).astype(int)
        inside = (row >= 0) & (col >= 0) & (row < g.shape[0]) & (col < g.shape[1])
        hit = np.zeros_like(inside)
        hit[inside] = g.occupied[row[inside], col[inside]]
        first = np.where(hit.any(axis=1), hit.argmax(axis=1), -1)
        return [None if k < 0 else float(steps[k]) for k in first]

    def _run(self) -> None:
        k = 0
        while not self.stop_ev.wait(0.1):
            x, y, th = self.pose
            if k % 10 == 0:
                tel = RobotTelemetry(
                    robot_id=self.robot_id,
                    t_unix_s=time.time(),
                    map_id=MAP_ID,
                    x_m=x,
                    y_m=y,
                    theta_rad=th,
                    v_mps=0.0,
                    w_radps=0.0,
                    cmd_v_mps=0.0,
                    cmd_w_radps=0.0,
                    mode="local_planner",
                    battery_pct=90.0,
                    link=LinkReport(state=LinkState.CONNECTED),
                )
                self.session.put(telemetry_key("robot", self.robot_id), encode(tel))
            scan = RobotScan(
                robot_id=self.robot_id,
                t_unix_s=time.time(),
                map_id=MAP_ID,
                pose=Pose(x_m=x, y_m=y, theta_rad=th),
                angle_min_rad=-math.pi,
                angle_increment_rad=2 * math.pi / 120,
                range_max_m=8.0,
                ranges_m=self.ranges(),
                people=[TrackedPerson(x_m=px, y_m=py) for px, py in self.people],
            )
            self.session.put(robot_key(self.robot_id, "scan"), encode(scan))
            k += 1

    def close(self) -> None:
        self.stop_ev.set()
        self.thread.join(timeout=2)
        self.sub.undeclare()
        self.token.undeclare()
        self.session.close()


def clear_of(path_xy, person) -> bool:
    """Independent geometry: the polyline keeps robot radius + person radius from the person."""
    if len(path_xy) < 2:
        return True
    return LineString(path_xy).distance(Point(person)) >= R_ROBOT + R_PERSON - 0.02


def cuts_goal_off(space, robot, goal, person) -> bool:
    """True if a person (disc R_PERSON) at ``person`` disconnects the goal from the robot for a robot of
    radius R_ROBOT: the free cells of the static space with the person added (same inflation as the path
    check below) hold robot and goal in different connected regions."""
    sp = space.with_obstacles(np.zeros((0, 2)), np.array([person]), R_PERSON)
    lab, _ = label(sp.blocked == 0)
    gx, gy = sp.to_grid_cells(np.array([robot, goal]))
    a, b = lab[int(gy[0]), int(gx[0])], lab[int(gy[1]), int(gx[1])]
    return a == 0 or a != b


@pytest.fixture(scope="module")
def office(datasets):
    grid = load_map(datasets / "maps", MAP_ID)
    space = SearchSpace.from_map(grid, R_ROBOT)
    lab, _ = label(space.blocked_static_inflated == 0)
    sizes = np.bincount(lab.ravel())
    sizes[0] = 0
    cells = np.argwhere(lab == sizes.argmax())
    rng = np.random.default_rng(7)
    while True:
        a, b = cells[rng.integers(len(cells))], cells[rng.integers(len(cells))]
        if 9.0 < np.hypot(*(a - b)) * grid.resolution_m < 14.0:
            break
    (sx, sy), (gx, gy) = space.cells_to_world(np.array([a[0], b[0]]), np.array([a[1], b[1]]))
    return grid, space, (float(sx), float(sy)), (float(gx), float(gy))


@pytest.fixture(scope="module")
def nav(system, office):
    grid, _space, start, _goal = office
    proc = system.start("navigator", "navigator", "--rate", str(RATE_HZ), "--seed", "3")
    config = system.client_config("robot", "navtest-1")
    robot = FakeRobot(config, "navtest-1", grid, (start[0], start[1], 0.0))
    try:
        wait_until(
            lambda: (system.agent("robot", "navtest-1") or {}).get("present"), 20, 0.1, "fake robot present"
        )

        # a robot may not see others' presence (the bus's access control): ask as the cloud
        cloud = zenoh.open(system.client_config(cloud=True))

        def navigator_alive():
            return [
                r
                for r in cloud.liveliness().get("cloudnav/v1/alive/navigator/*", timeout=1.0)
                if r.ok is not None
            ]

        try:
            wait_until(navigator_alive, 30, 0.2, "the navigator's liveliness token")
        finally:
            cloud.close()
        wait_until(
            lambda: system.http.get("/api/v1/robots/navtest-1/nav").json().get("scan"),
            20,
            0.1,
            "the API sees the fake robot's scan",
        )
        yield robot
    except BaseException:
        print(proc.tail(40))
        raise
    finally:
        robot.close()
        proc.stop()


def send_goal(system, xy, planner="dynamic"):
    return system.http.post(
        "/api/v1/robots/navtest-1/goal", json={"x_m": xy[0], "y_m": xy[1], "planner": planner}
    )


def test_goal_validation_codes(system, nav, office):
    grid, _, _, goal = office
    r = system.http.post(
        "/api/v1/robots/navtest-1/goal",
        content='{"x_m": NaN, "y_m": 1.0}',
        headers={"Content-Type": "application/json"},
    )
    assert r.status_code == 422 and r.json()["error"]["field"] == "x_m"
    r = send_goal(system, (goal[0], 1e4))
    err = r.json()["error"]
    assert r.status_code == 422 and err["field"] == "y_m" and "outside map" in err["reason"]
    occ = np.argwhere(grid.occupied)[0]
    ox = grid.origin.x_m + (occ[1] + 0.5) * grid.resolution_m
    oy = grid.origin.y_m + (occ[0] + 0.5) * grid.resolution_m
    r = send_goal(system, (ox, oy))
    assert r.status_code == 422 and "occupied" in r.json()["error"]["reason"]
    assert send_goal(system, goal, planner="teleport").status_code == 422
    assert system.http.post("/api/v1/robots/nobody/goal", json={"x_m": 0, "y_m": 0}).status_code == 404
    assert system.http.post("/api/v1/robots/nobody/stop").status_code == 404
    # a robot that was there and left: 409
    ghost = zenoh.open(system.client_config("robot", "navtest-ghost"))
    tok = ghost.liveliness().declare_token(alive_key("robot", "navtest-ghost"))
    wait_until(
        lambda: (system.agent("robot", "navtest-ghost") or {}).get("present"), 10, 0.1, "ghost present"
    )
    tok.undeclare()
    wait_until(lambda: not system.agent("robot", "navtest-ghost")["present"], 10, 0.1, "ghost gone")
    ghost.close()
    r = system.http.post("/api/v1/robots/navtest-ghost/goal", json={"x_m": 0, "y_m": 0})
    assert r.status_code == 409 and "disconnected" in r.json()["error"]["message"]
    assert (
        system.http.post(
            "/api/v1/robots/navtest-1/goal",
            json={"x_m": 0, "y_m": 0},
            headers={"Authorization": "Bearer wrong"},
        ).status_code
        == 401
    )


def test_goal_reaches_the_robot_and_stays_valid_while_a_person_crosses_then_stop(system, nav, office):
    _grid, space, start, goal = office
    t_sent = time.monotonic()
    r = send_goal(system, goal)
    assert r.status_code == 202, r.text
    assert r.json()["map_id"] == MAP_ID

    def active():
        last = nav.latest()
        return last if last and last[0] > t_sent and last[1].status == "active" else None

    _t_rx, path = wait_until(active, 15, 0.02, "an active RobotPath at the robot")
    xy = np.array(path.waypoints_xy_m)
    assert np.hypot(*(xy[0] - start)) < 1.0 and np.hypot(*(xy[-1] - goal)) < 1e-3
    assert space.path_valid(xy), "the path crosses the static map (robot radius as tolerance)"
    assert np.hypot(*np.diff(xy, axis=0).T).max() <= 0.1 + 1e-6
    snap = system.http.get("/api/v1/robots/navtest-1/nav").json()
    assert snap["path"]["path_id"] == path.path_id and snap["scan"]["map_id"] == MAP_ID

    # a person steps onto the path 2 m ahead, five times; each time the robot must hold a path clear of them
    # within one loop period (+ the loop's own time and the transport)
    delays, full_delays, static_invalid = [], [], []
    for k in range(5):
        _, cur = nav.latest()
        cur_xy = np.array(cur.waypoints_xy_m)
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(cur_xy, axis=0).T))])
        i = int(np.searchsorted(s, min(2.0 + 0.4 * k, s[-1] - 1.0)))
        # a person standing in a door cuts the goal off (no full path can exist): step further along
        while i < len(cur_xy) - 1 and cuts_goal_off(space, cur_xy[0], goal, cur_xy[i]):
            i += 1
        person = tuple(cur_xy[i])
        assert not clear_of(cur_xy, person)
        t_jump = time.monotonic()
        nav.people = [person]

        def fixed(person=person, t_jump=t_jump, statuses=("active", "no_path")):
            # the robot holds a valid path again: a full one, or (no path exists past the person) the valid
            # part before them, on which it stops
            last = nav.latest()
            return (
                last
                if last[0] > t_jump
                and last[1].status in statuses
                and clear_of(np.array(last[1].waypoints_xy_m), person)
                else None
            )

        t_valid, _ = wait_until(fixed, 5, 0.01, f"a path clear of the person at {person}")
        delays.append(t_valid - t_jump)
        t_ok, p_ok = wait_until(
            lambda f=fixed: f(statuses=("active",)), 10, 0.01, f"a full path around the person at {person}"
        )
        full_delays.append(t_ok - t_jump)
        assert p_ok.path_id == path.path_id and p_ok.seq > cur.seq
        pxy = np.array(p_ok.waypoints_xy_m)
        sv = space.states_valid(pxy)
        ev = space.segments_valid(pxy[:-1], pxy[1:])
        if not (sv.all() and ev.all()):
            static_invalid.append(
                f"seq {p_ok.seq}: states {np.nonzero(~sv)[0].tolist()}, "
                f"edges {np.nonzero(~ev)[0].tolist()} of {len(pxy)}"
            )
        time.sleep(0.6)
        # no later path may walk into the person again
        with nav.lock:
            later = [m for t, m in nav.paths if t > t_ok]
        assert all(clear_of(np.array(m.waypoints_xy_m), person) for m in later if m.status == "active")
    nav.people = []
    print(
        f"person-to-valid-path delays: {[round(d, 3) for d in delays]} s, to a full path "
        f"{[round(d, 3) for d in full_delays]} s (loop period {PERIOD_S} s)"
    )
    assert max(delays) <= PERIOD_S + 0.5, delays

    t_stop = time.monotonic()
    assert system.http.post("/api/v1/robots/navtest-1/stop").status_code == 202
    _t_c, p_c = wait_until(
        lambda: (lambda x: x if x[0] > t_stop and x[1].status == "cancelled" else None)(nav.latest()),
        5,
        0.02,
        "a cancelled path",
    )
    assert p_c.waypoints_xy_m == []
    names = wait_until(
        lambda: [
            e["name"]
            for e in system.http.get("/api/v1/events").json()
            if e["source_id"] == "navtest-1" and e["name"] == "nav.cancelled"
        ],
        5,
        0.1,
        "nav.cancelled in the fleet event log",
    )
    assert names
    # checked last so that the timing and stop checks above run anyway: every path handed out by the
    # dynamic planner must be valid in the static map too (a superset of obstacles is planned on)
    assert not static_invalid, (
        f"dynamic planner handed out paths crossing the inflated static map: {static_invalid}"
    )




@pytest.mark.browser
def test_robot_page_shows_path_scan_and_sends_goal_and_stop(system, nav, office, page):
    _grid, _space, _start, goal = office
    requests: list[str] = []
    page.on("request", lambda r: requests.append(r.url))
    page.goto(f"{system.base_url}/robots/?robot=navtest-1#token={TOKEN}")
    page.wait_for_selector('[data-testid="stream-state"]:has-text("live")', timeout=15_000)
    page.wait_for_function(
        "() => document.getElementById('robot-map').dataset.mapLoaded === '1' && "
        "+document.getElementById('robot-map').dataset.scanPoints > 10",
        timeout=15_000,
    )
    # click on the goal: the page converts to map metres and posts it
    u, v = page.evaluate(f"() => window.robotsView.toPx({goal[0]}, {goal[1]})")
    box = page.locator("#robot-map").bounding_box()
    w = page.evaluate("() => document.getElementById('robot-map').width")
    sc = box["width"] / w
    page.mouse.click(box["x"] + u * sc, box["y"] + v * sc)
    page.wait_for_function(
        "() => document.getElementById('robot-map').dataset.lastGoalStatus === '202'", timeout=10_000
    )
    page.wait_for_function(
        "() => document.getElementById('robot-map').dataset.pathStatus === 'active' && "
        "+document.getElementById('robot-map').dataset.pathPoints > 20",
        timeout=15_000,
    )
    shown_id = page.locator("#robot-map").get_attribute("data-path-id")
    # the page (WebSocket) and the robot (Zenoh) are told by different transports: the robot may
    # hear of the shown path a moment after the page
    def robot_has_it() -> bool:
        with nav.lock:
            return shown_id in {m.path_id for _, m in nav.paths}

    wait_until(robot_has_it, 5, 0.05, f"the robot receives the path the page shows ({shown_id})")
    ng = system.http.get("/api/v1/robots/navtest-1/nav").json()["goal"]["goal"]
    assert math.hypot(ng["x_m"] - goal[0], ng["y_m"] - goal[1]) < 0.2  # the click landed on the goal
    page.click('[data-testid="stop"]')
    page.wait_for_function(
        "() => document.getElementById('robot-map').dataset.pathStatus === 'cancelled'",
        timeout=10_000,
    )
    assert all(u.startswith(system.base_url) or u.startswith("ws://127.0.0.1") for u in requests), (
        requests
    )
