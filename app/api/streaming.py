"""Shared plumbing of the WebSocket streams: run a sender until it ends or the client goes away."""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable

from fastapi import WebSocket, WebSocketDisconnect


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
