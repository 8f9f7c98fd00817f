"""Issue 12's Zenoh attacks, on the whole system: the API's TLS router with access control, real agents.

An outsider is refused at connect; an enrolled agent cannot arm another drone, publish as another vehicle,
read the fleet's traffic, or pass itself off inside a payload (rejected, alerted, counted in /metrics);
a revoked agent process is cut off within a second while the rest of the fleet carries on.
"""

from __future__ import annotations

import time

import pytest
import zenoh

from protocol import CommandRequest, alive_key, command_key, encode, telemetry_key
from tests.app.fleet.conftest import uav_telemetry
from tests.integration.conftest import wait_until

pytestmark = [pytest.mark.integration, pytest.mark.timeout(300)]


def _plain_client(endpoint: str) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", f'["{endpoint}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def _metric(system, name: str) -> float:
    for line in system.http.get("/metrics").text.splitlines():
        if line.startswith(name + " ") or line.startswith(name + "_total "):
            return float(line.split()[-1])
    return 0.0


def test_the_fleet_is_present_over_the_secured_bus(system):
    for kind, aid in [("uav", "uav-1"), ("uav", "uav-2"), ("robot", "robot-1")]:
        a = system.agent(kind, aid)
        assert a["present"] and a["link"]["state"] == "connected"  # liveliness and pings over mutual TLS
    assert system.zenoh.startswith("tls/")


def test_an_outsider_is_refused_at_connect(system):
    with pytest.raises(zenoh.ZError):  # issue 12's anonymous client, on the old plain endpoint
        zenoh.open(_plain_client(system.zenoh.replace("tls/", "tcp/")))
    conf = _plain_client(system.zenoh)  # TLS that trusts the fleet CA, but no certificate to show
    conf.insert_json5("transport/link/tls", f'{{"root_ca_certificate": "{system.pki.ca_cert_path}"}}')
    with pytest.raises(zenoh.ZError):
        zenoh.open(conf)


@pytest.fixture
def intruder(system):
    """An enrolled drone agent that turns hostile."""
    s = zenoh.open(system.client_config("uav", "sec-intruder"))
    wait_until(lambda: system.agent("uav", "uav-2")["present"], 10, what="the fleet back after the enrolment")
    yield s
    s.close()


def test_an_enrolled_agent_cannot_arm_another_drone(system, intruder):
    system.wait_connected("uav", "uav-2")
    arm = CommandRequest(name="arm", params={}, issued_unix_s=time.time(), timeout_s=2.0)
    replies = [r for r in intruder.get(command_key("uav", "uav-2"), payload=encode(arm), timeout=2.0) if r.ok]
    assert replies == []  # the query never reached uav-2's queryable
    time.sleep(0.5)
    assert system.agent("uav", "uav-2")["telemetry"]["armed"] is False
    assert not any(e["source_id"] == "uav-2" and "arm" in e["name"] for e in system.http.get("/api/v1/events")
                   .json())


def test_an_enrolled_agent_cannot_publish_as_another_vehicle(system, intruder):
    system.wait_connected("uav", "uav-2")
    for _ in range(20):
        intruder.put(telemetry_key("uav", "uav-2"), uav_telemetry("uav-2", mode="SPOOFED"))
        time.sleep(0.02)
    time.sleep(0.5)
    assert system.agent("uav", "uav-2")["telemetry"]["mode"] != "SPOOFED"
    tok = intruder.liveliness().declare_token(alive_key("uav", "evil-1"))  # issue 12's fake vehicle
    intruder.put(telemetry_key("uav", "evil-1"), uav_telemetry("evil-1", mode="<img src=x onerror=alert(1)>"))
    time.sleep(0.5)
    assert system.agent("uav", "evil-1") is None
    del tok


def test_an_enrolled_agent_cannot_read_the_fleets_traffic(system, intruder):
    seen: list[str] = []
    sub = intruder.declare_subscriber("cloudnav/v1/**", lambda s: seen.append(str(s.key_expr)))
    time.sleep(2.0)  # three agents stream telemetry at 10 Hz, the cloud pings them every 0.2 s
    assert [k for k in seen if "sec-intruder" not in k] == []
    del sub


def test_a_spoofed_id_in_a_payload_is_rejected_alerted_and_counted(system, intruder):
    before = _metric(system, "cloudnav_bus_rejected_messages")
    intruder.put(telemetry_key("uav", "sec-intruder"), uav_telemetry("uav-2", mode="SPOOFED"))
    alert = wait_until(
        lambda: next((e for e in system.http.get("/api/v1/events").json() if e["name"] == "bus.spoofed_id"),
                     None),
        5,
        what="the spoofing alert",
    )
    assert alert["severity"] == "critical" and alert["source_id"] == "sec-intruder"
    assert alert["data"]["claimed_id"] == "uav-2"
    assert system.agent("uav", "uav-2")["telemetry"]["mode"] != "SPOOFED"
    assert system.agent("uav", "sec-intruder") is None  # not registered by a rejected message
    assert _metric(system, "cloudnav_bus_rejected_messages") >= before + 1


def test_a_revoked_agent_is_cut_off_within_a_second(system):
    system.start_robot("robot-rv", "--pose", "1,1,0")  # a real agent process, enrolled by start_robot
    system.wait_connected("robot", "robot-rv")
    system.wait_connected("uav", "uav-1")
    t0 = time.monotonic()
    system.pki.revoke("robot-rv")  # what `cloudnav agent revoke --id robot-rv` does beside the store
    wait_until(lambda: not system.agent("robot", "robot-rv")["present"], 1.0, 0.01, "robot-rv cut off")
    cut_s = time.monotonic() - t0
    print(f"\n[revocation, whole system] robot-rv off the bus {cut_s * 1000:.0f} ms after the revocation")
    seen = system.agent("robot", "robot-rv")["last_seen_unix_s"]
    time.sleep(2.0)  # the agent keeps trying (its certificate is still valid) but may do nothing
    a = system.agent("robot", "robot-rv")
    assert not a["present"] and a["last_seen_unix_s"] == seen and a["link"]["state"] == "disconnected"
    assert system.procs["agent-robot-rv"].alive
    for kind, aid in [("uav", "uav-1"), ("uav", "uav-2"), ("robot", "robot-1")]:
        system.wait_connected(kind, aid, timeout_s=5)  # the rest of the fleet carries on
    system.procs["agent-robot-rv"].stop()
