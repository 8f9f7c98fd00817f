"""PostgreSQL stopped and started again under load, with the real API and a real Celery worker on it.

The PostgreSQL is the test's own (``initdb`` + ``pg_ctl`` in a temporary folder, on a free port; as user
``postgres`` when the test runs as root, since PostgreSQL refuses root) — never the machine's shared one.
While it is down every request that needs the store is answered 503 ``store_unavailable`` with
``Retry-After``, quickly (no 500, no hang); afterwards every request works and nothing stored before is
lost: the tokens, the risk-map jobs and versions, and what was accepted right before the outage.
"""

from __future__ import annotations

import collections
import os
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import httpx
import pytest

from cloudnav.services import free_port
from tests.integration.conftest import TOKEN, System, wait_until

pytestmark = pytest.mark.integration

MILAN = {
    "cell_size_m": 10,
    "aircraft": "phantom4",
    "altitude_m": {"mean": 50, "std": 5},
    "sources": {"population": {"kind": "census", "dataset": "milan_istat2021"}},
    "area": {"bbox": [9.189, 45.463, 9.192, 45.465]},
}
DOWN_S = 6.0
FAST_S = 3.0  # an answer during the outage comes within this


def _pg_bin(name: str) -> str | None:
    found = shutil.which(name)
    if found:
        return found
    for d in sorted(Path("/usr/lib/postgresql").glob("*/bin"), reverse=True):
        if (d / name).exists():
            return str(d / name)
    return None


class Postgres:
    """A PostgreSQL cluster of the test's own on a free loopback port."""

    def __init__(self) -> None:
        self.initdb, self.pg_ctl = _pg_bin("initdb"), _pg_bin("pg_ctl")
        if self.initdb is None or self.pg_ctl is None:
            pytest.skip("PostgreSQL's initdb and pg_ctl are not installed (CI has them)")
        self.dir = Path(tempfile.mkdtemp(prefix="cloudnav-pg-"))  # not under pytest's root-only tmp
        self.data = self.dir / "data"
        self.port = free_port()
        self.url = f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/postgres"
        self.as_postgres = os.geteuid() == 0
        if self.as_postgres:
            shutil.chown(self.dir, "postgres", "postgres")
        self._run([self.initdb, "-D", str(self.data), "-U", "postgres", "--auth=trust", "-E", "UTF8"])

    def _run(self, argv: list[str]) -> None:
        if self.as_postgres:
            argv = ["runuser", "-u", "postgres", "--", *argv]
        out = subprocess.run(argv, capture_output=True, text=True, timeout=60)
        if out.returncode != 0:
            raise RuntimeError(f"{' '.join(argv)}: {out.stdout}\n{out.stderr}")

    def start(self) -> None:
        opts = f"-p {self.port} -k {self.dir} -c listen_addresses=127.0.0.1 -c fsync=off"
        log = str(self.dir / "pg.log")
        self._run([self.pg_ctl, "-D", str(self.data), "-l", log, "-o", opts, "-w", "start"])

    def stop(self) -> None:
        self._run([self.pg_ctl, "-D", str(self.data), "-m", "fast", "-w", "stop"])

    def remove(self) -> None:
        try:
            self.stop()
        except RuntimeError:
            pass
        shutil.rmtree(self.dir, ignore_errors=True)


def hammer(base_url: str, stop: threading.Event, out: list) -> None:  # type: ignore[type-arg]
    """Reads and writes that need the store, in a loop: ``(t_mono_s, what, status, seconds, code)``."""
    h = {"Authorization": f"Bearer {TOKEN}"}
    with httpx.Client(base_url=base_url, headers=h, timeout=15.0) as c:
        i = 0
        while not stop.is_set():
            i += 1
            token = {"name": f"load-{i}", "role": "viewer"}
            for what, call in (
                ("GET tokens", lambda: c.get("/api/v1/tokens")),
                ("GET riskmaps", lambda: c.get("/api/v1/riskmaps")),
                ("POST token", lambda t=token: c.post("/api/v1/tokens", json=t)),
            ):
                t0 = time.monotonic()
                try:
                    r = call()
                    code = r.json().get("error", {}).get("code") if r.status_code >= 400 else None
                    out.append((t0, what, r.status_code, time.monotonic() - t0, code,
                                r.headers.get("Retry-After")))
                except httpx.HTTPError as exc:
                    out.append((t0, what, type(exc).__name__, time.monotonic() - t0, None, None))
            time.sleep(0.05)


def test_postgres_restarted_under_load_503_then_everything_works_and_nothing_is_lost(tmp_path, redis_url):
    pg = Postgres()
    s = System(tmp_path, redis_url)
    s.env["CLOUDNAV_DATABASE_URL"] = pg.url
    s.env["CLOUDNAV_RISKJOB_STALE_S"] = "5"  # a job whose worker lost the store mid-way is sent again soon
    stop = threading.Event()
    calls: list = []  # type: ignore[type-arg]
    try:
        pg.start()
        s.start_api()
        s.start_worker()
        wait_until(lambda: s.http.get("/health").status_code == 200, 60, 0.5, "a healthy system")
        kept = s.http.post("/api/v1/tokens", json={"name": "kept", "role": "viewer"}).json()
        first = {**MILAN, "params": {"n_samples": 2000, "seed": 1}}
        done = s.http.post("/api/v1/riskmaps", json=first).json()
        wait_until(lambda: s.http.get(f"/api/v1/riskmaps/{done['id']}").json()["state"] == "succeeded", 60,
                   0.2, "the first map")
        pending = s.http.post("/api/v1/riskmaps", json={**MILAN, "params": {"n_samples": 20000, "seed": 2}})
        assert pending.status_code == 202, pending.text

        loader = threading.Thread(target=hammer, args=(s.base_url, stop, calls), daemon=True)
        loader.start()
        time.sleep(1.0)
        t_stop = time.monotonic()
        pg.stop()
        t_down = time.monotonic()
        time.sleep(DOWN_S)
        health = s.http.get("/health")
        assert health.status_code == 503 and health.json()["checks"]["store"]["ok"] is False
        t_start = time.monotonic()
        pg.start()
        t_up = time.monotonic()
        time.sleep(2.0)
        stop.set()
        loader.join(20)

        during = [c for c in calls if t_down <= c[0] and c[0] + c[3] < t_start]
        after = [c for c in calls if c[0] > t_up + 0.5]
        assert during and after, (len(during), len(after))
        statuses = collections.Counter((c[1], c[2], c[4]) for c in during)
        print(f"PostgreSQL stopped in {t_down - t_stop:.1f} s, down {t_start - t_down:.1f} s; during: "
              f"{dict(statuses)}; slowest {max(c[3] for c in during):.2f} s; after: "
              f"{dict(collections.Counter((c[1], c[2]) for c in after))}")
        assert all(c[2] == 503 and c[4] == "store_unavailable" and c[5] for c in during), statuses
        assert max(c[3] for c in during) < FAST_S
        assert all(c[2] in (200, 201) for c in after), after
        # nothing stored is lost: tokens (the load's too), the map, the job accepted before
        names = {t["name"] for t in s.http.get("/api/v1/tokens").json()}
        created = sum(1 for c in calls if c[1] == "POST token" and c[2] == 201)
        assert "kept" in names and sum(n.startswith("load-") for n in names) == created
        r = httpx.get(f"{s.base_url}/api/v1/vehicles", headers={"Authorization": f"Bearer {kept['token']}"})
        assert r.status_code == 200
        assert s.http.get(f"/api/v1/riskmaps/{done['id']}/raster.tif").status_code == 200
        job = wait_until(lambda: (j := s.http.get(f"/api/v1/riskmaps/{pending.json()['id']}").json())["state"]
                         in ("succeeded", "failed") and j, 90, 0.5, "the job accepted before the outage")
        assert job["state"] == "succeeded", job
        print(f"the job accepted before the outage: attempt {job['attempt']}, done "
              f"{time.monotonic() - t_up:.1f} s after PostgreSQL was back")
        assert wait_until(lambda: s.http.get("/health").status_code == 200, 30, 0.5, "/health ok")
    except BaseException:
        for p in s.procs.values():
            print(f"----- {p.name} -----\n{p.tail(60)}")
        raise
    finally:
        stop.set()
        s.shutdown()
        pg.remove()
