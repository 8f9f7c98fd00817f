"""The mission protocol of the UAS agent: the client (``agents.uav.mission`` through ``Autopilot``)
against the MAVLink simulator over UDP (round trips, retries through a lossy UDP relay, flights,
a new mission while flying), against scripted fake peers (rejection, silence, fallbacks, ArduPilot's
home item), cross-checked with MAVSDK, and the agent's mission commands (validation, errors, events).
"""

from __future__ import annotations

import importlib.util
import json
import math
import select
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mav2

from agents.common import AgentLinkConfig
from agents.uav.agent import UavAgent, mission_upload_timeout_s
from agents.uav.autopilot import Autopilot, MissionEvent, MissionItem, VehicleState
from agents.uav.contingency import ContingencyAction, ContingencyPolicy
from agents.uav.exceptions import CommandRejected, MissionRejected, MissionTimeout, NotConnected
from agents.uav.mission import first_mismatch
from protocol import CommandRequest, CommandResult, Event, MissionItemSpec, UavTelemetry, decode, encode
from sim.uav import MavlinkVehicleServer, SimConfig
from sim.uav import vehicle as vh
from tests.agents.uav.test_autopilot import FakePeer, free_udp_port, wait_for

pytestmark = pytest.mark.timeout(60)

HOME = SimConfig()
FRAME = vh.LocalFrame(HOME.home_lat_deg, HOME.home_lon_deg, HOME.home_alt_m)
NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF, DO_CHANGE_SPEED = 16, 21, 22, 178


def at(east_m: float, north_m: float) -> tuple[float, float]:
    """WGS84 (lat, lon) of a point ``east_m`` / ``north_m`` from the sim's home (ENU)."""
    lat, lon, _ = FRAME.to_geodetic(east_m, north_m, 0.0)
    return lat, lon


def wp(command: int, east_m: float, north_m: float, alt_m: float, **kw: Any) -> MissionItem:
    lat, lon = at(east_m, north_m)
    return MissionItem(command=command, lat_deg=lat, lon_deg=lon, alt_m=alt_m, **kw)


def survey() -> list[MissionItem]:
    """Takeoff to 20 m, two waypoints 60 m apart, land at the second (the issue's mission)."""
    return [wp(NAV_TAKEOFF, 0, 0, 20.0), wp(NAV_WAYPOINT, 0, 30, 20.0), wp(NAV_WAYPOINT, 60, 30, 20.0),
            wp(NAV_LAND, 60, 30, 0.0)]


def assert_same_items(sent: Sequence[MissionItem], got: Sequence[MissionItem]) -> None:
    assert len(got) == len(sent)
    for i, (a, b) in enumerate(zip(sent, got, strict=True)):
        assert b.command == a.command and b.frame == a.frame and b.autocontinue == a.autocontinue, i
        assert b.lat_deg == pytest.approx(a.lat_deg, abs=1e-7), i
        assert b.lon_deg == pytest.approx(a.lon_deg, abs=1e-7), i
        assert b.alt_m == pytest.approx(a.alt_m, abs=1e-4), i
        for name in ("param1", "param2", "param3", "param4"):
            x, y = getattr(a, name), getattr(b, name)
            assert (math.isnan(x) and math.isnan(y)) or y == pytest.approx(x, abs=1e-5), (i, name)
        assert a.same_on_wire(b), i
    assert first_mismatch(sent, got) is None


# --------------------------------------------------------------------------------------- a lossy UDP relay
class UdpRelay:
    """Forwards MAVLink datagrams between the simulator and the client, dropping the ones ``drop`` picks.

    The simulator sends to :attr:`sim_side_port`; the relay forwards to the client's ``udpin`` port from
    a second socket, and what the client answers there goes back to the simulator. Each pymavlink
    message is one datagram, so a drop loses exactly one message. ``log`` keeps (direction, type, seq).
    """

    def __init__(self, client_port: int) -> None:
        self.sim_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sim_side.bind(("127.0.0.1", 0))
        self.client_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.client_side.bind(("127.0.0.1", 0))
        self.client_addr = ("127.0.0.1", client_port)
        self.sim_addr: tuple[str, int] | None = None
        self.drops: list[Callable[[str, Any], bool]] = []
        self.dropped: list[tuple[str, str, int]] = []
        self.log: list[tuple[str, str, int]] = []
        self._parsers = {"to_client": mav2.MAVLink(None), "to_sim": mav2.MAVLink(None)}
        for p in self._parsers.values():
            p.robust_parsing = True
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @property
    def sim_side_port(self) -> int:
        return int(self.sim_side.getsockname()[1])

    def drop_once(self, direction: str, mtype: str, seq: int) -> None:
        """Drop the first ``mtype`` message with ``seq`` travelling ``direction`` ("to_sim" / "to_client")."""
        done = threading.Event()

        def pick(d: str, msg: Any) -> bool:
            if done.is_set() or d != direction or msg.get_type() != mtype or getattr(msg, "seq", None) != seq:
                return False
            done.set()
            return True

        self.drops.append(pick)

    def _forward(self, direction: str, data: bytes) -> None:
        msgs = self._parsers[direction].parse_buffer(data) or []
        for msg in msgs:
            entry = (direction, msg.get_type(), int(getattr(msg, "seq", -1)))
            if any(d(direction, msg) for d in self.drops):
                self.dropped.append(entry)
                return
            if msg.get_type().startswith("MISSION_") and msg.get_type() != "MISSION_CURRENT":
                self.log.append(entry)
        if direction == "to_client":
            self.client_side.sendto(data, self.client_addr)
        elif self.sim_addr is not None:
            self.sim_side.sendto(data, self.sim_addr)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                readable, _, _ = select.select([self.sim_side, self.client_side], [], [], 0.05)
            except (OSError, ValueError):
                return
            for sock in readable:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                if sock is self.sim_side:
                    self.sim_addr = addr
                    self._forward("to_client", data)
                else:
                    self._forward("to_sim", data)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.sim_side.close()
        self.client_side.close()


# --------------------------------------------------------------------------------------- fixtures
@pytest.fixture
def sim_and_client() -> Iterator[tuple[MavlinkVehicleServer, Autopilot]]:
    port = free_udp_port()
    server = MavlinkVehicleServer(SimConfig(target_port=port, speedup=5.0, system_id=4))
    server.start()
    ap = Autopilot(f"udpin:127.0.0.1:{port}", heartbeat_timeout_s=1.5)
    try:
        ap.connect(timeout_s=5.0)
        yield server, ap
    finally:
        ap.close()
        server.stop()


@pytest.fixture
def relayed() -> Iterator[tuple[MavlinkVehicleServer, Autopilot, UdpRelay]]:
    client_port = free_udp_port()
    relay = UdpRelay(client_port)
    server = MavlinkVehicleServer(SimConfig(target_port=relay.sim_side_port, speedup=5.0, system_id=4))
    relay.sim_addr = ("127.0.0.1", server.local_port)
    server.start()
    ap = Autopilot(f"udpin:127.0.0.1:{client_port}", heartbeat_timeout_s=1.5, mission_retry_interval_s=0.3)
    try:
        ap.connect(timeout_s=5.0)
        yield server, ap, relay
    finally:
        ap.close()
        server.stop()
        relay.close()


def agent_for(ap: Any) -> tuple[UavAgent, list[Event]]:
    """A UAS agent whose link is never started; the events it publishes are collected."""
    agent = UavAgent("uav-t", ap, AgentLinkConfig(kind="uav", agent_id="uav-t"),
                     ContingencyPolicy(ContingencyAction.HOLD, timeout_s=30.0))
    events: list[Event] = []
    agent.link.publish_event = events.append  # type: ignore[method-assign]
    return agent, events


def command(name: str, timeout_s: float = 30.0, **params: Any) -> CommandRequest:
    return CommandRequest(name=name, params=params, issued_unix_s=time.time(), timeout_s=timeout_s)


def spec_of(item: MissionItem) -> dict[str, Any]:
    return MissionItemSpec(command=item.command, frame=item.frame, lat_deg=item.lat_deg, lon_deg=item.lon_deg,
                           alt_m=item.alt_m, param1=item.param1, param2=item.param2, param3=item.param3,
                           param4=None if math.isnan(item.param4) else item.param4,
                           autocontinue=item.autocontinue).model_dump()


# --------------------------------------------------------------------------------------- against the sim
@pytest.mark.integration
def test_upload_download_round_trip_item_by_item(
        sim_and_client: tuple[MavlinkVehicleServer, Autopilot]) -> None:
    server, ap = sim_and_client
    items = [*survey()[:2],
             MissionItem(command=DO_CHANGE_SPEED, frame=mav2.MAV_FRAME_MISSION, param1=1.0, param2=7.5,
                         param3=-1.0),
             wp(NAV_WAYPOINT, -12.5, 80.25, 35.5, param1=2.0, param2=1.5, param4=90.0, autocontinue=False),
             MissionItem(command=NAV_WAYPOINT, frame=mav2.MAV_FRAME_GLOBAL_INT, lat_deg=45.0630001,
                         lon_deg=7.6625001, alt_m=262.25)]
    ap.upload_mission(items, timeout_s=5.0)
    assert len(server.mission()) == len(items)  # the sim stored them
    got = ap.download_mission(timeout_s=5.0)
    assert_same_items(items, got)
    assert wait_for(lambda: ap.state().mission_count == len(items), 3.0)
    assert ap.state().mission_state == "NOT_STARTED" and ap.state().mission_seq == 0
    ap.clear_mission()
    assert ap.download_mission(timeout_s=3.0) == []
    assert wait_for(lambda: ap.state().mission_count == 0 and ap.state().mission_state == "NO_MISSION", 3.0)


@pytest.mark.integration
def test_unsupported_mission_type_is_rejected_with_its_name(
        sim_and_client: tuple[MavlinkVehicleServer, Autopilot]) -> None:
    """The sim stores mission / fence / rally only: another MAV_MISSION_TYPE gets MAV_MISSION_UNSUPPORTED."""
    _, ap = sim_and_client
    with pytest.raises(MissionRejected) as err:
        ap.upload_mission(survey(), timeout_s=3.0, mission_type=3)
    assert err.value.result_name == "MAV_MISSION_UNSUPPORTED" and err.value.operation == "upload"
    assert "MAV_MISSION_UNSUPPORTED" in str(err.value)
    with pytest.raises(MissionRejected, match="MAV_MISSION_UNSUPPORTED"):
        ap.download_mission(timeout_s=3.0, mission_type=3)


@pytest.mark.integration
def test_lost_item_answer_is_requested_again(
        relayed: tuple[MavlinkVehicleServer, Autopilot, UdpRelay]) -> None:
    """Upload: our MISSION_ITEM_INT 2 is lost on the way; the item is sent again and the upload completes."""
    server, ap, relay = relayed
    relay.drop_once("to_sim", "MISSION_ITEM_INT", 2)
    items = survey()
    ap.upload_mission(items, timeout_s=8.0)
    assert relay.dropped == [("to_sim", "MISSION_ITEM_INT", 2)]
    sent_2 = [e for e in relay.log if e == ("to_sim", "MISSION_ITEM_INT", 2)]
    assert sent_2  # sent again, and that copy got through (the lost one is in ``dropped``)
    assert [it.command for it in server.mission()] == [it.command for it in items]
    assert_same_items(items, ap.download_mission(timeout_s=5.0))


@pytest.mark.integration
def test_download_rerequests_a_lost_item(relayed: tuple[MavlinkVehicleServer, Autopilot, UdpRelay]) -> None:
    """Download: the sim's MISSION_ITEM_INT 1 is lost; the client re-sends MISSION_REQUEST_INT 1 itself."""
    _, ap, relay = relayed
    items = survey()
    ap.upload_mission(items, timeout_s=5.0)
    relay.log.clear()
    relay.drop_once("to_client", "MISSION_ITEM_INT", 1)
    t0 = time.monotonic()
    got = ap.download_mission(timeout_s=5.0)
    assert time.monotonic() - t0 >= 0.25  # one retry interval (0.3 s) was waited
    assert relay.dropped == [("to_client", "MISSION_ITEM_INT", 1)]
    requests_1 = [e for e in relay.log if e == ("to_sim", "MISSION_REQUEST_INT", 1)]
    assert len(requests_1) == 2
    assert wait_for(lambda: ("to_sim", "MISSION_ACK", -1) in relay.log, 1.0)  # the download is closed
    assert_same_items(items, got)


@pytest.mark.integration
def test_lost_mission_count_is_sent_again(relayed: tuple[MavlinkVehicleServer, Autopilot, UdpRelay]) -> None:
    server, ap, relay = relayed

    done = threading.Event()

    def first_count(d: str, msg: Any) -> bool:
        if d == "to_sim" and msg.get_type() == "MISSION_COUNT" and not done.is_set():
            done.set()
            return True
        return False

    relay.drops.append(first_count)
    ap.upload_mission(survey(), timeout_s=5.0)
    assert done.is_set()
    assert [e[1] for e in relay.log if e[0] == "to_sim"].count("MISSION_COUNT") == 1
    assert len(server.mission()) == 4


@pytest.mark.integration
def test_agent_flies_the_mission_and_reports_items_in_order(
        sim_and_client: tuple[MavlinkVehicleServer, Autopilot]) -> None:
    server, ap = sim_and_client
    agent, events = agent_for(ap)
    items = survey()
    up = agent.handle_command(command("mission_upload", items=[spec_of(it) for it in items]))
    assert up.result == CommandResult.ACCEPTED, up.message
    assert up.data == {"count": 4, "verified": True}
    assert not ap.state().armed
    start = agent.handle_command(command("mission_start"))
    assert start.result == CommandResult.ACCEPTED, start.message
    assert wait_for(lambda: ap.state().armed and ap.state().mode == "MISSION", 2.0)  # armed by start
    max_alt: list[float] = [0.0]
    ap.on_state(lambda s: max_alt.__setitem__(0, max(max_alt[0], s.alt_rel_m)))
    assert wait_for(lambda: ap.state().last_item_reached == 3, 40.0), ap.state()
    reached = [e.data["seq"] for e in events if e.name == "mission.item_reached"]
    assert reached == [0, 1, 2, 3]
    currents = [(e.data["seq"], e.data["total"], e.data["state"])
                for e in events if e.name == "mission.current"]
    assert (0, 4, "ACTIVE") in currents and (3, 4, "ACTIVE") in currents
    assert [c[0] for c in currents] == sorted(c[0] for c in currents)  # never backwards
    assert 19.0 < max_alt[0] < 21.0
    lat, lon = at(60, 30)
    st = server.state()
    glat, glon, _ = st.geodetic()
    assert glat == pytest.approx(lat, abs=3e-6) and glon == pytest.approx(lon, abs=4e-6)
    assert wait_for(lambda: ap.state().landed, 10.0)
    tel = agent.telemetry()
    assert tel is not None and tel.mission_count == 4 and tel.mission_seq == 3
    assert decode(encode(tel), UavTelemetry) == tel


@pytest.mark.integration
def test_new_mission_while_flying_continues_from_item_k_without_landing(
        sim_and_client: tuple[MavlinkVehicleServer, Autopilot]) -> None:
    server, ap = sim_and_client
    reached: list[int] = []
    ap.on_mission(lambda ev: reached.append(ev.seq) if ev.kind == "item_reached" else None)
    ap.upload_mission(survey(), timeout_s=5.0)
    ap.start_mission()
    assert wait_for(lambda: reached[:1] == [0], 15.0)  # took off to 20 m, flying to item 1
    assert wait_for(lambda: math.hypot(server.state().east_m, server.state().north_m) > 5.0, 10.0)
    alts: list[float] = []
    ap.on_state(lambda s: alts.append(s.alt_rel_m))
    # a new mission: item 0 a takeoff (must not be flown again), then elsewhere, then land
    new = [wp(NAV_TAKEOFF, 0, 0, 20.0), wp(NAV_WAYPOINT, -40, 20, 25.0), wp(NAV_WAYPOINT, -40, 60, 25.0),
           wp(NAV_LAND, -40, 60, 0.0)]
    k = 1
    reached.clear()
    ap.upload_mission(new, timeout_s=5.0)
    ap.set_mission_current(k)
    ap.start_mission(k)
    assert wait_for(lambda: reached[:1] == [k], 25.0), (reached, ap.state())
    st = ap.state()
    assert st.armed and not st.landed and st.mission_state == "ACTIVE"
    assert min(alts) >= 15.0, min(alts)
    assert 0 not in reached
    glat, glon, _ = server.state().geodetic()
    lat, lon = at(-40, 20)
    assert glat == pytest.approx(lat, abs=2e-5) and glon == pytest.approx(lon, abs=3e-5)
    assert_same_items(new, ap.download_mission(timeout_s=5.0))


MAVSDK_DOWNLOAD = r"""
import json, sys
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.mission_raw import MissionRaw
out = {}
m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
try:
    m.add_any_connection(f"udpin://127.0.0.1:{int(sys.argv[1])}")
    system = m.first_autopilot(8.0)
    if system is None:
        out["error"] = "no autopilot discovered"
    else:
        out["items"] = [{"seq": x.seq, "frame": x.frame, "command": x.command, "autocontinue": x.autocontinue,
                         "param1": x.param1, "param2": x.param2, "param3": x.param3, "param4": x.param4,
                         "x": x.x, "y": x.y, "z": x.z, "mission_type": x.mission_type}
                        for x in MissionRaw(system).download_mission()]
except Exception as exc:
    out["error"] = f"{type(exc).__name__}: {exc}"
finally:
    print("REPORT " + json.dumps(out), flush=True)
    m.destroy()
"""


@pytest.mark.integration
@pytest.mark.skipif(importlib.util.find_spec("mavsdk") is None,
                    reason="the 'mavsdk' package is not installed")
def test_mavsdk_downloads_the_mission_the_agent_uploaded() -> None:
    """Independent software (MAVSDK's mission_raw, in a subprocess) reads back what our client wrote."""
    port = free_udp_port()
    server = MavlinkVehicleServer(SimConfig(target_port=port, speedup=5.0, system_id=6))
    server.start()
    items = [*survey()[:3],
             MissionItem(command=DO_CHANGE_SPEED, frame=mav2.MAV_FRAME_MISSION, param1=1.0, param2=6.0,
                         param3=-1.0),
             wp(NAV_WAYPOINT, 10.5, -20.25, 30.75, param4=45.0), survey()[3]]
    try:
        ap = Autopilot(f"udpin:127.0.0.1:{port}")
        try:
            ap.connect(timeout_s=5.0)
            ap.upload_mission(items, timeout_s=5.0)
        finally:
            ap.close()  # MAVSDK takes over the same UDP port: the sim keeps sending there
        proc = subprocess.run([sys.executable, "-c", MAVSDK_DOWNLOAD, str(port)], capture_output=True,
                              text=True, timeout=40, check=False)
    finally:
        server.stop()
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("REPORT ")]
    assert lines, f"MAVSDK printed no report (rc={proc.returncode}): {proc.stderr[-2000:]}"
    report = json.loads(lines[-1][len("REPORT "):])
    assert "error" not in report, report["error"]
    got = report["items"]
    assert [g["seq"] for g in got] == list(range(len(items)))
    for it, g in zip(items, got, strict=True):
        assert g["command"] == it.command and g["frame"] == it.frame and g["mission_type"] == 0
        assert g["autocontinue"] == int(it.autocontinue)
        if it.frame != mav2.MAV_FRAME_MISSION:
            assert g["x"] * 1e-7 == pytest.approx(it.lat_deg, abs=1e-7)
            assert g["y"] * 1e-7 == pytest.approx(it.lon_deg, abs=1e-7)
        assert (g["x"], g["y"]) == it.xy_int()
        assert g["z"] == pytest.approx(it.alt_m, abs=1e-4)
        for name in ("param1", "param2", "param3", "param4"):
            x = getattr(it, name)
            assert (math.isnan(x) and math.isnan(g[name])) or g[name] == pytest.approx(x, abs=1e-5)


# --------------------------------------------------------------------------------------- fake peers
class FakeMissionVehicle:
    """The vehicle half of the mission protocol, scripted: room for ``capacity`` items, no retries.

    ``set_current_unsupported`` makes MAV_CMD_DO_SET_MISSION_CURRENT answer UNSUPPORTED (older autopilots)
    and MISSION_SET_CURRENT answer with MISSION_CURRENT; ``autopilot`` picks the heartbeat's MAV_AUTOPILOT.
    """

    def __init__(self, *, capacity: int = 100, autopilot: int = mav2.MAV_AUTOPILOT_PX4,
                 set_current_unsupported: bool = False) -> None:
        self.capacity = capacity
        self.set_current_unsupported = set_current_unsupported
        self.items: list[Any] = []
        self._incoming: list[Any] = []
        self._expect = 0
        self.port = free_udp_port()
        self.peer = FakePeer(self.port, hb_type=mav2.MAV_TYPE_QUADROTOR, autopilot=autopilot, on_msg=self._on)

    def _on(self, peer: FakePeer, msg: Any) -> None:
        mav, t = peer.mav, msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if t == "MISSION_COUNT":
            if msg.count > self.capacity:
                mav.mission_ack_send(*src, mav2.MAV_MISSION_NO_SPACE, msg.mission_type)
                return
            self._incoming, self._expect = [], msg.count
            mav.mission_request_int_send(*src, 0, msg.mission_type)
        elif t == "MISSION_ITEM_INT" and msg.seq == len(self._incoming) < self._expect:
            self._incoming.append(msg)
            if len(self._incoming) == self._expect:
                self.items = self._incoming
                mav.mission_ack_send(*src, mav2.MAV_MISSION_ACCEPTED, msg.mission_type)
            else:
                mav.mission_request_int_send(*src, len(self._incoming), msg.mission_type)
        elif t == "MISSION_REQUEST_LIST":
            mav.mission_count_send(*src, len(self.items), msg.mission_type)
        elif t == "MISSION_REQUEST_INT" and msg.seq < len(self.items):
            it = self.items[msg.seq]
            mav.mission_item_int_send(*src, it.seq, it.frame, it.command, 0, it.autocontinue, it.param1,
                                      it.param2, it.param3, it.param4, it.x, it.y, it.z, it.mission_type)
        elif t == "COMMAND_LONG" and msg.command == mav2.MAV_CMD_DO_SET_MISSION_CURRENT:
            result = mav2.MAV_RESULT_UNSUPPORTED if self.set_current_unsupported else mav2.MAV_RESULT_ACCEPTED
            mav.command_ack_send(msg.command, result, 0, 0, *src)
        elif t == "MISSION_SET_CURRENT":
            mav.mission_current_send(msg.seq, len(self.items), mav2.MISSION_STATE_PAUSED, 2)

    def close(self) -> None:
        self.peer.close()


@pytest.fixture
def fake_vehicle(request: pytest.FixtureRequest) -> Iterator[tuple[FakeMissionVehicle, Autopilot]]:
    vehicle = FakeMissionVehicle(**getattr(request, "param", {}))
    ap = Autopilot(f"udpin:127.0.0.1:{vehicle.port}", mission_retry_interval_s=0.2, mission_max_retries=3)
    try:
        ap.connect(timeout_s=3.0)
        yield vehicle, ap
    finally:
        ap.close()
        vehicle.close()


@pytest.mark.parametrize("fake_vehicle", [{"capacity": 3}], indirect=True)
def test_full_vehicle_rejects_with_no_space(fake_vehicle: tuple[FakeMissionVehicle, Autopilot]) -> None:
    vehicle, ap = fake_vehicle
    ap.upload_mission(survey()[:3], timeout_s=3.0)  # fits
    assert len(vehicle.items) == 3
    with pytest.raises(MissionRejected) as err:
        ap.upload_mission(survey(), timeout_s=3.0)
    assert err.value.result_name == "MAV_MISSION_NO_SPACE" and "MAV_MISSION_NO_SPACE" in str(err.value)
    agent, _ = agent_for(ap)
    ack = agent.handle_command(command("mission_upload", items=[spec_of(it) for it in survey()]))
    assert ack.result == CommandResult.REJECTED and ack.data == {"mavlink_result": "MAV_MISSION_NO_SPACE"}
    assert "MAV_MISSION_NO_SPACE" in ack.message
    assert decode(encode(ack), type(ack)) == ack


def test_silent_vehicle_gives_mission_timeout_after_retries() -> None:
    port = free_udp_port()
    peer = FakePeer(port, hb_type=mav2.MAV_TYPE_QUADROTOR, autopilot=mav2.MAV_AUTOPILOT_PX4)
    ap = Autopilot(f"udpin:127.0.0.1:{port}", mission_retry_interval_s=0.2, mission_max_retries=3)
    try:
        ap.connect(timeout_s=3.0)
        t0 = time.monotonic()
        with pytest.raises(MissionTimeout) as err:
            ap.upload_mission(survey(), timeout_s=10.0)
        assert 0.75 <= time.monotonic() - t0 < 1.5  # 4 waits of 0.2 s, far less than timeout_s
        assert err.value.operation == "upload" and "MISSION_REQUEST" in err.value.stage
        with pytest.raises(MissionTimeout, match="MISSION_COUNT"):
            ap.download_mission(timeout_s=10.0)
        with pytest.raises(MissionTimeout):  # the whole budget is the other bound
            ap.clear_mission(timeout_s=0.3)
        time.sleep(0.1)
        types = [m.get_type() for m in peer.received]
        assert types.count("MISSION_COUNT") == 4 and types.count("MISSION_REQUEST_LIST") == 4
        assert types.count("MISSION_CLEAR_ALL") == 2
    finally:
        ap.close()
        peer.close()


def test_close_ends_a_waiting_transaction_with_not_connected() -> None:
    port = free_udp_port()
    peer = FakePeer(port, hb_type=mav2.MAV_TYPE_QUADROTOR, autopilot=mav2.MAV_AUTOPILOT_PX4)
    ap = Autopilot(f"udpin:127.0.0.1:{port}", mission_retry_interval_s=1.0, mission_max_retries=10)
    errors: list[BaseException] = []

    def upload() -> None:
        try:
            ap.upload_mission(survey(), timeout_s=20.0)
        except BaseException as exc:
            errors.append(exc)

    try:
        ap.connect(timeout_s=3.0)
        worker = threading.Thread(target=upload)
        worker.start()
        time.sleep(0.3)
        t0 = time.monotonic()
        ap.close()
        worker.join(timeout=5.0)
        assert not worker.is_alive() and time.monotonic() - t0 < 1.5
        assert len(errors) == 1 and isinstance(errors[0], NotConnected)
        with pytest.raises(NotConnected):
            ap.download_mission()
    finally:
        ap.close()
        peer.close()


@pytest.mark.parametrize("fake_vehicle", [{"set_current_unsupported": True}], indirect=True)
def test_set_current_falls_back_to_mission_set_current(
        fake_vehicle: tuple[FakeMissionVehicle, Autopilot]) -> None:
    vehicle, ap = fake_vehicle
    ap.upload_mission(survey(), timeout_s=3.0)
    events: list[MissionEvent] = []
    ap.on_mission(events.append)
    ap.set_mission_current(2, timeout_s=2.0)
    sent = [m.get_type() for m in vehicle.peer.received]
    assert "COMMAND_LONG" in sent and "MISSION_SET_CURRENT" in sent
    assert wait_for(lambda: ap.state().mission_seq == 2, 1.0)
    assert events[-1] == MissionEvent("current", 2, 4, "PAUSED")


@pytest.mark.parametrize("fake_vehicle", [{"autopilot": mav2.MAV_AUTOPILOT_ARDUPILOTMEGA}], indirect=True)
def test_ardupilot_home_item_is_hidden(fake_vehicle: tuple[FakeMissionVehicle, Autopilot]) -> None:
    vehicle, ap = fake_vehicle
    items = survey()
    ap.upload_mission(items, timeout_s=3.0)
    assert len(vehicle.items) == 5 and vehicle.items[0].seq == 0  # home placeholder first
    assert [m.command for m in vehicle.items[1:]] == [it.command for it in items]
    assert_same_items(items, ap.download_mission(timeout_s=3.0))
    ap.set_mission_current(1, timeout_s=2.0)
    cmd = [m for m in vehicle.peer.received if m.get_type() == "COMMAND_LONG"
           and m.command == mav2.MAV_CMD_DO_SET_MISSION_CURRENT][-1]
    assert cmd.param1 == 2.0  # item 1 of ours is ArduPilot's seq 2


def test_item_check_refuses_what_cannot_be_encoded() -> None:
    with pytest.raises(ValueError, match="frame"):
        MissionItem(command=16, frame=mav2.MAV_FRAME_LOCAL_NED).check()
    with pytest.raises(ValueError, match="WGS84"):
        MissionItem(command=16, lat_deg=91.0).check()
    with pytest.raises(ValueError, match="finite"):
        MissionItem(command=16, lat_deg=math.nan).check()
    MissionItem(command=16, alt_m=math.nan, param1=math.nan).check()  # unset params are fine


# --------------------------------------------------------------------------------------- agent commands
class FakeAutopilot:
    """An in-memory AutopilotPort: stores the mission, records calls, raises what it is told to."""

    def __init__(self) -> None:
        self.items: list[MissionItem] = []
        self.calls: list[tuple[str, Any, float]] = []
        self.raise_next: Exception | None = None
        self.corrupt_download = False
        self.mission_cb: Callable[[MissionEvent], None] | None = None
        self.link_ok = True

    def _call(self, name: str, arg: Any, timeout_s: float) -> None:
        self.calls.append((name, arg, timeout_s))
        if self.raise_next is not None:
            exc, self.raise_next = self.raise_next, None
            raise exc

    def state(self) -> VehicleState:
        return VehicleState(HOME.home_lat_deg, HOME.home_lon_deg, 0.0, 240.0, 0.0, 0.0, 0.0, 0.0, False,
                            "HOLD", True, 100.0, 16.8, 1, "px4", 0.1, mission_seq=1, mission_count=4,
                            mission_state="PAUSED", last_item_reached=0)

    def arm(self, timeout_s: float = 3.0) -> None: ...
    def disarm(self, timeout_s: float = 3.0) -> None: ...
    def takeoff(self, altitude_m: float, timeout_s: float = 3.0) -> None: ...
    def land(self, timeout_s: float = 3.0) -> None: ...
    def hold(self, timeout_s: float = 3.0) -> None: ...
    def return_to_launch(self, timeout_s: float = 3.0) -> None: ...

    def upload_mission(self, items: Sequence[MissionItem], timeout_s: float = 30.0) -> None:
        self._call("upload", len(items), timeout_s)
        self.items = list(items)

    def download_mission(self, timeout_s: float = 30.0) -> list[MissionItem]:
        self._call("download", None, timeout_s)
        if self.corrupt_download:
            return [*self.items[:-1], MissionItem(command=NAV_LAND)]
        return list(self.items)

    def clear_mission(self, timeout_s: float = 5.0) -> None:
        self._call("clear", None, timeout_s)
        self.items = []

    def set_mission_current(self, seq: int, timeout_s: float = 3.0) -> None:
        self._call("set_current", seq, timeout_s)

    def start_mission(self, first_item: int = 0, last_item: int = -1, timeout_s: float = 3.0) -> None:
        self._call("start", first_item, timeout_s)

    def on_mission(self, callback: Callable[[MissionEvent], None]) -> None:
        self.mission_cb = callback


@pytest.fixture
def fake_agent() -> tuple[UavAgent, FakeAutopilot, list[Event]]:
    ap = FakeAutopilot()
    agent, events = agent_for(ap)
    return agent, ap, events


GOOD = {"command": 16, "lat_deg": 45.0, "lon_deg": 7.6, "alt_m": 20.0}


@pytest.mark.parametrize(("name", "params", "needle"), [
    ("mission_upload", {}, "params.items"),
    ("mission_upload", {"items": []}, "params.items"),
    ("mission_upload", {"items": "abc"}, "params.items"),
    ("mission_upload", {"items": [GOOD] * 2001}, "params.items"),
    ("mission_upload", {"items": [GOOD, {**GOOD, "lat_deg": 95.0}]}, "params.items[1].lat_deg"),
    ("mission_upload", {"items": [{**GOOD, "command": 70000}]}, "params.items[0].command"),
    ("mission_upload", {"items": [{**GOOD, "speed": 3}]}, "params.items[0].speed"),
    ("mission_upload", {"items": [{k: v for k, v in GOOD.items() if k != "alt_m"}]}, "params.items[0].alt_m"),
    ("mission_upload", {"items": [{**GOOD, "frame": 1}]}, "params.items[0]: frame 1 is not supported"),
    ("mission_upload", {"items": [GOOD], "verify": "yes"}, "params.verify"),
    ("mission_upload", {"items": [GOOD], "oops": 1}, "unknown params ['oops']"),
    ("mission_set_current", {}, "params.seq"),
    ("mission_set_current", {"seq": -1}, "params.seq"),
    ("mission_set_current", {"seq": True}, "params.seq"),
    ("mission_set_current", {"seq": 1.5}, "params.seq"),
    ("mission_start", {"first_item": "0"}, "params.first_item"),
    ("mission_clear", {"all": True}, "unknown params ['all']"),
])
def test_agent_rejects_bad_mission_params_naming_the_param(
        fake_agent: tuple[UavAgent, FakeAutopilot, list[Event]], name: str, params: dict[str, Any],
        needle: str) -> None:
    agent, ap, _ = fake_agent
    ack = agent.handle_command(command(name, **params))
    assert ack.result == CommandResult.INVALID
    assert needle in ack.message, ack.message
    assert ap.calls == []


def test_agent_upload_verifies_and_scales_its_timeout(
        fake_agent: tuple[UavAgent, FakeAutopilot, list[Event]]) -> None:
    agent, ap, _ = fake_agent
    items = [GOOD, {**GOOD, "command": 21, "param4": 90.0}]
    ack = agent.handle_command(command("mission_upload", timeout_s=60.0, items=items))
    assert ack.result == CommandResult.ACCEPTED and ack.data == {"count": 2, "verified": True}
    assert [c[0] for c in ap.calls] == ["upload", "download"]
    assert ap.calls[0][2] == pytest.approx(mission_upload_timeout_s(2, True, 60.0)) == pytest.approx(11.0)
    assert ap.items[1].param4 == 90.0 and math.isnan(ap.items[0].param4)  # None -> NaN (keep yaw)
    # 400 items verified: 10 s + 0.5 s per item = 210 s, bounded by the request's 120 s
    many = agent.handle_command(command("mission_upload", timeout_s=120.0, items=[GOOD] * 400, verify=False))
    assert many.result == CommandResult.ACCEPTED and many.data == {"count": 400, "verified": False}
    assert ap.calls[-1] == ("upload", 400, 110.0)
    ap.corrupt_download = True
    bad = agent.handle_command(command("mission_upload", items=items))
    assert bad.result == CommandResult.FAILED and bad.data["mismatch_seq"] == 1


def test_agent_maps_mission_errors(fake_agent: tuple[UavAgent, FakeAutopilot, list[Event]]) -> None:
    agent, ap, _ = fake_agent
    ap.raise_next = MissionRejected("upload", "MAV_MISSION_NO_SPACE")
    ack = agent.handle_command(command("mission_upload", items=[GOOD]))
    assert ack.result == CommandResult.REJECTED and ack.data == {"mavlink_result": "MAV_MISSION_NO_SPACE"}
    ap.raise_next = MissionTimeout("upload", "the first MISSION_REQUEST", 2.5)
    ack = agent.handle_command(command("mission_upload", items=[GOOD]))
    assert ack.result == CommandResult.TIMEOUT and "MISSION_REQUEST" in ack.message
    ap.raise_next = CommandRejected(mav2.MAV_CMD_MISSION_START, "MAV_RESULT_DENIED")
    ack = agent.handle_command(command("mission_start", first_item=2))
    assert ack.result == CommandResult.REJECTED and ack.data == {"mavlink_result": "MAV_RESULT_DENIED"}
    ack = agent.handle_command(command("mission_set_current", seq=3))
    assert ack.result == CommandResult.ACCEPTED and ap.calls[-1] == ("set_current", 3, 10.0)
    ack = agent.handle_command(command("mission_start", timeout_s=4.0))
    assert ack.result == CommandResult.ACCEPTED and ap.calls[-1] == ("start", 0, 4.0)
    assert agent.handle_command(command("mission_clear")).result == CommandResult.ACCEPTED


def test_agent_download_returns_items_as_specs(
        fake_agent: tuple[UavAgent, FakeAutopilot, list[Event]]) -> None:
    agent, ap, _ = fake_agent
    ap.items = [wp(NAV_TAKEOFF, 0, 0, 20.0), MissionItem(command=DO_CHANGE_SPEED, frame=2, param1=math.nan,
                                                         param2=5.0)]
    ack = agent.handle_command(command("mission_download"))
    assert ack.result == CommandResult.ACCEPTED and ack.data["count"] == 2
    first = MissionItemSpec.model_validate(ack.data["items"][0])
    assert first.command == NAV_TAKEOFF and first.param4 is None and first.alt_m == 20.0
    assert ack.data["items"][1]["param1"] is None  # NaN is not JSON: None
    assert decode(encode(ack), type(ack)).data == ack.data


def test_agent_publishes_mission_events_and_telemetry(
        fake_agent: tuple[UavAgent, FakeAutopilot, list[Event]]) -> None:
    agent, ap, events = fake_agent
    assert ap.mission_cb is not None
    ap.mission_cb(MissionEvent("current", 1, 4, "ACTIVE"))
    ap.mission_cb(MissionEvent("item_reached", 1, 4, "ACTIVE"))
    assert [(e.name, e.data) for e in events] == [
        ("mission.current", {"seq": 1, "total": 4, "state": "ACTIVE"}),
        ("mission.item_reached", {"seq": 1}),
    ]
    tel = agent.telemetry()
    assert tel is not None
    assert (tel.mission_seq, tel.mission_count, tel.mission_state) == (1, 4, "PAUSED")
