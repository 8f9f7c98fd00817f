"""The agent end of the cloud link: a Zenoh client session that survives the cloud going away.

:class:`AgentLink` opens a client session to the cloud's router, declares the agent's liveliness token
and command queryable, pings the cloud and answers the cloud's pings (connection diagnostic, thesis
§2.2.2), and publishes telemetry and events. When no pong has come back for ``reconnect_after_s`` it
closes the session and keeps reopening it until the cloud answers again, re-declaring everything.

Commands arrive as Zenoh queries and are answered on the query (one :class:`CommandAck` each). They run
on two worker threads, never on Zenoh's callback thread, so that a slow command never stalls the pings:

* **immediate commands** (flight-safety and everything short: ``land``, ``hold``, ``return``, ``disarm``,
  the robot's ``stop``...) run one at a time, in the order they arrived (FIFO), on the command worker;
* **long commands** (``long_command(name)`` true; by default :func:`is_mission_command`, the
  ``mission_*`` transfers that take tens of seconds on a radio link) run on a worker of their own, so an
  immediate command is never delayed by a transfer. One long command runs at a time: a second one that
  arrives while one runs is refused at once with ``REJECTED`` and a ``busy`` message (``data``:
  ``busy_with``, ``busy_command_id``) rather than queued, because a queued transfer could start after
  the cloud's query for it has already timed out (the cloud would report it lost while the agent went
  on to overwrite or start a mission), and the MAVLink mission protocol serialises transactions anyway.

On a ``tls/`` endpoint the agent proves who it is with the certificate the cloud issued it at enrolment
(:class:`AgentIdentity`, an identity folder of ``ca.pem``, ``cert.pem``, ``key.pem``): the router admits
only certificates of the fleet CA, and its access-control rules let the agent publish only under its own
keys and answer only its own command queryable.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from protocol import (
    CommandAck,
    CommandRequest,
    CommandResult,
    Event,
    LinkMonitor,
    LinkReport,
    LinkState,
    LinkThresholds,
    Ping,
    Pong,
    alive_key,
    command_key,
    decode,
    encode,
    event_key,
    link_key,
    telemetry_key,
)
from protocol.messages import Payload

log = logging.getLogger(__name__)

CommandHandler = Callable[[CommandRequest], CommandAck]
LinkListener = Callable[[LinkState, LinkState], None]
LongCommand = Callable[[str], bool]


def is_mission_command(name: str) -> bool:
    """The default :class:`AgentLink` ``long_command``: the ``mission_*`` commands (mission transfers).

    >>> is_mission_command("mission_upload"), is_mission_command("land"), is_mission_command("")
    (True, False, False)
    """
    return name.startswith("mission_")


class IdentityError(ValueError):
    """An identity folder that cannot be used (a file missing, or a certificate for another agent)."""


@dataclass(frozen=True)
class AgentIdentity:
    """The agent's TLS files: the fleet CA to trust, its certificate (common name = agent id), its key."""

    ca: Path
    cert: Path
    key: Path

    @classmethod
    def from_folder(cls, folder: Path) -> AgentIdentity:
        """The identity folder ``cloudnav agent enroll --out`` wrote; :class:`IdentityError` if incomplete."""
        ident = cls(folder / "ca.pem", folder / "cert.pem", folder / "key.pem")
        missing = [p.name for p in (ident.ca, ident.cert, ident.key) if not p.is_file()]
        if missing:
            raise IdentityError(f"identity folder {folder} lacks {', '.join(missing)}")
        return ident


def zenoh_client_config(endpoint: str, identity: AgentIdentity | None = None) -> zenoh.Config:
    """A client-mode Zenoh config connecting to ``endpoint`` only (no multicast scouting).

    With ``identity``, TLS with the agent's certificate (mutual TLS); a ``tls/`` endpoint needs one.
    """
    if endpoint.startswith("tls/") and identity is None:
        raise IdentityError(f"{endpoint} is a TLS endpoint: the agent needs its identity (--identity)")
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    # the cloud re-opens its router when agents are enrolled or revoked: be back within ~0.1 s
    # (zenoh's first reconnection attempt is otherwise 1 s after the loss)
    retry = {"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2}
    conf.insert_json5("connect/retry", json.dumps(retry))
    if identity is not None:
        conf.insert_json5(
            "transport/link/tls",
            json.dumps(
                {
                    "root_ca_certificate": str(identity.ca),
                    "connect_certificate": str(identity.cert),
                    "connect_private_key": str(identity.key),
                    "enable_mtls": True,
                }
            ),
        )
    return conf


@dataclass(frozen=True)
class AgentLinkConfig:
    """Identity of the agent and the rules of its link."""

    kind: str
    agent_id: str
    endpoint: str = "tls/127.0.0.1:7447"
    thresholds: LinkThresholds = field(default_factory=LinkThresholds)
    reconnect_after_s: float = 3.0
    open_retry_s: float = 0.5
    identity: AgentIdentity | None = None


class AgentLink:
    """Zenoh client session, presence, commands and the on-board connection diagnostic.

    ``on_command`` is called from two threads (see the module docstring): one for the immediate commands,
    one for the long commands, the ones ``long_command(name)`` says are (default
    :func:`is_mission_command`); it must be safe to call while a long command is running.
    """

    def __init__(
        self,
        config: AgentLinkConfig,
        on_command: CommandHandler,
        on_link_change: LinkListener | None = None,
        clock: Callable[[], float] = time.monotonic,
        long_command: LongCommand = is_mission_command,
    ) -> None:
        self.config = config
        self._on_command = on_command
        self._long_command = long_command
        self._on_link_change = on_link_change
        self._clock = clock
        self._lock = threading.RLock()
        self._session: zenoh.Session | None = None
        self._declared: list[Any] = []
        self._monitor = LinkMonitor(config.thresholds, now_s=clock())
        self._state = LinkState.DISCONNECTED
        self._state_since_unix_s = time.time()
        self._seq = 0
        self._stop = threading.Event()
        self._commands: queue.Queue[_Job | None] = queue.Queue()  # immediate commands, FIFO
        self._long_commands: queue.Queue[_Job | None] = queue.Queue()
        self._long_running: CommandRequest | None = None  # the long command accepted and not yet answered
        self._threads: list[threading.Thread] = []
        self._opened_mono_s = 0.0
        self._outbox: list[tuple[str, Payload]] = []

    # ----------------------------------------------------------------- lifecycle
    def start(self) -> None:
        """Start the link threads (session keeper + pinger, command workers). Returns at once."""
        aid = self.config.agent_id
        self._threads = [
            threading.Thread(target=self._run, name=f"link-{aid}", daemon=True),
            threading.Thread(target=self._command_worker, args=(self._commands, False), name=f"cmd-{aid}",
                             daemon=True),
            threading.Thread(target=self._command_worker, args=(self._long_commands, True),
                             name=f"cmd-long-{aid}", daemon=True),
        ]
        for t in self._threads:
            t.start()

    def stop(self, timeout_s: float = 3.0) -> None:
        """Stop the threads and close the session."""
        self._stop.set()
        self._commands.put(None)
        self._long_commands.put(None)
        for t in self._threads:
            t.join(timeout=timeout_s)
        self._close_session()

    # ------------------------------------------------------------------ queries
    def report(self) -> LinkReport:
        """The agent's current view of the link (goes into every telemetry message)."""
        with self._lock:
            return LinkReport(
                state=self._state, rtt_ms=self._monitor.rtt_ms, since_unix_s=self._state_since_unix_s
            )

    @property
    def state(self) -> LinkState:
        """Current link state."""
        with self._lock:
            return self._state

    # ---------------------------------------------------------------- publishing
    def publish_telemetry(self, message: Payload) -> None:
        """Publish a telemetry payload (dropped silently while there is no session)."""
        self._put(telemetry_key(self.config.kind, self.config.agent_id), message)

    OUTBOX_MAX = 200

    def publish_event(self, event: Event) -> None:
        """Publish an event; while the cloud is unreachable it waits in a bounded outbox, sent later."""
        log.info("event %s: %s", event.name, event.message)
        key = event_key(self.config.kind, self.config.agent_id)
        with self._lock:
            if self._session is None or self._state == LinkState.DISCONNECTED:
                self._outbox.append((key, event))
                del self._outbox[: -self.OUTBOX_MAX]
                return
        self._put(key, event)

    def _flush_outbox(self) -> None:
        with self._lock:
            pending, self._outbox = self._outbox, []
        for key, message in pending:
            self._put(key, message)

    def event(self, name: str, message: str = "", severity: str = "info", **data: Any) -> None:
        """Build and publish an :class:`Event` from this agent."""
        self.publish_event(
            Event(
                source_kind=self.config.kind,  # type: ignore[arg-type]
                source_id=self.config.agent_id,
                t_unix_s=time.time(),
                name=name,
                severity=severity,  # type: ignore[arg-type]
                message=message,
                data=data,
            )
        )

    def _put(self, key: str, message: Payload) -> None:
        session = self._session
        if session is None:
            return
        try:
            session.put(key, encode(message))
        except Exception as exc:  # a session closing under us: the keeper reopens it
            log.debug("put on %s failed: %s", key, exc)

    # ------------------------------------------------------------------ internals
    def _open_session(self) -> bool:
        cfg = self.config
        try:
            session = zenoh.open(zenoh_client_config(cfg.endpoint, cfg.identity))
        except Exception as exc:
            log.debug("cloud not reachable at %s: %s", cfg.endpoint, exc)
            return False
        kind, aid = cfg.kind, cfg.agent_id
        declared: list[Any] = [
            session.liveliness().declare_token(alive_key(kind, aid)),
            session.declare_queryable(command_key(kind, aid), self._on_query),
            session.declare_subscriber(link_key(kind, aid, "down", "ping"), self._on_cloud_ping),
            session.declare_subscriber(link_key(kind, aid, "down", "pong"), self._on_cloud_pong),
        ]
        with self._lock:
            self._session = session
            self._declared = declared
            self._opened_mono_s = self._clock()
        log.info("%s/%s connected to the cloud at %s", kind, aid, cfg.endpoint)
        return True

    def _close_session(self) -> None:
        with self._lock:
            session, declared = self._session, self._declared
            self._session, self._declared = None, []
        if session is None:
            return
        for d in declared:
            try:
                d.undeclare()
            except Exception:
                pass
        try:
            session.close()
        except Exception as exc:
            log.debug("closing session: %s", exc)

    def _on_cloud_ping(self, sample: zenoh.Sample) -> None:
        try:
            ping = decode(sample.payload.to_bytes(), Ping)
        except Exception:
            log.warning("malformed ping from the cloud dropped")
            return
        pong = Pong(
            seq=ping.seq,
            sent_mono_s=ping.sent_mono_s,
            responder=self.config.agent_id,
            responder_link=self.report(),
        )
        self._put(link_key(self.config.kind, self.config.agent_id, "up", "pong"), pong)

    def _on_cloud_pong(self, sample: zenoh.Sample) -> None:
        try:
            pong = decode(sample.payload.to_bytes(), Pong)
        except Exception:
            log.warning("malformed pong from the cloud dropped")
            return
        with self._lock:
            self._monitor.pong_received(pong.seq, pong.sent_mono_s, self._clock())
        self._evaluate()

    def _evaluate(self) -> None:
        now = self._clock()
        with self._lock:
            new = self._monitor.state(now)
            old = self._state
            if new == old:
                return
            self._state = new
            self._state_since_unix_s = time.time()
        log.info("link %s -> %s", old.value, new.value)
        if new != LinkState.DISCONNECTED:
            self._flush_outbox()
        if self._on_link_change is not None:
            try:
                self._on_link_change(old, new)
            except Exception:
                log.exception("link listener failed")

    def _run(self) -> None:
        cfg = self.config
        period = cfg.thresholds.ping_period_s
        next_ping = self._clock()
        while not self._stop.is_set():
            if self._session is None:
                if not self._open_session():
                    self._evaluate()
                    self._stop.wait(cfg.open_retry_s)
                    continue
                next_ping = self._clock()
            now = self._clock()
            if now >= next_ping:
                with self._lock:
                    seq = self._seq
                    self._seq += 1
                    self._monitor.ping_sent(seq, now)
                self._put(
                    link_key(cfg.kind, cfg.agent_id, "up", "ping"),
                    Ping(seq=seq, sent_mono_s=now, sender=cfg.agent_id),
                )
                next_ping = now + period
            self._evaluate()
            # a cloud that has not answered for a while is gone: reopen the session until it is back
            last = self._monitor.last_pong_s
            since = last if last is not None and last > self._opened_mono_s else self._opened_mono_s
            if now - since > cfg.reconnect_after_s:
                log.info("no answer from the cloud for %.1f s: reopening the session", now - since)
                self._close_session()
                continue
            self._stop.wait(min(0.05, period))

    def _on_query(self, query: zenoh.Query) -> None:
        """Zenoh's callback for a command: decode it and hand it to its worker (never runs the command)."""
        payload = query.payload
        try:
            request: CommandRequest | Exception = decode(
                payload.to_bytes() if payload is not None else b"", CommandRequest)
        except Exception as exc:  # answered INVALID by the command worker
            request = exc
        if isinstance(request, Exception) or not self._is_long(request.name):
            self._commands.put(_Job(query, request))
            return
        with self._lock:
            running = self._long_running
            if running is None:
                self._long_running = request
        if running is None:
            self._long_commands.put(_Job(query, request))
            return
        log.warning("command %s refused: %s is still running", request.name, running.name)
        busy = CommandAck(
            command_id=request.command_id,
            result=CommandResult.REJECTED,
            message=f"busy: {running.name} ({running.command_id}) is still running; one long command "
                    f"runs at a time, send {request.name} again when it has been acknowledged",
            t_unix_s=time.time(),
            data={"busy_with": running.name, "busy_command_id": running.command_id},
        )
        self._reply(query, busy)

    def _is_long(self, name: str) -> bool:
        try:
            return bool(self._long_command(name))
        except Exception:  # a broken predicate must not delay a command: run it as an immediate one
            log.exception("long_command(%r) failed: handled as an immediate command", name)
            return False

    def _command_worker(self, jobs: queue.Queue[_Job | None], long: bool) -> None:
        while True:
            job = jobs.get()
            if job is None:
                return
            ack: CommandAck | None = None
            try:
                ack = self._ack_for(job.request)
            except Exception:
                log.exception("command handling failed")
            finally:
                if long:  # freed before the reply: the cloud may send the next one as soon as it hears
                    with self._lock:
                        self._long_running = None
            if ack is not None:
                self._reply(job.query, ack)
            else:
                _drop(job.query)

    def _ack_for(self, request: CommandRequest | Exception) -> CommandAck:
        if isinstance(request, Exception):
            return CommandAck(
                command_id="",
                result=CommandResult.INVALID,
                message=f"malformed command: {request}",
                t_unix_s=time.time(),
            )
        try:
            return self._on_command(request)
        except Exception as exc:
            log.exception("command %s failed", request.name)
            return CommandAck(
                command_id=request.command_id,
                result=CommandResult.FAILED,
                message=str(exc),
                t_unix_s=time.time(),
            )

    @staticmethod
    def _reply(query: zenoh.Query, ack: CommandAck) -> None:
        try:
            query.reply(query.key_expr, encode(ack))
        except Exception as exc:  # the session closed under the query: the cloud's get times out
            log.warning("reply to command %s failed: %s", ack.command_id or "(malformed)", exc)
        finally:
            _drop(query)


@dataclass(frozen=True)
class _Job:
    """A command query and its decoded request (or why it could not be decoded)."""

    query: zenoh.Query
    request: CommandRequest | Exception


def _drop(query: zenoh.Query) -> None:
    """End a query (its final reply goes out): the cloud's ``get`` then returns at once."""
    try:
        query.drop()
    except Exception:
        pass
