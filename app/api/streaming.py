"""The one snapshot-then-deltas WebSocket helper (CONVENTIONS §7): every stream route hands a
:class:`StreamSource` to :func:`serve_stream`.

A source says what its first message is (:meth:`StreamSource.snapshot`), what changed since it last said
(:meth:`StreamSource.deltas`), and how it learns of changes: listeners that call ``wake()`` from any thread
(:meth:`StreamSource.subscribe`), or polling every ``poll_s``. The helper accepts, sends the snapshot, then
the deltas as changes arrive, re-asks when a throttled change falls due (:class:`Throttle`), sends a
``keepalive`` after ``keepalive_s`` of quiet, closes with 1000 when the source is ``finished``, and stops as
soon as the client goes away (listeners removed).
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable, Hashable
from dataclasses import dataclass, field
from typing import Any

from fastapi import WebSocket, WebSocketDisconnect

__all__ = ["ChannelWake", "Deltas", "StreamSource", "Throttle", "run_until_disconnect", "serve_stream"]

Message = dict[str, Any]


@dataclass
class Deltas:
    """What a source has to send now, and in how many seconds throttled changes fall due (None: none)."""

    messages: list[Message] = field(default_factory=list)
    due_in_s: float | None = None


class Throttle:
    """At most one message per key every ``min_interval_s`` (a per-vehicle or per-topic rate limit).

    >>> t = Throttle(0.5)
    >>> t.wait("uav-1", now=10.0), t.sent("uav-1", now=10.0), t.wait("uav-1", now=10.2)
    (0.0, None, 0.3)
    >>> Throttle(0.0).wait("x", now=0.0)  # no limit
    0.0
    """

    def __init__(self, min_interval_s: float) -> None:
        self.min_interval_s = float(min_interval_s)
        self._last: dict[Hashable, float] = {}

    def wait(self, key: Hashable, now: float) -> float:
        """Seconds until ``key`` may be sent again (0: now)."""
        last = self._last.get(key)
        return 0.0 if last is None else round(max(0.0, last + self.min_interval_s - now), 9)

    def sent(self, key: Hashable, now: float) -> None:
        self._last[key] = now


class StreamSource:
    """A resource's stream. Subclasses override :meth:`snapshot` and :meth:`deltas`, and either
    :meth:`subscribe` / :meth:`unsubscribe` (push) or ``poll_s`` (pull)."""

    #: also ask :meth:`deltas` every this many seconds (None: only when woken)
    poll_s: float | None = None
    #: send ``{"type": "keepalive"}`` after this long without a message
    keepalive_s: float = 15.0
    #: set by :meth:`deltas` when the resource will not change again: the server closes with 1000
    finished: bool = False

    def subscribe(self, wake: Callable[[], None]) -> None:
        """Start calling ``wake()`` (thread-safe) on every change."""

    def unsubscribe(self) -> None:
        """Stop calling it (the client went away)."""

    async def snapshot(self) -> Message:
        raise NotImplementedError

    async def deltas(self) -> Deltas:
        raise NotImplementedError

    async def on_keepalive(self) -> None:
        """Called after each keepalive (e.g. to revive a stale job)."""


class ChannelWake:
    """Calls ``wake()`` on every message published on one Redis pub/sub channel (how a stream learns that
    a job moved: the job runner announces each change there). Every Redis wait has a timeout; while Redis
    cannot be reached it retries every ``retry_s`` and the source's slow ``poll_s`` carries the stream."""

    def __init__(self, redis_url: str, channel: str, retry_s: float = 2.0, timeout_s: float = 2.0) -> None:
        self.redis_url, self.channel, self.retry_s, self.timeout_s = redis_url, channel, retry_s, timeout_s
        self._task: asyncio.Task[None] | None = None

    def start(self, wake: Callable[[], None]) -> None:
        self._task = asyncio.get_running_loop().create_task(self._listen(wake))

    def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()

    async def _listen(self, wake: Callable[[], None]) -> None:
        import redis.asyncio as aioredis

        while True:
            client = aioredis.Redis.from_url(self.redis_url, socket_connect_timeout=self.timeout_s,
                                             socket_timeout=self.timeout_s + 1.0)
            try:
                async with client.pubsub() as pubsub:
                    await pubsub.subscribe(self.channel)
                    wake()  # a change may have fallen before the subscription: look once
                    while True:
                        msg = await pubsub.get_message(ignore_subscribe_messages=True, timeout=1.0)
                        if msg is not None:
                            wake()
            except asyncio.CancelledError:
                raise
            except Exception:  # Redis went away: the slow poll carries the stream until it is back
                await asyncio.sleep(self.retry_s)
            finally:
                await client.aclose()


async def serve_stream(websocket: WebSocket, source: StreamSource) -> None:
    """Accept and serve ``source``: snapshot first, then deltas, until it finishes or the client leaves."""
    loop = asyncio.get_running_loop()
    wake = asyncio.Event()

    def notify() -> None:
        loop.call_soon_threadsafe(wake.set)

    await websocket.accept()
    gauge = getattr(getattr(websocket.app.state, "metrics", None), "ws_clients", None)
    source.subscribe(notify)  # before the snapshot: no change falls between the two

    async def sender() -> None:
        await websocket.send_json(await source.snapshot())
        quiet_since = loop.time()
        while not source.finished:
            timeout = source.keepalive_s - (loop.time() - quiet_since)
            if source.poll_s is not None:
                timeout = min(timeout, source.poll_s)
            try:
                await asyncio.wait_for(wake.wait(), timeout=max(0.0, timeout))
            except TimeoutError:
                pass
            wake.clear()
            batch = await source.deltas()
            for message in batch.messages:
                await websocket.send_json(message)
            if batch.messages:
                quiet_since = loop.time()
            if batch.due_in_s is not None:
                loop.call_later(batch.due_in_s, wake.set)
            if not source.finished and loop.time() - quiet_since >= source.keepalive_s:
                await websocket.send_json({"type": "keepalive", "t_unix_s": time.time()})
                quiet_since = loop.time()
                await source.on_keepalive()
        await websocket.close(code=1000)

    if gauge is not None:
        gauge.inc()
    try:
        await run_until_disconnect(websocket, sender)
    finally:
        source.unsubscribe()
        if gauge is not None:
            gauge.dec()


async def run_until_disconnect(websocket: WebSocket, sender: Callable[[], Awaitable[None]]) -> None:
    """Run ``sender()`` beside a receiver that watches for the client's disconnect; when either ends, cancel
    the other. Exceptions of a client that vanished mid-send are swallowed: the stream is simply over."""

    async def receiver() -> None:
        while True:
            msg = await websocket.receive()
            if msg["type"] == "websocket.disconnect":
                return

    tasks = [asyncio.create_task(sender()), asyncio.create_task(receiver())]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    except WebSocketDisconnect:
        pass
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
