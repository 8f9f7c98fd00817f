"""Simulated PX4-like multicopter over MAVLink 2 / UDP (stands in for the physical drone)."""

from sim.uav.mavlink_server import DEFAULT_PORT, FailureKind, MavlinkVehicleServer, SimConfig
from sim.uav.runner import run_uav_sim, udp_port_for_instance
from sim.uav.vehicle import (
    DataLinkLossAction,
    DescentKind,
    FlightMode,
    Impact,
    LandedState,
    LocalFrame,
    LowBatteryAction,
    MissionItem,
    MulticopterParams,
    VehicleState,
)
from sim.uav.wind import Wind

__all__ = [
    "DEFAULT_PORT",
    "DataLinkLossAction",
    "DescentKind",
    "FailureKind",
    "FlightMode",
    "Impact",
    "LandedState",
    "LocalFrame",
    "LowBatteryAction",
    "MavlinkVehicleServer",
    "MissionItem",
    "MulticopterParams",
    "SimConfig",
    "VehicleState",
    "Wind",
    "run_uav_sim",
    "udp_port_for_instance",
]
