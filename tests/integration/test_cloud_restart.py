"""Stopping the cloud: the airborne drone runs its contingency on board; the registry survives the API
restart; every agent reconnects and the buffered contingency event reaches the new API.

It restarts the API, so it runs on a system of its own (``own_system``).
"""

from __future__ import annotations

import time

import pytest

from tests.integration.conftest import wait_until

pytestmark = pytest.mark.integration


def test_cloud_loss_runs_contingency_and_everything_recovers(own_system):
    system = own_system
    def post(name, **p):
        return system.http.post("/api/v1/vehicles/uav-1/commands", json={"name": name, "params": p})

    assert post("arm").status_code == 200
    assert post("takeoff", altitude_m=20).status_code == 200
    wait_until(lambda: system.agent("uav", "uav-1")["telemetry"]["alt_rel_m"] > 10, 30, what="uav-1 airborne")
    # stop the cloud (API process with its Zenoh router)
    t_stop = time.time()
    system.procs["api"].stop()
    time.sleep(4.0)  # > loss timeout (1.5 s) + contingency timeout (1.0 s)
    system.start_api()
    # the registry came back from the store before any agent talked again
    listed = {
        (a["kind"], a["id"])
        for a in system.http.get("/api/v1/vehicles").json() + system.http.get("/api/v1/robots").json()
    }
    assert {("uav", "uav-1"), ("uav", "uav-2"), ("robot", "robot-1")} <= listed
    for kind, aid in [("uav", "uav-1"), ("uav", "uav-2"), ("robot", "robot-1")]:
        system.wait_connected(kind, aid, timeout_s=20)
    tel = system.agent("uav", "uav-1")["telemetry"]
    assert tel["contingency"] == "land"
    assert tel["mode"] == "LAND" or tel["landed"]
    # the agent's event, raised while the cloud was gone, was buffered and delivered
    ev = wait_until(
        lambda: [
            e
            for e in system.http.get("/api/v1/events", params={"limit": 500}).json()
            if e["source_id"] == "uav-1" and e["name"] == "contingency.started"
        ],
        10,
        what="contingency event delivered",
    )
    assert ev[0]["data"]["action"] == "land" and ev[0]["t_unix_s"] > t_stop
    # and it lands on its own
    wait_until(lambda: system.agent("uav", "uav-1")["telemetry"]["landed"], 60, 0.5, "uav-1 landed")
