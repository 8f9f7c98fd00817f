"""FleetService: the fleet state, the Zenoh bus, persistence and the event log, wired together.

Lives in an API process (opened in its lifespan). Threads: a pinger that also applies the link rule
every ping period (so a late or lost link is known within about one period of the threshold), and a
persister that writes changed agents to the store (new agents at once).
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from app.fleet.bus import CloudBus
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
        self.bus: CloudBus | None = None
        self._stop = threading.Event()
        self._persist_now = threading.Event()
        self._threads: list[threading.Thread] = []
        self._events_lock = threading.Lock()
        self._recent_events: collections.deque[dict[str, Any]] = collections.deque(maxlen=500)
        self._pending_events: list[EventRecord] = []
        self._event_listeners: list[EventListener] = []
        self.telemetry_count = 0

    # -------------------------------------------------------------- lifecycle
    def start(self) -> None:
        for row in self.store.list_agents():
            self.state.load(
                row.kind, row.agent_id, row.first_seen_unix_s, row.last_seen_unix_s, row.last_state
            )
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
            )
            self.bus.open()
        self._threads = [
            threading.Thread(target=self._pinger, name="fleet-pinger", daemon=True),
            threading.Thread(target=self._persister, name="fleet-persister", daemon=True),
        ]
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
