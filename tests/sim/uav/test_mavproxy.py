"""MAVProxy, an independent ground station, run headless against the simulator: it detects the vehicle
from its heartbeats (a PX4 quadrotor, in its telemetry log) and downloads the stored mission (``wp save``)."""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav2

from sim.uav import MavlinkVehicleServer
from tests.sim.uav.conftest import Peer

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(importlib.util.find_spec("MAVProxy") is None, reason="MAVProxy is not installed"),
]


def test_mavproxy_sees_the_px4_quadrotor_and_downloads_its_mission(
        sim_link: Callable[..., tuple[MavlinkVehicleServer, Peer]], tmp_path: Path) -> None:
    server, peer = sim_link(system_id=7)
    frame = server.state().frame
    plan = [(mav2.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 15.0), (mav2.MAV_CMD_NAV_WAYPOINT, 50.0, 0.0, 15.0),
            (mav2.MAV_CMD_NAV_WAYPOINT, 50.0, 50.0, 20.0), (mav2.MAV_CMD_NAV_LAND, 50.0, 50.0, 0.0)]
    items = [(cmd, *frame.to_geodetic(e, n, 0.0)[:2], alt) for cmd, e, n, alt in plan]
    assert peer.upload_mission(items) == mav2.MAV_MISSION_ACCEPTED

    saved = tmp_path / "mission.txt"
    # udpout to the simulator's own port: MAVProxy talks first, the simulator answers whoever talks
    # (so MAVProxy needs no fixed port); no console, map or network beyond loopback
    cmd = [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpout:127.0.0.1:{server.local_port}",
           "--daemon", "--non-interactive", "--target-system=7", f"--state-basedir={tmp_path}",
           "--aircraft=sim", "--default-modules=wp,mode,link,log", f"--cmd=wp save {saved}"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path,
                            start_new_session=True, env={**os.environ, "DISPLAY": ""})
    try:
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and not saved.exists() and proc.poll() is None:
            time.sleep(0.1)
        time.sleep(2.5)  # a few heartbeats (1 Hz) more into its log
    finally:
        with_group = proc.pid
        if proc.poll() is None:
            os.killpg(with_group, signal.SIGTERM)
        try:
            console, _ = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(with_group, signal.SIGKILL)
            console, _ = proc.communicate()
    assert saved.exists(), f"MAVProxy saved no mission:\n{console[-3000:]}"
    assert "Detected vehicle 7:1" in console
    assert "Mode LOITER" in console      # PX4's AUTO.LOITER (our HOLD), decoded from custom_mode

    # the waypoint file (QGC WPL 110): seq current frame command p1..p4 lat lon alt autocontinue
    lines = saved.read_text().split("\n")
    assert lines[0].startswith("QGC WPL 110")
    rows = [ln.split("\t") for ln in lines[1:] if ln.strip()]
    assert len(rows) == len(plan)
    for row, (command, lat, lon, alt) in zip(rows, items, strict=True):
        assert int(row[3]) == command and int(row[2]) == mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        assert (float(row[8]), float(row[9]), float(row[10])) == pytest.approx((lat, lon, alt), abs=1e-6)

    # what MAVProxy received, from its own telemetry log: the simulator's autopilot heartbeats
    tlogs = list(tmp_path.glob("sim/logs/**/flight.tlog"))
    assert tlogs, f"no telemetry log under {tmp_path}"
    log = mavutil.mavlink_connection(str(tlogs[0]))
    heartbeats = []
    while (m := log.recv_match(type="HEARTBEAT")) is not None:
        if m.get_srcSystem() == 7:
            heartbeats.append(m)
    log.close()
    assert len(heartbeats) >= 2
    assert {(m.type, m.autopilot) for m in heartbeats} == {(mav2.MAV_TYPE_QUADROTOR, mav2.MAV_AUTOPILOT_PX4)}
