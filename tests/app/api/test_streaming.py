"""WebSocket streams: one auth dependency (token in the query string), refusals accepted then closed with
4401 / 4403 / 4404 so a browser sees the code, and the snapshot first."""

from __future__ import annotations

import time
from typing import Annotated

import pytest
from fastapi import Depends, WebSocket
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from app.api.auth import COMMAND_ROLES, Principal, Role, issue_token
from app.api.deps import require_ws
from app.api.main import create_app
from app.api.streaming import Deltas, StreamSource, Throttle, serve_stream
from tests.app.api.conftest import OPERATOR, offline_settings

Operator = Annotated[Principal, Depends(require_ws(COMMAND_ROLES, "steer"))]
STREAMS = ["/api/v1/fleet", "/api/v1/robots/r1/nav", "/api/v1/riskmaps/j1"]


def _close_code_after_accept(client: TestClient, url: str) -> int:
    """Connect (the server must accept), then read until the server closes; the close code."""
    with client.websocket_connect(url) as ws, pytest.raises(WebSocketDisconnect) as closed:
        ws.receive_json()  # connecting raised nothing: the server accepted
    return closed.value.code


@pytest.mark.parametrize("path", STREAMS)
@pytest.mark.parametrize("query", ["", "?token=", "?token=cn_wrong"])
def test_a_missing_or_bad_token_is_closed_with_4401_after_accept(client, path, query):
    assert _close_code_after_accept(client, path + query) == 4401


def test_the_header_is_not_how_a_websocket_authenticates(client):
    # tokens travel in the query string on WebSockets only; a header alone is not read
    headers = {"Authorization": f"Bearer {OPERATOR}"}
    with (
        client.websocket_connect("/api/v1/fleet", headers=headers) as ws,
        pytest.raises(WebSocketDisconnect) as closed,
    ):
        ws.receive_json()
    assert closed.value.code == 4401


def test_an_unknown_job_is_closed_with_4404_after_accept(client):
    assert _close_code_after_accept(client, f"/api/v1/riskmaps/nope?token={OPERATOR}") == 4404


def _first_message(client: TestClient, url: str) -> dict:
    """The first message of a stream; then the client leaves and waits until the server's stream is over
    (the open-streams gauge back to 0), so the test client does not cancel a stream still closing."""
    registry = client.app.state.metrics.registry
    with client.websocket_connect(url) as ws:
        first = ws.receive_json()
        assert registry.get_sample_value("cloudnav_ws_clients") == 1
        ws.close()
        deadline = time.monotonic() + 5
        while registry.get_sample_value("cloudnav_ws_clients") and time.monotonic() < deadline:
            time.sleep(0.01)
        assert registry.get_sample_value("cloudnav_ws_clients") == 0
    return first


def test_a_reader_gets_the_snapshot_first(client):
    first = _first_message(client, f"/api/v1/fleet?token={client.viewer}")
    assert first["type"] == "snapshot" and first["agents"] == [] and "events" in first
    first = _first_message(client, f"/api/v1/robots/r1/nav?token={client.viewer}")
    assert first["type"] == "snapshot" and first["robot_id"] == "r1" and first["path"] is None


def test_a_viewer_on_an_operator_only_stream_is_closed_with_4403(tmp_path):
    # no stream of the API is operator-only today: the dependency is tried on a stream made for the test
    app = create_app(offline_settings(tmp_path))

    @app.websocket("/operator-only")
    async def operator_only(websocket: WebSocket, who: Operator) -> None:
        await websocket.accept()
        await websocket.send_json({"hello": who.name})
        await websocket.close()

    with TestClient(app) as client:
        viewer = issue_token(app.state.store, "v", Role.VIEWER)[0]
        assert _close_code_after_accept(client, f"/operator-only?token={viewer}") == 4403
        with client.websocket_connect(f"/operator-only?token={OPERATOR}") as ws:
            assert ws.receive_json() == {"hello": "bootstrap operator"}


class _Countdown(StreamSource):
    """A polled source that sends three deltas, then finishes."""

    poll_s = 0.01

    def __init__(self) -> None:
        self.left = 3

    async def snapshot(self):
        return {"type": "snapshot", "left": self.left}

    async def deltas(self):
        self.left -= 1
        self.finished = self.left == 0
        return Deltas([{"type": "delta", "left": self.left}])


def test_serve_stream_sends_snapshot_then_deltas_then_closes_1000(tmp_path):
    app = create_app(offline_settings(tmp_path))

    @app.websocket("/countdown")
    async def countdown(websocket: WebSocket) -> None:
        await serve_stream(websocket, _Countdown())

    with TestClient(app) as client, client.websocket_connect("/countdown") as ws:
        got = [ws.receive_json() for _ in range(4)]
        with pytest.raises(WebSocketDisconnect) as closed:
            ws.receive_json()
    assert [m["left"] for m in got] == [3, 2, 1, 0] and got[0]["type"] == "snapshot"
    assert closed.value.code == 1000


def test_throttle_spaces_messages_per_key():
    t = Throttle(1.0)
    assert t.wait("a", 5.0) == 0.0
    t.sent("a", 5.0)
    assert t.wait("a", 5.25) == 0.75 and t.wait("b", 5.25) == 0.0
    assert t.wait("a", 6.0) == 0.0


def test_a_publication_on_the_job_channel_wakes_the_stream(redis_url):
    """ChannelWake: one look at subscribe time, then one wake per message published on its channel."""
    import asyncio

    import redis

    from app.api.streaming import ChannelWake
    from app.navigator.jobs import JobKind, job_channel

    channel = job_channel(JobKind.RISKMAP, f"t{time.time_ns()}")

    async def scenario() -> int:
        woken = asyncio.Queue()
        watch = ChannelWake(redis_url, channel)
        watch.start(lambda: woken.put_nowait(time.monotonic()))
        await asyncio.wait_for(woken.get(), 5.0)  # the look at subscribe time
        pub = redis.Redis.from_url(redis_url, socket_timeout=2)
        try:
            for i in range(3):
                await asyncio.to_thread(pub.publish, channel, f'{{"seq": {i}}}')
                await asyncio.wait_for(woken.get(), 5.0)
            await asyncio.to_thread(pub.publish, "cloudnav:jobs:riskmap:someone-else", "{}")
            await asyncio.sleep(0.3)
        finally:
            watch.stop()
            pub.close()
        return woken.qsize()

    assert asyncio.run(scenario()) == 0  # three wakes for three messages, none for another job's channel


def test_the_wake_survives_an_unreachable_redis():
    """No Redis: the listener retries quietly (the source's slow poll carries the stream) and stops."""
    import asyncio

    from app.api.streaming import ChannelWake

    async def scenario() -> bool:
        watch = ChannelWake("redis://127.0.0.1:1/0", "cloudnav:jobs:riskmap:x", retry_s=0.05, timeout_s=0.2)
        watch.start(lambda: None)
        await asyncio.sleep(0.5)
        alive = watch._task is not None and not watch._task.done()
        watch.stop()
        await asyncio.sleep(0)
        return alive

    assert asyncio.run(scenario())
