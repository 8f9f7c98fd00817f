"""The camera routes in-process (no bus: frames are fed to the app's CameraFrames as the bus would)."""

from __future__ import annotations

import base64

import pytest
from fastapi.testclient import TestClient

from app.api.main import create_app
from app.fleet.camera import CameraFrames
from protocol import CameraFrameHeader, camera_key, encode
from tests.app.api.conftest import OPERATOR, bearer, offline_settings

JPEG = b"\xff\xd8" + b"\x00" * 50 + b"\xff\xd9"


def _feed(frames: CameraFrames, robot_id: str, seq: int, t: float, key_id: str | None = None,
          payload: bytes = JPEG) -> None:
    h = CameraFrameHeader(robot_id=robot_id, seq=seq, t_unix_s=t, width_px=320, height_px=240, source="sim")
    frames.on_sample(camera_key(key_id or robot_id), payload, encode(h))


@pytest.fixture
def client(tmp_path):
    with TestClient(create_app(offline_settings(tmp_path))) as c:
        c.app.state.fleet.state.on_telemetry("robot", "rb-1", {"robot_id": "rb-1"})
        yield c


def test_latest_frame_with_its_stamp_and_seq_404_and_503(client):
    assert client.get("/api/v1/robots/nope/camera.jpg", headers=bearer()).json()["error"]["code"] == \
        "robot_not_found"
    r = client.get("/api/v1/robots/rb-1/camera.jpg", headers=bearer())
    assert r.status_code == 503 and r.json()["error"]["code"] == "no_camera_frame"
    frames = client.app.state.camera
    _feed(frames, "rb-1", 3, 1000.25)
    _feed(frames, "rb-1", 2, 1000.0)  # older: ignored
    r = client.get("/api/v1/robots/rb-1/camera.jpg", headers=bearer())
    assert r.status_code == 200 and r.headers["content-type"] == "image/jpeg" and r.content == JPEG
    assert (r.headers["x-frame-seq"], float(r.headers["x-frame-timestamp"])) == ("3", 1000.25)
    assert r.headers["x-frame-width"] == "320" and r.headers["cache-control"] == "no-store"
    assert client.get("/api/v1/robots/rb-1/camera.jpg").status_code == 401


def test_frames_that_name_another_robot_or_are_not_jpeg_are_dropped():
    frames = CameraFrames()
    _feed(frames, "rb-2", 1, 1.0, key_id="rb-1")  # header names rb-2 on rb-1's key
    _feed(frames, "rb-1", 1, 1.0, payload=b"GIF89a")
    frames.on_sample(camera_key("rb-1"), JPEG, None)
    frames.on_sample(camera_key("rb-1"), JPEG, b"{not json")
    assert frames.latest("rb-1") is None and frames.latest("rb-2") is None and frames.rejected == 4
    _feed(frames, "rb-1", 5, 2.0)
    _feed(frames, "rb-1", 0, 3.0)  # a restarted agent counts from 0 again
    assert frames.latest("rb-1").header.seq == 0


def test_the_websocket_sends_the_latest_frame_first_then_new_ones(client):
    frames = client.app.state.camera
    _feed(frames, "rb-1", 1, 10.0)
    with client.websocket_connect(f"/api/v1/robots/rb-1/camera?token={OPERATOR}") as ws:
        snap = ws.receive_json()
        assert snap["type"] == "snapshot" and snap["frame"]["seq"] == 1
        assert base64.b64decode(snap["frame"]["jpeg_b64"]) == JPEG
        _feed(frames, "rb-1", 2, 10.25)
        msg = ws.receive_json()
        assert msg["type"] == "frame" and msg["frame"]["seq"] == 2 and msg["frame"]["t_unix_s"] == 10.25
        ws.close()
        _wait_server_side_closed(frames)


def _wait_server_side_closed(frames: CameraFrames) -> None:
    """The test client raises at exit if the server's stream is still running: wait for it to end."""
    import time

    deadline = time.monotonic() + 5
    while frames._listeners and time.monotonic() < deadline:
        time.sleep(0.01)


def test_the_websocket_of_an_unknown_robot_is_closed_4404(client):
    from starlette.websockets import WebSocketDisconnect

    with pytest.raises(WebSocketDisconnect) as exc, \
            client.websocket_connect(f"/api/v1/robots/nope/camera?token={OPERATOR}") as ws:
        ws.receive_json()
    assert exc.value.code == 4404
