"""A mission replaced in flight over MAVLink: HOLD on upload (PX4), then DO_SET_MISSION_CURRENT k and
MISSION_START k resume at item k without descending, even when k is a TAKEOFF item below the vehicle."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mav2

from sim.uav import MavlinkVehicleServer
from sim.uav import vehicle as vh
from sim.uav.mavlink_server import px4_custom_mode_of
from tests.sim.uav.conftest import Peer

P = vh.MulticopterParams()
HOME = vh.LocalFrame(45.0628, 7.6624, 240.0)
TAKEOFF, WAYPOINT = mav2.MAV_CMD_NAV_TAKEOFF, mav2.MAV_CMD_NAV_WAYPOINT


def at(frame: vh.LocalFrame, east_m: float, north_m: float) -> tuple[float, float]:
    lat, lon, _ = frame.to_geodetic(east_m, north_m, 0.0)
    return lat, lon


@pytest.mark.integration
def test_upload_while_flying_then_set_current_and_start_resume_without_descending(
        sim_link: Callable[..., tuple[MavlinkVehicleServer, Peer]]) -> None:
    server, peer = sim_link(speedup=4.0)
    frame = server.state().frame
    rel_alt_m: list[float] = []
    reached: list[int] = []

    def watch(m: Any) -> None:
        if m.get_type() == "GLOBAL_POSITION_INT":
            rel_alt_m.append(m.relative_alt / 1000.0)
        elif m.get_type() == "MISSION_ITEM_REACHED":
            reached.append(m.seq)

    peer.on_message = watch
    first = [(TAKEOFF, *at(frame, 0, 0), 20.0), (WAYPOINT, *at(frame, 0, 80), 20.0),
             (WAYPOINT, *at(frame, 80, 80), 20.0)]
    assert peer.upload_mission(first) == mav2.MAV_MISSION_ACCEPTED
    assert peer.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0].result == mav2.MAV_RESULT_ACCEPTED
    assert peer.command(mav2.MAV_CMD_MISSION_START, 0)[0].result == mav2.MAV_RESULT_ACCEPTED
    peer.first("GLOBAL_POSITION_INT", timeout_s=15.0, cond=lambda m: m.lat >= at(frame, 0, 30)[0] * 1e7)
    assert 0 in reached and 1 not in reached                       # half way along the first leg
    cruise_alt_m = rel_alt_m[-1]
    assert cruise_alt_m == pytest.approx(20.0, abs=0.5)

    # the new mission starts with a TAKEOFF to 10 m: resuming at it must not bring the vehicle down
    second = [(TAKEOFF, *at(frame, 0, 0), 10.0), (WAYPOINT, *at(frame, -60, 60), 20.0),
              (WAYPOINT, *at(frame, -60, 0), 20.0)]
    assert peer.upload_mission(second) == mav2.MAV_MISSION_ACCEPTED
    hold = px4_custom_mode_of(vh.FlightMode.HOLD)
    peer.first("HEARTBEAT", cond=lambda m: m.custom_mode == hold)  # PX4: a new upload pauses in HOLD
    replaced_at = len(rel_alt_m)
    reached.clear()
    k = 0
    assert peer.command(mav2.MAV_CMD_DO_SET_MISSION_CURRENT, k)[0].result == mav2.MAV_RESULT_ACCEPTED
    assert peer.first("MISSION_CURRENT").seq == k
    assert peer.command(mav2.MAV_CMD_MISSION_START, k)[0].result == mav2.MAV_RESULT_ACCEPTED
    peer.first("HEARTBEAT", cond=lambda m: m.custom_mode == px4_custom_mode_of(vh.FlightMode.MISSION))
    peer.first("MISSION_ITEM_REACHED", timeout_s=15.0, cond=lambda m: m.seq == 1)
    assert reached[:2] == [0, 1]                                   # the TAKEOFF at once, then item 1
    s = server.state()
    assert s.mission_current == 2 and s.mode == vh.FlightMode.MISSION
    after = rel_alt_m[replaced_at:]
    assert len(after) > 20
    assert min(after) > cruise_alt_m - 2.0                         # never dropped more than 2 m
    assert min(rel_alt_m[rel_alt_m.index(cruise_alt_m):]) > cruise_alt_m - 2.0


def test_takeoff_item_below_an_airborne_vehicle_is_reached_at_once_above_it_climbs() -> None:
    s, _ = vh.arm(vh.initial_state(P, HOME), P)
    s, _ = vh.takeoff(s, P, 20.0)
    for _ in range(150):
        s = vh.step(s, P, 0.1)
    lat, lon = at(HOME, 0, 0)
    for alt_m, climbs in ((10.0, False), (20.0, False), (35.0, True)):
        item = vh.MissionItem(0, vh.CMD_NAV_TAKEOFF, lat_deg=lat, lon_deg=lon, alt_m=alt_m)
        t, _ = vh.start_mission(vh.set_mission(s, (item,)), P, 0)
        t = vh.step(t, P, 0.1)
        assert (t.mission_reached_seq == 0) is not climbs
        for _ in range(150):
            t = vh.step(t, P, 0.1)
        assert t.up_m == pytest.approx(max(alt_m, 20.0), abs=P.altitude_acceptance_m)
