"""The cloud end of the Zenoh link: a router session agents connect to as clients.

Thin adapter: it validates incoming payloads into :mod:`protocol` models once, at the edge, and hands
them to callbacks; it sends pings, pongs and command queries. Opened after any ``fork()`` (a Zenoh
session does not survive one).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any, TypeVar

import zenoh
from pydantic import ValidationError

from protocol import (
    CommandAck,
    CommandRequest,
    Event,
    Ping,
    Pong,
    RobotTelemetry,
    UavTelemetry,
    alive_pattern,
    command_key,
    decode,
    encode,
    link_key,
    parse_agent_key,
    telemetry_pattern,
)
from protocol.keys import PREFIX, link_pattern
from protocol.messages import Payload

M = TypeVar("M", bound=Payload)

log = logging.getLogger(__name__)


class BusError(RuntimeError):
    """The bus could not do what was asked (no session, no reply)."""


def router_config(listen: str, connect: list[str] | None = None) -> zenoh.Config:
    """Router-mode config listening on ``listen`` (no multicast scouting)."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", f'["{listen}"]')
    if connect:
        conf.insert_json5("connect/endpoints", "[" + ",".join(f'"{c}"' for c in connect) + "]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


class CloudBus:
    """Subscriptions and publications of the cloud on the agents' key space."""

    def __init__(
        self,
        listen: str,
        connect: list[str],
        on_telemetry: Callable[[str, str, dict[str, Any]], None],
        on_presence: Callable[[str, str, bool], None],
        on_pong: Callable[[str, str, Pong], None],
        on_event: Callable[[Event], None],
    ) -> None:
        self.listen = listen
        self.connect = connect
        self._on_telemetry = on_telemetry
        self._on_presence = on_presence
        self._on_pong = on_pong
        self._on_event = on_event
        self._session: zenoh.Session | None = None
        self._declared: list[Any] = []
        self.received = 0
        self.rejected = 0

    def open(self) -> None:
        zenoh.init_log_from_env_or("error")
        s = zenoh.open(router_config(self.listen, self.connect))
        self._session = s
        self._declared = [
            s.declare_subscriber(telemetry_pattern(), self._telemetry),
            s.declare_subscriber(f"{PREFIX}/*/*/event", self._event),
            s.declare_subscriber(link_pattern("up"), self._link),
            s.liveliness().declare_subscriber(alive_pattern(), self._alive, history=True),
        ]
        log.info("zenoh router listening on %s", self.listen)

    def close(self) -> None:
        for d in self._declared:
            try:
                d.undeclare()
            except Exception:
                pass
        self._declared = []
        if self._session is not None:
            self._session.close()
            self._session = None

    @property
    def is_open(self) -> bool:
        return self._session is not None and not self._session.is_closed()

    def zid(self) -> str:
        if self._session is None:
            raise BusError("zenoh session is not open")
        return str(self._session.zid())

    # ------------------------------------------------------------ incoming
    def _telemetry(self, sample: zenoh.Sample) -> None:
        self.received += 1
        try:
            kind, agent_id, _ = parse_agent_key(str(sample.key_expr))
            model = UavTelemetry if kind == "uav" else RobotTelemetry
            msg = decode(sample.payload.to_bytes(), model)
        except (ValueError, ValidationError) as exc:
            self.rejected += 1
            log.warning("telemetry on %s rejected: %s", sample.key_expr, exc)
            return
        own_id = msg.vehicle_id if isinstance(msg, UavTelemetry) else msg.robot_id
        if own_id != agent_id:
            self.rejected += 1
            log.warning("telemetry on %s names another agent (%s): rejected", sample.key_expr, own_id)
            return
        self._on_telemetry(kind, agent_id, msg.model_dump(mode="json"))

    def _event(self, sample: zenoh.Sample) -> None:
        try:
            kind, agent_id, _ = parse_agent_key(str(sample.key_expr))
            ev = decode(sample.payload.to_bytes(), Event)
        except (ValueError, ValidationError) as exc:
            log.warning("event on %s rejected: %s", sample.key_expr, exc)
            return
        if ev.source_kind != kind or ev.source_id != agent_id:
            log.warning("event on %s names another source: rejected", sample.key_expr)
            return
        self._on_event(ev)

    def _link(self, sample: zenoh.Sample) -> None:
        try:
            kind, agent_id, rest = parse_agent_key(str(sample.key_expr))
            if rest == "up/ping":
                ping = decode(sample.payload.to_bytes(), Ping)
                pong = Pong(seq=ping.seq, sent_mono_s=ping.sent_mono_s, responder="cloud")
                self._put(link_key(kind, agent_id, "down", "pong"), encode(pong))
            elif rest == "up/pong":
                self._on_pong(kind, agent_id, decode(sample.payload.to_bytes(), Pong))
        except (ValueError, ValidationError) as exc:
            log.warning("link message on %s rejected: %s", sample.key_expr, exc)

    def _alive(self, sample: zenoh.Sample) -> None:
        try:
            kind, agent_id, _ = parse_agent_key(str(sample.key_expr))
        except ValueError:
            return
        self._on_presence(kind, agent_id, sample.kind == zenoh.SampleKind.PUT)

    # ------------------------------------------------------------ outgoing
    def _put(self, key: str, data: bytes) -> None:
        s = self._session
        if s is None:
            return
        try:
            s.put(key, data)
        except Exception as exc:
            log.debug("put %s failed: %s", key, exc)

    def publish(self, key: str, message: Payload) -> None:
        """Publish a protocol payload on ``key`` (dropped if the session is closed)."""
        self._put(key, encode(message))

    def subscribe(self, key_expr: str, model: type[M], callback: Callable[[str, M], None]) -> None:
        """Validate every sample on ``key_expr`` into ``model`` and call ``callback(key, message)``.

        Malformed samples are counted in ``rejected`` and logged. The subscription lives until :meth:`close`.
        """
        if self._session is None:
            raise BusError("zenoh session is not open")

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                msg = decode(sample.payload.to_bytes(), model)
            except ValidationError as exc:
                self.rejected += 1
                log.warning("%s on %s rejected: %s", model.__name__, sample.key_expr, exc)
                return
            callback(str(sample.key_expr), msg)

        self._declared.append(self._session.declare_subscriber(key_expr, on_sample))

    def ping(self, kind: str, agent_id: str, seq: int, sent_mono_s: float) -> None:
        self._put(
            link_key(kind, agent_id, "down", "ping"),
            encode(Ping(seq=seq, sent_mono_s=sent_mono_s, sender="cloud")),
        )

    def command(
        self, kind: str, agent_id: str, name: str, params: dict[str, Any], timeout_s: float
    ) -> CommandAck | None:
        """Send a command as a query and wait for the agent's ack; None when no agent answered in time.

        Blocking: call it from a worker thread, never from an event loop.
        """
        s = self._session
        if s is None:
            raise BusError("zenoh session is not open")
        req = CommandRequest(name=name, params=params, issued_unix_s=time.time(), timeout_s=timeout_s)
        replies = s.get(
            command_key(kind, agent_id),
            payload=encode(req),
            timeout=timeout_s,
            consolidation=zenoh.ConsolidationMode.NONE,
        )
        for reply in replies:
            if reply.ok is None:
                continue
            try:
                return decode(reply.ok.payload.to_bytes(), CommandAck)
            except ValidationError as exc:
                log.warning("malformed ack from %s/%s: %s", kind, agent_id, exc)
        return None
