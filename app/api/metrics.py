"""Prometheus metrics of one API process (a registry per app, no globals).

The fleet's are read from the fleet state at scrape time. The Courier service's (issue 11: visits handled,
waiting and escort times, failures by reason, the robots' states) are computed at scrape time from the
Courier store (:class:`app.store.courier.CourierStore`: the visits and the first time each visit reached a
milestone event), so they survive a restart and every replica scraped says the same;
:func:`courier_metrics` is the pure computation, also behind ``GET /api/v1/courier/metrics`` (the
dashboard's Services panel).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from prometheus_client import CollectorRegistry, Gauge
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, HistogramMetricFamily

from app.fleet.service import FleetService

if TYPE_CHECKING:
    from app.store.courier import CourierRobotRecord, CourierStore, VisitRecord
    from app.store.store import Store

#: the events whose first time is a visit's milestone: the robot waits at the ready pose, Start, arrival
READY_EVENT, START_EVENT, ARRIVED_EVENT = "robot.ready", "visit.escorting", "visit.arrived"
MILESTONES = (READY_EVENT, START_EVENT, ARRIVED_EVENT)
#: upper bounds of the waiting- and escort-time histograms (s)
DURATION_BUCKETS_S = (15.0, 30.0, 60.0, 120.0, 300.0, 600.0)
#: a visit's end states: ``arrived`` and ``accepted`` (the visitor walks) are served, ``declined`` is the
#: receiver's answer, the other three are failures (counted by reason)
OUTCOMES = ("arrived", "accepted", "declined", "no_answer", "cancelled", "failed")
FAILED_OUTCOMES = ("no_answer", "cancelled", "failed")
#: the reasons the Courier Service Manager gives a visit's end (app/coordinator/courier), as bounded labels
FAILURE_REASONS: tuple[tuple[str, str], ...] = (
    ("no robot became available", "no_robot"),
    ("did not answer", "no_answer"),
    ("blocked", "robot_blocked"),
    ("lost its link", "robot_link"),
    ("left the directory", "receiver_left"),
    ("paused too long", "paused_too_long"),
    ("start was not pressed", "start_not_pressed"),
    ("on the tablet", "sent_home"),
    ("cancelled by", "cancelled"),
)


def failure_reason(state: str, reason: str | None) -> str:
    """The bounded label of a failed visit's reason (``other`` for a text not known here).

    >>> failure_reason("failed", "no robot became available in time")
    'no_robot'
    >>> failure_reason("cancelled", "cancelled by courier-kiosk (cloudnav up)")
    'cancelled'
    >>> failure_reason("no_answer", None)          # degenerate: no reason stored
    'no_answer'
    """
    text = (reason or "").lower()
    for needle, label in FAILURE_REASONS:
        if needle in text:
            return label
    return state if state in FAILED_OUTCOMES and not text else "other"


@dataclass(frozen=True)
class CourierMetrics:
    """The Courier service over a set of visits: ``visits`` registered, ``open`` (not ended yet), ended ones
    ``by_outcome``, failures ``by_reason``; per visit that got there, the seconds from registration to the
    robot at the ready pose (``wait_ready_s``), to Start pressed (``wait_start_s``), and from Start to the
    arrival (``escort_s``); ``robots``: each Courier robot's state."""

    visits: int = 0
    open: int = 0
    by_outcome: Mapping[str, int] = field(default_factory=dict)
    by_reason: Mapping[str, int] = field(default_factory=dict)
    wait_ready_s: tuple[float, ...] = ()
    wait_start_s: tuple[float, ...] = ()
    escort_s: tuple[float, ...] = ()
    robots: Mapping[str, str] = field(default_factory=dict)

    def public(self) -> dict[str, Any]:
        def mean(xs: Sequence[float]) -> float | None:
            return sum(xs) / len(xs) if xs else None

        return {"visits": self.visits, "open": self.open, "by_outcome": dict(self.by_outcome),
                "failures": dict(self.by_reason),
                "wait_ready": {"count": len(self.wait_ready_s), "mean_s": mean(self.wait_ready_s)},
                "wait_start": {"count": len(self.wait_start_s), "mean_s": mean(self.wait_start_s)},
                "escort": {"count": len(self.escort_s), "mean_s": mean(self.escort_s)},
                "robots": [{"robot_id": k, "state": v} for k, v in sorted(self.robots.items())]}


def courier_metrics(visits: Iterable[VisitRecord], milestones: Mapping[str, Mapping[str, float]],
                    robots: Iterable[CourierRobotRecord] = ()) -> CourierMetrics:
    """The service metrics of ``visits`` (``milestones``: visit id -> :data:`MILESTONES` event -> its first
    Unix s, as :meth:`CourierStore.first_event_times` gives them). A visit's escort time counts only if it
    arrived; a milestone before the registration (clock skew between replicas) counts as 0 s.

    >>> from app.store.courier import VisitRecord
    >>> v = VisitRecord("v1", "Ann", "ada", False, "arrived", since_unix_s=190.0, created_unix_s=100.0)
    >>> m = courier_metrics([v], {"v1": {READY_EVENT: 130.0, START_EVENT: 140.0, ARRIVED_EVENT: 190.0}})
    >>> m.wait_ready_s, m.wait_start_s, m.escort_s, dict(m.by_outcome)
    ((30.0,), (40.0,), (50.0,), {'arrived': 1})
    >>> courier_metrics([], {}).visits                 # degenerate: no visit
    0
    """
    n = n_open = 0
    by_outcome: dict[str, int] = {}
    by_reason: dict[str, int] = {}
    ready: list[float] = []
    start: list[float] = []
    escort: list[float] = []
    for v in visits:
        n += 1
        if v.state in OUTCOMES:
            by_outcome[v.state] = by_outcome.get(v.state, 0) + 1
        else:
            n_open += 1
        if v.state in FAILED_OUTCOMES:
            why = failure_reason(v.state, v.reason)
            by_reason[why] = by_reason.get(why, 0) + 1
        t = milestones.get(v.visit_id, {})
        if READY_EVENT in t:
            ready.append(max(0.0, t[READY_EVENT] - v.created_unix_s))
        if START_EVENT in t:
            start.append(max(0.0, t[START_EVENT] - v.created_unix_s))
            if v.state == "arrived":
                arrived = t.get(ARRIVED_EVENT, v.since_unix_s)
                escort.append(max(0.0, arrived - t[START_EVENT]))
    return CourierMetrics(n, n_open, by_outcome, by_reason, tuple(ready), tuple(start), tuple(escort),
                          {r.robot_id: r.state for r in robots})


def read_courier_metrics(store: CourierStore, since_unix_s: float = 0.0) -> CourierMetrics:
    """:func:`courier_metrics` of the visits registered since ``since_unix_s``, read from the store (two
    queries for the visits and their milestones, one for the robots)."""
    return courier_metrics(store.list_visits_since(since_unix_s),
                           store.first_event_times(MILESTONES, since_unix_s), store.list_robots())


def _histogram(name: str, doc: str, values: Sequence[float]) -> HistogramMetricFamily:
    buckets = [(repr(le), sum(1 for x in values if x <= le)) for le in DURATION_BUCKETS_S]
    return HistogramMetricFamily(name, doc, buckets=[*buckets, ("+Inf", len(values))],
                                 sum_value=float(sum(values)))


class CourierCollector:
    """Reads the Courier store at scrape time (every visit ever registered)."""

    def __init__(self, store: Store) -> None:
        from app.store.courier import CourierStore

        self.store = CourierStore(store)

    def collect(self):  # type: ignore[no-untyped-def]
        from app.coordinator.courier.machine import RobotState

        m = read_courier_metrics(self.store)
        visits = CounterMetricFamily("cloudnav_courier_visits", "Courier visits registered")
        visits.add_metric([], m.visits)
        yield visits
        ended = CounterMetricFamily("cloudnav_courier_visits_ended", "Courier visits ended, by outcome",
                                    labels=["outcome"])
        for o in OUTCOMES:
            ended.add_metric([o], m.by_outcome.get(o, 0))
        yield ended
        failures = CounterMetricFamily("cloudnav_courier_failures", "Courier visits that failed, were "
                                       "cancelled or had no answer, by reason", labels=["reason"])
        for r in sorted({label for _, label in FAILURE_REASONS} | {"other", *m.by_reason}):
            failures.add_metric([r], m.by_reason.get(r, 0))
        yield failures
        still = GaugeMetricFamily("cloudnav_courier_visits_open", "Courier visits not ended yet")
        still.add_metric([], m.open)
        yield still
        yield _histogram("cloudnav_courier_wait_ready_seconds",
                         "Courier visits: registration to the robot waiting at the ready pose",
                         m.wait_ready_s)
        yield _histogram("cloudnav_courier_wait_start_seconds",
                         "Courier visits: registration to Start pressed on the tablet", m.wait_start_s)
        yield _histogram("cloudnav_courier_escort_seconds",
                         "Courier visits that arrived: Start to the arrival at the office", m.escort_s)
        robots = GaugeMetricFamily("cloudnav_courier_robots", "Courier robots by service state",
                                   labels=["state"])
        counts: dict[str, int] = {}
        for st in m.robots.values():
            counts[st] = counts.get(st, 0) + 1
        for st in RobotState:
            robots.add_metric([st.value], counts.get(st.value, 0))
        yield robots


class FleetCollector:
    """Reads the fleet state at scrape time."""

    def __init__(self, fleet: FleetService) -> None:
        self.fleet = fleet

    def collect(self):  # type: ignore[no-untyped-def]
        links = GaugeMetricFamily("cloudnav_agents", "Agents by kind and link state", labels=["kind", "link"])
        counts: dict[tuple[str, str], int] = {}
        for v in self.fleet.state.views():
            counts[(v.kind, v.link_state)] = counts.get((v.kind, v.link_state), 0) + 1
        for kind in ("uav", "robot"):
            for link in ("connected", "degraded", "disconnected"):
                links.add_metric([kind, link], counts.get((kind, link), 0))
        yield links
        rtt = GaugeMetricFamily(
            "cloudnav_link_rtt_ms", "Last round-trip time per agent", labels=["kind", "id"]
        )
        for v in self.fleet.state.views():
            if v.link_rtt_ms is not None:
                rtt.add_metric([v.kind, v.agent_id], v.link_rtt_ms)
        yield rtt
        tel = CounterMetricFamily("cloudnav_telemetry_messages", "Telemetry messages received")
        tel.add_metric([], self.fleet.telemetry_count)
        yield tel
        if self.fleet.bus is not None:
            rej = CounterMetricFamily("cloudnav_bus_rejected_messages", "Bus messages rejected at validation")
            rej.add_metric([], self.fleet.bus.rejected)
            yield rej
            spoof = CounterMetricFamily(
                "cloudnav_bus_spoofed_messages", "Bus messages naming another agent than their key (rejected)"
            )
            spoof.add_metric([], self.fleet.bus.spoofed)
            yield spoof


class Metrics:
    """The app's registry and its instruments."""

    def __init__(self, fleet: FleetService, store: Store | None = None) -> None:
        self.registry = CollectorRegistry()
        self.registry.register(FleetCollector(fleet))
        if store is not None:
            self.registry.register(CourierCollector(store))
        self.ws_clients = Gauge(
            "cloudnav_ws_clients", "Open WebSocket streams (fleet, risk-map jobs, robot navigation)",
            registry=self.registry,
        )
