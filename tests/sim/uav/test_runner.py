"""The runner behind ``cloudnav sim uav``: wind and failure injection reach the server."""

from __future__ import annotations

import threading

import pytest

from sim.uav import MavlinkVehicleServer, Wind, run_uav_sim

pytestmark = pytest.mark.integration


def test_run_uav_sim_passes_wind_and_sys_failure_en() -> None:
    stop, ready = threading.Event(), threading.Event()
    out: list[MavlinkVehicleServer] = []
    wind = Wind(6.0, 270.0, gust_mps=2.0)
    kwargs = dict(target_port=9, wind=wind, failure_injection=True, ready=ready, server_out=out)
    t = threading.Thread(target=run_uav_sim, args=(stop,), kwargs=kwargs, daemon=True)
    t.start()
    try:
        assert ready.wait(5.0)
        server = out[0]
        assert server.wind == wind and server.config.failure_injection
    finally:
        stop.set()
        t.join(5.0)
    assert not t.is_alive()
