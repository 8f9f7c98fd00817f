"""Independent MAVLink software accepts the simulator: MAVSDK (native, v4) connects, reads telemetry,
arms, takes off, lands, uploads / downloads / flies a mission and round-trips a QGroundControl plan.

MAVSDK runs in a subprocess (``mavsdk_driver.py``) so its native library stays out of pytest.
"""

from __future__ import annotations

import importlib.util
import json
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from sim.uav import MavlinkVehicleServer, SimConfig

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(importlib.util.find_spec("mavsdk") is None,
                       reason="the 'mavsdk' package (MAVSDK native Python binding, >=4) is not installed"),
]

DRIVER = Path(__file__).with_name("mavsdk_driver.py")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def report(datasets: Path) -> tuple[dict[str, Any], SimConfig]:
    port = free_udp_port()
    config = SimConfig(target_port=port, speedup=5.0, system_id=3)
    server = MavlinkVehicleServer(config)
    server.start()
    plan = datasets / "missions" / "mavsdk" / "qgroundcontrol_sample.plan"
    try:
        proc = subprocess.run([sys.executable, str(DRIVER), str(port), str(plan)], capture_output=True,
                              text=True, timeout=150, check=False)
    finally:
        server.stop()
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("REPORT ")]
    assert lines, f"MAVSDK driver printed no report (rc={proc.returncode}): {proc.stderr[-2000:]}"
    data = json.loads(lines[-1][len("REPORT "):])
    assert "error" not in data, data["error"]
    return data, config


def test_mavsdk_discovers_px4_autopilot_and_reads_telemetry(report: tuple[dict[str, Any], SimConfig]) -> None:
    data, config = report
    assert data["system_id"] == config.system_id
    assert data["autopilot_type"] == "1"  # mavsdk.Autopilot.PX4
    start = data["start"]
    assert start["lat"] == pytest.approx(config.home_lat_deg, abs=1e-7)
    assert start["lon"] == pytest.approx(config.home_lon_deg, abs=1e-7)
    assert start["amsl"] == pytest.approx(config.home_alt_m, abs=0.01)
    assert start["rel"] == 0.0 and start["armed"] is False and start["mode"] == "HOLD"
    assert start["battery_pct"] == pytest.approx(100.0)
    assert start["battery_v"] == pytest.approx(16.8, abs=0.01)
    assert start["home_ok"] and start["global_ok"] and data["armable_seen"]


def test_mavsdk_params_arm_takeoff_land(report: tuple[dict[str, Any], SimConfig]) -> None:
    data, _ = report
    assert data["takeoff_alt_param"] == pytest.approx(12.0)  # PARAM_SET / PARAM_REQUEST_READ round trip
    assert data["armed_after_arm"] and data["mode_takeoff"] and data["reached_alt"] and data["in_air"]
    assert data["alt_at_hold"] == pytest.approx(12.0, abs=0.5)
    assert data["mode_land"] and data["disarmed_after_land"] and data["alt_after_land"] == 0.0


def test_mavsdk_mission_upload_download_and_flight(report: tuple[dict[str, Any], SimConfig]) -> None:
    data, _ = report
    assert data["mission_roundtrip"] and data["mode_mission"] and data["mission_finished"]
    assert data["mission_progress"] == [4, 4]
    end = data["mission_end"]
    assert end["rel"] == 0.0
    assert end["lat"] == pytest.approx(end["target"][0], abs=2e-6)   # landed at the last item (~0.2 m)
    assert end["lon"] == pytest.approx(end["target"][1], abs=3e-6)


def test_qgroundcontrol_plan_round_trips(report: tuple[dict[str, Any], SimConfig], datasets: Path) -> None:
    """The items the sim hands back equal those MAVSDK's own import test expects for this plan."""
    data, _ = report
    table = json.loads((datasets / "missions" / "mavsdk" / "mavsdk_expected_import.json").read_text())
    expected = table["expectations"]["qgroundcontrol_sample.plan (Autopilot PX4)"]["mission_items"]
    assert data["qgc_roundtrip"]
    got = data["qgc_downloaded"]
    assert len(got) == len(expected) == data["qgc_plan_items"]
    for g, e in zip(got, expected, strict=True):
        for key, value in g.items():
            if isinstance(value, float) and e[key] is not None:
                assert value == pytest.approx(e[key], abs=1e-4), (g["seq"], key)
            else:
                assert value == e[key], (g["seq"], key)
