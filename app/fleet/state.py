"""Fleet state held by an API process: the latest telemetry and the cloud-side link diagnostic per agent.

Fed from the Zenoh bus threads, read by the routes and the WebSocket streams; thread-safe. Every change
bumps a global version and the agent's own, so a stream can send "what changed since I last sent".
Durable facts (registry, last state) are persisted by :class:`app.fleet.service.FleetService`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from protocol import LinkMonitor, LinkState, LinkThresholds


@dataclass
class _Entry:
    kind: str
    agent_id: str
    first_seen_unix_s: float
    last_seen_unix_s: float
    monitor: LinkMonitor
    telemetry: dict[str, Any] | None = None
    present: bool = False
    link_state: LinkState = LinkState.DISCONNECTED
    link_since_unix_s: float = field(default_factory=time.time)
    agent_link: dict[str, Any] | None = None  # what the agent says of the link (its last pong/telemetry)
    hold: dict[str, Any] | None = None  # the operator hold, as the API shows it (app.fleet.holds)
    version: int = 0
    dirty: bool = True  # not yet persisted
    seq: int = 0


@dataclass(frozen=True)
class AgentView:
    """A read-only snapshot of one agent, as the API shows it."""

    kind: str
    agent_id: str
    first_seen_unix_s: float
    last_seen_unix_s: float
    present: bool
    link_state: str
    link_rtt_ms: float | None
    link_since_unix_s: float
    agent_link: dict[str, Any] | None
    telemetry: dict[str, Any] | None
    version: int
    hold: dict[str, Any] | None = None

    def public(self) -> dict[str, Any]:
        """JSON-ready form used by REST and the WebSocket stream."""
        return {
            "kind": self.kind,
            "id": self.agent_id,
            "first_seen_unix_s": self.first_seen_unix_s,
            "last_seen_unix_s": self.last_seen_unix_s,
            "present": self.present,
            "link": {
                "state": self.link_state,
                "rtt_ms": self.link_rtt_ms,
                "since_unix_s": self.link_since_unix_s,
                "agent_view": self.agent_link,
            },
            "telemetry": self.telemetry,
            "hold": self.hold,
        }


@dataclass(frozen=True)
class FleetChange:
    """A link state change the cloud observed (becomes an event and an operator alert)."""

    kind: str
    agent_id: str
    old: LinkState
    new: LinkState
    rtt_ms: float | None


Listener = Callable[[], None]


class FleetState:
    """Thread-safe fleet registry in memory."""

    def __init__(self, thresholds: LinkThresholds, clock: Callable[[], float] = time.monotonic) -> None:
        self.thresholds = thresholds
        self._clock = clock
        self._lock = threading.Lock()
        self._entries: dict[tuple[str, str], _Entry] = {}
        self._version = 0
        self._listeners: list[Listener] = []

    # ------------------------------------------------------------- listeners
    def add_listener(self, listener: Listener) -> None:
        """``listener()`` is called (from any thread) after every change."""
        with self._lock:
            self._listeners.append(listener)

    def remove_listener(self, listener: Listener) -> None:
        with self._lock:
            if listener in self._listeners:
                self._listeners.remove(listener)

    def _notify(self) -> None:
        for listener in list(self._listeners):
            try:
                listener()
            except Exception:
                pass

    # --------------------------------------------------------------- updates
    def _entry(self, kind: str, agent_id: str) -> tuple[_Entry, bool]:
        key = (kind, agent_id)
        e = self._entries.get(key)
        if e is not None:
            return e, False
        now = time.time()
        e = _Entry(kind, agent_id, now, now, LinkMonitor(self.thresholds, self._clock()))
        self._entries[key] = e
        return e, True

    def _touch(self, e: _Entry) -> None:
        self._version += 1
        e.version = self._version
        e.dirty = True

    def load(
        self, kind: str, agent_id: str, first_seen: float, last_seen: float, last_state: dict[str, Any] | None
    ) -> None:
        """Restore a persisted agent (as disconnected until it talks again)."""
        with self._lock:
            e, _ = self._entry(kind, agent_id)
            e.first_seen_unix_s, e.last_seen_unix_s = first_seen, last_seen
            e.telemetry = last_state
            e.monitor.set_peer_present(False)
            self._touch(e)
            e.dirty = False
        self._notify()

    def on_telemetry(self, kind: str, agent_id: str, telemetry: dict[str, Any]) -> bool:
        """Store the latest telemetry; returns True when the agent is new (first contact)."""
        with self._lock:
            e, new = self._entry(kind, agent_id)
            e.telemetry = telemetry
            e.last_seen_unix_s = time.time()
            e.agent_link = telemetry.get("link")
            if not e.present:
                e.present = True
                e.monitor.set_peer_present(True)
            self._touch(e)
        self._notify()
        return new

    def on_presence(self, kind: str, agent_id: str, present: bool) -> bool:
        """Liveliness token appeared or vanished; returns True when the agent is new."""
        with self._lock:
            e, new = self._entry(kind, agent_id)
            e.present = present
            e.monitor.set_peer_present(present)
            if present:
                e.last_seen_unix_s = time.time()
            self._touch(e)
        self._notify()
        return new

    def on_pong(
        self, kind: str, agent_id: str, seq: int, sent_mono_s: float, agent_link: dict[str, Any] | None
    ) -> None:
        """A pong to one of the cloud's pings."""
        with self._lock:
            e = self._entries.get((kind, agent_id))
            if e is None:
                return
            if not e.present:  # talking, so present (a liveliness sample may still be on its way)
                e.present = True
                e.monitor.set_peer_present(True)
            e.monitor.pong_received(seq, sent_mono_s, self._clock())
            if agent_link is not None:
                e.agent_link = agent_link

    def next_pings(self) -> list[tuple[str, str, int, float]]:
        """Allocate the next ping for every present agent: ``(kind, id, seq, sent_mono_s)``."""
        now = self._clock()
        out = []
        with self._lock:
            for e in self._entries.values():
                if not e.present:
                    continue
                e.seq += 1
                e.monitor.ping_sent(e.seq, now)
                out.append((e.kind, e.agent_id, e.seq, now))
        return out

    def evaluate(self) -> list[FleetChange]:
        """Apply the link rule to every agent; returns the state changes."""
        now = self._clock()
        changes = []
        with self._lock:
            for e in self._entries.values():
                new = e.monitor.state(now)
                if new != e.link_state:
                    changes.append(FleetChange(e.kind, e.agent_id, e.link_state, new, e.monitor.rtt_ms))
                    e.link_state = new
                    e.link_since_unix_s = time.time()
                    self._touch(e)
        if changes:
            self._notify()
        return changes

    def set_hold(self, kind: str, agent_id: str, hold: dict[str, Any] | None) -> None:
        """Show an operator hold (None: released) on a known agent (an unknown one is ignored)."""
        with self._lock:
            e = self._entries.get((kind, agent_id))
            if e is None:
                return
            e.hold = hold
            self._touch(e)
        self._notify()

    def remove(self, kind: str, agent_id: str) -> bool:
        """Forget an agent (retired); False when it was not known. It is registered again if it talks."""
        with self._lock:
            e = self._entries.pop((kind, agent_id), None)
            if e is not None:
                self._version += 1
        if e is not None:
            self._notify()
        return e is not None

    # ---------------------------------------------------------------- reads
    @property
    def version(self) -> int:
        return self._version

    def _view(self, e: _Entry) -> AgentView:
        return AgentView(
            e.kind,
            e.agent_id,
            e.first_seen_unix_s,
            e.last_seen_unix_s,
            e.present,
            e.link_state.value,
            e.monitor.rtt_ms if e.link_state != LinkState.DISCONNECTED else None,
            e.link_since_unix_s,
            e.agent_link,
            e.telemetry,
            e.version,
            e.hold,
        )

    def views(self, kind: str | None = None) -> list[AgentView]:
        """Snapshot of every agent (of ``kind``), sorted by kind then id."""
        with self._lock:
            es = sorted(self._entries.values(), key=lambda e: (e.kind, e.agent_id))
            return [self._view(e) for e in es if kind is None or e.kind == kind]

    def view(self, kind: str, agent_id: str) -> AgentView | None:
        with self._lock:
            e = self._entries.get((kind, agent_id))
            return self._view(e) if e is not None else None

    def changed_since(self, versions: dict[tuple[str, str], int]) -> list[AgentView]:
        """Agents whose version is newer than in ``versions`` (the stream's bookkeeping)."""
        with self._lock:
            return [self._view(e) for key, e in self._entries.items() if e.version > versions.get(key, -1)]

    def take_dirty(self) -> list[AgentView]:
        """Agents changed since the last call (for persistence); clears their dirty flag."""
        with self._lock:
            out = [self._view(e) for e in self._entries.values() if e.dirty]
            for e in self._entries.values():
                e.dirty = False
            return out
