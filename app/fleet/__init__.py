"""The cloud's view of the fleet: registry, latest telemetry, link diagnostic per agent, and the Zenoh bus."""

from app.fleet.state import AgentView, FleetChange, FleetState

__all__ = ["AgentView", "FleetChange", "FleetState"]
