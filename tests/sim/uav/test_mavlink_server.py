"""The simulator's MAVLink endpoint seen by a raw pymavlink peer: wire format, rates, params, mission."""

from __future__ import annotations

import struct
from collections.abc import Callable

import pytest
from pymavlink.dialects.v20 import common as mav2

from sim.uav import MavlinkVehicleServer
from tests.sim.uav.conftest import Peer

pytestmark = pytest.mark.integration


@pytest.fixture
def link(sim_link: Callable[..., tuple[MavlinkVehicleServer, Peer]]) -> tuple[MavlinkVehicleServer, Peer]:
    return sim_link(system_id=5)


def test_mavlink2_heartbeat_identity_and_rates(link: tuple[MavlinkVehicleServer, Peer]) -> None:
    _, peer = link
    msgs = peer.collect(2.0)
    assert all(d[0] == 0xFD for d in peer.raw)  # MAVLink 2 magic on every datagram
    hbs = [m for m in msgs if m.get_type() == "HEARTBEAT"]
    pos = [m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]
    assert 1 <= len(hbs) <= 3 and 15 <= len(pos) <= 25     # 1 Hz and 10 Hz over 2 s
    hb = hbs[0]
    assert (hb.type, hb.autopilot, hb.get_srcSystem(), hb.get_srcComponent()) == (
        mav2.MAV_TYPE_QUADROTOR, mav2.MAV_AUTOPILOT_PX4, 5, 1)
    assert hb.base_mode & mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED
    assert {m.get_type() for m in msgs} >= {"SYS_STATUS", "BATTERY_STATUS", "ATTITUDE", "GPS_RAW_INT",
                                           "EXTENDED_SYS_STATE", "HOME_POSITION", "VFR_HUD"}
    gps = next(m for m in msgs if m.get_type() == "GPS_RAW_INT")
    assert gps.fix_type == mav2.GPS_FIX_TYPE_3D_FIX
    landed = next(m for m in msgs if m.get_type() == "EXTENDED_SYS_STATE")
    assert landed.landed_state == mav2.MAV_LANDED_STATE_ON_GROUND


Link = tuple[MavlinkVehicleServer, Peer]


def test_set_message_interval_changes_rate_and_request_message(link: Link) -> None:
    _, peer = link
    peer.mav.command_long_send(5, 1, mav2.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                               mav2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 500_000, 0, 0, 0, 0, 0)
    ack = peer.first("COMMAND_ACK")
    assert ack.result == mav2.MAV_RESULT_ACCEPTED and ack.target_system == 250
    n = len(peer.collect(2.0, {"GLOBAL_POSITION_INT"}))
    assert 3 <= n <= 5                                           # 2 Hz now
    peer.mav.command_long_send(5, 1, mav2.MAV_CMD_REQUEST_MESSAGE, 0,
                               mav2.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    ver = peer.first("AUTOPILOT_VERSION")
    assert ver.capabilities & mav2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert ver.capabilities & mav2.MAV_PROTOCOL_CAPABILITY_MISSION_INT


def test_param_list_set_and_bytewise_integers(link: tuple[MavlinkVehicleServer, Peer]) -> None:
    server, peer = link
    peer.mav.param_request_list_send(5, 1)
    values = peer.collect(1.0, {"PARAM_VALUE"})
    assert values and len(values) == values[0].param_count
    assert sorted(v.param_index for v in values) == list(range(values[0].param_count))
    by_name = {v.param_id: v for v in values}
    sys_id = by_name["MAV_SYS_ID"]
    assert sys_id.param_type == mav2.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", sys_id.param_value))[0] == 5   # PX4 bytewise encoding
    peer.mav.param_set_send(5, 1, b"RTL_RETURN_ALT", 45.0, mav2.MAV_PARAM_TYPE_REAL32)
    echo = peer.first("PARAM_VALUE")
    assert echo.param_id == "RTL_RETURN_ALT" and echo.param_value == pytest.approx(45.0)
    assert server.params.rtl_return_alt_m == pytest.approx(45.0)


def test_stalled_mission_upload_is_cancelled_and_count_zero_clears(link: Link) -> None:
    server, peer = link
    peer.mav.mission_count_send(5, 1, 3, 0)
    requests = peer.collect(3.5, {"MISSION_REQUEST_INT", "MISSION_ACK"})
    reqs = [m for m in requests if m.get_type() == "MISSION_REQUEST_INT"]
    acks = [m for m in requests if m.get_type() == "MISSION_ACK"]
    assert len(reqs) >= 3 and all(r.seq == 0 for r in reqs)              # retransmitted, never advanced
    assert acks and acks[-1].type == mav2.MAV_MISSION_OPERATION_CANCELLED
    assert server.mission() == ()
    peer.mav.mission_count_send(5, 1, 0, 0)
    assert peer.first("MISSION_ACK").type == mav2.MAV_MISSION_ACCEPTED
    peer.mav.mission_request_list_send(5, 1, 0)
    assert peer.first("MISSION_COUNT").count == 0


def test_answers_whoever_talks_back(link: tuple[MavlinkVehicleServer, Peer]) -> None:
    server, _ = link
    other = Peer()
    try:
        other.addr = ("127.0.0.1", server.local_port)
        other.mav.heartbeat_send(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert other.first("HEARTBEAT").get_srcSystem() == 5
        assert server.peer == ("127.0.0.1", other.port)
    finally:
        other.sock.close()


def test_a_mission_above_the_storage_capacity_is_refused_no_space(
        sim_link: Callable[..., tuple[MavlinkVehicleServer, Peer]]) -> None:
    server, peer = sim_link(system_id=5, max_mission_items=3)
    items = [(mav2.MAV_CMD_NAV_WAYPOINT, 45.0628 + 1e-4 * i, 7.6624, 20.0) for i in range(4)]
    peer.mav.mission_count_send(5, 1, len(items), 0)
    got = peer.collect(1.0, {"MISSION_REQUEST_INT", "MISSION_ACK", "STATUSTEXT"})
    assert not [m for m in got if m.get_type() == "MISSION_REQUEST_INT"]  # no item asked for
    acks = [m for m in got if m.get_type() == "MISSION_ACK"]
    assert [a.type for a in acks] == [mav2.MAV_MISSION_NO_SPACE]
    assert any("storage holds 3" in m.text for m in got if m.get_type() == "STATUSTEXT")
    assert server.mission() == ()
    # at the capacity it is taken
    assert peer.upload_mission(items[:3]) == mav2.MAV_MISSION_ACCEPTED
    assert len(server.mission()) == 3
    # an over-capacity upload leaves the stored mission as it was
    assert peer.upload_mission(items) == mav2.MAV_MISSION_NO_SPACE
    assert len(server.mission()) == 3


def test_mission_capacity_is_unlimited_by_default_and_never_negative(
        link: tuple[MavlinkVehicleServer, Peer]) -> None:
    from sim.uav.mavlink_server import SimConfig

    server, peer = link
    assert server.config.max_mission_items is None
    items = [(mav2.MAV_CMD_NAV_WAYPOINT, 45.0628 + 1e-5 * i, 7.6624, 20.0) for i in range(60)]
    assert peer.upload_mission(items) == mav2.MAV_MISSION_ACCEPTED
    with pytest.raises(ValueError, match="max_mission_items"):
        SimConfig(max_mission_items=-1)
