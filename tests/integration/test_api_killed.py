"""The API SIGKILLed under the real supervisor of ``cloudnav up`` (:class:`cloudnav.supervisor.Supervisor`
running the API and a worker): the supervisor restarts it, and the registry, the tokens (a created one
works, a revoked one stays refused), a stored risk map (byte for byte) and a job accepted just before the
kill all come back; the drone reconnects; ``/health`` reports the supervisor's parts. (Active missions
resumed after a SIGKILL of the API: ``test_mission_faults.py``.)"""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import httpx
import pytest

from app.supervision import read_status
from cloudnav.cli import worker_argv
from cloudnav.supervisor import STATUS_FILE, ProcessSpec, Supervisor
from tests.integration.conftest import System, wait_until

pytestmark = pytest.mark.integration

MILAN = {
    "cell_size_m": 10,
    "aircraft": "phantom4",
    "altitude_m": {"mean": 50, "std": 5},
    "sources": {"population": {"kind": "census", "dataset": "milan_istat2021"}},
    "area": {"bbox": [9.189, 45.463, 9.192, 45.465]},
}


def test_api_sigkilled_is_restarted_by_the_supervisor_and_everything_resumes(tmp_path, redis_url):
    s = System(tmp_path, redis_url)
    data_dir = Path(s.env["CLOUDNAV_DATA_DIR"])
    s.identity("uav", "uav-k")  # enrolled before the router opens
    sup = Supervisor(s.logs / "supervised", status_path=data_dir / STATUS_FILE, heartbeat_s=1.0)
    watcher = threading.Thread(target=sup.watch, kwargs={"poll_s": 0.1}, daemon=True)
    env = {k: v for k, v in s.env.items() if k.startswith(("CLOUDNAV_", "OPENBLAS", "PYTHON"))}
    try:
        api = sup.start(ProcessSpec("api", [*worker_argv(1)[:3], "api"], env, critical=True))
        sup.start(ProcessSpec("worker", worker_argv(1), env))
        watcher.start()
        up = lambda: httpx.get(f"{s.base_url}/docs", timeout=1).status_code == 200  # noqa: E731
        wait_until(up, 60, 0.2, "the API")
        s.start_uav("uav-k", 7, speedup=3.0)
        s.wait_connected("uav", "uav-k")

        viewer = s.http.post("/api/v1/tokens", json={"name": "kept", "role": "viewer"}).json()
        revoked = s.http.post("/api/v1/tokens", json={"name": "gone", "role": "viewer"}).json()
        assert s.http.delete(f"/api/v1/tokens/{revoked['token_id']}").status_code == 204
        first = s.http.post("/api/v1/riskmaps", json={**MILAN, "params": {"n_samples": 2000, "seed": 1}})
        assert first.status_code == 202, first.text
        first_id = first.json()["id"]
        wait_until(lambda: s.http.get(f"/api/v1/riskmaps/{first_id}").json()["state"] == "succeeded",
                   60, 0.2, "the first map")
        raster = s.http.get(f"/api/v1/riskmaps/{first.json()['id']}/raster.tif").content
        pending = s.http.post("/api/v1/riskmaps", json={**MILAN, "params": {"n_samples": 30000, "seed": 2}})
        assert pending.status_code == 202, pending.text

        os.killpg(api.pid, signal.SIGKILL)
        t_kill = time.monotonic()
        restarted = lambda: (read_status(data_dir) or {})["parts"]["api"]["restarts"] == 1  # noqa: E731
        wait_until(lambda: restarted() and up(), 60, 0.1, "the API restarted by the supervisor")
        t_back = time.monotonic() - t_kill
        part = (read_status(data_dir) or {})["parts"]["api"]
        assert part["state"] == "running" and part["restarts"] == 1 and part["exit_codes"] == [-9], part
        assert part["pid"] != api.pid

        # the registry came back from the store before the drone talked again
        assert "uav-k" in {v["id"] for v in s.http.get("/api/v1/vehicles").json()}
        s.wait_connected("uav", "uav-k", timeout_s=30)
        t_drone = time.monotonic() - t_kill
        as_viewer = httpx.get(f"{s.base_url}/api/v1/vehicles", timeout=5,
                              headers={"Authorization": f"Bearer {viewer['token']}"})
        assert as_viewer.status_code == 200
        refused = httpx.get(f"{s.base_url}/api/v1/vehicles", timeout=5,
                            headers={"Authorization": f"Bearer {revoked['token']}"})
        assert refused.status_code == 401
        assert s.http.get(f"/api/v1/riskmaps/{first.json()['id']}/raster.tif").content == raster
        job = wait_until(lambda: (j := s.http.get(f"/api/v1/riskmaps/{pending.json()['id']}").json())["state"]
                         in ("succeeded", "failed") and j, 60, 0.3, "the job accepted before the kill")
        assert job["state"] == "succeeded", job
        health = wait_until(lambda: (r := s.http.get("/health")).status_code == 200 and r.json(), 30, 0.5,
                            "/health ok")
        assert health["checks"]["supervisor"]["parts"] == {"api": "running", "worker": "running"}
        print(f"API answering again {t_back:.1f} s after SIGKILL, drone connected at {t_drone:.1f} s")
        assert sup.given_up() == []
    except BaseException:
        for name in ("api", "worker"):
            print(f"----- {name} -----\n" + "\n".join(
                (s.logs / "supervised" / f"{name}.log").read_text(errors="replace").splitlines()[-40:]))
        for p in s.procs.values():
            print(f"----- {p.name} -----\n{p.tail()}")
        raise
    finally:
        sup.request_stop()
        watcher.join(20)
        s.shutdown()
