"""A link emulator: a TCP proxy between an agent and the cloud that adds delay and outages.

Stands in for the mobile network of the thesis (§2.1.1): put it between an agent and the cloud's Zenoh
router (agent -> ``listen`` -> proxy -> ``upstream`` router) and set, at run time,

* ``delay_s`` — added to every chunk in each direction (so the round trip grows by twice that), with
  optional uniform ``jitter_s``; order is preserved, as on a TCP link;
* ``blackhole`` — nothing is forwarded while set (total loss; TCP keeps the bytes, so they arrive late
  when it clears, as after a coverage hole);
* :meth:`LinkEmulator.reset` — drop every connection (a link reset).

Controlled in-process (tests) or over a small HTTP control port (``cloudnav netem``):
``GET /set?delay_ms=500&jitter_ms=0&blackhole=0``, ``GET /reset``, ``GET /status``.
"""

from __future__ import annotations

import asyncio
import json
import logging
import random
import threading
import time
from urllib.parse import parse_qs, urlparse

log = logging.getLogger(__name__)


class LinkEmulator:
    """A delaying TCP proxy running on its own event-loop thread."""

    def __init__(
        self,
        upstream_host: str,
        upstream_port: int,
        listen_host: str = "127.0.0.1",
        listen_port: int = 0,
        control_port: int | None = None,
        seed: int = 0,
    ) -> None:
        self.upstream = (upstream_host, upstream_port)
        self.listen = (listen_host, listen_port)
        self.control_port = control_port
        self.delay_s = 0.0
        self.jitter_s = 0.0
        self.blackhole = False
        self._rng = random.Random(seed)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._server: asyncio.base_events.Server | None = None
        self._control: asyncio.base_events.Server | None = None
        self._conns: set[asyncio.StreamWriter] = set()
        self._unblocked: asyncio.Event | None = None
        self.port = 0
        self.bytes_forwarded = 0

    # ------------------------------------------------------------- control
    def start(self, timeout_s: float = 5.0) -> LinkEmulator:
        self._thread = threading.Thread(target=self._run, name="netem", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            raise TimeoutError("link emulator did not start")
        return self

    def stop(self) -> None:
        loop = self._loop
        if loop is None:
            return
        fut = asyncio.run_coroutine_threadsafe(self._shutdown(), loop)
        try:
            fut.result(timeout=5)
        finally:
            loop.call_soon_threadsafe(loop.stop)
            if self._thread is not None:
                self._thread.join(timeout=5)
            self._loop = None

    def set(
        self, delay_s: float | None = None, jitter_s: float | None = None, blackhole: bool | None = None
    ) -> None:
        """Change the link's behaviour (thread-safe)."""
        if delay_s is not None:
            if delay_s < 0:
                raise ValueError("delay_s must be >= 0")
            self.delay_s = delay_s
        if jitter_s is not None:
            if jitter_s < 0:
                raise ValueError("jitter_s must be >= 0")
            self.jitter_s = jitter_s
        if blackhole is not None:
            self.blackhole = blackhole
            if self._loop is not None and self._unblocked is not None:
                ev = self._unblocked
                self._loop.call_soon_threadsafe(ev.clear if blackhole else ev.set)

    def reset(self) -> None:
        """Drop every proxied connection."""
        if self._loop is not None:
            self._loop.call_soon_threadsafe(self._close_all)

    def status(self) -> dict[str, object]:
        return {
            "delay_ms": self.delay_s * 1000,
            "jitter_ms": self.jitter_s * 1000,
            "blackhole": self.blackhole,
            "connections": len(self._conns) // 2,
            "bytes_forwarded": self.bytes_forwarded,
        }

    # ------------------------------------------------------------ internals
    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        asyncio.set_event_loop(loop)
        loop.run_until_complete(self._startup())
        self._ready.set()
        loop.run_forever()
        loop.close()

    async def _startup(self) -> None:
        self._unblocked = asyncio.Event()
        self._unblocked.set()
        self._server = await asyncio.start_server(self._handle, *self.listen)
        self.port = self._server.sockets[0].getsockname()[1]
        if self.control_port is not None:
            self._control = await asyncio.start_server(
                self._handle_control, self.listen[0], self.control_port
            )

    async def _shutdown(self) -> None:
        for srv in (self._server, self._control):
            if srv is not None:
                srv.close()
        self._close_all()

    def _close_all(self) -> None:
        for w in list(self._conns):
            w.close()
        self._conns.clear()

    async def _handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            up_reader, up_writer = await asyncio.wait_for(asyncio.open_connection(*self.upstream), timeout=5)
        except (OSError, TimeoutError):
            writer.close()
            return
        self._conns.update({writer, up_writer})
        await asyncio.gather(
            self._pump(reader, up_writer), self._pump(up_reader, writer), return_exceptions=True
        )
        for w in (writer, up_writer):
            self._conns.discard(w)
            w.close()

    async def _pump(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        queue: asyncio.Queue[tuple[float, bytes] | None] = asyncio.Queue()

        async def deliver() -> None:
            last_due = 0.0
            while True:
                item = await queue.get()
                if item is None:
                    break
                due, chunk = item
                due = max(due, last_due)  # keep order under jitter
                last_due = due
                wait = due - time.monotonic()
                if wait > 0:
                    await asyncio.sleep(wait)
                assert self._unblocked is not None
                await self._unblocked.wait()
                writer.write(chunk)
                await writer.drain()
                self.bytes_forwarded += len(chunk)
            writer.close()

        task = asyncio.create_task(deliver())
        try:
            while True:
                chunk = await reader.read(65536)
                if not chunk:
                    break
                jitter = self._rng.uniform(0, self.jitter_s) if self.jitter_s else 0.0
                await queue.put((time.monotonic() + self.delay_s + jitter, chunk))
        finally:
            await queue.put(None)
            await asyncio.gather(task, return_exceptions=True)

    async def _handle_control(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            line = (await asyncio.wait_for(reader.readline(), timeout=5)).decode(errors="replace")
            parts = line.split()
            url = urlparse(parts[1] if len(parts) > 1 else "/")
            q = {k: v[-1] for k, v in parse_qs(url.query).items()}
            code, body = 200, {}
            try:
                if url.path == "/set":
                    self.set(
                        delay_s=float(q["delay_ms"]) / 1000 if "delay_ms" in q else None,
                        jitter_s=float(q["jitter_ms"]) / 1000 if "jitter_ms" in q else None,
                        blackhole=q["blackhole"] in ("1", "true", "yes") if "blackhole" in q else None,
                    )
                elif url.path == "/reset":
                    self.reset()
                elif url.path != "/status":
                    code, body = 404, {"error": f"unknown path {url.path}; use /set, /reset or /status"}
            except ValueError as exc:
                code, body = 422, {"error": str(exc)}
            body = body or self.status()
            data = json.dumps(body).encode()
            reason = {200: "OK", 404: "Not Found", 422: "Unprocessable Content"}[code]
            writer.write(
                f"HTTP/1.1 {code} {reason}\r\nContent-Type: application/json\r\n"
                f"Content-Length: {len(data)}\r\n"
                f"Connection: close\r\n\r\n".encode()
                + data
            )
            await writer.drain()
        finally:
            writer.close()
