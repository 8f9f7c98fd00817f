"""Fleet load benchmark (issue 2): N agents publishing telemetry at 10 Hz through Zenoh into the API and out
to a WebSocket client.

For each N it starts a real API process (uvicorn + its Zenoh router), publisher processes hosting the N agents
(each agent a real ``AgentLink``: its own Zenoh client session, liveliness token and pings), and, in this
process, a WebSocket client of ``/api/v1/fleet`` plus — the baseline, side by side — a plain Zenoh subscriber
on the same telemetry keys. Latency is receive time minus the telemetry's own send timestamp (one clock: one
machine). It prints p50/p99 latency and delivered messages/s for both paths, and their ratio.

    python bench/fleet_load.py                 # N = 10, 50, 100; 10 s each; plain TCP and TLS
    python bench/fleet_load.py --n 100 --seconds 20 --transport tls
Target: 100 agents at 10 Hz with p99 under 100 ms on a 2-core machine. The rows with the per-vehicle stream
throttle off show the pipeline itself; the last row of each transport runs with the default throttle (0.05 s),
which by design may hold an update back by up to its interval.

``--transport tls`` runs the bus as deployed: the router on ``tls/`` with mutual TLS and the access-control
rules of the N enrolled agents (each agent presents its own certificate; the Zenoh-only baseline subscriber
presents the cloud's), beside the plain ``tcp/`` rows.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import zenoh
from websockets.sync.client import connect

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents.common import AgentIdentity, AgentLink, AgentLinkConfig, zenoh_client_config  # noqa: E402
from app.fleet.acl import cloud_client_config  # noqa: E402
from app.fleet.pki import Pki  # noqa: E402
from app.settings import Settings  # noqa: E402
from cloudnav.services import free_port  # noqa: E402
from protocol import (  # noqa: E402
    CommandAck,
    CommandRequest,
    CommandResult,
    LinkReport,
    LinkState,
    RobotTelemetry,
    telemetry_pattern,
)

TOKEN = "cn_bench-fleet-load-token-0000000000000000"


# ------------------------------------------------------------------- publisher process
def publisher(endpoint: str, ids: list[str], rate_hz: float, seconds: float, identities: str = "") -> None:
    def on_command(req: CommandRequest) -> CommandAck:
        return CommandAck(command_id=req.command_id, result=CommandResult.ACCEPTED, t_unix_s=time.time())

    def ident(i: str) -> AgentIdentity | None:
        return AgentIdentity.from_folder(Path(identities) / i) if identities else None

    links = [
        AgentLink(AgentLinkConfig("robot", i, endpoint=endpoint, identity=ident(i)), on_command=on_command)
        for i in ids
    ]
    for link in links:
        link.start()
    period = 1.0 / rate_hz
    t0 = time.monotonic()
    k = 0
    report = LinkReport(state=LinkState.CONNECTED)
    while time.monotonic() - t0 < seconds:
        # spread the agents over the period, as independent vehicles would be
        for j, (aid, link) in enumerate(zip(ids, links, strict=True)):
            target = t0 + k * period + j * period / len(ids)
            delay = target - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            link.publish_telemetry(
                RobotTelemetry(
                    robot_id=aid,
                    t_unix_s=time.time(),
                    x_m=float(k),
                    y_m=float(j),
                    theta_rad=0.0,
                    v_mps=0.1,
                    w_radps=0.0,
                    cmd_v_mps=0.1,
                    cmd_w_radps=0.0,
                    mode="bench",
                    battery_pct=90.0,
                    link=report,
                )
            )
        k += 1
    for link in links:
        link.stop()


# ---------------------------------------------------------------------------- one run
def run(n: int, seconds: float, procs: int, throttle_s: float, redis_url: str, tls: bool) -> dict[str, float]:
    tmp = Path(tempfile.mkdtemp(prefix="cloudnav-bench-"))
    api_port, zenoh_port = free_port(), free_port()
    endpoint = f"{'tls' if tls else 'tcp'}/127.0.0.1:{zenoh_port}"
    ids = [f"bench-{i:03d}" for i in range(n)]
    pki = Pki(tmp / "pki")
    identities = ""
    if tls:  # enrolled before the router opens, as `cloudnav up` does
        for i in ids:
            pki.enrol(i, "robot")[1].write(tmp / "identities" / i)
        identities = str(tmp / "identities")
    env = {
        **os.environ,
        "CLOUDNAV_DATA_DIR": str(tmp),
        "CLOUDNAV_REDIS_URL": redis_url,
        "CLOUDNAV_ZENOH_LISTEN": endpoint,
        "CLOUDNAV_API_PORT": str(api_port),
        "CLOUDNAV_BOOTSTRAP_TOKEN": TOKEN,
        "CLOUDNAV_WS_MIN_INTERVAL_S": str(throttle_s),
        "CLOUDNAV_PERSIST_INTERVAL_S": "2.0",
    }
    api = subprocess.Popen(
        [sys.executable, "-m", "cloudnav", "api"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=open(tmp / "api.log", "wb"),  # noqa: SIM115 - owned by the child
        start_new_session=True,
    )
    pubs: list[subprocess.Popen[bytes]] = []
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                if httpx.get(f"http://127.0.0.1:{api_port}/docs", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("API did not start")
            time.sleep(0.2)
        chunks = [ids[p::procs] for p in range(procs)]
        for chunk in chunks:
            if chunk:
                pubs.append(
                    subprocess.Popen(
                        [
                            sys.executable,
                            __file__,
                            "--publisher",
                            endpoint,
                            "--ids",
                            ",".join(chunk),
                            "--seconds",
                            str(seconds + 20),
                            "--identities",
                            identities,
                        ],
                        start_new_session=True,
                    )
                )
        # baseline: a plain Zenoh subscriber through the same router
        z_lat: list[float] = []
        z_lock = threading.Lock()
        measuring = threading.Event()

        def on_sample(sample: zenoh.Sample) -> None:
            if measuring.is_set():
                t = json.loads(sample.payload.to_bytes())["t_unix_s"]
                with z_lock:
                    z_lat.append(time.time() - t)

        zs = zenoh.open(cloud_client_config(endpoint, pki) if tls else zenoh_client_config(endpoint))
        sub = zs.declare_subscriber(telemetry_pattern("robot"), on_sample)
        ws_lat: list[float] = []
        last_t: dict[str, float] = {}
        with connect(
            f"ws://127.0.0.1:{api_port}/api/v1/fleet?token={TOKEN}", open_timeout=10, max_size=None
        ) as ws:
            seen: set[str] = set()
            deadline = time.monotonic() + 30
            while len(seen) < n:
                msg = json.loads(ws.recv(timeout=10))
                for a in msg.get("agents", []):
                    if a["telemetry"] is not None:
                        seen.add(a["id"])
                if time.monotonic() > deadline:
                    raise RuntimeError(f"only {len(seen)} of {n} agents reached the stream")
            warm_end = (
                time.monotonic() + 1.0
            )  # warm-up: keep reading (a client that sleeps lets messages queue)
            while time.monotonic() < warm_end:
                ws.recv(timeout=5)
            measuring.set()
            t_start = time.monotonic()
            while time.monotonic() - t_start < seconds:
                msg = json.loads(ws.recv(timeout=5))
                now = time.time()
                if msg["type"] != "delta":
                    continue
                for a in msg["agents"]:
                    t = a["telemetry"]["t_unix_s"] if a["telemetry"] else None
                    # a delta can carry an unchanged telemetry (a link-state change): count each message once
                    if t is not None and last_t.get(a["id"]) != t:
                        last_t[a["id"]] = t
                        ws_lat.append(now - t)
            measuring.clear()
            elapsed = time.monotonic() - t_start
        sub.undeclare()
        zs.close()
    finally:
        for p in pubs:
            p.terminate()
        for p in pubs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
        os.killpg(api.pid, signal.SIGTERM)
        try:
            api.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(api.pid, signal.SIGKILL)
    ws_ms, z_ms = np.array(ws_lat) * 1000, np.array(z_lat) * 1000
    return {
        "transport": "tls" if tls else "tcp",
        "n": n,
        "throttle_s": throttle_s,
        "ws_p50": float(np.percentile(ws_ms, 50)),
        "ws_p99": float(np.percentile(ws_ms, 99)),
        "ws_rate": len(ws_ms) / elapsed,
        "z_p50": float(np.percentile(z_ms, 50)),
        "z_p99": float(np.percentile(z_ms, 99)),
        "z_rate": len(z_ms) / elapsed,
        "offered": n * 10.0,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", default="10,50,100", help="comma-separated agent counts")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--procs", type=int, default=2, help="publisher processes hosting the agents")
    ap.add_argument("--redis", default=os.environ.get("CLOUDNAV_REDIS_URL", "redis://127.0.0.1:6379/14"))
    ap.add_argument("--publisher", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--ids", default="", help=argparse.SUPPRESS)
    ap.add_argument("--identities", default="", help=argparse.SUPPRESS)
    ap.add_argument("--transport", default="tcp,tls", help="comma-separated: tcp (plain), tls (mTLS + ACL)")
    args = ap.parse_args()
    if args.publisher:
        publisher(args.publisher, args.ids.split(","), 10.0, args.seconds, args.identities)
        return 0
    rows = []
    default_throttle = Settings().fleet.ws_min_interval_s
    plan = [(int(n), 0.0) for n in args.n.split(",")] + [
        (max(int(n) for n in args.n.split(",")), default_throttle)
    ]
    for transport in args.transport.split(","):
        if transport not in ("tcp", "tls"):
            ap.error(f"--transport: {transport!r} is neither tcp nor tls")
        for n, throttle in plan:
            print(f"running {transport} N={n} (stream throttle {throttle:g} s) for {args.seconds:.0f} s ...",
                  flush=True)
            rows.append(run(n, args.seconds, args.procs, throttle, args.redis, tls=transport == "tls"))
    print()
    print(
        "| bus | agents | throttle s | offered msg/s | WS msg/s | WS p50 ms | WS p99 ms | Zenoh-only p50 ms |"
        " Zenoh-only p99 ms | p99 ratio WS/Zenoh | target p99 < 100 ms |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ok = "met" if r["ws_p99"] < 100 else "NOT met"
        print(
            f"| {r['transport']} | {r['n']} | {r['throttle_s']:.2f} | {r['offered']:.0f} | "
            f"{r['ws_rate']:.0f} | "
            f"{r['ws_p50']:.1f} | {r['ws_p99']:.1f} | {r['z_p50']:.1f} | {r['z_p99']:.1f} | "
            f"{r['ws_p99'] / max(r['z_p99'], 1e-6):.1f}x | {ok} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
