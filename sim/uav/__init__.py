"""Simulated PX4-like multicopter over MAVLink 2 / UDP (stands in for the physical drone)."""

from sim.uav.mavlink_server import DEFAULT_PORT, MavlinkVehicleServer, SimConfig
from sim.uav.runner import run_uav_sim, udp_port_for_instance
from sim.uav.vehicle import FlightMode, LandedState, LocalFrame, MissionItem, MulticopterParams, VehicleState

__all__ = [
    "DEFAULT_PORT",
    "FlightMode",
    "LandedState",
    "LocalFrame",
    "MavlinkVehicleServer",
    "MissionItem",
    "MulticopterParams",
    "SimConfig",
    "VehicleState",
    "run_uav_sim",
    "udp_port_for_instance",
]
