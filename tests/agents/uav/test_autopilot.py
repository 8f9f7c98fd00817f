"""Autopilot client against the MAVLink simulator over UDP, and against scripted fake peers."""

from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav2

from agents.uav.autopilot import (
    Autopilot,
    VehicleState,
    heartbeat_is_from_autopilot,
    mode_name_from_heartbeat,
)
from agents.uav.exceptions import AutopilotTimeout, CommandRejected, CommandTimeout, NotConnected
from sim.uav import MavlinkVehicleServer, SimConfig

pytestmark = pytest.mark.integration


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for(pred: Callable[[], bool], timeout_s: float, period_s: float = 0.05) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(period_s)
    return pred()


@pytest.fixture
def sim_and_client() -> Iterator[tuple[MavlinkVehicleServer, Autopilot]]:
    port = free_udp_port()
    server = MavlinkVehicleServer(SimConfig(target_port=port, speedup=4.0, system_id=7))
    server.start()
    ap = Autopilot(f"udpin:127.0.0.1:{port}", heartbeat_timeout_s=1.5)
    try:
        ap.connect(timeout_s=5.0)
        yield server, ap
    finally:
        ap.close()
        server.stop()


class FakePeer:
    """A scripted MAVLink peer on its own socket that sends to the client's udpin port."""

    def __init__(self, port: int, *, hb_type: int, autopilot: int, on_msg: Callable[[FakePeer, Any], None]
                 | None = None, sysid: int = 1) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.dest = ("127.0.0.1", port)
        self.mav = mav2.MAVLink(self, srcSystem=sysid, srcComponent=1)
        self.hb = (hb_type, autopilot)
        self.on_msg = on_msg
        self.received: list[Any] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def write(self, buf: bytes) -> None:
        self.sock.sendto(buf, self.dest)

    def _run(self) -> None:
        next_hb = 0.0
        while not self.stop.is_set():
            if time.monotonic() >= next_hb:
                self.mav.heartbeat_send(self.hb[0], self.hb[1], mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                        (4 << 16) | (3 << 24), mav2.MAV_STATE_STANDBY)
                next_hb = time.monotonic() + 0.2
            try:
                data, _ = self.sock.recvfrom(4096)
            except OSError:
                continue
            for msg in self.mav.parse_buffer(data) or []:
                self.received.append(msg)
                if self.on_msg is not None:
                    self.on_msg(self, msg)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=2.0)
        self.sock.close()


# ------------------------------------------------------------------------------------------- pure helpers
@pytest.mark.parametrize(("main", "sub"), [(4, 3), (4, 2), (4, 4), (4, 5), (4, 6), (1, 0), (3, 0), (6, 0)])
def test_px4_mode_names_agree_with_pymavlink(main: int, sub: int) -> None:
    hb = mav2.MAVLink_heartbeat_message(mav2.MAV_TYPE_QUADROTOR, mav2.MAV_AUTOPILOT_PX4,
                                        mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main << 16 | sub << 24, 3, 3)
    ours = mode_name_from_heartbeat(hb)
    theirs = mavutil.interpret_px4_mode(hb.base_mode, hb.custom_mode)
    assert ours == {"LOITER": "HOLD"}.get(theirs, theirs)


def test_only_autopilot_heartbeats_count() -> None:
    def hb(t: int, a: int) -> Any:
        return mav2.MAVLink_heartbeat_message(t, a, 0, 0, 0, 3)

    assert heartbeat_is_from_autopilot(hb(mav2.MAV_TYPE_QUADROTOR, mav2.MAV_AUTOPILOT_PX4))
    assert heartbeat_is_from_autopilot(hb(mav2.MAV_TYPE_FIXED_WING, mav2.MAV_AUTOPILOT_ARDUPILOTMEGA))
    assert not heartbeat_is_from_autopilot(hb(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID))
    assert not heartbeat_is_from_autopilot(hb(mav2.MAV_TYPE_GIMBAL, mav2.MAV_AUTOPILOT_PX4))
    assert not heartbeat_is_from_autopilot(hb(mav2.MAV_TYPE_QUADROTOR, mav2.MAV_AUTOPILOT_INVALID))


def test_state_before_connect_raises_not_connected() -> None:
    ap = Autopilot(f"udpin:127.0.0.1:{free_udp_port()}")
    with pytest.raises(NotConnected):
        ap.state()
    with pytest.raises(NotConnected):
        ap.arm()
    assert not ap.link_ok


# ------------------------------------------------------------------------------------------- against the sim
def test_heartbeat_and_telemetry(sim_and_client: tuple[MavlinkVehicleServer, Autopilot]) -> None:
    server, ap = sim_and_client
    seen: list[VehicleState] = []
    ap.on_state(seen.append)
    assert wait_for(lambda: len(seen) > 20, 3.0)
    st = ap.state()
    assert ap.link_ok and st.last_heartbeat_age_s < 1.5
    assert st.system_id == 7 and st.autopilot == "px4" and st.mode == "HOLD"
    assert not st.armed and st.landed
    home = server.config
    assert st.lat_deg == pytest.approx(home.home_lat_deg, abs=1e-7)
    assert st.lon_deg == pytest.approx(home.home_lon_deg, abs=1e-7)
    assert st.alt_amsl_m == pytest.approx(home.home_alt_m, abs=0.01)
    assert st.battery_pct == pytest.approx(100.0) and st.battery_v == pytest.approx(16.8, abs=0.01)


def test_arm_takeoff_hold_land_autodisarm(sim_and_client: tuple[MavlinkVehicleServer, Autopilot]) -> None:
    server, ap = sim_and_client
    ap.arm()
    assert wait_for(lambda: ap.state().armed, 2.0)
    ap.takeoff(30.0)
    assert wait_for(lambda: ap.state().mode == "TAKEOFF", 2.0)
    alts: list[float] = []
    ap.on_state(lambda s: alts.append(s.alt_rel_m))
    assert wait_for(lambda: ap.state().mode == "HOLD" and ap.state().alt_rel_m > 29.0, 15.0)
    time.sleep(1.0)  # holds
    st = ap.state()
    assert st.alt_rel_m == pytest.approx(30.0, abs=0.5) and not st.landed
    assert max(alts) < 30.5
    assert st.alt_amsl_m - st.alt_rel_m == pytest.approx(server.config.home_alt_m, abs=0.01)
    assert st.battery_pct < 100.0 or st.battery_v < 16.8  # draining in flight
    ap.land()
    assert wait_for(lambda: ap.state().mode == "LAND", 2.0)
    assert wait_for(lambda: not ap.state().armed, 25.0)
    st = ap.state()
    assert st.alt_rel_m == pytest.approx(0.0, abs=0.01) and st.landed
    assert abs(st.vd_mps) < 0.05


def test_takeoff_while_disarmed_is_denied(sim_and_client: tuple[MavlinkVehicleServer, Autopilot]) -> None:
    _, ap = sim_and_client
    with pytest.raises(CommandRejected) as err:
        ap.takeoff(30.0)
    assert err.value.result_name == "MAV_RESULT_DENIED"
    assert err.value.command == mav2.MAV_CMD_NAV_TAKEOFF


def test_unknown_command_is_unsupported(sim_and_client: tuple[MavlinkVehicleServer, Autopilot]) -> None:
    _, ap = sim_and_client
    assert ap.command_long(31999, [1.0]) == mav2.MAV_RESULT_UNSUPPORTED
    with pytest.raises(CommandRejected, match="UNSUPPORTED"):
        ap.command_long(31999, [1.0], check=True)


def test_hold_and_rtl_switch_px4_modes(sim_and_client: tuple[MavlinkVehicleServer, Autopilot]) -> None:
    server, ap = sim_and_client
    ap.arm()
    ap.takeoff(10.0)
    assert wait_for(lambda: ap.state().alt_rel_m > 5.0, 10.0)
    ap.hold()
    assert wait_for(lambda: ap.state().mode == "HOLD", 2.0)
    ap.return_to_launch()
    assert wait_for(lambda: ap.state().mode == "RTL", 2.0)
    assert server.state().mode.name == "RTL"


def test_link_lost_when_sim_killed(sim_and_client: tuple[MavlinkVehicleServer, Autopilot]) -> None:
    server, ap = sim_and_client
    assert wait_for(lambda: ap.link_ok, 2.0)
    server.stop()
    t0 = time.monotonic()
    assert wait_for(lambda: not ap.link_ok, ap.heartbeat_timeout_s + 1.0, period_s=0.02)
    # the last heartbeat left the sim before the kill; allow 0.5 s of reader lag on a loaded machine
    assert time.monotonic() - t0 <= ap.heartbeat_timeout_s + 0.5
    assert ap.state().last_heartbeat_age_s >= ap.heartbeat_timeout_s


# ------------------------------------------------------------------------------------------- fake peers
def test_silent_peer_gives_command_timeout_after_retransmissions() -> None:
    port = free_udp_port()
    ap = Autopilot(f"udpin:127.0.0.1:{port}")
    peer = FakePeer(port, hb_type=mav2.MAV_TYPE_QUADROTOR, autopilot=mav2.MAV_AUTOPILOT_PX4)
    try:
        ap.connect(timeout_s=3.0)
        t0 = time.monotonic()
        with pytest.raises(CommandTimeout) as err:
            ap.arm(timeout_s=0.9)
        assert 0.85 <= time.monotonic() - t0 < 1.5
        assert err.value.command == mav2.MAV_CMD_COMPONENT_ARM_DISARM
        time.sleep(0.1)
        sent = [m for m in peer.received
                if m.get_type() == "COMMAND_LONG" and m.command == mav2.MAV_CMD_COMPONENT_ARM_DISARM]
        assert [m.confirmation for m in sent] == [0, 1, 2]
        assert all(m.target_system == 1 and m.target_component == 1 for m in sent)
    finally:
        ap.close()
        peer.close()


def test_retransmission_is_answered() -> None:
    """A peer that drops the first COMMAND_LONG and acks the retransmission."""

    def answer_second(peer: FakePeer, msg: Any) -> None:
        if msg.get_type() == "COMMAND_LONG" and msg.confirmation >= 1:
            peer.mav.command_ack_send(msg.command, mav2.MAV_RESULT_ACCEPTED, 0, 0, 245,
                                      msg.get_srcComponent())

    port = free_udp_port()
    ap = Autopilot(f"udpin:127.0.0.1:{port}")
    peer = FakePeer(port, hb_type=mav2.MAV_TYPE_QUADROTOR, autopilot=mav2.MAV_AUTOPILOT_PX4,
                    on_msg=answer_second)
    try:
        ap.connect(timeout_s=3.0)
        result = ap.command_long(mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH, [], timeout_s=1.5)
        assert result == mav2.MAV_RESULT_ACCEPTED
    finally:
        ap.close()
        peer.close()


def test_gcs_heartbeats_do_not_connect() -> None:
    port = free_udp_port()
    peer = FakePeer(port, hb_type=mav2.MAV_TYPE_GCS, autopilot=mav2.MAV_AUTOPILOT_INVALID, sysid=255)
    ap = Autopilot(f"udpin:127.0.0.1:{port}")
    try:
        t0 = time.monotonic()
        with pytest.raises(AutopilotTimeout):
            ap.connect(timeout_s=1.0)
        assert time.monotonic() - t0 == pytest.approx(1.0, abs=0.3)
        assert not ap.link_ok
    finally:
        ap.close()
        peer.close()


def test_close_joins_reader_and_is_idempotent(sim_and_client: tuple[MavlinkVehicleServer, Autopilot]) -> None:
    _, ap = sim_and_client
    ap.close()
    ap.close()
    assert not any(t.name.startswith("autopilot-reader") and t.is_alive() for t in threading.enumerate())
    with pytest.raises(NotConnected):
        ap.state()
    assert math.isfinite(ap.heartbeat_timeout_s)
