"""Prometheus metrics of one API process (a registry per app, no globals)."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Gauge
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily

from app.fleet.service import FleetService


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

    def __init__(self, fleet: FleetService) -> None:
        self.registry = CollectorRegistry()
        self.registry.register(FleetCollector(fleet))  # type: ignore[arg-type]
        self.ws_clients = Gauge(
            "cloudnav_ws_clients", "Open WebSocket streams (fleet, risk-map jobs, robot navigation)",
            registry=self.registry,
        )
