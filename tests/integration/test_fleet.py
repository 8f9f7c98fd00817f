"""The real system end to end: agents appear with live telemetry over HTTP and the WebSocket; drone commands
travel API -> Zenoh -> agent -> MAVLink -> simulator and back; the worker answers through Redis."""

from __future__ import annotations

import itertools
import json
import time
from pathlib import Path

import pytest
from websockets.sync.client import connect

from tests.integration.conftest import TOKEN, wait_until

pytestmark = pytest.mark.integration


def ws_url(system) -> str:
    return f"ws://127.0.0.1:{system.api_port}/api/v1/fleet?token={TOKEN}"


def test_all_agents_appear_with_changing_telemetry_over_http(system):
    vehicles = {v["id"]: v for v in system.http.get("/api/v1/vehicles").json()}
    robots = {r["id"]: r for r in system.http.get("/api/v1/robots").json()}
    assert {"uav-1", "uav-2"} <= set(vehicles)
    assert "robot-1" in robots
    first = {
        k: system.agent(*k)["telemetry"] for k in [("uav", "uav-1"), ("uav", "uav-2"), ("robot", "robot-1")]
    }
    time.sleep(1.0)
    for key, before in first.items():
        after = system.agent(*key)["telemetry"]
        assert after["t_unix_s"] > before["t_unix_s"], f"{key} telemetry is not live"
    # the patrolling robot moves; the drones on the ground report their real position and battery
    r0, r1 = first[("robot", "robot-1")], system.agent("robot", "robot-1")["telemetry"]
    assert (r0["x_m"], r0["y_m"], r0["theta_rad"]) != (r1["x_m"], r1["y_m"], r1["theta_rad"])
    u = system.agent("uav", "uav-1")["telemetry"]
    assert 60.0 < u["lat_deg"] < 60.2 and u["autopilot"] == "px4" and u["autopilot_link_ok"]


def test_ws_snapshot_then_throttled_deltas(system):
    with connect(ws_url(system), open_timeout=10) as ws:
        snap = json.loads(ws.recv(timeout=10))
        assert snap["type"] == "snapshot"
        ids = {(a["kind"], a["id"]) for a in snap["agents"]}
        assert {("uav", "uav-1"), ("uav", "uav-2"), ("robot", "robot-1")} <= ids
        deltas: dict[str, list[float]] = {}
        poses = []
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end:
            msg = json.loads(ws.recv(timeout=5))
            if msg["type"] != "delta":
                continue
            sent = msg["t_unix_s"]  # the server's send time (arrival adds the client's jitter)
            for a in msg["agents"]:
                deltas.setdefault(a["id"], []).append(sent)
                if a["id"] == "robot-1":
                    poses.append((a["telemetry"]["x_m"], a["telemetry"]["y_m"]))
    for agent_id in ("uav-1", "uav-2", "robot-1"):
        times = deltas.get(agent_id, [])
        assert len(times) >= 10, f"{agent_id}: only {len(times)} deltas in 3 s"
        # throttled per vehicle: ws_min_interval_s = 0.05 s, on the server's send times
        gaps = [b - a for a, b in itertools.pairwise(times)]
        assert min(gaps) > 0.045, f"{agent_id}: deltas {min(gaps):.3f} s apart"
    assert len(set(poses)) > 5, "robot pose did not change in the stream"


def test_ws_rejects_bad_token_after_accept(system):
    """The handshake succeeds, then the server closes with 4401: a browser sees the code, not 1006."""
    from websockets.exceptions import ConnectionClosed

    with (
        connect(f"ws://127.0.0.1:{system.api_port}/api/v1/fleet?token=cn_bad", open_timeout=5) as ws,
        pytest.raises(ConnectionClosed) as closed,
    ):
        ws.recv(timeout=5)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 4401


def test_drone_commands_reach_the_simulator_and_altitude_follows(system):
    def post(name, **params):
        return system.http.post("/api/v1/vehicles/uav-2/commands", json={"name": name, "params": params})

    r = post("takeoff", altitude_m=30)
    err = r.json()["error"]
    assert r.status_code == 409 and err["code"] == "command_rejected" and "DENIED" in err["reason"]
    r = post("arm")
    assert r.status_code == 200 and r.json()["result"] == "accepted"
    wait_until(lambda: system.agent("uav", "uav-2")["telemetry"]["armed"], 5, what="armed in telemetry")
    r = post("takeoff", altitude_m=30)
    assert r.status_code == 200, r.text
    t = wait_until(
        lambda: (tel := system.agent("uav", "uav-2")["telemetry"])["alt_rel_m"] > 29.0 and tel,
        40,
        what="altitude 30 m",
    )
    assert t["alt_rel_m"] < 31.0
    wait_until(
        lambda: system.agent("uav", "uav-2")["telemetry"]["mode"] == "HOLD", 10, what="hold after takeoff"
    )
    r = post("land")
    assert r.status_code == 200
    t = wait_until(
        lambda: (tel := system.agent("uav", "uav-2")["telemetry"])["landed"] and not tel["armed"] and tel,
        60,
        what="landed and disarmed",
    )
    assert abs(t["alt_rel_m"]) < 0.5


def test_health_reports_every_dependency_and_a_worker_process(system):
    r = system.http.get("/health")
    assert r.status_code == 200, r.text
    checks = r.json()["checks"]
    assert all(c["ok"] for c in checks.values()), checks
    worker_pid = checks["worker"]["worker"]["pid"]
    # the answer came from a Celery pool process of our worker (its parent is the worker's main process)
    status = Path(f"/proc/{worker_pid}/status").read_text()
    ppid = int(next(line.split()[1] for line in status.splitlines() if line.startswith("PPid:")))
    assert ppid == system.procs["worker"].popen.pid
    assert checks["store"]["dialect"] == "sqlite"
    metrics = system.http.get("/metrics").text
    assert 'cloudnav_agents{kind="uav",link="connected"}' in metrics


def test_health_is_503_when_the_worker_is_gone(system):
    system.procs["worker"].stop()
    try:
        r = system.http.get("/health")
        assert r.status_code == 503
        assert r.json()["checks"]["worker"]["ok"] is False
    finally:
        system.start_worker()
        wait_until(lambda: system.http.get("/health").status_code == 200, 30, 0.5, "worker back in /health")
