"""Pure multicopter model: geodesy against pyproj, kinematics against closed-form profiles, mode logic."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import pytest
from pyproj import Geod

from sim.uav import vehicle as vh

P = vh.MulticopterParams()
HOME = vh.LocalFrame(45.0628, 7.6624, 240.0)


def fly(state: vh.VehicleState, seconds: float, dt: float = 0.1, params: vh.MulticopterParams = P
        ) -> list[vh.VehicleState]:
    out = []
    for _ in range(round(seconds / dt)):
        state = vh.step(state, params, dt)
        out.append(state)
    return out


def airborne(alt_m: float = 20.0) -> vh.VehicleState:
    s = vh.initial_state(P, HOME)
    s, _ = vh.arm(s, P)
    s, _ = vh.takeoff(s, P, alt_m)
    return fly(s, 30.0)[-1]


# ------------------------------------------------------------------------------------------- geodesy
OFFSETS_M = [(0.0, 1000.0), (1000.0, 0.0), (-700.0, 700.0), (1500.0, -2000.0), (3000.0, 3000.0),
             (5000.0, 0.0)]


@pytest.mark.parametrize(("east_m", "north_m"), OFFSETS_M)
def test_flat_earth_matches_geodesic_on_the_ellipsoid(east_m: float, north_m: float) -> None:
    frame = vh.LocalFrame(HOME.lat0_deg, HOME.lon0_deg, 0.0)  # on the ellipsoid, where pyproj's geodesic runs
    lat, lon, _ = frame.to_geodetic(east_m, north_m, 0.0)
    az_deg, _, dist_m = Geod(ellps="WGS84").inv(frame.lon0_deg, frame.lat0_deg, lon, lat)
    planar_m = math.hypot(east_m, north_m)
    assert dist_m == pytest.approx(planar_m, rel=2e-4)       # documented bound: 2e-4 within 5 km
    expected_az = math.degrees(math.atan2(east_m, north_m))
    assert (az_deg - expected_az + 180) % 360 - 180 == pytest.approx(0.0, abs=0.03)


def test_frame_radius_includes_home_altitude() -> None:
    """1 km north at 240 m AMSL spans (R+h)/R of the same angle on the ellipsoid."""
    lat_high = HOME.to_geodetic(0.0, 1000.0, 0.0)[0]
    lat_sea = vh.LocalFrame(HOME.lat0_deg, HOME.lon0_deg, 0.0).to_geodetic(0.0, 1000.0, 0.0)[0]
    ratio = (lat_sea - HOME.lat0_deg) / (lat_high - HOME.lat0_deg)
    assert ratio == pytest.approx(1.0 + 240.0 / 6.3675e6, rel=2e-6)


def test_frame_round_trip() -> None:
    e, n, u = HOME.to_enu(*HOME.to_geodetic(123.4, -56.7, 8.9))
    assert (e, n, u) == pytest.approx((123.4, -56.7, 8.9), abs=1e-6)


# ------------------------------------------------------------------------------------------- commands
def test_takeoff_denied_when_disarmed() -> None:
    s = vh.initial_state(P, HOME)
    s2, reply = vh.takeoff(s, P, 30.0)
    assert reply.result == vh.CommandResult.DENIED
    assert s2 == s


def test_disarm_refused_in_air_but_forced_disarm_falls() -> None:
    s = airborne(20.0)
    _, reply = vh.disarm(s, P)
    assert reply.result == vh.CommandResult.TEMPORARILY_REJECTED
    s, reply = vh.disarm(s, P, force=True)
    assert reply.result == vh.CommandResult.ACCEPTED
    # free fall: h = g t^2 / 2 -> 20 m in ~2.02 s
    traj = fly(s, 3.0, dt=0.01)
    t_ground = next(i for i, x in enumerate(traj) if x.up_m == 0.0) * 0.01
    assert t_ground == pytest.approx(math.sqrt(2 * 20.0 / vh.GRAVITY_MPS2), abs=0.05)


def test_arm_rejected_in_land_mode_and_with_critical_battery() -> None:
    s = vh.initial_state(P, HOME)
    s_land, _ = vh.land(s, P)
    assert vh.arm(s_land, P)[1].result == vh.CommandResult.TEMPORARILY_REJECTED
    low = replace(s, battery_frac=0.05)
    assert vh.arm(low, P)[1].result == vh.CommandResult.DENIED
    assert vh.arm(low, P, force=True)[1].result == vh.CommandResult.ACCEPTED


def test_preflight_auto_disarm() -> None:
    s, _ = vh.arm(vh.initial_state(P, HOME), P)
    traj = fly(s, P.disarm_preflight_s + 1.0)
    first_disarmed = next(x.time_s for x in traj if not x.armed)
    assert first_disarmed == pytest.approx(P.disarm_preflight_s, abs=0.11)


# ------------------------------------------------------------------------------------------- kinematics
def test_takeoff_profile_respects_limits_and_matches_trapezoid_time() -> None:
    s, _ = vh.arm(vh.initial_state(P, HOME), P)
    s, _ = vh.takeoff(s, P, 30.0)
    dt = 0.05
    traj = fly(s, 25.0, dt=dt)
    ups = [x.up_m for x in traj]
    vus = [x.vu_mps for x in traj]
    assert max(vus) <= P.climb_speed_mps + 1e-9
    accels = [(b - a) / dt for a, b in itertools.pairwise(vus)]
    assert max(abs(a) for a in accels) <= P.vertical_accel_mps2 + 1e-6
    assert max(ups) <= 30.0 + 0.05          # no overshoot
    # time to 29.5 m: never faster than the bang-bang trapezoid h/v + v/a
    t_reach = next(i for i, u in enumerate(ups) if u >= 29.5) * dt
    t_min = 29.5 / P.climb_speed_mps + P.climb_speed_mps / P.vertical_accel_mps2
    assert t_min - 0.1 <= t_reach <= t_min + 4.0
    final = traj[-1]
    assert final.mode == vh.FlightMode.HOLD and final.landed_state == vh.LandedState.IN_AIR
    assert final.up_m == pytest.approx(30.0, abs=0.3)
    assert math.hypot(final.east_m, final.north_m) < 1e-9  # vertical climb


def test_land_descends_touches_down_and_disarms() -> None:
    s, _ = vh.land(airborne(20.0), P)
    traj = fly(s, 40.0)
    low = [x for x in traj if 0.0 < x.up_m < P.land_slow_alt_m - 1.0]
    assert low and max(-x.vu_mps for x in low) <= P.land_speed_mps + 1e-9
    touch = next(x for x in traj if x.landed_state == vh.LandedState.ON_GROUND)
    disarm_t = next(x.time_s for x in traj if not x.armed)
    assert touch.up_m == 0.0 and touch.armed
    assert disarm_t - touch.time_s == pytest.approx(P.disarm_after_land_s, abs=0.15)
    assert traj[-1].mode == vh.FlightMode.HOLD and not traj[-1].armed


def test_rtl_climbs_first_flies_home_and_lands() -> None:
    s = airborne(10.0)
    s = replace(s, east_m=150.0, north_m=-80.0, target_enu_m=(150.0, -80.0, 10.0))
    s, reply = vh.return_to_launch(s, P)
    assert reply.result == vh.CommandResult.ACCEPTED
    traj = fly(s, 120.0)
    climb = [x for x in traj if x.rtl_phase == vh.RtlPhase.CLIMB]
    assert all(math.hypot(x.east_m - 150.0, x.north_m + 80.0) < 0.5 for x in climb)
    assert max(x.up_m for x in traj) == pytest.approx(P.rtl_return_alt_m, abs=0.5)
    cruise = [math.hypot(x.ve_mps, x.vn_mps) for x in traj]
    assert max(cruise) <= P.cruise_speed_mps + 1e-9
    end = traj[-1]
    assert not end.armed and end.on_ground
    assert math.hypot(end.east_m, end.north_m) < 0.6


def test_horizontal_acceleration_limited_and_heading_follows_track() -> None:
    s = airborne(10.0)
    s = replace(s, mode=vh.FlightMode.HOLD, target_enu_m=(100.0, 0.0, 10.0))
    dt = 0.05
    traj = fly(s, 40.0, dt=dt)
    speeds = [(x.ve_mps, x.vn_mps) for x in traj]
    acc = [math.hypot(b[0] - a[0], b[1] - a[1]) / dt for a, b in itertools.pairwise(speeds)]
    assert max(acc) <= P.horizontal_accel_mps2 + 1e-6
    assert traj[-1].east_m == pytest.approx(100.0, abs=0.2)
    cruising = [x for x in traj if x.ve_mps > 4.0]
    assert cruising and math.degrees(cruising[-1].heading_rad) == pytest.approx(90.0, abs=1.0)
    roll, pitch, _ = vh.attitude_rad(traj[2])  # accelerating east, facing north at first: roll right
    assert roll > 0.0 and abs(pitch) < abs(roll)


def test_battery_drains_linearly_with_flight_time() -> None:
    s = airborne(10.0)
    frac0, t0 = s.battery_frac, s.time_s
    s = fly(s, 60.0)[-1]
    assert s.battery_frac == pytest.approx(frac0 - (s.time_s - t0) / P.hover_endurance_s, abs=1e-9)
    assert vh.battery_voltage_v(s, P) < vh.battery_voltage_v(replace(s, battery_frac=frac0), P)


# ------------------------------------------------------------------------------------------- mission
def _mission(*points: tuple[int, float, float, float]) -> tuple[vh.MissionItem, ...]:
    items = []
    for seq, (cmd, e, n, up) in enumerate(points):
        lat, lon, _ = HOME.to_geodetic(e, n, 0.0)
        items.append(vh.MissionItem(seq=seq, command=cmd, frame=6, lat_deg=lat, lon_deg=lon, alt_m=up))
    return tuple(items)


def test_mission_flies_items_in_order_and_lands() -> None:
    items = _mission((vh.CMD_NAV_TAKEOFF, 0, 0, 15.0), (vh.CMD_NAV_WAYPOINT, 60, 0, 15.0),
                     (vh.CMD_NAV_WAYPOINT, 60, 40, 20.0), (vh.CMD_NAV_LAND, 60, 40, 0.0))
    s = vh.set_mission(vh.initial_state(P, HOME), items)
    s, _ = vh.arm(s, P)
    s, reply = vh.start_mission(s, P)
    assert reply.result == vh.CommandResult.ACCEPTED
    traj = fly(s, 120.0)
    reached: list[int] = []
    for x in traj:
        if x.mission_reached_seq >= 0 and (not reached or reached[-1] != x.mission_reached_seq):
            reached.append(x.mission_reached_seq)
    assert reached == [0, 1, 2, 3]
    at_wp1 = next(x for x in traj if x.mission_reached_seq == 1)
    assert math.hypot(at_wp1.east_m - 60, at_wp1.north_m) <= P.acceptance_radius_m
    end = traj[-1]
    assert not end.armed and end.on_ground
    assert math.hypot(end.east_m - 60, end.north_m - 40) < 1.0


def test_mission_start_without_mission_denied() -> None:
    assert vh.start_mission(vh.initial_state(P, HOME), P)[1].result == vh.CommandResult.DENIED


def test_step_rejects_negative_dt() -> None:
    with pytest.raises(ValueError, match="dt_s"):
        vh.step(vh.initial_state(P, HOME), P, -0.1)
