"""FleetService on a real TLS router: revocation cuts an agent off (timed); spoofed ids rejected, alerted."""

from __future__ import annotations

import threading
import time

import pytest

from app.fleet.pki import Pki
from protocol import Event, UavTelemetry, alive_key, encode, event_key, telemetry_key, telemetry_pattern
from tests.app.fleet.conftest import Fleet, Pump, uav_telemetry, wait_for

pytestmark = pytest.mark.timeout(60)


class Arrivals:
    """When each agent's telemetry reached the cloud (monotonic seconds)."""

    def __init__(self, fleet: Fleet) -> None:
        self.lock = threading.Lock()
        self.t: dict[str, list[float]] = {}
        fleet.service.bus.subscribe(telemetry_pattern("uav"), UavTelemetry, self._on)

    def _on(self, _key: str, msg: UavTelemetry) -> None:
        with self.lock:
            self.t.setdefault(msg.vehicle_id, []).append(time.monotonic())

    def after(self, agent_id: str, t0: float) -> list[float]:
        with self.lock:
            return [t for t in self.t.get(agent_id, []) if t > t0]

    def last(self, agent_id: str) -> float:
        with self.lock:
            return self.t[agent_id][-1]


def _two_agents_streaming(fleet: Fleet):  # type: ignore[no-untyped-def]
    ids = {a: fleet.enrol(a) for a in ("uav-1", "uav-2")}
    sessions = {a: fleet.connect(i) for a, i in ids.items()}
    tokens = [s.liveliness().declare_token(alive_key("uav", a)) for a, s in sessions.items()]
    pumps = [
        Pump(s, telemetry_key("uav", a), lambda a=a: uav_telemetry(a), 0.01) for a, s in sessions.items()
    ]
    arrivals = Arrivals(fleet)
    wait_for(lambda: all(arrivals.after(a, 0.0) for a in ids), 5, "both streams")
    wait_for(lambda: all(fleet.service.state.view("uav", a).present for a in ids), 5, "both present")
    return sessions, tokens, pumps, arrivals


def _report(what: str, seconds: float) -> None:
    print(f"\n[revocation] {what}: {seconds * 1000:.1f} ms")


def test_a_revoked_agent_is_cut_off_at_once_and_the_others_carry_on(fleet: Fleet):
    _sessions, _tokens, pumps, arrivals = _two_agents_streaming(fleet)
    t0 = time.monotonic()
    rec = fleet.service.revoke("uav-1", actor="test operator")
    t1 = time.monotonic()
    assert not rec.active
    assert fleet.service.last_revocation_s is not None and fleet.service.last_revocation_s < 1.0
    cut = arrivals.last("uav-1") - t0  # the last message of the revoked agent that reached the cloud
    _report("revoke() call", t1 - t0)
    _report("last message of the revoked agent after the call began", max(cut, 0.0))
    assert cut < 1.0
    assert not fleet.service.state.view("uav", "uav-1").present  # presence gone at once
    wait_for(lambda: arrivals.after("uav-2", t1), 2, "the other agent back")  # reconnected by itself
    back = arrivals.after("uav-2", t1)[0] - t0
    _report("the other agent's stream back", back)
    time.sleep(1.5)  # the revoked client reconnects (its certificate is still valid) but may do nothing
    assert arrivals.after("uav-1", t1 + 0.05) == []
    assert not fleet.service.state.view("uav", "uav-1").present
    assert fleet.service.state.view("uav", "uav-2").present
    ev = next(e for e in fleet.service.recent_events() if e["name"] == "agent.revoked")
    assert ev["source_id"] == "uav-1" and ev["data"]["actor"] == "test operator"
    for p in pumps:
        p.stop()


def test_a_revocation_by_another_process_cuts_the_agent_off_within_a_second(fleet: Fleet):
    """``cloudnav agent revoke`` writes the CA's registry; the running service sees it and re-opens."""
    _sessions, _tokens, pumps, arrivals = _two_agents_streaming(fleet)
    t0 = time.monotonic()
    Pki(fleet.settings.data_dir / "pki").revoke("uav-1")  # what the CLI does, from its own Pki
    wait_for(lambda: not fleet.service.state.view("uav", "uav-1").present, 1.0, "uav-1 cut off")
    t_gone = time.monotonic() - t0
    time.sleep(0.5)
    cut = arrivals.last("uav-1") - t0
    _report("CLI revocation: presence gone", t_gone)
    _report("CLI revocation: last message of the revoked agent", max(cut, 0.0))
    assert cut < 1.0 and t_gone < 1.0
    assert arrivals.after("uav-1", t0 + 1.0) == []
    assert arrivals.after("uav-2", t0 + 0.5)  # the other one carries on
    for p in pumps:
        p.stop()


def test_an_enrolment_lets_a_new_agent_on_without_restarting_the_service(fleet: Fleet):
    s1 = fleet.connect(fleet.enrol("uav-1"))
    arrivals = Arrivals(fleet)
    pump = Pump(s1, telemetry_key("uav", "uav-1"), lambda: uav_telemetry("uav-1"), 0.01)
    wait_for(lambda: arrivals.after("uav-1", 0.0), 5, "uav-1")
    t0 = time.monotonic()
    s3 = fleet.connect(fleet.enrol("uav-3"))  # the router re-opened with uav-3's rules
    s3.put(telemetry_key("uav", "uav-3"), uav_telemetry("uav-3"))
    wait_for(lambda: arrivals.after("uav-3", t0), 5, "uav-3's telemetry")
    t_new = time.monotonic()
    wait_for(lambda: arrivals.after("uav-1", t_new), 2, "uav-1 reconnected by itself")
    gap = max(b - a for a, b in zip(arrivals.t["uav-1"], arrivals.t["uav-1"][1:], strict=False))
    print(f"\n[enrolment] longest gap in another agent's 100 Hz stream at the re-open: {gap * 1e3:.0f} ms")
    assert gap < 1.0
    pump.stop()


def test_a_spoofed_id_inside_a_payload_is_rejected_counted_and_alerted(fleet: Fleet):
    ids = {a: fleet.enrol(a) for a in ("uav-1", "uav-2")}
    a1 = fleet.connect(ids["uav-1"])
    a1.put(telemetry_key("uav", "uav-1"), uav_telemetry("uav-2", mode="SPOOFED"))  # own key, other's id
    wait_for(lambda: fleet.service.bus.spoofed == 1, 5, "the spoofed message counted")
    assert fleet.service.state.view("uav", "uav-2") is None
    assert fleet.service.state.view("uav", "uav-1") is None
    alert = next(e for e in fleet.service.recent_events() if e["name"] == "bus.spoofed_id")
    assert alert["severity"] == "critical" and alert["source_id"] == "uav-1"
    assert alert["data"]["claimed_id"] == "uav-2" and alert["data"]["key"] == telemetry_key("uav", "uav-1")
    ev = Event(source_kind="uav", source_id="uav-2", t_unix_s=time.time(), name="armed", message="x")
    a1.put(event_key("uav", "uav-1"), encode(ev))  # an event in another's name
    wait_for(lambda: fleet.service.bus.spoofed == 2, 5, "the spoofed event counted")
    assert not any(e["name"] == "armed" for e in fleet.service.recent_events())
    # one alert per agent per interval, every message counted
    assert sum(e["name"] == "bus.spoofed_id" for e in fleet.service.recent_events()) == 1
    assert fleet.service.bus.rejected >= 2
    wait_for(lambda: any(r.name == "bus.spoofed_id" for r in fleet.store.recent_events(10)), 5, "persisted")
