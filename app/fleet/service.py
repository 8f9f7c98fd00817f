"""FleetService: the fleet state, the Zenoh bus, persistence and the event log, wired together.

Lives in an API process (opened in its lifespan). Threads: a pinger that also applies the link rule
every ping period (so a late or lost link is known within about one period of the threshold), a
persister that writes changed agents to the store (new agents at once), and, on a TLS bus, a watcher of
the fleet CA's enrolments (``<data_dir>/pki``) that re-opens the router with new access-control rules
when an agent is enrolled or revoked by another process (``cloudnav agent enroll|revoke``).
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from app.fleet.bus import CloudBus
from app.fleet.holds import Holds
from app.fleet.pki import AgentNotEnrolled, Enrolment, Identity, Pki
from app.fleet.state import FleetChange, FleetState
from app.settings import Settings
from app.store import AgentRecord, EventRecord, Store
from protocol import CommandAck, Event, LinkState, LinkThresholds, Pong, Severity

log = logging.getLogger(__name__)

EventListener = Callable[[dict[str, Any]], None]


def _event_public(e: Event | EventRecord) -> dict[str, Any]:
    return {
        "event_id": e.event_id,
        "source_kind": e.source_kind,
        "source_id": e.source_id,
        "t_unix_s": e.t_unix_s,
        "name": e.name,
        "severity": str(e.severity),
        "message": e.message,
        "data": e.data,
    }


class FleetService:
    """Everything the API needs about the fleet."""

    def __init__(self, settings: Settings, store: Store) -> None:
        self.settings = settings
        self.store = store
        self.thresholds = LinkThresholds(
            degraded_rtt_ms=settings.fleet.degraded_rtt_ms,
            loss_timeout_s=settings.fleet.loss_timeout_s,
            ping_period_s=settings.fleet.ping_period_s,
        )
        self.state = FleetState(self.thresholds)
        self.holds = Holds(store, self.state)
        self._flush_lock = threading.Lock()  # a retirement is not undone by a flush of an older view
        self.bus: CloudBus | None = None
        self._stop = threading.Event()
        self._persist_now = threading.Event()
        self._threads: list[threading.Thread] = []
        self._events_lock = threading.Lock()
        self._recent_events: collections.deque[dict[str, Any]] = collections.deque(maxlen=500)
        self._pending_events: list[EventRecord] = []
        self._event_listeners: list[EventListener] = []
        self.telemetry_count = 0
        self.pki = Pki(settings.data_dir / "pki", lock_timeout_s=settings.fleet.pki_lock_timeout_s)
        self._pki_fingerprint = ""
        self._reload_lock = threading.Lock()
        self._spoof_alerted: dict[tuple[str, str], float] = {}
        self.spoof_alert_interval_s = 10.0
        #: seconds from the last revocation to the router running without the agent's transport
        self.last_revocation_s: float | None = None

    # -------------------------------------------------------------- lifecycle
    def start(self) -> None:
        for row in self.store.list_agents():
            self.state.load(
                row.kind, row.agent_id, row.first_seen_unix_s, row.last_seen_unix_s, row.last_state
            )
        self.holds.load()
        for ev in reversed(self.store.recent_events(100)):
            self._recent_events.append(_event_public(ev))
        if self.settings.zenoh.enabled:
            self.bus = CloudBus(
                self.settings.zenoh.listen,
                self.settings.zenoh.connect,
                on_telemetry=self._on_telemetry,
                on_presence=self._on_presence,
                on_pong=self._on_pong,
                on_event=self._on_agent_event,
                pki=self.pki,
                on_spoofed=self._on_spoofed,
            )
            self._pki_fingerprint = self.pki.fingerprint()
            self.bus.open()
        self._threads = [
            threading.Thread(target=self._pinger, name="fleet-pinger", daemon=True),
            threading.Thread(target=self._persister, name="fleet-persister", daemon=True),
        ]
        if self.bus is not None and self.bus.secure:
            self._threads.append(threading.Thread(target=self._pki_watcher, name="fleet-pki", daemon=True))
        for t in self._threads:
            t.start()

    def stop(self) -> None:
        self._stop.set()
        self._persist_now.set()
        for t in self._threads:
            t.join(timeout=5)
        self._flush()
        if self.bus is not None:
            self.bus.close()

    # ------------------------------------------------------------ bus inputs
    def _on_telemetry(self, kind: str, agent_id: str, telemetry: dict[str, Any]) -> None:
        self.telemetry_count += 1
        if self.state.on_telemetry(kind, agent_id, telemetry):
            log.info("registered %s %s on first contact", kind, agent_id)
            self._persist_now.set()

    def _on_presence(self, kind: str, agent_id: str, present: bool) -> None:
        if self.state.on_presence(kind, agent_id, present):
            self._persist_now.set()
        self._apply_changes(self.state.evaluate())

    def _on_pong(self, kind: str, agent_id: str, pong: Pong) -> None:
        link = pong.responder_link.model_dump(mode="json") if pong.responder_link is not None else None
        self.state.on_pong(kind, agent_id, pong.seq, pong.sent_mono_s, link)

    def _on_agent_event(self, event: Event) -> None:
        self._record_event(event)

    def _on_spoofed(self, kind: str, agent_id: str, claimed: str, key: str) -> None:
        """A payload named another agent than its key: an alert (at most one per agent per interval)."""
        now = time.monotonic()
        last = self._spoof_alerted.get((kind, agent_id))
        if last is not None and now - last < self.spoof_alert_interval_s:
            return
        self._spoof_alerted[(kind, agent_id)] = now
        self._record_event(
            Event(
                source_kind="cloud",
                source_id=agent_id,
                t_unix_s=time.time(),
                name="bus.spoofed_id",
                severity=Severity.CRITICAL,
                message=f"rejected a message on {key} that names {claimed!r}, not {kind} {agent_id!r}",
                data={"kind": kind, "key": key, "claimed_id": claimed,
                      "rejected_total": self.bus.spoofed if self.bus is not None else None},
            )
        )

    # ------------------------------------------------------------ enrolment
    @property
    def bus_secured(self) -> bool:
        """Whether the bus enforces mutual TLS and the access-control rules."""
        return self.bus is not None and self.bus.secure

    def enrolments(self) -> list[Enrolment]:
        """Every agent the fleet CA has enrolled, revoked ones included."""
        return self.pki.enrolments()

    def enrol(self, agent_id: str, kind: str, actor: str) -> tuple[Enrolment, Identity]:
        """Issue an agent's certificate and key (returned once, never kept) and let it on the bus.

        Raises ``ValueError`` (bad id or kind) and :class:`~app.fleet.pki.PkiError` subclasses.
        """
        rec, identity = self.pki.enrol(agent_id, kind)
        self._audit("agent.enrolled", Severity.INFO, rec, actor, f"{kind} {agent_id} enrolled by {actor}")
        self.reload_access_control()
        return rec, identity

    def revoke(self, agent_id: str, actor: str) -> Enrolment:
        """Revoke an agent: its id is denied everything and its open transport is closed at once."""
        t0 = time.monotonic()
        rec = self.pki.revoke(agent_id)
        self.reload_access_control()
        self.last_revocation_s = time.monotonic() - t0
        self._audit(
            "agent.revoked", Severity.WARNING, rec, actor,
            f"{rec.kind} {agent_id} revoked by {actor}: cut off the bus in {self.last_revocation_s:.3f} s",
        )
        return rec

    def retire(self, kind: str, agent_id: str, actor: str) -> Enrolment | None:
        """Remove an agent from the registry for good: its enrolment (if it has an active one of this kind) is
        revoked first, so it cannot come back on a secured bus; then it leaves the fleet state and the store
        (its hold too). Returns the revoked enrolment (None: it had none). An agent that talks again with a
        valid identity (or on an unsecured bus) is registered again, as on first contact."""
        rec: Enrolment | None = None
        try:
            enrolment = self.pki.enrolment(agent_id)
        except AgentNotEnrolled:
            enrolment = None
        if enrolment is not None and enrolment.kind == kind and enrolment.active:
            rec = self.revoke(agent_id, actor)
        with self._flush_lock:
            self.state.remove(kind, agent_id)
            self.store.delete_agent(kind, agent_id)
        revoked = f"; its certificate (serial {rec.serial_hex}) is revoked" if rec is not None else ""
        message = f"{kind} {agent_id} retired by {actor}: removed from the registry{revoked}"
        log.warning("%s", message)
        self._record_event(Event(source_kind="cloud", source_id=agent_id, t_unix_s=time.time(),
                                 name="agent.retired", severity=Severity.WARNING, message=message,
                                 data={"kind": kind, "actor": actor, "revoked": rec is not None}))
        self._persist_now.set()
        return rec

    def _audit(self, name: str, severity: Severity, rec: Enrolment, actor: str, message: str) -> None:
        log.warning("%s", message)
        self._record_event(
            Event(
                source_kind="cloud",
                source_id=rec.agent_id,
                t_unix_s=time.time(),
                name=name,
                severity=severity,
                message=message,
                data={"kind": rec.kind, "serial": rec.serial_hex, "actor": actor,
                      "bus_secured": self.bus_secured},
            )
        )
        self._persist_now.set()

    def reload_access_control(self) -> None:
        """Re-open the router when the enrolled agents changed (Zenoh reads its rules at open only)."""
        if self.bus is None or not self.bus.secure:
            return
        with self._reload_lock:
            fingerprint = self.pki.fingerprint()
            if fingerprint == self._pki_fingerprint:
                return
            before = {(e.kind, e.agent_id) for e in self.bus.enrolled}
            down_s = self.bus.reload()
            self._pki_fingerprint = fingerprint
            after = {(e.kind, e.agent_id) for e in self.bus.enrolled}
            log.info("router re-opened with %d enrolled agents in %.3f s", len(after), down_s)
            for kind, agent_id in before - after:  # revoked: its token went with its transport
                self._on_presence(kind, agent_id, False)
        threading.Thread(target=self._reconcile_presence, name="fleet-presence", daemon=True).start()

    def _reconcile_presence(self, after_s: float = 3.0) -> None:
        """After a re-open: an agent whose token did not come back is gone (no delete was seen)."""
        if self._stop.wait(after_s) or self.bus is None:
            return
        try:
            alive = self.bus.present()
        except Exception as exc:
            log.debug("presence query failed: %s", exc)
            return
        for v in self.state.views():
            if v.present and (v.kind, v.agent_id) not in alive:
                self._on_presence(v.kind, v.agent_id, False)

    def _pki_watcher(self, period_s: float = 0.1) -> None:
        while not self._stop.wait(period_s):
            try:
                if self.pki.fingerprint() != self._pki_fingerprint:
                    self.reload_access_control()
            except Exception:
                log.exception("re-opening the router for new enrolments failed; retrying")

    # ---------------------------------------------------------------- events
    def add_event_listener(self, listener: EventListener) -> None:
        with self._events_lock:
            self._event_listeners.append(listener)

    def remove_event_listener(self, listener: EventListener) -> None:
        with self._events_lock:
            if listener in self._event_listeners:
                self._event_listeners.remove(listener)

    def recent_events(self, limit: int = 100) -> list[dict[str, Any]]:
        with self._events_lock:
            return list(self._recent_events)[-limit:][::-1]

    def record_event(self, event: Event) -> None:
        """Log an event (from an agent, the cloud or a service): kept, persisted, pushed to the streams."""
        self._record_event(event)

    def _record_event(self, event: Event) -> None:
        public = _event_public(event)
        row = EventRecord(
            event.event_id,
            event.source_kind,
            event.source_id,
            event.t_unix_s,
            event.name,
            str(event.severity),
            event.message,
            event.data,
        )
        with self._events_lock:
            self._recent_events.append(public)
            self._pending_events.append(row)
            listeners = list(self._event_listeners)
        for listener in listeners:
            try:
                listener(public)
            except Exception:
                pass

    def _apply_changes(self, changes: list[FleetChange]) -> None:
        for c in changes:
            severity = {LinkState.CONNECTED: Severity.INFO, LinkState.DEGRADED: Severity.WARNING}.get(
                c.new, Severity.CRITICAL
            )
            rtt = (
                f" (rtt {c.rtt_ms:.0f} ms)"
                if c.rtt_ms is not None and c.new != LinkState.DISCONNECTED
                else ""
            )
            self._record_event(
                Event(
                    source_kind="cloud",
                    source_id=c.agent_id,
                    t_unix_s=time.time(),
                    name=f"link.{c.new.value}",
                    severity=severity,
                    message=f"{c.kind} {c.agent_id}: link {c.old.value} -> {c.new.value}{rtt}",
                    data={"kind": c.kind, "old": c.old.value, "new": c.new.value, "rtt_ms": c.rtt_ms},
                )
            )
            log.info("link %s/%s %s -> %s", c.kind, c.agent_id, c.old.value, c.new.value)
        if changes:
            self._persist_now.set()

    # --------------------------------------------------------------- threads
    def _pinger(self) -> None:
        period = self.thresholds.ping_period_s
        while not self._stop.wait(period / 2):
            if self.bus is not None:
                for kind, agent_id, seq, sent in self.state.next_pings():
                    self.bus.ping(kind, agent_id, seq, sent)
            self._apply_changes(self.state.evaluate())
            # second evaluation half a period later keeps detection latency at about period/2
            if self._stop.wait(period / 2):
                return
            self._apply_changes(self.state.evaluate())

    def _persister(self) -> None:
        while not self._stop.is_set():
            self._persist_now.wait(self.settings.fleet.persist_interval_s)
            self._persist_now.clear()
            try:
                self._flush()
            except Exception:
                log.exception("persisting the fleet failed; retrying next period")

    def _flush(self) -> None:
        with self._flush_lock:
            self._flush_locked()

    def _flush_locked(self) -> None:
        dirty = self.state.take_dirty()
        rows = [
            AgentRecord(
                v.kind,
                v.agent_id,
                v.first_seen_unix_s,
                v.last_seen_unix_s,
                v.telemetry,
                v.link_state,
                v.link_rtt_ms,
            )
            for v in dirty
        ]
        with self._events_lock:
            events, self._pending_events = self._pending_events, []
        try:
            self.store.upsert_agents(rows)
            self.store.add_events(events)
        except Exception:
            with self._events_lock:  # keep them for the next try: nothing is lost on a store hiccup
                self._pending_events[:0] = events
            raise

    # -------------------------------------------------------------- commands
    def command(
        self, kind: str, agent_id: str, name: str, params: dict[str, Any], timeout_s: float
    ) -> CommandAck | None:
        """Send a command to an agent and wait for its ack (blocking)."""
        if self.bus is None:
            return None
        return self.bus.command(kind, agent_id, name, params, timeout_s)
