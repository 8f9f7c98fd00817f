"""Entry point the CLI calls to run one simulated UAV (``cloudnav sim uav``)."""

from __future__ import annotations

import threading

from sim.uav.mavlink_server import DEFAULT_PORT, MavlinkVehicleServer, SimConfig
from sim.uav.vehicle import MulticopterParams
from sim.uav.wind import CALM, Wind

__all__ = ["run_uav_sim", "udp_port_for_instance"]


def udp_port_for_instance(instance: int) -> int:
    """PX4 SITL convention: instance ``i`` sends to UDP port 14540 + i.

    >>> udp_port_for_instance(0), udp_port_for_instance(3)
    (14540, 14543)
    """
    if instance < 0:
        raise ValueError(f"instance must be >= 0, got {instance}")
    return DEFAULT_PORT + instance


def run_uav_sim(
    stop: threading.Event,
    *,
    vehicle_id: str = "uav-1",
    system_id: int = 1,
    home_lat_deg: float = 45.0628,
    home_lon_deg: float = 7.6624,
    home_alt_m: float = 240.0,
    target_host: str = "127.0.0.1",
    target_port: int | None = None,
    instance: int = 0,
    physics_rate_hz: float = 50.0,
    speedup: float = 1.0,
    params: MulticopterParams | None = None,
    wind: Wind | None = None,
    failure_injection: bool = False,
    max_mission_items: int | None = None,
    ready: threading.Event | None = None,
    server_out: list[MavlinkVehicleServer] | None = None,
) -> None:
    """Run a simulated PX4 multicopter until ``stop`` is set (blocks the calling thread).

    Parameters
    ----------
    stop : threading.Event
        Set it to stop the simulator; the socket is closed before returning.
    vehicle_id : str
        Name used in the start-up STATUSTEXT (the MAVLink identity is ``system_id``).
    system_id : int
        MAVLink system id (1..255); component id is 1 (autopilot).
    home_lat_deg, home_lon_deg, home_alt_m : float
        Home position, WGS84 degrees and metres AMSL; the vehicle starts there, on the ground.
    target_host, target_port : str, int
        Where telemetry goes (``udpout``); ``target_port`` defaults to 14540 + ``instance``.
    physics_rate_hz : float
        Integration / service loop rate.
    speedup : float
        Simulated seconds per wall-clock second.
    params : MulticopterParams, optional
        Vehicle performance (defaults to a PX4-like quadrotor).
    wind : Wind, optional
        Wind at start (calm by default; meteorological: ``Wind.from_deg`` is where it blows from).
    failure_injection : bool
        Initial SYS_FAILURE_EN: accept MAV_CMD_INJECT_FAILURE (PX4 denies it unless enabled).
    max_mission_items : int, optional
        Mission storage capacity: an upload of more items is refused with MAV_MISSION_NO_SPACE
        (None: unlimited).
    ready : threading.Event, optional
        Set once the socket is bound.
    server_out : list, optional
        The running server is appended to it (for tests and the embedded launcher).
    """
    config = SimConfig(
        system_id=system_id, home_lat_deg=home_lat_deg, home_lon_deg=home_lon_deg, home_alt_m=home_alt_m,
        target_host=target_host,
        target_port=udp_port_for_instance(instance) if target_port is None else int(target_port),
        physics_rate_hz=physics_rate_hz, speedup=speedup,
        params=params if params is not None else MulticopterParams(),
        wind=wind if wind is not None else CALM, failure_injection=failure_injection,
        max_mission_items=max_mission_items,
    )
    server = MavlinkVehicleServer(config)
    if server_out is not None:
        server_out.append(server)
    try:
        server.statustext(f"{vehicle_id}: simulator ready")
        if ready is not None:
            ready.set()
        server.run(stop)
    finally:
        server.stop()
