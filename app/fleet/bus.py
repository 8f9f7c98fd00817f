"""The cloud end of the Zenoh link: a router session agents connect to as clients.

Thin adapter: it validates incoming payloads into :mod:`protocol` models once, at the edge, and hands
them to callbacks; it sends pings, pongs and command queries. Opened after any ``fork()`` (a Zenoh
session does not survive one).

On a ``tls/`` endpoint the router requires mutual TLS with the fleet CA and enforces Zenoh's access
control for the enrolled agents (:mod:`app.fleet.acl`); :meth:`CloudBus.reload` re-opens it with the
current enrolments. A payload naming another agent than the key it came on is rejected, counted in
``spoofed`` and reported to ``on_spoofed``.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

import zenoh
from pydantic import ValidationError

from app.fleet.acl import access_control, is_tls, router_tls
from app.fleet.pki import Enrolment, Pki, router_names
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


SpoofListener = Callable[[str, str, str, str], None]


def router_config(
    listen: str,
    connect: list[str] | None = None,
    pki: Pki | None = None,
    enrolments: Iterable[Enrolment] = (),
) -> zenoh.Config:
    """Router-mode config listening on ``listen`` (no multicast scouting).

    A ``tls/`` endpoint needs ``pki``: mutual TLS against its CA and the access-control rules of
    ``enrolments`` (the active ones).
    """
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", json.dumps([listen]))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
    else:  # nothing to discover: open at once (a router otherwise waits 0.5 s, which a reload would pay)
        conf.insert_json5("scouting/delay", "0")
    conf.insert_json5("scouting/multicast/enabled", "false")
    if is_tls(listen):
        if pki is None:
            raise BusError(f"{listen} is a TLS endpoint: the router needs the fleet CA")
        conf.insert_json5("transport/link/tls", json.dumps(router_tls(pki)))
        conf.insert_json5("access_control", json.dumps(access_control(enrolments)))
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
        pki: Pki | None = None,
        on_spoofed: SpoofListener | None = None,
    ) -> None:
        self.listen = listen
        self.connect = connect
        self.pki = pki
        self._on_telemetry = on_telemetry
        self._on_presence = on_presence
        self._on_pong = on_pong
        self._on_event = on_event
        self._on_spoofed = on_spoofed
        self._session: zenoh.Session | None = None
        self._declared: list[Any] = []
        self._extra: list[tuple[str, Callable[[zenoh.Sample], None]]] = []  # re-declared on reload
        self._lock = threading.RLock()
        self.received = 0
        self.rejected = 0
        self.spoofed = 0
        self.reloads = 0
        self.enrolled: list[Enrolment] = []

    @property
    def secure(self) -> bool:
        """Whether the router enforces mutual TLS and the access-control rules."""
        return is_tls(self.listen)

    def open(self) -> None:
        zenoh.init_log_from_env_or("error")
        with self._lock:
            self.enrolled = []
            if self.secure:
                if self.pki is None:
                    raise BusError(f"{self.listen} is a TLS endpoint: the router needs the fleet CA")
                self.pki.ensure(router_names(self.listen))
                self.enrolled = self.pki.active()
            else:
                log.warning("zenoh router on %s WITHOUT TLS or access control: any client may publish, "
                            "subscribe and command agents (use a tls/ endpoint)", self.listen)
            s = self._open_retrying()
            self._session = s
            self._declared = [
                s.declare_subscriber(telemetry_pattern(), self._telemetry),
                s.declare_subscriber(f"{PREFIX}/*/*/event", self._event),
                s.declare_subscriber(link_pattern("up"), self._link),
                s.liveliness().declare_subscriber(alive_pattern(), self._alive, history=True),
                *(s.declare_subscriber(k, cb) for k, cb in self._extra),
            ]
        log.info("zenoh router listening on %s (%s)", self.listen,
                 f"mutual TLS, {len(self.enrolled)} enrolled agents" if self.secure else "plain")

    def _open_retrying(self, timeout_s: float = 3.0) -> zenoh.Session:
        conf_args = (self.listen, self.connect, self.pki, self.enrolled)
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                return zenoh.open(router_config(*conf_args))
            except zenoh.ZError:
                if time.monotonic() > deadline:  # the old listener may take a moment to free its port
                    raise
                time.sleep(0.02)

    def close(self) -> None:
        with self._lock:
            for d in self._declared:
                try:
                    d.undeclare()
                except Exception:
                    pass
            self._declared = []
            if self._session is not None:
                self._session.close()
                self._session = None

    def reload(self) -> float:
        """Re-open the router with the current enrolments (Zenoh reads its access control once, at open).

        Every transport closes: revoked agents are cut off, the others reconnect in about 0.1 s and
        re-declare their tokens, subscribers and queryables. Returns the seconds the router was down.
        """
        with self._lock:
            t0 = time.monotonic()
            self.close()
            self.open()
            self.reloads += 1
            return time.monotonic() - t0

    def links(self) -> list[tuple[str, str | None]]:
        """``(zid, certificate common name)`` of every client connected to the router."""
        s = self._session
        if s is None:
            return []
        return [(str(link.zid), link.auth_identifier) for link in s.info.links()]

    def present(self) -> set[tuple[str, str]]:
        """``(kind, id)`` of every liveliness token the router knows now (a query, 1 s at most)."""
        s = self._session
        out: set[tuple[str, str]] = set()
        if s is None:
            return out
        for reply in s.liveliness().get(alive_pattern(), timeout=1.0):
            if reply.ok is not None:
                try:
                    kind, agent_id, _ = parse_agent_key(str(reply.ok.key_expr))
                except ValueError:
                    continue
                out.add((kind, agent_id))
        return out

    def _spoof(self, kind: str, agent_id: str, claimed: str, key: str) -> None:
        self.rejected += 1
        self.spoofed += 1
        log.warning("%s names another agent (%r): rejected", key, claimed)
        if self._on_spoofed is not None:
            self._on_spoofed(kind, agent_id, claimed, key)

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
            self._spoof(kind, agent_id, own_id, str(sample.key_expr))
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
            self._spoof(kind, agent_id, f"{ev.source_kind}/{ev.source_id}", str(sample.key_expr))
            return
        self._on_event(ev)

    def _link(self, sample: zenoh.Sample) -> None:
        try:
            kind, agent_id, rest = parse_agent_key(str(sample.key_expr))
            if rest == "up/ping":
                ping = decode(sample.payload.to_bytes(), Ping)
                if ping.sender != agent_id:
                    self._spoof(kind, agent_id, ping.sender, str(sample.key_expr))
                    return
                pong = Pong(seq=ping.seq, sent_mono_s=ping.sent_mono_s, responder="cloud")
                self._put(link_key(kind, agent_id, "down", "pong"), encode(pong))
            elif rest == "up/pong":
                pong = decode(sample.payload.to_bytes(), Pong)
                if pong.responder != agent_id:
                    self._spoof(kind, agent_id, pong.responder, str(sample.key_expr))
                    return
                self._on_pong(kind, agent_id, pong)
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

        Malformed samples are counted in ``rejected`` and logged; a payload whose ``robot_id`` or
        ``vehicle_id`` is not the agent of its key is rejected as spoofed. The subscription lives until
        :meth:`close` (re-declared by :meth:`reload`).
        """
        def on_sample(sample: zenoh.Sample) -> None:
            key = str(sample.key_expr)
            try:
                msg = decode(sample.payload.to_bytes(), model)
            except ValidationError as exc:
                self.rejected += 1
                log.warning("%s on %s rejected: %s", model.__name__, key, exc)
                return
            claimed = getattr(msg, "robot_id", None) or getattr(msg, "vehicle_id", None)
            if claimed is not None:
                try:
                    kind, agent_id, _ = parse_agent_key(key)
                except ValueError:
                    kind, agent_id = "", ""
                if claimed != agent_id:
                    self._spoof(kind, agent_id, str(claimed), key)
                    return
            callback(key, msg)

        with self._lock:
            if self._session is None:
                raise BusError("zenoh session is not open")
            self._extra.append((key_expr, on_sample))
            self._declared.append(self._session.declare_subscriber(key_expr, on_sample))

    def subscribe_bytes(self, key_expr: str, callback: Callable[[str, bytes, bytes | None], None]) -> None:
        """Call ``callback(key, payload, attachment)`` with the raw bytes of every sample on ``key_expr``
        (binary topics such as camera frames: the callback validates them). Lives until :meth:`close`
        (re-declared by :meth:`reload`)."""
        def on_sample(sample: zenoh.Sample) -> None:
            att = sample.attachment
            callback(str(sample.key_expr), bytes(sample.payload.to_bytes()),
                     None if att is None else bytes(att.to_bytes()))

        with self._lock:
            if self._session is None:
                raise BusError("zenoh session is not open")
            self._extra.append((key_expr, on_sample))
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
        try:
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
        except zenoh.ZError as exc:  # the router re-opened under the query
            log.warning("command %s to %s/%s lost: %s", name, kind, agent_id, exc)
        return None
