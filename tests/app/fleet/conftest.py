"""A fleet service whose router is real (mutual TLS and access control on loopback), and agent sessions."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh

from agents.common import AgentIdentity, zenoh_client_config
from app.fleet.service import FleetService
from app.settings import FleetSettings, Settings, ZenohSettings
from app.store import Store
from protocol import LinkReport, LinkState, UavTelemetry, encode


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for(pred: Callable[[], object], timeout_s: float, what: str, interval_s: float = 0.01) -> object:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        out = pred()
        if out:
            return out
        time.sleep(interval_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def uav_telemetry(vehicle_id: str, mode: str = "HOLD") -> bytes:
    return encode(
        UavTelemetry(
            vehicle_id=vehicle_id, t_unix_s=time.time(), lat_deg=60.0, lon_deg=24.0, alt_rel_m=0.0,
            alt_amsl_m=15.0, vn_mps=0.0, ve_mps=0.0, vd_mps=0.0, heading_deg=0.0, armed=False, mode=mode,
            landed=True, battery_pct=90.0, battery_v=16.0,
            link=LinkReport(state=LinkState.CONNECTED, rtt_ms=1.0, since_unix_s=time.time()),
        )
    )


class Fleet:
    """The service, its data folder, and helpers to enrol agents and open their sessions."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.endpoint = f"tls/127.0.0.1:{free_port()}"
        self.settings = Settings(
            data_dir=root / "data",
            zenoh=ZenohSettings(listen=self.endpoint),
            fleet=FleetSettings(persist_interval_s=0.2),
        )
        self.settings.data_dir.mkdir(parents=True)
        self.store = Store(self.settings.resolved_database_url())
        self.store.create_schema()
        self.service = FleetService(self.settings, self.store)
        self.sessions: list[zenoh.Session] = []

    def enrol(self, agent_id: str, kind: str = "uav") -> AgentIdentity:
        _, ident = self.service.enrol(agent_id, kind, actor="test")
        folder = ident.write(self.root / "identities" / agent_id)
        return AgentIdentity.from_folder(folder)

    def connect(self, identity: AgentIdentity | None, endpoint: str | None = None) -> zenoh.Session:
        ep = endpoint or self.endpoint
        if identity is None:  # a client with no certificate: TLS trusting the CA, nothing to present
            conf = zenoh.Config()
            conf.insert_json5("mode", '"client"')
            conf.insert_json5("connect/endpoints", f'["{ep}"]')
            conf.insert_json5("scouting/multicast/enabled", "false")
            if ep.startswith("tls/"):
                conf.insert_json5(
                    "transport/link/tls", f'{{"root_ca_certificate": "{self.service.pki.ca_cert_path}"}}'
                )
        else:
            conf = zenoh_client_config(ep, identity)
        s = zenoh.open(conf)
        self.sessions.append(s)
        return s

    def close(self) -> None:
        for s in self.sessions:
            try:
                s.close()
            except Exception:
                pass
        self.service.stop()
        self.store.close()


@pytest.fixture
def fleet(tmp_path: Path) -> Iterator[Fleet]:
    f = Fleet(tmp_path)
    f.service.start()
    try:
        yield f
    finally:
        f.close()


class Pump:
    """Puts ``payload()`` on ``key`` every ``period_s`` from a session, until stopped."""

    def __init__(
        self, session: zenoh.Session, key: str, payload: Callable[[], bytes], period_s: float
    ) -> None:
        self.stop_ev = threading.Event()
        self.sent = 0

        def run() -> None:
            while not self.stop_ev.wait(period_s):
                try:
                    session.put(key, payload())
                    self.sent += 1
                except Exception:
                    pass

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()

    def stop(self) -> None:
        self.stop_ev.set()
        self.thread.join(timeout=2)
