"""Virgil with the real system in the museum map: the API (router on TLS with access control), the navigator
process, and a simulated robot agent (``cloudnav agent robot --sim --map collection_museum``) with its camera.

Camera frames reach the API with strictly increasing capture stamps at about the configured rate, as JPEGs of
the right size; the guide sends the robot to two stops of the museum (both reached); teleoperation toward a
wall is stopped on board before it; stop stops at once; the multimedia the guide selects reaches the screen's
channel.
"""

from __future__ import annotations

import base64
import functools
import io
import itertools
import json
import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy.ndimage import distance_transform_edt
from websockets.sync.client import connect

from sim.robot.maps import load_map
from tests.integration.conftest import TOKEN, System, wait_until

pytestmark = [pytest.mark.integration]

ROBOT = "virgil-1"
REPO = Path(__file__).resolve().parents[2]
MAP_YAML = REPO / "data" / "maps" / "collection_museum" / "collection1-cropped.yaml"
START = (-22.8, 0.9, 0.0)  # the entrance_hall stop, facing east
CAMERA_HZ = 4.0
RADIUS_M = 0.25


@pytest.fixture(scope="module")
def museum(tmp_path_factory, redis_url):
    s = System(tmp_path_factory.mktemp("virgil"), redis_url)
    try:
        s.identity("robot", ROBOT)
        s.start_api()
        s.start("navigator", "navigator", "--rate", "5", "--seed", "3")
        s.start_robot(ROBOT, f"--map={MAP_YAML}", "--map-id=collection_museum",
                      f"--pose={START[0]},{START[1]},{START[2]}", f"--camera-rate={CAMERA_HZ}",
                      "--camera-size=320x240")
        s.wait_connected("robot", ROBOT, timeout_s=60)
        r = s.http.post("/api/v1/tokens", json={"name": "wide screen", "role": "service"})
        assert r.status_code == 201, r.text
        s.screen_token = r.json()["token"]
        yield s
    except BaseException:
        for p in s.procs.values():
            print(f"----- {p.name} -----\n{p.tail(40)}")
        raise
    finally:
        s.shutdown()


def _ws(system: System, path: str, token: str = TOKEN):
    return connect(f"ws://127.0.0.1:{system.api_port}{path}{'&' if '?' in path else '?'}token={token}",
                   max_size=2**22, open_timeout=10)


def _telemetry(system: System) -> dict:
    return system.agent("robot", ROBOT)["telemetry"]


def _session(system: System) -> dict:
    r = system.http.get(f"/api/v1/virgil/sessions/{ROBOT}")
    assert r.status_code == 200, r.text
    return r.json()


@functools.cache
def _clearance_field() -> tuple:
    g = load_map(MAP_YAML)
    return g, distance_transform_edt(~g.occupied) * g.resolution_m


def _clearance_m(x: float, y: float) -> float:
    """Distance (m) from a point to the nearest occupied cell of the museum map."""
    g, dist = _clearance_field()
    row, col = g.world_to_cell(np.array([x]), np.array([y]))
    return float(dist[row[0], col[0]])


def test_camera_frames_arrive_through_the_api(museum):
    wait_until(lambda: museum.http.get(f"/api/v1/robots/{ROBOT}/camera.jpg").status_code == 200, 30, 0.2,
               "a first camera frame")
    r = museum.http.get(f"/api/v1/robots/{ROBOT}/camera.jpg")
    assert r.headers["content-type"] == "image/jpeg" and int(r.headers["x-frame-width"]) == 320
    with Image.open(io.BytesIO(r.content)) as im:
        assert im.format == "JPEG" and im.size == (320, 240)
    frames: list[tuple[float, dict]] = []
    with _ws(museum, f"/api/v1/robots/{ROBOT}/camera") as ws:
        snap = json.loads(ws.recv(timeout=10))
        assert snap["type"] == "snapshot" and snap["frame"] is not None
        t_end = time.monotonic() + 5.0
        while time.monotonic() < t_end:
            msg = json.loads(ws.recv(timeout=5))
            if msg["type"] == "frame":
                frames.append((time.time(), msg["frame"]))
    stamps = [f["t_unix_s"] for _, f in frames]
    seqs = [f["seq"] for _, f in frames]
    assert len(frames) >= 12, len(frames)
    assert all(b > a for a, b in itertools.pairwise(stamps)), stamps
    assert all(b > a for a, b in itertools.pairwise(seqs)), seqs
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    latency = [got - f["t_unix_s"] for got, f in frames]
    print(f"camera: {len(frames)} frames, {rate:.2f} Hz (configured {CAMERA_HZ}), seq gaps "
          f"{sum(b - a - 1 for a, b in itertools.pairwise(seqs))}, capture-to-client latency median "
          f"{1000 * float(np.median(latency)):.0f} ms, max {1000 * max(latency):.0f} ms")
    assert 0.75 * CAMERA_HZ <= rate <= 1.25 * CAMERA_HZ
    assert float(np.median(latency)) < 0.5
    with Image.open(io.BytesIO(base64.b64decode(frames[-1][1]["jpeg_b64"]))) as im:
        assert im.size == (320, 240)


class Channel:
    """A Virgil channel read in a thread."""

    def __init__(self, system: System, app: str, token: str) -> None:
        self.messages: list[dict] = []
        self.ws = _ws(system, f"/api/v1/virgil/channel?app={app}&robot_id={ROBOT}", token)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            try:
                self.messages.append(json.loads(self.ws.recv(timeout=0.5)))
            except TimeoutError:
                continue
            except Exception:
                return

    def close(self) -> None:
        self.stop.set()
        self.ws.close()
        self.thread.join(timeout=3)

    def named(self, name: str) -> list[dict]:
        return [m for m in list(self.messages) if m.get("type") == "event" and m.get("name") == name]


def test_the_guide_tours_two_stops_and_the_screen_shows_what_the_guide_selects(museum):
    screen = Channel(museum, "screen", museum.screen_token)
    try:
        wait_until(lambda: screen.messages, 10, 0.05, "the screen's snapshot")
        assert screen.messages[0]["type"] == "snapshot"
        for stop_id in ("hall_east", "entrance_hall"):
            t0 = time.monotonic()
            r = museum.http.post(f"/api/v1/virgil/sessions/{ROBOT}/goal", json={"stop_id": stop_id})
            assert r.status_code == 200, r.text
            wait_until(lambda: _session(museum)["goal"]["status"] == "reached", 45, 0.2, f"{stop_id} reached")
            tel = _telemetry(museum)
            stop = next(s for s in museum.http.get("/api/v1/virgil/stops").json()["stops"]
                        if s["stop_id"] == stop_id)
            err = math.hypot(tel["x_m"] - stop["x_m"], tel["y_m"] - stop["y_m"])
            print(f"virgil: {stop_id} reached in {time.monotonic() - t0:.1f} s, {err:.2f} m from the stop")
            assert err < 0.5
        reached = [m["session"]["goal"]["stop_id"] for m in screen.named("goal.reached")]
        assert reached[-2:] == ["hall_east", "entrance_hall"]
        t0 = time.monotonic()
        r = museum.http.post(f"/api/v1/virgil/sessions/{ROBOT}/screen", json={"media_id": "welcome"})
        assert r.status_code == 200
        wait_until(lambda: screen.named("screen.changed"), 5, 0.01, "the screen told")
        ev = screen.named("screen.changed")[-1]
        ms = 1000 * (time.monotonic() - t0)
        print(f"virgil: multimedia on the screen channel {ms:.0f} ms after the POST")
        media = ev["session"]["screen"]["media"]
        assert media["media_id"] == "welcome"
        got = museum.http.get(media["href"], headers={"Authorization": f"Bearer {museum.screen_token}"})
        assert got.status_code == 200 and b"<svg" in got.content
    finally:
        screen.close()


def test_teleoperation_toward_a_wall_stops_before_it_and_stop_stops_at_once(museum):
    guide = Channel(museum, "guide", TOKEN)
    try:
        tel = _telemetry(museum)

        def wall_within_m(h: float) -> float:  # distance to the first wall along heading h (inf: none in 6 m)
            return next((d for d in np.arange(0.0, 6.0, 0.05)
                         if _clearance_m(tel["x_m"] + d * math.cos(h), tel["y_m"] + d * math.sin(h)) < 0.05),
                        math.inf)

        # the robot's heading after the tour is whatever its last goal left: turn it (teleoperation in
        # place) toward the nearest wall, so the test drives into something
        target = min(np.arange(-math.pi, math.pi, math.pi / 18), key=wall_within_m)
        assert wall_within_m(target) < 6.0, "no wall within 6 m of the robot in any direction"
        t_turn = time.monotonic()
        while True:
            err = math.atan2(math.sin(target - tel["theta_rad"]), math.cos(target - tel["theta_rad"]))
            if abs(err) < 0.1 or time.monotonic() - t_turn > 30:
                break
            museum.http.post(f"/api/v1/virgil/sessions/{ROBOT}/teleop",
                             json={"v_mps": 0.0, "w_radps": math.copysign(0.4, err),
                                   "duration_s": min(1.0, abs(err) / 0.4)})
            time.sleep(0.3)
            tel = _telemetry(museum)
        heading = tel["theta_rad"]
        ahead = [_clearance_m(tel["x_m"] + d * math.cos(heading), tel["y_m"] + d * math.sin(heading))
                 for d in np.arange(0.0, 6.0, 0.05)]
        assert min(ahead) < 0.05, "a wall lies within 6 m ahead"  # the test drives into something
        t0 = time.monotonic()
        stopped = None
        while time.monotonic() - t0 < 40:
            r = museum.http.post(f"/api/v1/virgil/sessions/{ROBOT}/teleop",
                                 json={"v_mps": 0.3, "w_radps": 0.0, "duration_s": 1.0})
            assert r.status_code == 200, r.text
            time.sleep(0.5)
            tel = _telemetry(museum)
            if tel["stop_reason"] == "obstacle" and abs(tel["v_mps"]) < 0.01:
                stopped = tel
                break
        assert stopped is not None, "the velocity manager never stopped the robot"
        time.sleep(1.0)  # keep pushing: still stopped
        museum.http.post(f"/api/v1/virgil/sessions/{ROBOT}/teleop", json={"v_mps": 0.3, "duration_s": 1.0})
        time.sleep(0.8)
        tel = _telemetry(museum)
        wall = _clearance_m(tel["x_m"], tel["y_m"])
        print(f"virgil: teleoperation stopped by the obstacle rule after {time.monotonic() - t0:.1f} s, "
              f"centre {wall:.2f} m from the wall (robot radius {RADIUS_M} m)")
        assert wall > RADIUS_M and abs(tel["v_mps"]) < 0.02
        wait_until(lambda: [m for m in list(guide.messages) if m.get("type") == "obstacles"
                            and m["too_close"]], 5, 0.05, "the obstacle panel says too close")
        # stop at once: backing away from the wall (the obstacle rule does not hold a reverse), then stop
        museum.http.post(f"/api/v1/virgil/sessions/{ROBOT}/teleop", json={"v_mps": -0.15, "duration_s": 3.0})
        wait_until(lambda: _telemetry(museum)["v_mps"] < -0.12, 5, 0.02, "backing at 0.15 m/s")
        t_stop = time.monotonic()
        r = museum.http.post(f"/api/v1/virgil/sessions/{ROBOT}/stop")
        assert r.status_code == 200 and r.json()["mode"] == "stopped"
        wait_until(lambda: abs(_telemetry(museum)["v_mps"]) < 0.02, 3, 0.02, "stopped")
        dt = time.monotonic() - t_stop
        print(f"virgil: stop -> speed < 0.02 m/s in {dt:.2f} s (POST answered after the agent's ack)")
        assert dt < 0.6  # 0.3 s of braking at 0.5 m/s^2, the command's round trip, a telemetry period (0.1 s)
        assert guide.named("stopped")
    finally:
        guide.close()


def _turn_to(system: System, target: float) -> dict:
    """Teleoperation in place until the heading is within 0.1 rad of ``target``; the last telemetry."""
    tel = _telemetry(system)
    t_turn = time.monotonic()
    while True:
        err = math.atan2(math.sin(target - tel["theta_rad"]), math.cos(target - tel["theta_rad"]))
        if abs(err) < 0.1 or time.monotonic() - t_turn > 30:
            return tel
        system.http.post(f"/api/v1/virgil/sessions/{ROBOT}/teleop",
                         json={"v_mps": 0.0, "w_radps": math.copysign(0.4, err),
                               "duration_s": min(1.0, abs(err) / 0.4)})
        time.sleep(0.3)
        tel = _telemetry(system)


def test_teleoperation_in_reverse_toward_a_wall_stops_before_it(museum):
    """The laser sees 270 deg: straight behind, the agent's static map (from the localised pose) stops it."""
    # from the most open stop: the test before leaves the robot stopped in front of a wall, and a wall beside
    # it (in the rear half-plane the velocity manager watches when reversing) would stop it at once
    stops = museum.http.get("/api/v1/virgil/stops").json()["stops"]
    open_stop = max(stops, key=lambda st: _clearance_m(st["x_m"], st["y_m"]))
    r = museum.http.post(f"/api/v1/virgil/sessions/{ROBOT}/goal", json={"stop_id": open_stop["stop_id"]})
    assert r.status_code == 200, r.text
    wait_until(lambda: _session(museum)["goal"]["status"] == "reached", 60, 0.2, "the most open stop reached")
    tel = _telemetry(museum)
    assert _clearance_m(tel["x_m"], tel["y_m"]) > 0.6, "the robot starts in the open"

    def wall_within_m(h: float) -> float:  # distance to the first wall along heading h (inf: none in 6 m)
        return next((d for d in np.arange(0.0, 6.0, 0.05)
                     if _clearance_m(tel["x_m"] + d * math.cos(h), tel["y_m"] + d * math.sin(h)) < 0.05),
                    math.inf)

    # turn the robot's back to the nearest wall at least 1 m away (nearer, it may already be within the stop
    # distance behind, with nothing left to show), so that reversing drives into it
    far_enough = [h for h in np.arange(-math.pi, math.pi, math.pi / 18) if 1.0 <= wall_within_m(h) < 6.0]
    assert far_enough, "no wall between 1 and 6 m of the robot in any direction"
    towards = min(far_enough, key=wall_within_m)
    tel = _turn_to(museum, math.atan2(math.sin(towards + math.pi), math.cos(towards + math.pi)))
    back = tel["theta_rad"] + math.pi
    behind = [_clearance_m(tel["x_m"] + d * math.cos(back), tel["y_m"] + d * math.sin(back))
              for d in np.arange(0.0, 6.0, 0.05)]
    assert min(behind) < 0.05, "a wall lies within 6 m behind"  # the test reverses into something
    start = (tel["x_m"], tel["y_m"])
    t0 = time.monotonic()
    stopped = None
    while time.monotonic() - t0 < 40:  # as the guide page: 1.0 s steps every 0.6 s while held
        r = museum.http.post(f"/api/v1/virgil/sessions/{ROBOT}/teleop",
                             json={"v_mps": -0.3, "w_radps": 0.0, "duration_s": 1.0})
        assert r.status_code == 200, r.text
        time.sleep(0.6)
        tel = _telemetry(museum)
        if tel["stop_reason"] == "obstacle" and abs(tel["v_mps"]) < 0.01:
            stopped = tel
            break
    assert stopped is not None, "the velocity manager never stopped the reverse"
    for _ in range(2):  # keep pushing backwards: still stopped
        museum.http.post(f"/api/v1/virgil/sessions/{ROBOT}/teleop", json={"v_mps": -0.3, "duration_s": 1.0})
        time.sleep(0.6)
    tel = _telemetry(museum)
    wall = _clearance_m(tel["x_m"], tel["y_m"])
    backed = math.hypot(tel["x_m"] - start[0], tel["y_m"] - start[1])
    print(f"virgil: reverse teleoperation stopped after {backed:.2f} m, {time.monotonic() - t0:.1f} s, "
          f"centre {wall:.2f} m from the wall (robot radius {RADIUS_M} m, clearance {wall - RADIUS_M:.2f} m)")
    assert backed > 0.1  # it did reverse
    assert wall > RADIUS_M and abs(tel["v_mps"]) < 0.02
    museum.http.post(f"/api/v1/virgil/sessions/{ROBOT}/stop")


def test_pan_turns_the_camera_and_the_initial_pose_reaches_the_localisation(museum):
    r = museum.http.post(f"/api/v1/virgil/sessions/{ROBOT}/camera", json={"pan_rad": 1.2, "tilt_rad": -0.1})
    assert r.status_code == 200 and r.json()["pan_rad"] == 1.2
    wait_until(lambda: museum.http.get(f"/api/v1/robots/{ROBOT}/camera.jpg").headers.get("x-frame-pan")
               == "1.200000", 5, 0.05, "a frame taken with the new pan")
    museum.http.post(f"/api/v1/virgil/sessions/{ROBOT}/camera", json={"pan_rad": 0.0})
    tel = _telemetry(museum)
    x, y = tel["x_m"] + 0.6, tel["y_m"]  # the guide says: it is 0.6 m east of where it thinks
    if _clearance_m(x, y) < 0.3:
        x = tel["x_m"] - 0.6
    r = museum.http.post(f"/api/v1/virgil/sessions/{ROBOT}/initial-pose",
                         json={"x_m": x, "y_m": y, "theta_rad": tel["theta_rad"]})
    assert r.status_code == 200, r.text
    assert r.json()["initial_pose"][:2] == [x, y] and r.json()["mode"] == "idle"
    def at_guide_pose() -> bool:
        t = _telemetry(museum)
        return math.hypot(t["x_m"] - x, t["y_m"] - y) < 0.1

    wait_until(at_guide_pose, 2, 0.02, "the estimate at the guide's pose")
    # the simulator's localisation then corrects itself toward the true pose (fixes every 1 s, gain 0.5)
