"""A flight-safety command is never delayed by a mission transfer: the UAS agent over a real Zenoh session
on loopback (an in-test router as the cloud) and the MAVLink simulator over UDP, through a relay that slows
the upload (each MISSION_REQUEST_INT reaches the agent 0.3 s late, as on a slow radio link).

While a verified upload of many items runs, the operator's ``land`` is acknowledged within 2 s, before the
upload ends, and the vehicle lands; the upload then completes and is verified.

On the autopilot side this works because ``Autopilot.command_long`` serialises only commands of the same
MAV_CMD id (one lock per id, acks carry only the id) and each datagram under the write lock, while a
mission transaction holds the mission client's own lock, which COMMAND_LONG never takes.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mav2

from agents.common import AgentLinkConfig
from agents.uav.agent import UavAgent
from agents.uav.autopilot import Autopilot
from agents.uav.contingency import ContingencyAction, ContingencyPolicy
from protocol import CommandResult
from sim.uav import MavlinkVehicleServer, SimConfig
from tests.agents.common.test_link import Cloud
from tests.agents.uav.test_autopilot import free_udp_port, wait_for
from tests.agents.uav.test_mission import NAV_WAYPOINT, UdpRelay, spec_of, wp

pytestmark = [pytest.mark.timeout(60), pytest.mark.integration]

REQUEST_DELAY_S = 0.3
N_ITEMS = 30  # ~9 s of upload at 0.3 s per item, then a (fast) verifying download


class SlowRequestRelay(UdpRelay):
    """The lossless relay of ``test_mission`` that holds every MISSION_REQUEST(_INT) to the agent for
    ``delay_s`` (everything else, COMMAND_LONG / COMMAND_ACK included, passes at once)."""

    def __init__(self, client_port: int, delay_s: float) -> None:
        self.delay_s = delay_s
        self.delayed = 0
        self._peek = mav2.MAVLink(None)
        self._peek.robust_parsing = True
        self._forward_lock = threading.Lock()
        self._timers: list[threading.Timer] = []
        super().__init__(client_port)

    def _forward(self, direction: str, data: bytes) -> None:
        if direction == "to_client":
            msgs = self._peek.parse_buffer(data) or []
            if any(m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST") for m in msgs):
                self.delayed += 1
                timer = threading.Timer(self.delay_s, self._forward_now, (direction, data))
                timer.daemon = True
                self._timers.append(timer)
                timer.start()
                return
        self._forward_now(direction, data)

    def _forward_now(self, direction: str, data: bytes) -> None:
        with self._forward_lock:  # the relay thread and the timers share the parsers and sockets
            super()._forward(direction, data)

    def close(self) -> None:
        for t in self._timers:
            t.cancel()
        super().close()


@pytest.fixture
def flying_setup() -> Iterator[tuple[Cloud, MavlinkVehicleServer, Autopilot, SlowRequestRelay]]:
    cloud = Cloud("uav", "uav-c")
    client_port = free_udp_port()
    relay = SlowRequestRelay(client_port, REQUEST_DELAY_S)
    server = MavlinkVehicleServer(SimConfig(target_port=relay.sim_side_port, speedup=5.0, system_id=5))
    relay.sim_addr = ("127.0.0.1", server.local_port)
    server.start()
    ap = Autopilot(f"udpin:127.0.0.1:{client_port}", heartbeat_timeout_s=1.5)
    agent = UavAgent("uav-c", ap, AgentLinkConfig(kind="uav", agent_id="uav-c", endpoint=cloud.endpoint),
                     ContingencyPolicy(ContingencyAction.HOLD, timeout_s=30.0))
    stop = threading.Event()
    runner = threading.Thread(target=agent.run, args=(stop,), name="uav-agent", daemon=True)
    try:
        ap.connect(timeout_s=5.0)
        runner.start()
        assert cloud.pinged.wait(5.0), "the agent never reached the cloud"
        yield cloud, server, ap, relay
    finally:
        stop.set()
        runner.join(timeout=5.0)
        ap.close()
        server.stop()
        relay.close()
        cloud.close()


def test_land_is_acknowledged_at_once_while_a_slow_mission_upload_runs(
        flying_setup: tuple[Cloud, MavlinkVehicleServer, Autopilot, SlowRequestRelay]) -> None:
    cloud, server, ap, relay = flying_setup
    for name, params in (("arm", {}), ("takeoff", {"altitude_m": 15.0})):
        ack = cloud.command(name, timeout_s=5.0, **params)
        assert ack is not None and ack.result == CommandResult.ACCEPTED, (name, ack)
    assert wait_for(lambda: ap.state().alt_rel_m > 5.0, 15.0), ap.state()

    items: list[dict[str, Any]] = [spec_of(wp(NAV_WAYPOINT, 5.0 * i, 10.0, 20.0)) for i in range(N_ITEMS)]
    upload = cloud.command_in_background("mission_upload", timeout_s=40.0, items=items, verify=True)

    def items_sent() -> int:
        return sum(1 for d, t, _ in list(relay.log) if d == "to_sim" and t == "MISSION_ITEM_INT")

    assert wait_for(lambda: items_sent() >= 3, 10.0), relay.log  # the upload is under way
    t0 = time.monotonic()
    land = cloud.command("land", timeout_s=5.0)
    land_s = time.monotonic() - t0
    assert land is not None and land.result == CommandResult.ACCEPTED, land
    assert land_s < 2.0, f"land took {land_s:.2f} s"
    assert not upload.done.is_set(), "the upload ended before the land ack: nothing was shown"
    assert wait_for(lambda: ap.state().mode == "LAND", 2.0), ap.state()
    assert not upload.done.is_set() and items_sent() < N_ITEMS  # still uploading while the vehicle lands

    assert upload.done.wait(35.0), "no answer to the upload"
    assert upload.ack is not None and upload.ack.result == CommandResult.ACCEPTED, upload.ack
    assert upload.ack.data == {"count": N_ITEMS, "verified": True}
    assert upload.answered_mono_s is not None and upload.answered_mono_s - upload.sent_mono_s >= (
        N_ITEMS - 1) * REQUEST_DELAY_S  # it really was slowed, item by item
    assert relay.delayed >= N_ITEMS
    assert len(server.mission()) == N_ITEMS
    # the new mission did not take the vehicle out of LAND: it lands and disarms (then shows HOLD, as PX4)
    assert wait_for(lambda: ap.state().landed and not ap.state().armed, 15.0), ap.state()
    assert server.state().up_m < 0.5
