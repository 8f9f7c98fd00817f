"""``cloudnav up`` whose worker can never start (``--concurrency -1``: Celery refuses it, exit status 1): the
supervisor gives up on it after its restarts with a CRITICAL banner on ``cloudnav up``'s output naming the
part, its exit codes and its log file; the API's ``/health`` says so (503, ``supervisor`` not ok) and so does
``cloudnav status`` (exit 1); Ctrl-C still stops everything."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import httpx
import pytest

from cloudnav.services import free_port
from tests.integration.conftest import wait_until

pytestmark = pytest.mark.integration


def test_cloudnav_up_gives_up_on_a_worker_that_always_fails_loudly(tmp_path, redis_url):
    port, zport = free_port(), free_port()
    data = tmp_path / "data"
    env = {**os.environ, "CLOUDNAV_REDIS_URL": redis_url, "PYTHONUNBUFFERED": "1",
           "CLOUDNAV_CELERY_QUEUE": f"cloudnav-up-test-{port}"}
    out_path = tmp_path / "up.out"
    with open(out_path, "wb") as out:
        up = subprocess.Popen(
            [sys.executable, "-m", "cloudnav", "up", "--no-fleet", "--concurrency", "-1", "--port", str(port),
             "--zenoh-port", str(zport), "--data-dir", str(data)],
            env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    t0 = time.monotonic()
    try:
        def given_up():  # type: ignore[no-untyped-def]
            r = httpx.get(f"http://127.0.0.1:{port}/health", timeout=5)
            sup = r.json()["checks"].get("supervisor") or {}
            return (r, sup) if sup.get("parts", {}).get("worker") == "given_up" else None

        r, sup = wait_until(given_up, 90, 0.5, "/health reporting the worker given up")
        took = time.monotonic() - t0
        assert r.status_code == 503 and sup["ok"] is False
        log_file = data / "logs" / "worker.log"
        assert sup["error"] == f"gave up on worker (exit codes 1, 1, 1, 1, 1, 1; log {log_file})"
        assert sup["parts"]["api"] == "running" and sup["parts"]["navigator"] == "running"
        text = out_path.read_text(errors="replace")
        assert "CLOUDNAV SUPERVISOR GAVE UP ON 'worker' after 5 restarts" in text
        assert "exit codes: 1, 1, 1, 1, 1, 1" in text and f"log file:   {log_file}" in text
        assert "must be a non-negative integer" in log_file.read_text(errors="replace")
        st = subprocess.run([sys.executable, "-m", "cloudnav", "status", "--data-dir", str(data)],
                            capture_output=True, text=True, timeout=60, env=env)
        assert st.returncode == 1 and "ALARM: gave up on worker" in st.stdout, st.stdout + st.stderr
        print(f"worker given up and reported by /health {took:.1f} s after cloudnav up started")
    except BaseException:
        print(out_path.read_text(errors="replace")[-4000:])
        raise
    finally:
        os.killpg(up.pid, signal.SIGINT)
        try:
            rc = up.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(up.pid, signal.SIGKILL)
            rc = up.wait(timeout=5)
    assert rc == 0  # stopped by Ctrl-C: the API was never given up on
    assert "CloudNav stopped." in out_path.read_text(errors="replace")
