"""The real system as processes: Redis, the API (with its Zenoh router), a Celery worker, MAVLink simulators,
UAS agents, robot agents (one behind a link emulator so the tests can delay or cut its link).

The bus is the real secured one: the router listens on ``tls/`` with mutual TLS and access control, and every
agent the system starts is enrolled first (:meth:`System.identity`). A test's own Zenoh session plays an
enrolled agent with :meth:`System.client_config` (or the cloud, with ``cloud=True``)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx
import pytest

from cloudnav.services import free_port
from sim.netem import LinkEmulator

TOKEN = "cn_integration-operator-token-000000000000"
HERE = Path(__file__).resolve().parent


def wait_until(
    predicate: Callable[[], object], timeout_s: float, interval_s: float = 0.05, what: str = "condition"
):
    """Poll ``predicate`` until it returns something truthy; fail with ``what`` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    last_exc = None
    while time.monotonic() < deadline:
        try:
            value = predicate()
            if value:
                return value
        except Exception as exc:  # the service may be restarting
            last_exc = exc
        time.sleep(interval_s)
    raise AssertionError(
        f"timed out after {timeout_s} s waiting for {what}"
        + (f" (last error: {last_exc})" if last_exc else "")
    )


class Proc:
    """A child process in its own group, its output in a log file."""

    def __init__(self, name: str, argv: list[str], env: dict[str, str], log_dir: Path) -> None:
        self.name = name
        self.log_path = log_dir / f"{name}.log"
        with open(self.log_path, "ab") as out:
            self.popen = subprocess.Popen(
                argv, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True
            )

    @property
    def alive(self) -> bool:
        return self.popen.poll() is None

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 8.0) -> None:
        if self.popen.poll() is None:
            try:
                os.killpg(self.popen.pid, sig)
            except ProcessLookupError:
                pass
            try:
                self.popen.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(self.popen.pid, signal.SIGKILL)  # grandchildren (Celery's pool) too
        except (ProcessLookupError, PermissionError):
            pass
        try:
            self.popen.wait(timeout=3)
        except subprocess.TimeoutExpired:
            pass

    def tail(self, n: int = 30) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""


class System:
    """Starts and stops the parts; ``http`` is an authenticated client of the API."""

    def __init__(self, root: Path, redis_url: str) -> None:
        self.root = root
        self.logs = root / "logs"
        self.logs.mkdir(parents=True, exist_ok=True)
        self.api_port = free_port()
        self.zenoh_port = free_port()
        self.base_url = f"http://127.0.0.1:{self.api_port}"
        self.zenoh = f"tls/127.0.0.1:{self.zenoh_port}"
        self.env = {
            **os.environ,
            "CLOUDNAV_DATA_DIR": str(root / "data"),
            "CLOUDNAV_REDIS_URL": redis_url,
            "CLOUDNAV_ZENOH_LISTEN": self.zenoh,
            "CLOUDNAV_API_PORT": str(self.api_port),
            "CLOUDNAV_BOOTSTRAP_TOKEN": TOKEN,
            # a queue of its own: several test sessions may share one Redis
            "CLOUDNAV_CELERY_QUEUE": f"cloudnav-test-{uuid.uuid4().hex[:8]}",
            "OPENBLAS_NUM_THREADS": "1",
            "PYTHONUNBUFFERED": "1",
        }
        self.procs: dict[str, Proc] = {}
        self.emulators: dict[str, LinkEmulator] = {}
        self.http = httpx.Client(
            base_url=self.base_url, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=15.0
        )

    # ---------------------------------------------------------------- agent identity on the bus
    @property
    def pki(self):  # type: ignore[no-untyped-def]
        from app.fleet.pki import Pki

        return Pki(Path(self.env["CLOUDNAV_DATA_DIR"]) / "pki")

    def identity(self, kind: str, agent_id: str) -> Path:
        """The identity folder of an agent, enrolled on first use (as ``cloudnav agent enroll`` does).

        Enrol before the API starts where you can: an enrolment re-opens a running router."""
        folder = self.root / "identities" / agent_id
        if not (folder / "key.pem").exists():
            _, ident = self.pki.enrol(agent_id, kind)
            ident.write(folder)
            if "api" in self.procs and self.procs["api"].alive:
                time.sleep(0.5)  # the API's watcher re-opens the router with the new rules (~0.2 s)
        return folder

    def client_config(
        self, kind: str = "", agent_id: str = "", endpoint: str | None = None, cloud: bool = False
    ):
        """A Zenoh client config of the system's router: as the enrolled agent ``kind``/``agent_id``, or as
        the cloud's own identity (``cloud=True``, what the navigator presents)."""
        from agents.common import AgentIdentity, zenoh_client_config
        from app.fleet.acl import cloud_client_config

        ep = endpoint or self.zenoh
        if cloud:
            conf = cloud_client_config(ep, self.pki)
        else:
            conf = zenoh_client_config(ep, AgentIdentity.from_folder(self.identity(kind, agent_id)))
        conf.insert_json5("connect/timeout_ms", "5000")  # zenoh.open retries while the router re-opens
        return conf

    def start(self, name: str, *args: str) -> Proc:
        proc = Proc(name, [sys.executable, "-m", "cloudnav", *args], self.env, self.logs)
        self.procs[name] = proc
        return proc

    def start_api(self) -> Proc:
        proc = self.start("api", "api")
        wait_until(
            lambda: httpx.get(f"{self.base_url}/docs", timeout=1).status_code == 200, 30, 0.2, "the API"
        )
        return proc

    def start_worker(self) -> Proc:
        from cloudnav.cli import worker_argv

        proc = Proc("worker", worker_argv(2), self.env, self.logs)
        self.procs["worker"] = proc
        return proc

    def start_uav(self, vid: str, system_id: int, *agent_args: str, speedup: float = 1.0,
                  home: tuple[float, float] | None = None, sim_args: tuple[str, ...] = ()) -> int:
        """A simulator and its UAS agent; the simulator's UDP port."""
        port = free_port()
        lat, lon = home if home is not None else (60.1690, 24.9410 + 0.0005 * system_id)
        self.start(
            f"sim-{vid}",
            "sim",
            "uav",
            "--id",
            vid,
            "--system-id",
            str(system_id),
            "--port",
            str(port),
            "--speedup",
            str(speedup),
            "--home",
            f"{lat},{lon},15",
            *sim_args,
        )
        self.start(
            f"agent-{vid}",
            "agent",
            "uav",
            "--id",
            vid,
            "--mavlink",
            f"udpin:127.0.0.1:{port}",
            "--cloud",
            self.zenoh,
            f"--identity={self.identity('uav', vid)}",
            *agent_args,
        )
        return port

    def start_robot(self, rid: str, *agent_args: str, through_emulator: bool = False) -> None:
        endpoint = self.zenoh
        if through_emulator:
            em = LinkEmulator("127.0.0.1", self.zenoh_port).start()
            self.emulators[rid] = em
            endpoint = f"tls/127.0.0.1:{em.port}"
        self.start(
            f"agent-{rid}",
            "agent",
            "robot",
            "--id",
            rid,
            "--sim",
            "--anchor",
            "60.1693,24.9400",
            "--cloud",
            endpoint,
            f"--identity={self.identity('robot', rid)}",
            *agent_args,
        )

    def agent(self, kind: str, agent_id: str) -> dict | None:
        path = "vehicles" if kind == "uav" else "robots"
        r = self.http.get(f"/api/v1/{path}/{agent_id}")
        return r.json() if r.status_code == 200 else None

    def link(self, kind: str, agent_id: str) -> dict | None:
        for link in self.http.get("/api/v1/links").json():
            if link["kind"] == kind and link["id"] == agent_id:
                return link
        return None

    def wait_connected(self, kind: str, agent_id: str, timeout_s: float = 30.0) -> dict:
        def ok():
            a = self.agent(kind, agent_id)
            return a if a and a["link"]["state"] == "connected" and a["telemetry"] else None

        return wait_until(ok, timeout_s, 0.1, f"{kind} {agent_id} connected with telemetry")

    def shutdown(self) -> None:
        for proc in reversed(list(self.procs.values())):
            proc.stop()
        for em in self.emulators.values():
            em.stop()
        self.http.close()


#: Debian's chromium (never ``playwright install``), with the flags this closed network needs
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@contextmanager
def chromium(*extra_args: str) -> Iterator[Any]:
    """A headless Debian chromium driven by Playwright; closed on exit."""
    if not os.path.exists(CHROMIUM):
        pytest.fail("Debian chromium is not installed at /usr/bin/chromium (make test installs it)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=[*CHROMIUM_ARGS, *extra_args],
                                     timeout=30_000)
        try:
            yield browser
        finally:
            browser.close()


@pytest.fixture
def page() -> Iterator[Any]:
    """A desktop-sized page (1400 x 900) in a fresh chromium."""
    with chromium() as browser:
        yield browser.new_page(viewport={"width": 1400, "height": 900})


@contextmanager
def running_system(root: Path, redis_url: str) -> Iterator[System]:
    """The whole system: API, worker, two drones, a robot behind a link emulator; stopped on exit."""
    s = System(root, redis_url)
    try:
        for kind, aid in [("uav", "uav-1"), ("uav", "uav-2"), ("robot", "robot-1")]:
            s.identity(kind, aid)  # enrolled before the router opens
        s.start_api()
        s.start_worker()
        s.start_uav("uav-1", 1, "--contingency", "land", "--contingency-timeout", "1.0", speedup=3.0)
        s.start_uav("uav-2", 2, speedup=3.0)
        s.start_robot("robot-1", "--patrol", "0,0;6,0;6,4;0,4", through_emulator=True)
        for kind, aid in [("uav", "uav-1"), ("uav", "uav-2"), ("robot", "robot-1")]:
            s.wait_connected(kind, aid)
        yield s
    except BaseException:
        for p in s.procs.values():
            print(f"----- {p.name} -----\n{p.tail()}")
        raise
    finally:
        s.shutdown()


@pytest.fixture(scope="session")
def system(tmp_path_factory, redis_url):
    """The whole system, once per session, shared by the tests that leave it as they found it."""
    with running_system(tmp_path_factory.mktemp("system"), redis_url) as s:
        yield s


@pytest.fixture
def own_system(tmp_path, redis_url):
    """A whole system of the test's own, for a test that stops or restarts parts of it."""
    with running_system(tmp_path, redis_url) as s:
        yield s
