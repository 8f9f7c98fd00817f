"""The agent process with ``--sim --map <g4s office> --people social:5`` over a real Zenoh session.

The test process is the cloud's router (an in-test Zenoh router session): it receives RobotScan,
RobotControl and telemetry, sends a RobotPath along the office corridor, and checks that the robot
reports following it with PF-MPEPC (local goal on the path, a predicted trajectory) and drives along it.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from protocol import (
    Ping,
    Pong,
    Pose,
    RobotControl,
    RobotPath,
    RobotScan,
    RobotTelemetry,
    decode,
    encode,
    link_key,
    robot_key,
    telemetry_key,
)
from sim.robot.maps import load_map
from sim.robot.world import disc_hits_cells

START = (-2.5, 6.8, 0.0)
GOAL = (1.0, 6.8)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Inbox:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.items: dict[str, list] = {"scan": [], "control": [], "telemetry": []}

    def add(self, topic: str, msg: object) -> None:
        with self.lock:
            self.items[topic].append(msg)

    def get(self, topic: str) -> list:
        with self.lock:
            return list(self.items[topic])


def _wait(pred, timeout_s: float, what: str):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        out = pred()
        if out:
            return out
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture
def router():
    port = _free_port()
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", f'["tcp/127.0.0.1:{port}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    yield session, f"tcp/127.0.0.1:{port}"
    session.close()


def test_agent_publishes_scan_and_control_and_follows_a_path(router, datasets: Path,
                                                              tmp_path: Path) -> None:
    session, endpoint = router
    yaml = datasets / "maps/g4s_office/g4s_y2.yaml"
    grid = load_map(yaml)
    # the corridor segment is free for the robot disc (independent check on the map)
    for s in np.linspace(0.0, 1.0, 50):
        x = START[0] + s * (GOAL[0] - START[0])
        assert not disc_hits_cells(grid, x, START[1], 0.3, unknown_is_obstacle=True)
    inbox = Inbox()

    def answer_ping(sample) -> None:  # the cloud's half of the connection diagnostic
        ping = decode(sample.payload.to_bytes(), Ping)
        session.put(link_key("robot", "r1", "down", "pong"),
                    encode(Pong(seq=ping.seq, sent_mono_s=ping.sent_mono_s, responder="cloud")))

    subs = [
        session.declare_subscriber(link_key("robot", "r1", "up", "ping"), answer_ping),
        session.declare_subscriber(robot_key("r1", "scan"),
                                   lambda s: inbox.add("scan", decode(s.payload.to_bytes(), RobotScan))),
        session.declare_subscriber(robot_key("r1", "control"),
                                   lambda s: inbox.add("control",
                                                       decode(s.payload.to_bytes(), RobotControl))),
        session.declare_subscriber(telemetry_key("robot", "r1"),
                                   lambda s: inbox.add("telemetry", decode(s.payload.to_bytes(),
                                                                           RobotTelemetry))),
    ]
    repo = Path(__file__).resolve().parents[3]
    log = (tmp_path / "agent.log").open("w")
    env = {**os.environ, "PYTHONPATH": str(repo)}
    proc = subprocess.Popen(
        [sys.executable, "-c", "import sys; from cloudnav.cli import main; sys.exit(main())",
         "agent", "robot", "--id", "r1", "--sim", "--map", str(yaml), "--people", "social:5",
         "--pose=" + ",".join(str(v) for v in START), "--cloud", endpoint, "--seed", "3"],
        cwd=repo, env=env, stdout=subprocess.DEVNULL, stderr=log, text=True,
    )
    try:
        scan = _wait(lambda: inbox.get("scan"), 60, "a RobotScan")[-1]
        assert scan.map_id == "g4s_office" and scan.robot_id == "r1"
        assert len(scan.ranges_m) == math.ceil(541 / 4)  # 1 in 4 beams of the 541-beam lidar
        assert math.isclose(scan.angle_increment_rad, 4 * math.radians(270.0) / 540, rel_tol=1e-9)
        assert any(r is not None for r in scan.ranges_m)
        for p in scan.people:  # people reported only within the sensor range
            assert math.hypot(p.x_m - scan.pose.x_m, p.y_m - scan.pose.y_m) <= 5.5 + 1e-9
        ctl = _wait(lambda: inbox.get("control"), 10, "a RobotControl")[-1]
        assert ctl.state == "idle" and ctl.planner == "idle"
        xs = np.linspace(START[0], GOAL[0], 42)
        path = RobotPath(robot_id="r1", path_id="p1", seq=0, t_unix_s=time.time(),
                         goal=Pose(x_m=GOAL[0], y_m=GOAL[1], theta_rad=0.0),
                         waypoints_xy_m=[(float(x), START[1]) for x in xs], planner="test")
        _wait(lambda: [t for t in inbox.get("telemetry") if t.link.state.value == "connected"], 20,
              "the agent's link connected")

        def following_state():
            session.put(robot_key("r1", "path"), encode(path))  # re-sent, as the navigator does on changes
            return [c for c in inbox.get("control") if c.state == "following" and c.local_goal is not None]

        following = _wait(following_state, 20, "following the path")[-1]
        assert following.planner == "pfmpepc" and following.path_id == "p1"
        assert abs(following.local_goal.y_m - START[1]) < 1e-6  # the local goal lies on the path
        assert len(following.predicted_xy_m) == 21  # H_p = 20 steps + the current pose (Table 9.1)
        moved = _wait(lambda: [t for t in inbox.get("telemetry") if t.x_m > START[0] + 0.5], 30,
                      "the robot driving along the path")
        assert abs(moved[-1].y_m - START[1]) < 0.5
        assert moved[-1].mode == "local_planner"
    except AssertionError:
        log.flush()
        print((tmp_path / "agent.log").read_text()[-3000:])
        raise
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        for s in subs:
            s.undeclare()
        log.close()
    assert proc.returncode is not None
