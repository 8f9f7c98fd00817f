"""The Courier scenarios of thesis §9.2.3 (and the service's other branches) end to end on the real system:
the API (its Zenoh router, Redis, the Courier Service Manager), the navigator process and real simulated robot
agents on the G4S office map (data/maps/g4s_office). Scenario 5 (500 ms link delay) and the main story are in
test_courier.py.

Two systems, one per class, each shared by its scenarios (every scenario leaves its robot docked or on its way
back, the service takes a returning robot for the next visit), with short time-outs (``CLOUDNAV_COURIER_*``):

* ``TestOneRobot``: ``robot-courier`` at dock-1 with three simulated people walking the office and a box in
  the corridor to Room 1.02, and ``robot-low`` docked at dock-2 with its battery at 15 % (below the 20 %
  threshold): Start never pressed, paused never resumed, declined, no answer, the low battery, people and
  obstacles, an API restart mid-escort.
* ``TestTwoRobots``: a directory variant whose second dock is near the reception (``DOCK_NEAR``, so that
  the nearest robot is not the one at dock-1; the carried dock-2 was first at
  (1.9, 0.8), behind furniture whose gaps are 0.71 m, where the navigator answered no path: it moved to
  (3.45, 3.95)), ``robot-near`` there (1.1 m from the ready pose) with Room 1.01 closed in its world (walls
  around the office: ``--obstacle``), ``robot-a`` at dock-1 (1.6 m): two visitors at once, the closed door.

The states are read from GET /api/v1/courier/events (one sequence for the whole service).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

from tests.integration.conftest import System, wait_until

pytestmark = [pytest.mark.integration, pytest.mark.timeout(420)]

DOCK1 = (-1.1, 7.3, 0.0)  # data/courier/directory.json
DOCK2 = (3.45, 3.95, 1.570796)
READY = (0.5, 7.3)
BRUNO = ("bruno-ferri", (4.3, 4.6))  # Room 1.02, ~4.6 m from the ready pose
ADA = ("ada-lindqvist", (4.0, 8.2))  # Room 1.01, ~3.6 m
CHIARA = ("chiara-russo", (7.4, 7.3))  # Room 1.03, ~6.9 m
START_S, PAUSED_S, ANSWER_S = 5.0, 5.0, 4.0
#: Room 1.01 closed: four walls 0.15 m thick around Ada's office pose, 0.6-0.7 m from it
ROOM_101_CLOSED = ["3.3,7.6,4.7,7.75", "3.3,8.65,4.7,8.8", "3.3,7.6,3.45,8.8", "4.55,7.6,4.7,8.8"]
#: a box in the corridor between the reception and Room 1.02 (not closing it)
CORRIDOR_BOX = "2.2,5.8,2.6,6.2"

FIGURES: dict[str, str] = {}


@contextmanager
def _system(root, redis_url, datasets, robots: list[tuple[str, tuple[float, float, float], list[str]]],
            directory: dict | None = None) -> Iterator[System]:
    s = System(root, redis_url)
    if directory is not None:
        root.joinpath("directory.json").write_text(json.dumps(directory))
        s.env["CLOUDNAV_COURIER_DIRECTORY"] = str(root / "directory.json")
    s.env.update({
        "CLOUDNAV_COURIER_ARRIVED_DWELL_S": "1", "CLOUDNAV_COURIER_START_S": str(START_S),
        "CLOUDNAV_COURIER_PAUSED_S": str(PAUSED_S), "CLOUDNAV_COURIER_ANSWER_S": str(ANSWER_S),
    })  # recovery keeps its 60 s: the on-board recovery behaviours may take ~20 s in a tight spot
    office = datasets / "maps" / "g4s_office" / "g4s_y2.yaml"
    try:
        for rid, _, _ in robots:
            s.identity("robot", rid)
        s.start_api()
        s.start("navigator", "navigator", "--seed", "3")
        for rid, pose, extra in robots:
            p = ",".join(str(v) for v in pose)
            s.start_robot(rid, f"--map={office}", "--map-id=g4s_office", f"--pose={p}", f"--dock={p}",
                          "--camera-rate=0", *extra)
        for rid, _, _ in robots:
            s.wait_connected("robot", rid, timeout_s=60.0)
        yield s
    except BaseException:
        for p in s.procs.values():
            print(f"----- {p.name} -----\n{p.tail(60)}")
        raise
    finally:
        s.shutdown()


# ------------------------------------------------------------------------------------------------ helpers
def _explain(s: System) -> None:
    try:
        for e in s.http.get("/api/v1/courier/events").json()[-80:]:
            print(f"{e['seq']:4d} {e['robot_id'] or '':14s} {e['name']:28s} {e['message']}")
        print(json.dumps(s.http.get("/api/v1/courier/robots").json(), indent=1)[:3000])
    except Exception as exc:
        print(f"(no events: {exc})")
    for p in s.procs.values():
        print(f"----- {p.name} -----\n{p.tail(30)}")


@contextmanager
def explained(s: System) -> Iterator[None]:
    try:
        yield
    except BaseException:
        _explain(s)
        raise


def robot(s: System, rid: str) -> dict:
    r = s.http.get(f"/api/v1/courier/robots/{rid}")
    return r.json() if r.status_code == 200 else {}


def visit(s: System, vid: str) -> dict:
    return s.http.get(f"/api/v1/courier/visits/{vid}").json()


def last_seq(s: System) -> int:
    ev = s.http.get("/api/v1/courier/events").json()
    return max((e["seq"] for e in ev), default=0)


def events(s: System, after: int) -> list[dict]:
    return s.http.get("/api/v1/courier/events", params={"after": after}).json()


def story(s: System, rid: str, after: int) -> list[str]:
    """The robot's states since ``after``, repeats and on-board recovery excursions folded (as
    test_courier.py)."""
    out: list[str] = []
    for e in events(s, after):
        if e["robot_id"] == rid and e["name"].startswith("robot.") and e["name"] != "robot.recovery":
            name = e["name"].removeprefix("robot.")
            if not out or out[-1] != name:
                out.append(name)
    return out


def distance(s: System, rid: str, xy: tuple[float, ...]) -> float:
    p = robot(s, rid)["pose"]
    return math.hypot(p["x_m"] - xy[0], p["y_m"] - xy[1])


def wait_state(s: System, rid: str, state: str, timeout_s: float) -> dict:
    return wait_until(lambda: (r := robot(s, rid)).get("state") == state and r, timeout_s, 0.25,
                      f"{rid} {state}")


def new_visit(s: System, receiver: str, name: str = "Ada Visitor", accept: bool = True) -> str:
    r = s.http.post("/api/v1/courier/visits", json={"visitor_name": name, "receiver_id": receiver})
    assert r.status_code == 202, r.text
    vid = r.json()["id"]
    if accept:
        r = s.http.post(f"/api/v1/courier/visits/{vid}/accept")
        assert r.status_code == 200 and r.json()["state"] == "waiting_for_robot", r.text
    return vid


def escort_to_ready(s: System, rid: str, receiver: str, timeout_s: float = 60.0) -> tuple[str, float]:
    t0 = time.monotonic()
    vid = new_visit(s, receiver)
    wait_state(s, rid, "ready", timeout_s)
    assert visit(s, vid)["robot_id"] == rid
    return vid, time.monotonic() - t0


def docked_again(s: System, rid: str, dock: tuple[float, float, float], timeout_s: float = 90.0) -> float:
    t0 = time.monotonic()
    wait_until(lambda: robot(s, rid).get("state") == "docked" and robot(s, rid)["available"], timeout_s,
               0.25, f"{rid} docked again")
    d = distance(s, rid, dock)
    assert d < 0.3, f"{rid} docked {d:.2f} m from its dock"
    return time.monotonic() - t0


@pytest.fixture(scope="module", autouse=True)
def _figures() -> Iterator[None]:
    yield
    print("\nCourier scenarios:")
    for k, v in FIGURES.items():
        print(f"  {k}: {v}")


# ======================================================================================== one robot (+ low)
@pytest.fixture(scope="class")
def one(tmp_path_factory, redis_url, datasets):
    with _system(tmp_path_factory.mktemp("courier1"), redis_url, datasets, [
        ("robot-courier", DOCK1, ["--people=social:3", f"--obstacle={CORRIDOR_BOX}", "--seed=4"]),
        ("robot-low", DOCK2, ["--people=none", "--battery=15"]),
    ]) as s:
        wait_until(lambda: robot(s, "robot-courier").get("state") == "docked"
                   and robot(s, "robot-courier")["available"], 30, 0.25, "robot-courier docked")
        yield s


class TestOneRobot:
    RID = "robot-courier"

    def test_battery_below_the_threshold_the_robot_stays_docked_unavailable(self, one):
        s = one
        with explained(s):
            low = wait_state(s, "robot-low", "unavailable", 20)
            assert low["reason"] == "battery" and low["unavailable_reason"] == "battery"
            assert low["battery_pct"] is not None and low["battery_pct"] < 20.0
            assert not low["available"] and low["visit_id"] is None
            assert distance(s, "robot-low", DOCK2) < 0.3
            assert story(s, "robot-low", 0) == ["docked", "unavailable"]
            # the only other robot busy: an escort cannot be promised (503 with the reasons)
            vid = new_visit(s, BRUNO[0])
            wait_until(lambda: robot(s, self.RID).get("state") == "going_to_ready", 20, 0.2,
                       "robot-courier taken")
            r = s.http.post("/api/v1/courier/visits", json={"visitor_name": "Cy", "receiver_id": ADA[0]})
            assert r.status_code == 503, r.text
            body = r.json()["error"]
            assert body["code"] == "no_robot_available", body
            assert "battery" in json.dumps(body) and "busy" in json.dumps(body), body
            assert visit(s, vid)["robot_id"] == self.RID
            time.sleep(1.0)
            low = robot(s, "robot-low")
            assert low["state"] == "unavailable" and distance(s, "robot-low", DOCK2) < 0.3
            # this visit goes on in the next scenario: Start never pressed
            FIGURES["battery"] = (f"robot-low at {low['battery_pct']:.0f} %: unavailable (battery), "
                                  f"{distance(s, 'robot-low', DOCK2):.2f} m from dock-2, escort request 503")
            TestOneRobot.pending = vid

    def test_start_never_pressed_the_robot_returns_to_the_dock(self, one):
        """§9.2.3 scenario 1."""
        s = one
        with explained(s):
            vid = getattr(TestOneRobot, "pending", None) or new_visit(s, BRUNO[0])
            seq = last_seq(s)
            t0 = time.monotonic()
            wait_state(s, self.RID, "ready", 60)
            t_ready = time.monotonic()
            wait_until(lambda: visit(s, vid)["state"] == "cancelled", START_S + 15, 0.25, "visit cancelled")
            waited = time.monotonic() - t_ready
            assert visit(s, vid)["reason"] == "Start was not pressed"
            assert waited >= START_S - 1.0, f"gave up after {waited:.1f} s < {START_S} s"
            t_dock = docked_again(s, self.RID, DOCK1)
            st = story(s, self.RID, seq)
            assert st[-3:] == ["returning", "docking", "docked"], st
            assert "ready" in st and "escorting" not in st, st
            FIGURES["1 start never pressed"] = (f"ready -> returning after {waited:.1f} s (time-out "
                                                f"{START_S:.0f} s), docked {t_dock:.0f} s later; "
                                                f"{time.monotonic() - t0:.0f} s in all")

    def test_paused_and_never_resumed_the_robot_goes_home(self, one):
        """§9.2.3 scenario 2."""
        s = one
        with explained(s):
            seq = last_seq(s)
            vid, _ = escort_to_ready(s, self.RID, BRUNO[0])
            assert s.http.post(f"/api/v1/courier/robots/{self.RID}/start").json()["state"] == "escorting"
            time.sleep(2.0)
            r = s.http.post(f"/api/v1/courier/robots/{self.RID}/pause")
            assert r.status_code == 200 and r.json()["state"] == "paused", r.text
            t_p = time.monotonic()
            wait_until(lambda: (t := s.agent("robot", self.RID)["telemetry"])["cmd_v_mps"] == 0.0
                       and t["cmd_w_radps"] == 0.0, 5, 0.1, "the robot commanded to stop")
            wait_until(lambda: visit(s, vid)["state"] == "cancelled", PAUSED_S + 15, 0.25, "visit cancelled")
            waited = time.monotonic() - t_p
            assert visit(s, vid)["reason"] == "paused too long"
            assert waited >= PAUSED_S - 1.0
            r = s.http.post(f"/api/v1/courier/robots/{self.RID}/resume")  # too late
            assert r.status_code == 409, r.text
            t_dock = docked_again(s, self.RID, DOCK1)
            st = story(s, self.RID, seq)
            assert st[st.index("escorting"):] == ["escorting", "paused", "returning", "docking",
                                                  "docked"], st
            FIGURES["2 paused, never resumed"] = (f"paused -> returning after {waited:.1f} s (time-out "
                                                  f"{PAUSED_S:.0f} s), resume then 409, docked "
                                                  f"{t_dock:.0f} s later")

    def test_the_receiver_declines_or_does_not_answer(self, one):
        s = one
        with explained(s):
            seq = last_seq(s)
            vid = new_visit(s, ADA[0], "Dee", accept=False)
            r = s.http.post(f"/api/v1/courier/visits/{vid}/decline")
            assert r.status_code == 200 and r.json()["state"] == "declined", r.text
            assert s.http.post(f"/api/v1/courier/visits/{vid}/accept").status_code == 409
            t0 = time.monotonic()
            vid2 = new_visit(s, ADA[0], "Eve", accept=False)
            v = wait_until(lambda: (v := visit(s, vid2))["state"] == "no_answer" and v, ANSWER_S + 10, 0.2,
                           "no answer")
            waited = time.monotonic() - t0
            assert waited >= ANSWER_S - 1.0 and v["robot_id"] is None
            assert s.http.post(f"/api/v1/courier/visits/{vid2}/accept").status_code == 409
            names = [(e["visit_id"], e["name"]) for e in events(s, seq) if e["name"].startswith("visit.")]
            assert [n for i, n in names if i == vid] == ["visit.awaiting_receiver", "visit.declined"]
            assert [n for i, n in names if i == vid2] == ["visit.awaiting_receiver", "visit.no_answer"]
            kiosk = [e["message"] for e in events(s, seq) if e["audience"] == "kiosk"]
            assert any("not available (no answer)" in m for m in kiosk), kiosk
            assert robot(s, self.RID)["state"] == "docked" and not story(s, self.RID, seq)  # never moved
            FIGURES["declined / no answer"] = (f"declined at once; no_answer after {waited:.1f} s "
                                               f"(time-out {ANSWER_S:.0f} s); the robot stayed docked")

    def test_people_and_an_obstacle_in_the_corridor_avoided_arrival(self, one):
        """§9.2.3 scenario 4: three social-force people walk the office, a box stands in the corridor."""
        s = one
        with explained(s):
            seq = last_seq(s)
            vid, _ = escort_to_ready(s, self.RID, BRUNO[0])
            t0 = time.monotonic()
            assert s.http.post(f"/api/v1/courier/robots/{self.RID}/start").json()["state"] == "escorting"
            min_box = math.inf
            deadline = time.monotonic() + 120
            while visit(s, vid)["state"] != "arrived":
                assert time.monotonic() < deadline, "no arrival in 120 s"
                p = robot(s, self.RID)["pose"]
                min_box = min(min_box, math.hypot(max(2.2 - p["x_m"], 0, p["x_m"] - 2.6),
                                                  max(5.8 - p["y_m"], 0, p["y_m"] - 6.2)))
                time.sleep(0.25)
            took = time.monotonic() - t0
            d = distance(s, self.RID, BRUNO[1])
            assert d < 0.8, f"arrived {d:.2f} m from the office"
            assert min_box > 0.2, f"came {min_box:.2f} m from the box"  # radius 0.25: no contact
            st = story(s, self.RID, seq)
            assert "blocked" not in st and "unavailable" not in st, st
            assert st[st.index("escorting"):][:2] == ["escorting", "arrived"], st
            FIGURES["4 people + obstacle"] = (f"arrived in {took:.0f} s, {d:.2f} m from the office, closest "
                                              f"{min_box:.2f} m to the box")

    def test_an_api_restart_mid_escort_resumes_the_visit(self, one):
        s = one
        with explained(s):
            seq = last_seq(s)
            vid, _ = escort_to_ready(s, self.RID, BRUNO[0], timeout_s=90)
            assert s.http.post(f"/api/v1/courier/robots/{self.RID}/start").json()["state"] == "escorting"
            time.sleep(3.0)
            s.procs["api"].stop()
            t_stop = time.monotonic()
            time.sleep(2.0)
            s.start_api()
            t_back = time.monotonic() - t_stop
            assert visit(s, vid)["state"] == "escorting"
            assert robot(s, self.RID)["state"] in ("escorting", "unavailable", "recovery"), robot(s, self.RID)
            s.wait_connected("robot", self.RID, timeout_s=30)
            wait_until(lambda: visit(s, vid)["state"] == "arrived", 120, 0.25, "arrival after the restart")
            d = distance(s, self.RID, BRUNO[1])
            assert d < 0.8
            wait_state(s, self.RID, "returning", 15)  # and home, as in the scenarios above (not waited for)
            st = story(s, self.RID, seq)
            assert "blocked" not in st and st[-2:] == ["arrived", "returning"], st
            assert st.count("escorting") >= 1 and "ready" not in st[st.index("escorting"):], st
            FIGURES["API restart mid-escort"] = (f"API back in {t_back:.0f} s, visit still escorting, "
                                                 f"arrived {d:.2f} m from the office; states "
                                                 f"{' > '.join(st[st.index('escorting'):])}")


# ============================================================================================== two robots
#: 1.1 m south of the ready pose, facing north: it leaves straight to its pre-dock pose (0.5, 7.0), backs in
DOCK_NEAR = (0.5, 6.2, math.pi / 2)


@pytest.fixture(scope="class")
def two(tmp_path_factory, redis_url, datasets):
    d = json.loads((datasets / "courier" / "directory.json").read_text())
    d["docks"] = [{"id": "dock-1", "pose": {"x_m": DOCK1[0], "y_m": DOCK1[1], "theta_rad": 0.0},
                   "robot_id": "robot-a"},
                  {"id": "dock-near",
                   "pose": {"x_m": DOCK_NEAR[0], "y_m": DOCK_NEAR[1], "theta_rad": DOCK_NEAR[2]},
                   "robot_id": "robot-near"}]
    with _system(tmp_path_factory.mktemp("courier2"), redis_url, datasets, [
        ("robot-a", DOCK1, ["--people=none"]),
        ("robot-near", DOCK_NEAR, ["--people=none", *(f"--obstacle={r}" for r in ROOM_101_CLOSED)]),
    ], directory=d) as s:
        for rid in ("robot-a", "robot-near"):
            wait_until(lambda rid=rid: robot(s, rid).get("state") == "docked" and robot(s, rid)["available"],
                       30, 0.25, f"{rid} docked")
        yield s


class TestTwoRobots:
    def test_two_visitors_at_once_both_escorted_nearest_first(self, two):
        s = two
        with explained(s):
            seq = last_seq(s)
            t0 = time.monotonic()
            v1 = new_visit(s, BRUNO[0], "First")
            v2 = new_visit(s, CHIARA[0], "Second")
            wait_until(lambda: visit(s, v1)["robot_id"] and visit(s, v2)["robot_id"], 10, 0.2,
                       "both assigned")
            assert visit(s, v1)["robot_id"] == "robot-near"  # 1.1 m from the ready pose; robot-a 1.6 m
            assert visit(s, v2)["robot_id"] == "robot-a"
            offices = {"robot-near": (v1, BRUNO[1]), "robot-a": (v2, CHIARA[1])}
            started: dict[str, float] = {}
            arrived: dict[str, float] = {}
            dists: dict[str, float] = {}
            deadline = time.monotonic() + 200
            while len(arrived) < 2:
                assert time.monotonic() < deadline, f"started {started}, arrived {arrived}"
                for rid, (vid, office) in offices.items():
                    if rid not in started and robot(s, rid).get("state") == "ready":
                        r = s.http.post(f"/api/v1/courier/robots/{rid}/start")
                        assert r.json()["state"] == "escorting", r.text
                        started[rid] = time.monotonic() - t0
                    if rid not in arrived and visit(s, vid)["state"] == "arrived":
                        arrived[rid] = time.monotonic() - t0
                        dists[rid] = distance(s, rid, office)
                time.sleep(0.25)
            assert max(dists.values()) < 0.8, dists
            for rid in offices:
                st = story(s, rid, seq)
                assert st[0] == "going_to_ready" and "blocked" not in st and "paused" not in st, st
                i = st.index("ready")
                assert st[i:i + 3] == ["ready", "escorting", "arrived"], st
            FIGURES["two visitors, two robots"] = (
                f"robot-near (1.1 m) took visit 1, robot-a (1.6 m) visit 2; Start at "
                f"{started['robot-near']:.0f} / {started['robot-a']:.0f} s, arrived at "
                f"{arrived['robot-near']:.0f} / {arrived['robot-a']:.0f} s "
                f"({dists['robot-near']:.2f} / {dists['robot-a']:.2f} m from the offices)")

    def test_the_office_door_closed_recovery_pause_alert_home(self, two):
        """§9.2.3 scenario 3: Room 1.01 is walled in in robot-near's world; robot-near is the nearest."""
        s = two
        rid = "robot-near"
        with explained(s):
            if robot(s, rid).get("state") == "blocked":  # left so by a failed scenario: the operator's reset
                assert s.http.post(f"/api/v1/courier/robots/{rid}/reset").status_code == 200
            for r in (rid, "robot-a"):  # robot-a on its way back may pass nearer the ready pose: wait
                wait_until(lambda r=r: robot(s, r).get("state") == "docked", 120, 0.25, f"{r} docked")
            seq = last_seq(s)
            vid, _ = escort_to_ready(s, rid, ADA[0])
            t0 = time.monotonic()
            assert s.http.post(f"/api/v1/courier/robots/{rid}/start").json()["state"] == "escorting"
            wait_state(s, rid, "paused", 60)
            t_pause = time.monotonic() - t0
            alerts = [e for e in events(s, seq)
                      if e["name"] == "visit.help" and e["audience"] == "receiver"]
            assert alerts and alerts[0]["receiver_id"] == ADA[0] and "no path" in alerts[0]["message"], alerts
            assert visit(s, vid)["state"] == "escorting"  # the visitor waits with the robot for the receiver
            wait_until(lambda: visit(s, vid)["state"] == "cancelled", PAUSED_S + 15, 0.25, "visit cancelled")
            t_dock = docked_again(s, rid, DOCK_NEAR, 90)
            st = story(s, rid, seq)
            raw = [e["name"] for e in events(s, seq) if e["robot_id"] == rid]
            assert "robot.recovery" in raw, raw
            assert raw.index("robot.recovery") < raw.index("robot.paused"), raw
            assert st[st.index("escorting"):] == ["escorting", "paused", "returning", "docking",
                                                  "docked"], st
            FIGURES["3 door closed"] = (f"escorting -> recovery -> paused in {t_pause:.0f} s, receiver "
                                        f"alerted ('{alerts[0]['message']}'), home after {PAUSED_S:.0f} s, "
                                        f"docked {t_dock:.0f} s later")
