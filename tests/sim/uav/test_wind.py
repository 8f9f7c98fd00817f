"""Wind: the meteorological convention, gusts, the controller's finite authority, WIND_COV over MAVLink."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav2

from sim.uav import MavlinkVehicleServer
from sim.uav import vehicle as vh
from sim.uav.wind import CALM, Wind
from tests.sim.uav.conftest import Peer

P = vh.MulticopterParams()
HOME = vh.LocalFrame(45.0628, 7.6624, 240.0)
DT = 0.1


# ------------------------------------------------------------------------------------------- the wind itself
@pytest.mark.parametrize(("from_deg", "east", "north"), [
    (270.0, 1.0, 0.0), (0.0, 0.0, -1.0), (90.0, -1.0, 0.0), (225.0, math.sqrt(0.5), math.sqrt(0.5))])
def test_wind_blows_from_its_meteorological_direction(from_deg: float, east: float, north: float) -> None:
    we, wn = Wind(speed_mps=8.0, from_deg=from_deg).velocity_enu_mps(3.0)
    assert (we, wn) == pytest.approx((8.0 * east, 8.0 * north), abs=1e-9)
    assert CALM.velocity_enu_mps(3.0) == (0.0, 0.0)


def test_gusts_sinusoid_and_seeded_random_are_bounded_and_reproducible() -> None:
    sine = Wind(6.0, 270.0, gust_mps=2.0, gust_period_s=4.0)
    assert [sine.speed_at(t) for t in (0.0, 1.0, 2.0, 3.0)] == pytest.approx([6.0, 8.0, 6.0, 4.0])
    times = np.linspace(0.0, 200.0, 2001)
    a = Wind.gusty(6.0, 270.0, 3.0, np.random.default_rng(7))
    b = Wind.gusty(6.0, 270.0, 3.0, np.random.default_rng(7))
    c = Wind.gusty(6.0, 270.0, 3.0, np.random.default_rng(8))
    gusts_a = np.array([a.gust_at(t) for t in times])
    assert a == b and np.array_equal(gusts_a, [b.gust_at(t) for t in times])
    assert not np.allclose(gusts_a, [c.gust_at(t) for t in times])
    assert np.abs(gusts_a).max() <= 3.0 and np.abs(gusts_a).max() > 1.0
    assert Wind(1.0, 0.0, gust_mps=3.0).speed_at(6.0) == 0.0  # never reverses: clipped at calm
    with pytest.raises(ValueError, match=">= 0"):
        Wind(-1.0, 0.0)


# ------------------------------------------------------------------------------------- the vehicle in wind
def fly_north_leg(wind: Wind, leg_m: float = 200.0, seconds: float = 100.0, takeoff_wind: Wind | None = None
                  ) -> list[vh.VehicleState]:
    """Take off to 20 m at home (in ``takeoff_wind``, default ``wind``), then a mission leg 200 m due
    north in ``wind``; the states of the leg."""
    lat, lon, _ = HOME.to_geodetic(0.0, leg_m, 0.0)
    items = (vh.MissionItem(0, vh.CMD_NAV_TAKEOFF, lat_deg=HOME.lat0_deg, lon_deg=HOME.lon0_deg, alt_m=20.0),
             vh.MissionItem(1, vh.CMD_NAV_WAYPOINT, lat_deg=HOME.lat0_deg, lon_deg=HOME.lon0_deg, alt_m=20.0),
             vh.MissionItem(2, vh.CMD_NAV_WAYPOINT, lat_deg=lat, lon_deg=lon, alt_m=20.0))
    s, _ = vh.arm(vh.set_mission(vh.initial_state(P, HOME), items), P)
    s, _ = vh.start_mission(s, P)
    traj: list[vh.VehicleState] = []
    for _ in range(round(seconds / DT)):
        on_leg = s.mission_reached_seq >= 1
        s = vh.step(s, P, DT, wind if on_leg or takeoff_wind is None else takeoff_wind)
        if s.mission_reached_seq >= 1:          # on the leg: waypoint 1 reached
            traj.append(s)
        if s.mission_reached_seq >= 2:
            break
    return traj


def cross_track_m(traj: list[vh.VehicleState]) -> float:
    return max(abs(s.east_m) for s in traj)    # the leg is the line east = 0


def test_moderate_cross_wind_is_compensated_within_a_small_cross_track_error() -> None:
    traj = fly_north_leg(Wind(6.0, 270.0))     # 6 m/s from the west, across the leg
    assert traj[-1].mission_reached_seq == 2   # the leg was completed
    assert cross_track_m(traj) < 1.0
    cruising = [s for s in traj if 20.0 < s.north_m < 180.0]
    assert np.mean([s.vn_mps for s in cruising]) == pytest.approx(P.cruise_speed_mps, abs=0.1)
    air = [math.hypot(s.air_ve_mps, s.air_vn_mps) for s in cruising]   # crabbing into the wind
    assert np.mean(air) == pytest.approx(math.hypot(6.0, P.cruise_speed_mps), abs=0.2)
    assert max(air) <= P.max_horizontal_speed_mps + 1e-9


def test_wind_above_the_speed_limit_pushes_the_vehicle_off_its_track() -> None:
    assert P.max_horizontal_speed_mps < 15.0
    # (taking off in it, it could not even hold position over home: the wind rises on the leg)
    traj = fly_north_leg(Wind(15.0, 270.0), seconds=80.0, takeoff_wind=CALM)
    assert cross_track_m(traj) > 50.0
    assert traj[-1].east_m > 50.0                               # downwind (the air moves east)
    assert traj[-1].mission_reached_seq < 2                     # never gets there


def test_gusts_push_it_off_more_than_steady_wind_but_it_recovers() -> None:
    steady = cross_track_m(fly_north_leg(Wind(6.0, 270.0)))
    gusty_traj = fly_north_leg(Wind(6.0, 270.0, gust_mps=4.0, gust_period_s=6.0))
    gusty = cross_track_m(gusty_traj)
    # ±4 m/s every 6 s changes the wind by up to 4.2 m/s², more than horizontal_accel_mps2: ~10 m off
    assert gusty > steady + 1.0                                 # visibly pushed off
    assert gusty < 15.0 and gusty_traj[-1].mission_reached_seq == 2
    seeded = fly_north_leg(Wind.gusty(6.0, 270.0, 4.0, np.random.default_rng(3), gust_period_s=6.0))
    assert steady + 0.5 < cross_track_m(seeded) < 10.0


def test_sudden_wind_drifts_a_hovering_vehicle_by_about_wind_times_estimator_lag() -> None:
    s, _ = vh.arm(vh.initial_state(P, HOME), P)
    s, _ = vh.takeoff(s, P, 20.0)
    for _ in range(200):
        s = vh.step(s, P, DT)
    wind = Wind(5.0, 0.0)                                       # from the north: pushes south
    traj = []
    for _ in range(300):
        s = vh.step(s, P, DT, wind)
        traj.append(s)
    worst = min(x.north_m for x in traj)
    assert -5.0 * P.wind_estimate_tau_s * 1.5 < worst < -0.5 * 5.0 * P.wind_estimate_tau_s
    assert math.hypot(traj[-1].east_m, traj[-1].north_m) < 0.2    # back over its hold point
    assert (traj[-1].wind_est_e_mps, traj[-1].wind_est_n_mps) == pytest.approx((0.0, -5.0), abs=1e-3)


def test_wind_does_nothing_on_the_ground() -> None:
    s = vh.initial_state(P, HOME)
    for _ in range(50):
        s = vh.step(s, P, DT, Wind(20.0, 90.0))
    assert (s.east_m, s.north_m, s.ve_mps, s.vn_mps) == (0.0, 0.0, 0.0, 0.0)


# ------------------------------------------------------------------------------------------- over MAVLink
@pytest.mark.integration
def test_wind_cov_reports_configured_wind_and_set_wind_changes_it(
        sim_link: Callable[..., tuple[MavlinkVehicleServer, Peer]]) -> None:
    server, peer = sim_link(wind=Wind(7.0, 90.0, gust_mps=2.0))    # from the east: the air moves west
    msg = peer.first("WIND_COV", timeout_s=3.0)
    assert msg.wind_y < -4.9 and abs(msg.wind_x) < 1e-4            # NED: x north, y east
    assert msg.var_horiz == pytest.approx(2.0, rel=1e-6)           # gust variance a^2 / 2
    server.set_wind(3.0, 180.0)                                    # from the south: moves north
    msg = peer.first("WIND_COV", timeout_s=3.0, cond=lambda m: m.wind_x > 0)
    assert msg.wind_x == pytest.approx(3.0, abs=1e-5) and abs(msg.wind_y) < 1e-5 and msg.var_horiz == 0.0
    assert server.wind == Wind(3.0, 180.0)
    assert msg.get_srcSystem() == 5 and msg.get_msgId() == mav2.MAVLINK_MSG_ID_WIND_COV
