"""The supervisor with real child processes: a part that always exits 1 is given up on loudly (a CRITICAL
banner naming it, its exit codes and its log file; the status file says so, and the API's ``/health``
reports it); a critical part given up on stops everything and ``watch`` returns 1."""

from __future__ import annotations

import logging
import os
import sys
import threading
import time
from pathlib import Path

from fastapi.testclient import TestClient

from app.supervision import read_status, status_problems
from cloudnav.supervisor import STATUS_FILE, ProcessSpec, Supervisor

FAILS = [sys.executable, "-c", "import sys; print('boom'); sys.exit(1)"]
SLEEPS = [sys.executable, "-c", "import time; time.sleep(60)"]


def _supervisor(tmp_path: Path, heartbeat_s: float = 0.5, **kw: object) -> Supervisor:
    return Supervisor(tmp_path / "logs", max_restarts=2, grace_s=2.0, status_path=tmp_path / STATUS_FILE,
                      backoff_base_s=0.05, heartbeat_s=heartbeat_s, **kw)  # type: ignore[arg-type]


def _wait(pred, timeout_s: float, what: str):  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def test_a_part_given_up_on_is_loud_and_the_rest_runs_on(tmp_path: Path, caplog) -> None:
    caplog.set_level(logging.INFO, logger="cloudnav.supervisor")
    sup = _supervisor(tmp_path, alarm_every_s=0.5)
    keeper = sup.start(ProcessSpec("keeper", SLEEPS))
    sup.start(ProcessSpec("flaky", FAILS))
    rc: list[int] = []
    t = threading.Thread(target=lambda: rc.append(sup.watch(poll_s=0.05)))
    t0 = time.monotonic()
    t.start()
    try:
        doc = _wait(lambda: (d := read_status(tmp_path)) and d["given_up"] and d, 20, "the give-up")
        took = time.monotonic() - t0
        part = doc["parts"]["flaky"]
        assert part["state"] == "given_up" and part["exit_codes"] == [1, 1, 1] and part["restarts"] == 2
        assert doc["parts"]["keeper"]["state"] == "running" and keeper.poll() is None  # the rest runs on
        assert "boom" in Path(part["log"]).read_text()
        banner = [r for r in caplog.records
                  if r.levelno == logging.CRITICAL and "GAVE UP ON" in r.getMessage()]
        assert len(banner) == 1
        text = banner[0].getMessage()
        assert "'flaky'" in text and "exit codes: 1, 1, 1" in text
        assert str(tmp_path / "logs" / "flaky.log") in text
        assert "run on WITHOUT it" in text
        # the alarm repeats while it is down
        _wait(lambda: sum("ALARM: flaky is down" in r.getMessage() for r in caplog.records) >= 2, 5, "alarms")
        assert status_problems(read_status(tmp_path) or {}, time.time()) == [
            f"gave up on flaky (exit codes 1, 1, 1; log {tmp_path / 'logs' / 'flaky.log'})"]
        print(f"given up after {took:.2f} s (3 runs, back-off 0.05 s, 0.1 s)")
    finally:
        sup.request_stop()
        t.join(10)
    assert rc == [0] and keeper.poll() is not None
    assert read_status(tmp_path)["state"] == "stopped"  # type: ignore[index]


def test_a_critical_part_given_up_on_stops_everything_and_watch_returns_1(tmp_path: Path, caplog) -> None:
    sup = _supervisor(tmp_path)
    sup.start(ProcessSpec("api", FAILS, critical=True))
    other = sup.start(ProcessSpec("worker", SLEEPS))
    t0 = time.monotonic()
    assert sup.watch(poll_s=0.05) == 1
    assert time.monotonic() - t0 < 15
    assert other.poll() is not None  # stopped, not left running
    doc = read_status(tmp_path)
    assert doc is not None and doc["state"] == "stopped" and doc["given_up"] == ["api"]
    assert any("GAVE UP ON 'api'" in r.getMessage() and "stopping every part" in r.getMessage()
               for r in caplog.records)


def test_health_reports_the_part_given_up_on(tmp_path: Path) -> None:
    from app.api.main import create_app
    from tests.app.api.conftest import offline_settings

    settings = offline_settings(tmp_path)
    sup = _supervisor(Path(settings.data_dir))
    sup.start(ProcessSpec("worker", FAILS))
    try:
        _wait(lambda: sup._step(time.monotonic()) or sup.given_up(), 20, "the give-up")
        with TestClient(create_app(settings)) as c:
            r = c.get("/health")
        check = r.json()["checks"]["supervisor"]
        assert r.status_code == 503 and check["ok"] is False
        assert check["parts"] == {"worker": "given_up"}
        assert check["error"].startswith("gave up on worker (exit codes 1, 1, 1; log ")
    finally:
        sup.stop_all()


def test_no_status_file_no_supervisor_check(tmp_path: Path) -> None:
    from app.api.routes.system import _supervisor_check

    assert _supervisor_check(tmp_path) is None
    (tmp_path / STATUS_FILE).write_text('{"state": "stopped", "parts": {}}')
    assert _supervisor_check(tmp_path) is None  # a supervisor that stopped runs nothing



def test_cloudnav_status_prints_the_parts_and_exits_1_on_a_given_up_part(tmp_path: Path) -> None:
    import subprocess

    def status() -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-m", "cloudnav", "status", "--data-dir", str(tmp_path)],
                              capture_output=True, text=True, timeout=60)

    none = status()
    assert none.returncode == 3 and "no supervisor status" in none.stdout
    # nothing steps the supervisor while `cloudnav status` starts (seconds on a loaded machine): a heartbeat
    # long enough that its record is not yet stale then (staleness: the doctest of status_problems)
    sup = _supervisor(tmp_path, heartbeat_s=20.0)
    sup.start(ProcessSpec("keeper", SLEEPS))
    sup.start(ProcessSpec("flaky", FAILS))
    try:
        _wait(lambda: sup._step(time.monotonic()) or sup.given_up(), 20, "the give-up")
        out = status()
        assert out.returncode == 1, out.stdout + out.stderr
        lines = out.stdout.splitlines()
        assert lines[0].startswith(f"supervisor pid {os.getpid()}: running")
        assert any(ln.split()[:2] == ["keeper", "running"] for ln in lines)
        assert any(ln.split()[:2] == ["flaky", "given_up"] and "exit codes 1, 1, 1" in ln for ln in lines)
        assert lines[-1].startswith("ALARM: gave up on flaky (exit codes 1, 1, 1; log ")
    finally:
        sup.stop_all()
    after = status()  # stopped: the last run's record is kept, what it gave up on too
    assert after.returncode == 1 and ": stopped (updated " in after.stdout.splitlines()[0]
    assert "ALARM: gave up on flaky" in after.stdout
