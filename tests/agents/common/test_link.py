"""The agent's link: its Zenoh client config (identity on a TLS bus, fast reconnection when the router
re-opens), and its commands over a real Zenoh session on loopback (an in-test router as the cloud):
immediate commands are never delayed by a long one, in order among themselves, one long command at a
time (a second is refused as busy), acks and errors on the query as before.
"""

from __future__ import annotations

import json
import socket
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import zenoh

from agents.common import AgentIdentity, AgentLink, AgentLinkConfig, IdentityError, zenoh_client_config
from protocol import (
    CommandAck,
    CommandRequest,
    CommandResult,
    Ping,
    Pong,
    command_key,
    decode,
    encode,
    link_key,
)


def _identity(tmp_path) -> AgentIdentity:
    for name in ("ca.pem", "cert.pem", "key.pem"):
        (tmp_path / name).write_text("pem")
    return AgentIdentity.from_folder(tmp_path)


def test_a_tls_endpoint_needs_an_identity_and_presents_it(tmp_path):
    with pytest.raises(IdentityError, match="--identity"):
        zenoh_client_config("tls/127.0.0.1:7447")
    ident = _identity(tmp_path)
    conf = zenoh_client_config("tls/127.0.0.1:7447", ident)
    tls = json.loads(conf.get_json("transport/link/tls"))
    assert tls["enable_mtls"] is True
    assert tls["connect_certificate"] == str(tmp_path / "cert.pem")
    assert tls["connect_private_key"] == str(tmp_path / "key.pem")
    assert tls["root_ca_certificate"] == str(tmp_path / "ca.pem")
    assert json.loads(conf.get_json("connect/retry"))["period_init_ms"] == 100


def test_a_plain_endpoint_needs_none(tmp_path):
    conf = zenoh_client_config("tcp/127.0.0.1:7447")
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(conf.get_json("transport/link/tls"))["connect_certificate"] is None


def test_an_incomplete_identity_folder_is_named(tmp_path):
    (tmp_path / "cert.pem").write_text("pem")
    with pytest.raises(IdentityError, match=r"lacks ca\.pem, key\.pem"):
        AgentIdentity.from_folder(tmp_path)


# --------------------------------------------------------------------------------------- the cloud in a test
def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Cloud:
    """The cloud's end of the bus: a Zenoh router on a loopback port that answers one agent's pings (so
    the agent's link stays up) and sends it commands as queries, the way ``app.fleet.bus`` does."""

    def __init__(self, kind: str, agent_id: str) -> None:
        self.kind, self.agent_id = kind, agent_id
        self.endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
        conf = zenoh.Config()
        conf.insert_json5("mode", '"router"')
        conf.insert_json5("listen/endpoints", json.dumps([self.endpoint]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        self.session = zenoh.open(conf)
        self.pinged = threading.Event()
        self._sub = self.session.declare_subscriber(link_key(kind, agent_id, "up", "ping"), self._pong)

    def _pong(self, sample: zenoh.Sample) -> None:
        ping = decode(sample.payload.to_bytes(), Ping)
        self.session.put(link_key(self.kind, self.agent_id, "down", "pong"),
                         encode(Pong(seq=ping.seq, sent_mono_s=ping.sent_mono_s, responder="cloud")))
        self.pinged.set()

    def command(self, name: str, timeout_s: float = 5.0, payload: bytes | None = None,
                **params: Any) -> CommandAck | None:
        """Send a command and wait for its ack (None when no answer came within ``timeout_s``)."""
        req = CommandRequest(name=name, params=params, issued_unix_s=time.time(), timeout_s=timeout_s)
        replies = self.session.get(command_key(self.kind, self.agent_id),
                                   payload=encode(req) if payload is None else payload, timeout=timeout_s,
                                   consolidation=zenoh.ConsolidationMode.NONE)
        for reply in replies:
            if reply.ok is not None:
                return decode(reply.ok.payload.to_bytes(), CommandAck)
        return None

    def command_in_background(self, name: str, timeout_s: float = 5.0, **params: Any) -> Sent:
        """Send a command from a thread of its own; :class:`Sent` says when and how it was answered."""
        sent = Sent(name)

        def run() -> None:
            sent.ack = self.command(name, timeout_s, **params)
            sent.answered_mono_s = time.monotonic()
            sent.done.set()

        threading.Thread(target=run, name=f"cloud-{name}", daemon=True).start()
        return sent

    def close(self) -> None:
        self._sub.undeclare()
        self.session.close()


class Sent:
    """A command sent in the background: ``done`` is set when its ack (or nothing) came back."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.sent_mono_s = time.monotonic()
        self.answered_mono_s: float | None = None
        self.ack: CommandAck | None = None
        self.done = threading.Event()


def wait_until(pred: Callable[[], bool], timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.01)
    return pred()


class Handler:
    """An agent's ``on_command``: records the order it ran commands in; ``slow`` ones block until released."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.started: list[str] = []
        self.release = threading.Event()

    def __call__(self, req: CommandRequest) -> CommandAck:
        with self.lock:
            self.started.append(req.name)
        if req.name == "boom":
            raise RuntimeError("the handler broke")
        if req.name.startswith("mission_") or req.name == "slow":
            assert self.release.wait(10.0), "never released"
        return CommandAck(command_id=req.command_id, result=CommandResult.ACCEPTED, message=req.name,
                          t_unix_s=time.time(), data=dict(req.params))


@pytest.fixture
def cloud() -> Iterator[Cloud]:
    c = Cloud("uav", "uav-9")
    yield c
    c.close()


def started_link(cloud: Cloud, handler: Handler, **kw: Any) -> AgentLink:
    link = AgentLink(AgentLinkConfig(cloud.kind, cloud.agent_id, endpoint=cloud.endpoint), handler, **kw)
    link.start()
    assert cloud.pinged.wait(5.0), "the agent never reached the cloud"
    return link


@pytest.mark.timeout(30)
def test_an_immediate_command_is_answered_while_a_long_one_runs(cloud: Cloud) -> None:
    handler = Handler()
    link = started_link(cloud, handler)
    try:
        upload = cloud.command_in_background("mission_upload", timeout_s=10.0, items=[1, 2])
        assert wait_until(lambda: handler.started == ["mission_upload"], 3.0)
        t0 = time.monotonic()
        land = cloud.command("land", timeout_s=3.0)
        assert land is not None and land.result == CommandResult.ACCEPTED and land.message == "land"
        assert time.monotonic() - t0 < 1.0 and not upload.done.is_set()
        handler.release.set()
        assert upload.done.wait(5.0)
        assert upload.ack is not None and upload.ack.result == CommandResult.ACCEPTED
        assert upload.ack.data == {"items": [1, 2]}  # the ack of that command, on its own query
    finally:
        handler.release.set()
        link.stop()


@pytest.mark.timeout(30)
def test_a_second_long_command_is_refused_as_busy_until_the_first_is_answered(cloud: Cloud) -> None:
    handler = Handler()
    link = started_link(cloud, handler)
    try:
        upload = cloud.command_in_background("mission_upload", timeout_s=10.0)
        assert wait_until(lambda: handler.started == ["mission_upload"], 3.0)
        t0 = time.monotonic()
        start = cloud.command("mission_start", timeout_s=3.0)
        assert time.monotonic() - t0 < 1.0
        assert start is not None and start.result == CommandResult.REJECTED
        assert start.message.startswith("busy: mission_upload")
        assert start.data["busy_with"] == "mission_upload"
        assert handler.started == ["mission_upload"]  # the refused one never reached the agent
        handler.release.set()
        assert upload.done.wait(5.0) and upload.ack is not None
        assert upload.ack.result == CommandResult.ACCEPTED
        again = cloud.command("mission_start", timeout_s=3.0)  # sent right after the ack: accepted
        assert again is not None and again.result == CommandResult.ACCEPTED
    finally:
        handler.release.set()
        link.stop()


@pytest.mark.timeout(30)
def test_immediate_commands_run_one_at_a_time_in_arrival_order(cloud: Cloud) -> None:
    handler = Handler()
    link = started_link(cloud, handler)
    try:
        first = cloud.command_in_background("slow", timeout_s=10.0)
        assert wait_until(lambda: handler.started == ["slow"], 3.0)
        later = []
        for name in ("hold", "land", "disarm"):
            later.append(cloud.command_in_background(name, timeout_s=10.0))
            time.sleep(0.1)  # let each query reach the agent before the next one
        time.sleep(0.3)
        assert handler.started == ["slow"]  # queued behind the running immediate command
        handler.release.set()
        assert all(s.done.wait(5.0) for s in [first, *later])
        assert handler.started == ["slow", "hold", "land", "disarm"]
        assert [s.ack.message for s in later if s.ack is not None] == ["hold", "land", "disarm"]
    finally:
        handler.release.set()
        link.stop()


@pytest.mark.timeout(30)
def test_malformed_and_failing_commands_are_answered_and_the_predicate_is_the_agents(cloud: Cloud) -> None:
    handler = Handler()
    # this agent calls "slow" a long command: it runs beside the immediate ones, mission_* do not
    link = started_link(cloud, handler, long_command=lambda name: name == "slow")
    try:
        bad = cloud.command("ignored", timeout_s=3.0, payload=b"{not json")
        assert bad is not None and bad.result == CommandResult.INVALID and bad.command_id == ""
        assert "malformed command" in bad.message
        boom = cloud.command("boom", timeout_s=3.0)
        assert boom is not None and boom.result == CommandResult.FAILED
        assert boom.message == "the handler broke"
        slow = cloud.command_in_background("slow", timeout_s=10.0)
        assert wait_until(lambda: handler.started[-1:] == ["slow"], 3.0)
        stop = cloud.command("stop", timeout_s=3.0)
        assert stop is not None and stop.result == CommandResult.ACCEPTED and not slow.done.is_set()
        handler.release.set()
        assert slow.done.wait(5.0) and slow.ack is not None and slow.ack.result == CommandResult.ACCEPTED
    finally:
        handler.release.set()
        link.stop()


def test_a_broken_predicate_makes_a_command_immediate() -> None:
    def broken(name: str) -> bool:
        raise ValueError(name)

    link = AgentLink(AgentLinkConfig("robot", "r-1"), Handler(), long_command=broken)
    assert link._is_long("mission_upload") is False
    assert AgentLink(AgentLinkConfig("robot", "r-1"), Handler())._is_long("mission_upload") is True
