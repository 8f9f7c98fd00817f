"""Attacks on the fleet's real Zenoh router (mutual TLS + Zenoh's access control, in-process, loopback).

Each test plays an agent (or an outsider) that tries what issue 12 found open: connecting without an
enrolment, publishing under another vehicle's key, reading what is addressed to others, answering another
agent's command queryable, sending a command. "Refused by the ACL" is shown by what does not arrive.
"""

from __future__ import annotations

import json
import threading
import time

import pytest
import zenoh

from app.fleet.acl import access_control, agent_rules
from app.fleet.pki import CLOUD_CN, Enrolment, Pki
from protocol import (
    CommandAck,
    CommandResult,
    Ping,
    Pose,
    RobotPath,
    alive_key,
    alive_pattern,
    command_key,
    decode,
    encode,
    link_key,
    robot_key,
    telemetry_key,
)
from tests.app.fleet.conftest import Fleet, uav_telemetry, wait_for

pytestmark = pytest.mark.timeout(60)


def _ack(name: str) -> bytes:
    ack = CommandAck(command_id=name, result=CommandResult.ACCEPTED, message=name, t_unix_s=time.time())
    return encode(ack)


def _queryable(session: zenoh.Session, key: str, name: str, calls: list[str]):
    def on_query(q: zenoh.Query) -> None:
        calls.append(name)
        q.reply(q.key_expr, _ack(name))

    return session.declare_queryable(key, on_query)


# ------------------------------------------------------------------------------------- the rules
def test_the_rules_name_only_the_agents_own_keys():
    rules = {r["id"]: r for r in agent_rules("robot", "r1")}
    assert rules["r1/publish"]["key_exprs"] == [
        "cloudnav/v1/robot/r1/telemetry", "cloudnav/v1/robot/r1/event", "cloudnav/v1/link/robot/r1/up/ping",
        "cloudnav/v1/link/robot/r1/up/pong", "cloudnav/v1/robot/r1/scan", "cloudnav/v1/robot/r1/control",
        "cloudnav/v1/robot/r1/camera",
    ]
    assert rules["r1/publish"]["flows"] == ["ingress"] and rules["r1/publish"]["messages"] == ["put"]
    assert rules["r1/deliver"]["key_exprs"][-1] == "cloudnav/v1/robot/r1/path"  # the cloud's, not its own
    assert rules["r1/commanded"] == {"id": "r1/commanded", "messages": ["query"], "flows": ["egress"],
                                     "permission": "allow", "key_exprs": ["cloudnav/v1/robot/r1/cmd"]}
    every = [k for r in rules.values() for k in r["key_exprs"]]
    assert all("/r1/" in k or k.endswith("/r1") for k in every)
    assert not any(k.endswith(("/path", "/nav", "/nav_event")) for k in rules["r1/publish"]["key_exprs"])
    acl = access_control([Enrolment("r1", "robot", "1", "00", 0.0, 1.0)])
    assert acl["default_permission"] == "deny"
    assert acl["subjects"] == [{"id": "cloud", "cert_common_names": [CLOUD_CN]},
                               {"id": "agent/r1", "cert_common_names": ["r1"]}]
    json.dumps(acl)  # what the router is given


# ------------------------------------------------------------------------------------ connecting
def test_a_client_without_an_enrolment_is_refused_at_connect(fleet: Fleet, tmp_path):
    with pytest.raises(zenoh.ZError):  # no certificate: the TLS handshake fails (CertificateRequired)
        fleet.connect(None)
    other = Pki(tmp_path / "other-ca")  # a certificate with a valid CN, from a CA the router does not trust
    _, forged = other.enrol("uav-1", "uav")
    forged_dir = forged.write(tmp_path / "forged")
    from agents.common import AgentIdentity

    with pytest.raises(zenoh.ZError):
        ca = fleet.service.pki.ca_cert_path
        fleet.connect(AgentIdentity(ca, forged_dir / "cert.pem", forged_dir / "key.pem"))
    with pytest.raises(zenoh.ZError):  # nothing listens in plain TCP
        fleet.connect(None, endpoint=fleet.endpoint.replace("tls/", "tcp/"))
    assert fleet.service.bus is not None and fleet.service.bus.links() == []


def test_an_enrolled_agent_connects_and_is_known_by_its_certificate(fleet: Fleet):
    s = fleet.connect(fleet.enrol("uav-1"))
    tok = s.liveliness().declare_token(alive_key("uav", "uav-1"))
    wait_for(lambda: (v := fleet.service.state.view("uav", "uav-1")) and v.present, 5, "presence")
    assert [cn for _, cn in fleet.service.bus.links()] == ["uav-1"]
    s.put(telemetry_key("uav", "uav-1"), uav_telemetry("uav-1"))
    wait_for(lambda: fleet.service.state.view("uav", "uav-1").telemetry, 5, "telemetry")
    tok.undeclare()
    wait_for(lambda: not fleet.service.state.view("uav", "uav-1").present, 5, "token gone")


# ------------------------------------------------------------------------------------ publishing
def test_an_agent_cannot_publish_under_another_vehicles_key(fleet: Fleet):
    i1, _ = fleet.enrol("uav-1"), fleet.enrol("uav-2")  # enrolments re-open the router: before connecting
    a1 = fleet.connect(i1)
    a1.put(telemetry_key("uav", "uav-2"), uav_telemetry("uav-2", mode="SPOOFED"))  # spoofing uav-2
    a1.put(telemetry_key("uav", "uav-1"), uav_telemetry("uav-1"))  # its own, after: arrives
    tok = a1.liveliness().declare_token(alive_key("uav", "uav-2"))  # presence of another
    wait_for(lambda: fleet.service.state.view("uav", "uav-1"), 5, "uav-1's own telemetry")
    time.sleep(0.3)
    assert fleet.service.state.view("uav", "uav-2") is None
    assert fleet.service.bus.spoofed == 0  # denied by the router: the fleet never saw it
    del tok


def test_an_agent_cannot_send_another_robot_a_path(fleet: Fleet):
    i1, i2 = fleet.enrol("r1", "robot"), fleet.enrol("r2", "robot")
    r1, r2 = fleet.connect(i1), fleet.connect(i2)
    got: list[str] = []
    sub = r2.declare_subscriber(robot_key("r2", "path"), lambda s: got.append(decode(s.payload.to_bytes(),
                                                                                      RobotPath).path_id))
    time.sleep(0.3)

    def path(pid: str) -> bytes:
        return encode(RobotPath(robot_id="r2", path_id=pid, seq=0, t_unix_s=time.time(),
                                goal=Pose(x_m=1.0, y_m=0.0, theta_rad=0.0), waypoints_xy_m=[(0.0, 0.0)]))

    r1.put(robot_key("r2", "path"), path("from-r1"))
    fleet.service.bus.publish(robot_key("r2", "path"), decode(path("from-cloud"), RobotPath))
    wait_for(lambda: "from-cloud" in got, 5, "the cloud's path")
    time.sleep(0.2)
    assert got == ["from-cloud"]
    del sub


def test_an_agent_cannot_publish_camera_frames_as_another_robot(fleet: Fleet):
    from app.fleet.camera import CameraFrames
    from protocol import CameraFrameHeader, camera_key, camera_pattern

    i1, i2 = fleet.enrol("r1", "robot"), fleet.enrol("r2", "robot")
    frames = CameraFrames()
    fleet.service.bus.subscribe_bytes(camera_pattern(), frames.on_sample)
    r1, r2 = fleet.connect(i1), fleet.connect(i2)
    time.sleep(0.3)
    jpeg = b"\xff\xd8" + b"x" * 100 + b"\xff\xd9"

    def header(robot_id: str, source: str) -> bytes:
        return encode(CameraFrameHeader(robot_id=robot_id, seq=1, t_unix_s=time.time(), width_px=8,
                                        height_px=8, source=source))

    r1.put(camera_key("r2"), jpeg, attachment=header("r2", "forged-by-r1"))  # under r2's key, naming r2
    r1.put(camera_key("r1"), jpeg, attachment=header("r1", "r1"))  # its own: arrives
    wait_for(lambda: frames.latest("r1"), 5, "r1's own frame")
    time.sleep(0.3)
    assert frames.latest("r2") is None and frames.rejected == 0  # denied by the router, never seen
    r2.put(camera_key("r2"), jpeg, attachment=header("r2", "r2"))
    wait_for(lambda: frames.latest("r2"), 5, "r2's own frame")
    assert frames.latest("r2").header.source == "r2"


# ------------------------------------------------------------------------------------- reading
def test_an_agent_reads_only_what_is_addressed_to_it(fleet: Fleet):
    i1, i2 = fleet.enrol("uav-1"), fleet.enrol("uav-2")
    a1, a2 = fleet.connect(i1), fleet.connect(i2)
    seen: list[str] = []
    sub = a1.declare_subscriber("cloudnav/v1/**", lambda s: seen.append(str(s.key_expr)))
    own = a1.declare_subscriber(link_key("uav", "uav-1", "down", "ping"), lambda s: None)
    lv: list[str] = []
    lsub = a1.liveliness().declare_subscriber(
        alive_pattern(), lambda s: lv.append(str(s.key_expr)), history=True
    )
    tok2 = a2.liveliness().declare_token(alive_key("uav", "uav-2"))
    time.sleep(0.3)
    for i in range(3):
        a2.put(telemetry_key("uav", "uav-2"), uav_telemetry("uav-2"))
        fleet.service.bus.ping("uav", "uav-2", i, time.monotonic())
        fleet.service.bus.ping("uav", "uav-1", i, time.monotonic())
    wait_for(lambda: seen, 5, "uav-1's own ping")
    time.sleep(0.3)
    assert set(seen) == {link_key("uav", "uav-1", "down", "ping")}  # nothing of uav-2's
    assert lv == []  # no presence of others either (declare_liveliness_subscriber denied)
    assert [str(r.ok.key_expr) for r in a1.liveliness().get(alive_pattern(), timeout=0.5) if r.ok] == []
    del sub, own, lsub, tok2


# ------------------------------------------------------------------------------------- commands
def test_an_agent_answers_only_its_own_command_queryable(fleet: Fleet):
    i1, i2 = fleet.enrol("uav-1"), fleet.enrol("uav-2")
    a1, a2 = fleet.connect(i1), fleet.connect(i2)
    calls: list[str] = []
    q_impostor = _queryable(a1, command_key("uav", "uav-2"), "impostor", calls)
    time.sleep(0.3)
    assert fleet.service.command("uav", "uav-2", "arm", {}, 0.5) is None  # uav-2 has no queryable yet
    q2 = _queryable(a2, command_key("uav", "uav-2"), "uav-2", calls)
    time.sleep(0.3)
    ack = fleet.service.command("uav", "uav-2", "arm", {}, 2.0)
    assert ack is not None and ack.message == "uav-2"
    assert calls == ["uav-2"]
    del q_impostor, q2


def test_only_the_cloud_may_send_commands(fleet: Fleet):
    i1, i2 = fleet.enrol("uav-1"), fleet.enrol("uav-2")
    a1, a2 = fleet.connect(i1), fleet.connect(i2)
    calls: list[str] = []
    q2 = _queryable(a2, command_key("uav", "uav-2"), "uav-2", calls)
    time.sleep(0.3)
    replies = list(a1.get(command_key("uav", "uav-2"), payload=b"{}", timeout=1.0))  # uav-1 arms uav-2
    assert [r.ok for r in replies if r.ok is not None] == [] and calls == []
    cloud = zenoh.open(_cloud_config(fleet))  # the cloud's own client identity (the navigator's) may
    try:
        ok = [r.ok for r in cloud.get(command_key("uav", "uav-2"), payload=b"{}", timeout=2.0) if r.ok]
        assert len(ok) == 1 and calls == ["uav-2"]
    finally:
        cloud.close()
    del q2


def _cloud_config(fleet: Fleet) -> zenoh.Config:
    from app.fleet.acl import cloud_client_config

    return cloud_client_config(fleet.endpoint, fleet.service.pki)


# ----------------------------------------------------------------------------------- a real agent
def test_an_agent_link_keeps_its_presence_pings_and_commands_under_the_rules(fleet: Fleet):
    from agents.common import AgentLink, AgentLinkConfig

    ident = fleet.enrol("uav-7")
    cmds: list[str] = []

    def on_command(req):  # type: ignore[no-untyped-def]
        cmds.append(req.name)
        return CommandAck(command_id=req.command_id, result=CommandResult.ACCEPTED, t_unix_s=time.time())

    link = AgentLink(AgentLinkConfig("uav", "uav-7", endpoint=fleet.endpoint, identity=ident), on_command)
    link.start()
    try:
        wait_for(lambda: (v := fleet.service.state.view("uav", "uav-7")) and v.link_state == "connected",
                 10, "the cloud's view connected")
        wait_for(lambda: link.state.value == "connected", 5, "the agent's view connected")
        link.event("hello", "from uav-7")
        wait_for(lambda: any(e["name"] == "hello" for e in fleet.service.recent_events()), 5, "the event")
        ack = fleet.service.command("uav", "uav-7", "hold", {}, 3.0)
        assert ack is not None and ack.result == CommandResult.ACCEPTED and cmds == ["hold"]
    finally:
        link.stop()


def test_ping_sent_as_another_agent_on_its_own_key_is_rejected(fleet: Fleet):
    a1 = fleet.connect(fleet.enrol("uav-1"))
    a1.put(link_key("uav", "uav-1", "up", "ping"), encode(Ping(seq=1, sent_mono_s=0.0, sender="uav-2")))
    wait_for(lambda: fleet.service.bus.spoofed == 1, 5, "the spoofed ping counted")


def test_the_rules_hold_under_concurrent_agents(fleet: Fleet):
    """Ten agents publish their own telemetry and someone else's: only the own ones arrive."""
    ids = [f"u{i}" for i in range(10)]
    identities = {i: fleet.enrol(i) for i in ids}
    sessions = {i: fleet.connect(identities[i]) for i in ids}

    def run(i: str) -> None:
        other = ids[(ids.index(i) + 1) % len(ids)]
        for _ in range(5):
            sessions[i].put(telemetry_key("uav", other), uav_telemetry(other, mode=f"BY-{i}"))
            sessions[i].put(telemetry_key("uav", i), uav_telemetry(i))

    threads = [threading.Thread(target=run, args=(i,)) for i in ids]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wait_for(lambda: all(fleet.service.state.view("uav", i) for i in ids), 5, "every own telemetry")
    time.sleep(0.3)
    assert all(fleet.service.state.view("uav", i).telemetry["mode"] == "HOLD" for i in ids)
