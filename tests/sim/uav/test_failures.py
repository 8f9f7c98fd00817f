"""Failure injection: motor failure descents against an independent ODE and closed forms, commands
refused, MAV_CMD_INJECT_FAILURE gated by SYS_FAILURE_EN, link loss seen by a pymavlink peer, the
data-link-loss failsafe."""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav2
from scipy.integrate import solve_ivp

from sim.uav import FailureKind, MavlinkVehicleServer
from sim.uav import vehicle as vh
from sim.uav.mavlink_server import px4_custom_mode_of
from sim.uav.wind import CALM, Wind
from tests.sim.uav.conftest import Peer

P = vh.MulticopterParams()
HOME = vh.LocalFrame(45.0628, 7.6624, 240.0)
G = vh.GRAVITY_MPS2


def flying_east(alt_m: float, speed_mps: float, params: vh.MulticopterParams = P,
                wind: Wind = CALM) -> vh.VehicleState:
    """Airborne at ``alt_m`` flying east at ``speed_mps`` over the ground (air velocity consistent)."""
    s, _ = vh.arm(vh.initial_state(params, HOME), params)
    s, _ = vh.takeoff(s, params, alt_m)
    for _ in range(400):
        s = vh.step(s, params, 0.1)
    assert abs(s.up_m - alt_m) < 0.3
    we, wn = wind.velocity_enu_mps(s.time_s)
    return replace(s, up_m=alt_m, vu_mps=0.0, ve_mps=speed_mps, vn_mps=0.0, air_ve_mps=speed_mps - we,
                   air_vn_mps=-wn)


def fall(s: vh.VehicleState, params: vh.MulticopterParams = P, wind: Wind = CALM,
         dt: float = 0.02) -> tuple[vh.VehicleState, list[vh.VehicleState]]:
    traj = []
    for _ in range(3000):
        s = vh.step(s, params, dt, wind)
        traj.append(s)
        if s.impact is not None:
            return s, traj
    raise AssertionError("never hit the ground")


def reference_ballistic(h_m: float, v0: tuple[float, float], wind: tuple[float, float],
                        k_per_m: float) -> tuple[float, np.ndarray]:
    """Independent oracle: solve_ivp of m dv/dt = m g - c |v - w| (v - w) from (0, 0, h)."""
    def rhs(_t: float, y: np.ndarray) -> list[float]:
        rel = np.array([y[3] - wind[0], y[4] - wind[1], y[5]])
        sp = float(np.linalg.norm(rel))
        return [y[3], y[4], y[5], -k_per_m * sp * rel[0], -k_per_m * sp * rel[1], -G - k_per_m * sp * rel[2]]

    def ground(_t: float, y: np.ndarray) -> float:
        return float(y[2])

    ground.terminal = True  # type: ignore[attr-defined]
    ground.direction = -1  # type: ignore[attr-defined]
    sol = solve_ivp(rhs, (0.0, 60.0), [0.0, 0.0, h_m, v0[0], v0[1], 0.0], events=ground, rtol=1e-10,
                    atol=1e-10)
    return float(sol.t_events[0][0]), sol.y_events[0][0]


# ------------------------------------------------------------------------------------------- motor failure
def test_ballistic_motor_failure_from_50m_at_10mps_matches_the_drag_ode() -> None:
    s = vh.inject_motor_failure(flying_east(50.0, 10.0), P, "ballistic")
    end, traj = fall(s)
    imp = end.impact
    assert imp is not None and imp.descent == vh.DescentKind.BALLISTIC
    t_ref, y_ref = reference_ballistic(50.0, (10.0, 0.0), (0.0, 0.0), vh.drag_constant_kgpm(P) / P.mass_kg)
    assert imp.fall_time_s == pytest.approx(t_ref, abs=2e-3)
    assert imp.distance_m == pytest.approx(y_ref[0], rel=1e-3)
    assert imp.speed_mps == pytest.approx(float(np.linalg.norm(y_ref[3:])), rel=1e-3)
    # bounds from the drag-free fall: drag slows the fall and shortens the throw
    t_vacuum = math.sqrt(2 * 50.0 / G)
    assert t_vacuum < imp.fall_time_s < 1.15 * t_vacuum
    assert 0.8 * 10.0 * t_vacuum < imp.distance_m < 10.0 * t_vacuum
    assert imp.speed_mps < math.hypot(10.0, G * t_vacuum)
    # where it landed, and how it ends: landed, disarmed
    lat, lon, _ = HOME.to_geodetic(imp.east_m, imp.north_m, 0.0)
    assert (imp.lat_deg, imp.lon_deg) == pytest.approx((lat, lon), abs=1e-12)
    assert imp.east_m > 0 and abs(imp.north_m) < 1e-9
    assert end.on_ground and not end.armed and end.up_m == 0.0
    assert all(x.up_m >= 0.0 for x in traj)
    assert all(b.up_m <= a.up_m + 1e-9 for a, b in itertools.pairwise(traj))


def test_ballistic_descent_agrees_with_the_risk_maps_models() -> None:
    """The risk map's closed form (la Cour-Harbo, ~9 % from the exact ODE) and its own ODE."""
    descent = pytest.importorskip("app.riskmap.descent")
    imp = fall(vh.inject_motor_failure(flying_east(50.0, 10.0), P))[0].impact
    assert imp is not None
    c = vh.drag_constant_kgpm(P)
    ode = descent.ballistic_descent_ode(P.mass_kg, c, 50.0, 10.0, 0.0, g_mps2=G)
    closed = descent.ballistic_descent(P.mass_kg, c, 50.0, 10.0, 0.0, g_mps2=G)
    assert imp.distance_m == pytest.approx(float(ode.distance_m), rel=1e-3)
    assert imp.fall_time_s == pytest.approx(float(ode.time_s), abs=2e-3)
    assert imp.distance_m == pytest.approx(float(closed.distance_m), rel=0.1)


def test_ballistic_descent_in_wind_drifts_downwind_as_the_relative_air_ode() -> None:
    wind = Wind(8.0, 0.0)                                          # from the north: the air moves south
    s = vh.inject_motor_failure(flying_east(40.0, 6.0, wind=wind), P)
    imp = fall(s, wind=wind)[0].impact
    assert imp is not None
    t_ref, y_ref = reference_ballistic(40.0, (6.0, 0.0), (0.0, -8.0), vh.drag_constant_kgpm(P) / P.mass_kg)
    fe, fn, _ = imp.failure_enu_m
    assert imp.fall_time_s == pytest.approx(t_ref, abs=2e-3)
    assert (imp.east_m - fe, imp.north_m - fn) == pytest.approx((y_ref[0], y_ref[1]), rel=2e-3)
    assert imp.north_m - fn < -1.0                                 # pushed south


@pytest.mark.parametrize("descent", ["parachute", "glide"])
def test_constant_rate_descents_drift_with_the_wind(descent: str) -> None:
    wind = Wind(4.0, 270.0)                                        # the air moves east at 4 m/s
    s = flying_east(30.0, 5.0, wind=wind)
    air_e = s.air_ve_mps
    s = vh.inject_motor_failure(s, P, descent, descent_rate_mps=3.0)
    end, _ = fall(s, wind=wind)
    imp = end.impact
    assert imp is not None and imp.descent.value == descent
    assert imp.fall_time_s == pytest.approx(10.0, abs=0.03)        # 30 m at 3 m/s
    assert imp.vertical_speed_mps == pytest.approx(3.0)
    drift_e = 4.0 if descent == "parachute" else air_e + 4.0     # parachute: with the air only
    assert imp.east_m - imp.failure_enu_m[0] == pytest.approx(drift_e * 10.0, abs=0.2)
    assert not end.armed and end.landed_state == vh.LandedState.ON_GROUND


def test_commands_refused_while_a_motor_has_failed_until_cleared() -> None:
    s = vh.inject_motor_failure(flying_east(20.0, 0.0), P)
    for reply in (vh.takeoff(s, P, 30.0)[1], vh.land(s, P)[1], vh.return_to_launch(s, P)[1],
                  vh.set_mode(s, P, vh.FlightMode.HOLD)[1], vh.start_mission(s, P)[1]):
        assert reply.result == vh.CommandResult.FAILED and "motor failure" in reply.text
    end, _ = fall(s)
    assert vh.arm(end, P)[1].result == vh.CommandResult.FAILED
    assert vh.arm(vh.clear_motor_failure(end), P)[1].result == vh.CommandResult.ACCEPTED


def test_clearing_a_motor_failure_mid_fall_recovers_in_hold() -> None:
    s = vh.inject_motor_failure(flying_east(40.0, 0.0), P)
    for _ in range(50):
        s = vh.step(s, P, 0.02)                                    # 1 s of fall: ~5 m lost
    s = vh.clear_motor_failure(s)
    assert s.armed and s.mode == vh.FlightMode.HOLD
    for _ in range(100):
        s = vh.step(s, P, 0.1)
    assert s.impact is None and not s.on_ground and s.vu_mps == pytest.approx(0.0, abs=0.05)


# ------------------------------------------------------------------------------------------- data link loss
@pytest.mark.parametrize(("action", "mode"), [(vh.DataLinkLossAction.CONTINUE, vh.FlightMode.MISSION),
                                              (vh.DataLinkLossAction.HOLD, vh.FlightMode.HOLD),
                                              (vh.DataLinkLossAction.RTL, vh.FlightMode.RTL),
                                              (vh.DataLinkLossAction.LAND, vh.FlightMode.LAND)])
def test_data_link_loss_failsafe_after_the_timeout(action: vh.DataLinkLossAction,
                                                    mode: vh.FlightMode) -> None:
    params = vh.MulticopterParams(dll_action=action, dll_timeout_s=5.0)
    lat, lon, _ = HOME.to_geodetic(0.0, 1000.0, 0.0)
    s = flying_east(20.0, 0.0, params)
    s = vh.set_mission(s, (vh.MissionItem(0, vh.CMD_NAV_WAYPOINT, lat_deg=lat, lon_deg=lon, alt_m=20.0),))
    s, _ = vh.start_mission(s, params)
    s = vh.set_link_lost(s, True)
    for _ in range(45):
        s = vh.step(s, params, 0.1)
    assert s.mode == vh.FlightMode.MISSION                          # 4.5 s: not yet
    for _ in range(10):
        s = vh.step(s, params, 0.1)
    assert s.mode == mode and s.dll_failsafe_done
    north = s.north_m
    s = vh.step(s, params, 2.0)
    assert (s.north_m > north + 5.0) == (mode == vh.FlightMode.MISSION)   # CONTINUE: still on its way


# ------------------------------------------------------------------------------------------- over MAVLink
SimLink = Callable[..., tuple[MavlinkVehicleServer, Peer]]


def take_off(peer: Peer, alt_rel_m: float) -> None:
    assert peer.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0].result == mav2.MAV_RESULT_ACCEPTED
    assert peer.command(mav2.MAV_CMD_NAV_TAKEOFF, *[0.0] * 6, 240.0 + alt_rel_m)[0].result == 0
    peer.first("GLOBAL_POSITION_INT", timeout_s=15.0,
               cond=lambda m: m.relative_alt > (alt_rel_m - 0.5) * 1000)


@pytest.mark.integration
def test_inject_failure_command_denied_unless_sys_failure_en(sim_link: SimLink) -> None:
    server, peer = sim_link(speedup=4.0)
    motor_off = (mav2.MAV_CMD_INJECT_FAILURE, mav2.FAILURE_UNIT_SYSTEM_MOTOR, mav2.FAILURE_TYPE_OFF, 0)
    ack, texts = peer.command(*motor_off)
    assert ack.result == mav2.MAV_RESULT_DENIED
    assert any("SYS_FAILURE_EN" in m.text for m in texts)
    assert server.active_failures == {}
    echo = peer.set_int_param("SYS_FAILURE_EN", 1)
    assert echo.param_type == mav2.MAV_PARAM_TYPE_INT32
    gps_off = (mav2.MAV_CMD_INJECT_FAILURE, mav2.FAILURE_UNIT_SENSOR_GPS, mav2.FAILURE_TYPE_OFF, 0)
    assert peer.command(*gps_off)[0].result == mav2.MAV_RESULT_UNSUPPORTED
    take_off(peer, 15.0)
    # heartbeats at 10 Hz, to see the fall (1.7 s simulated, 0.4 s of wall clock at speedup 4)
    hb_10hz = (mav2.MAV_CMD_SET_MESSAGE_INTERVAL, mav2.MAVLINK_MSG_ID_HEARTBEAT, 100_000)
    assert peer.command(*hb_10hz)[0].result == mav2.MAV_RESULT_ACCEPTED
    ack, texts = peer.command(*motor_off)
    assert ack.result == mav2.MAV_RESULT_ACCEPTED
    assert [m.severity for m in texts if "Motor failure" in m.text] == [mav2.MAV_SEVERITY_EMERGENCY]
    falling = peer.first("HEARTBEAT", cond=lambda m: m.system_status == mav2.MAV_STATE_EMERGENCY)
    assert falling.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED
    peer.first("STATUSTEXT", timeout_s=5.0, cond=lambda m: "Ground impact" in m.text)
    hb = peer.first("HEARTBEAT", cond=lambda m: not m.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb.system_status == mav2.MAV_STATE_STANDBY
    assert peer.first("EXTENDED_SYS_STATE").landed_state == mav2.MAV_LANDED_STATE_ON_GROUND
    imp = server.last_impact
    assert imp is not None
    assert imp.fall_time_s > math.sqrt(2 * 15.0 / G) - 0.05 and imp.speed_mps > 12.0
    pos = peer.first("GLOBAL_POSITION_INT")
    assert (pos.lat * 1e-7, pos.lon * 1e-7) == pytest.approx((imp.lat_deg, imp.lon_deg), abs=1e-6)
    # commands that cannot work are refused, with the reason
    ack, texts = peer.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == mav2.MAV_RESULT_FAILED and any("motor failure" in m.text for m in texts)
    ok = (mav2.MAV_CMD_INJECT_FAILURE, mav2.FAILURE_UNIT_SYSTEM_MOTOR, mav2.FAILURE_TYPE_OK, 0)
    assert peer.command(*ok)[0].result == mav2.MAV_RESULT_ACCEPTED
    assert peer.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0].result == mav2.MAV_RESULT_ACCEPTED


@pytest.mark.integration
def test_link_loss_silences_the_link_for_its_duration_while_the_mission_goes_on(sim_link: SimLink) -> None:
    server, peer = sim_link(failure_injection=True)
    take_off(peer, 5.0)
    lat, lon, _ = server.state().frame.to_geodetic(0.0, 300.0, 0.0)
    assert peer.upload_mission([(mav2.MAV_CMD_NAV_WAYPOINT, lat, lon, 5.0)]) == mav2.MAV_MISSION_ACCEPTED
    assert peer.command(mav2.MAV_CMD_MISSION_START)[0].result == mav2.MAV_RESULT_ACCEPTED
    peer.collect(0.5)
    north_before = server.state().north_m
    lost = (mav2.MAV_CMD_INJECT_FAILURE, mav2.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL, mav2.FAILURE_TYPE_OFF, 0,
            3.0)
    ack, _ = peer.command(*lost)                                   # param4: duration (s), a sim extension
    assert ack.result == mav2.MAV_RESULT_ACCEPTED                  # acknowledged before the link goes
    t0 = time.monotonic()
    peer.collect(0.1)
    peer.mav.command_long_send(5, 1, mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0)  # lost
    silent = peer.collect(2.3)
    assert silent == []
    first = peer.first("HEARTBEAT", timeout_s=2.0)                 # back after ~3 s
    gap = time.monotonic() - t0
    assert 2.7 < gap < 4.5 and first.custom_mode == px4_custom_mode_of(vh.FlightMode.MISSION)
    assert server.state().north_m > north_before + 8.0             # kept flying its mission
    assert FailureKind.LINK_LOSS not in server.active_failures
    server.inject_failure("link_loss")                             # Python: until cleared
    peer.collect(0.2)                                              # what was already on its way
    assert peer.collect(1.0) == []
    server.clear_failure("link_loss")
    peer.first("GLOBAL_POSITION_INT", timeout_s=1.0)
    with pytest.raises(TypeError, match="unknown parameters"):
        server.inject_failure("link_loss", seconds=3)
    with pytest.raises(ValueError, match="gps"):
        server.inject_failure("gps")
