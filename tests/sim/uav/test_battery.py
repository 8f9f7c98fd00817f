"""Battery: drain proportional to flight time, more with airspeed; low / critical failsafes, on MAVLink."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav2

from sim.uav import MavlinkVehicleServer
from sim.uav import vehicle as vh
from sim.uav.mavlink_server import px4_custom_mode_of
from sim.uav.wind import Wind
from tests.sim.uav.conftest import Peer

HOME = vh.LocalFrame(45.0628, 7.6624, 240.0)
DT = 0.1


def hovering(params: vh.MulticopterParams, alt_m: float = 15.0) -> vh.VehicleState:
    s, _ = vh.arm(vh.initial_state(params, HOME), params)
    s, _ = vh.takeoff(s, params, alt_m)
    for _ in range(150):
        s = vh.step(s, params, DT)
    assert s.mode == vh.FlightMode.HOLD and not s.on_ground
    return s


def test_hover_drain_is_linear_in_flight_time_at_the_configured_rate() -> None:
    params = vh.MulticopterParams(hover_endurance_s=600.0)
    s = hovering(params)
    t, frac = [], []
    for _ in range(600):
        s = vh.step(s, params, DT)
        t.append(s.time_s)
        frac.append(s.battery_frac)
    slope, _ = np.polyfit(t, frac, 1)
    assert slope == pytest.approx(-1.0 / 600.0, rel=1e-9)
    assert np.ptp(np.diff(frac)) < 1e-12                           # constant rate: linear
    assert s.battery_frac == pytest.approx(frac[0] - (t[-1] - t[0]) / 600.0, abs=1e-12)


def test_drain_grows_with_airspeed_whether_from_speed_or_from_wind() -> None:
    params = vh.MulticopterParams()
    expected = (1.0 + params.airspeed_drain_factor * (8.0 / params.max_horizontal_speed_mps) ** 2
                ) / params.hover_endurance_s
    s = hovering(params)
    in_wind = s
    for _ in range(150):                                           # hold position in 8 m/s of wind
        in_wind = vh.step(in_wind, params, DT, Wind(8.0, 45.0))
    assert math.hypot(in_wind.east_m, in_wind.north_m) < 0.3
    assert vh.battery_drain_per_s(in_wind, params) == pytest.approx(expected, rel=1e-3)
    fast = replace(s, speed_override_mps=8.0, target_enu_m=(2000.0, 0.0, 15.0))
    for _ in range(100):                                           # cruise at 8 m/s in calm air
        fast = vh.step(fast, params, DT)
    assert fast.ve_mps == pytest.approx(8.0)
    assert vh.battery_drain_per_s(fast, params) == pytest.approx(expected, rel=1e-9)
    before = fast.battery_frac
    fast = vh.step(fast, params, 10.0)
    assert before - fast.battery_frac == pytest.approx(10.0 * expected, rel=1e-9)
    assert vh.battery_drain_per_s(s, params) == pytest.approx(1.0 / params.hover_endurance_s)


@pytest.mark.parametrize(("action", "mode"), [(vh.LowBatteryAction.RTL, vh.FlightMode.RTL),
                                              (vh.LowBatteryAction.LAND, vh.FlightMode.LAND),
                                              (vh.LowBatteryAction.WARN, vh.FlightMode.MISSION)])
def test_low_warns_and_critical_runs_the_configured_failsafe_once(action: vh.LowBatteryAction,
                                                                   mode: vh.FlightMode) -> None:
    params = vh.MulticopterParams(low_battery_action=action, hover_endurance_s=100.0)
    lat, lon, _ = HOME.to_geodetic(0.0, 2000.0, 0.0)
    s = hovering(params)
    s = vh.set_mission(s, (vh.MissionItem(0, vh.CMD_NAV_WAYPOINT, lat_deg=lat, lon_deg=lon, alt_m=15.0),))
    s, _ = vh.start_mission(s, params)
    s = vh.set_battery_fraction(s, params.low_battery_frac + 0.001)
    for _ in range(5):
        s = vh.step(s, params, DT)
    assert s.battery_warning == vh.BatteryWarning.LOW and s.mode == vh.FlightMode.MISSION
    s = vh.set_battery_fraction(s, params.critical_battery_frac + 0.001)
    for _ in range(5):
        s = vh.step(s, params, DT)
    assert s.battery_warning == vh.BatteryWarning.CRITICAL and s.mode == mode
    s, reply = vh.start_mission(s, params)                         # cannot go on with the mission
    assert reply.result == vh.CommandResult.DENIED and "battery" in reply.text
    s, reply = vh.hold(s, params)                                  # but may take over
    assert reply.result == vh.CommandResult.ACCEPTED
    s = vh.step(s, params, 1.0)
    assert s.mode == vh.FlightMode.HOLD                            # the failsafe does not come back


@pytest.mark.integration
def test_battery_failsafe_over_mavlink_statustext_heartbeat_and_consistent_remaining(
        sim_link: Callable[..., tuple[MavlinkVehicleServer, Peer]]) -> None:
    server, peer = sim_link(speedup=4.0)
    assert peer.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0].result == mav2.MAV_RESULT_ACCEPTED
    assert peer.command(mav2.MAV_CMD_NAV_TAKEOFF, *[0.0] * 6, 240.0 + 12.0)[0].result == 0
    peer.first("EXTENDED_SYS_STATE", timeout_s=10.0,
               cond=lambda m: m.landed_state == mav2.MAV_LANDED_STATE_IN_AIR)
    server.inject_failure("low_battery", fraction=0.12)
    texts = peer.collect(1.5, {"STATUSTEXT", "SYS_STATUS", "BATTERY_STATUS", "HEARTBEAT"})
    assert any("Low battery" in m.text for m in texts if m.get_type() == "STATUSTEXT")
    sys_status = [m for m in texts if m.get_type() == "SYS_STATUS"][-1]
    battery = [m for m in texts if m.get_type() == "BATTERY_STATUS"][-1]
    assert sys_status.battery_remaining == battery.battery_remaining == 12
    assert battery.charge_state == mav2.MAV_BATTERY_CHARGE_STATE_LOW
    hold = px4_custom_mode_of(vh.FlightMode.HOLD)
    assert all(m.custom_mode == hold for m in texts if m.get_type() == "HEARTBEAT")   # only a warning

    server.inject_failure("low_battery")                            # just below BAT_CRIT_THR
    text = peer.first("STATUSTEXT", cond=lambda m: "Critical battery" in m.text)
    assert "RTL" in text.text and text.severity == mav2.MAV_SEVERITY_CRITICAL
    hb = peer.first("HEARTBEAT", cond=lambda m: m.custom_mode == px4_custom_mode_of(vh.FlightMode.RTL))
    assert hb.system_status == mav2.MAV_STATE_CRITICAL and hb.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED
    battery = peer.first("BATTERY_STATUS")
    assert battery.charge_state == mav2.MAV_BATTERY_CHARGE_STATE_CRITICAL
    # the message and the state are read a moment apart while the battery drains: within one percent
    assert abs(battery.battery_remaining - round(server.state().battery_frac * 100)) <= 1
    assert battery.battery_remaining in (5, 6)
    ack, texts = peer.command(mav2.MAV_CMD_MISSION_START)
    assert ack.result == mav2.MAV_RESULT_DENIED
    assert any("battery critically low" in m.text for m in texts)
    assert [k.value for k in server.active_failures] == ["low_battery"]
