"""Virgil routes in-process (no bus: what would go to the navigator and the agent is captured): the guide's
commands, the one error body (422 naming the field, 404 unknown stop/robot, 409 offline), roles, the screen
channel, a session that survives an API restart, and two API replicas on one store (SQLite; PostgreSQL when
CLOUDNAV_TEST_POSTGRES_URL is set): a change made through one reaches the other's channels once, in order."""

from __future__ import annotations

import time

import pytest
from fastapi.testclient import TestClient

from app.api.auth import Role, issue_token
from app.api.main import create_app
from app.coordinator.virgil.service import VirgilService
from protocol import CommandAck, CommandResult
from tests.app.api.conftest import OPERATOR, bearer, offline_settings

BASE = "/api/v1/virgil/sessions/rb-1"


class Sent:
    def __init__(self) -> None:
        self.nav: list = []
        self.commands: list[tuple[str, dict]] = []
        self.result = CommandResult.ACCEPTED


@pytest.fixture
def sent(monkeypatch):
    out = Sent()
    monkeypatch.setattr(VirgilService, "_nav", lambda self, goal: out.nav.append(goal))

    def command(self, kind, agent_id, name, params, timeout_s=None):
        out.commands.append((name, params))
        return CommandAck(command_id="c", result=out.result, message="ok", t_unix_s=time.time())

    from app.fleet.service import FleetService

    monkeypatch.setattr(FleetService, "command", command)
    return out


def _start(settings):
    c = TestClient(create_app(settings))
    c.__enter__()
    c.service_token = issue_token(c.app.state.store, "wide screen", Role.SERVICE)[0]
    fleet = c.app.state.fleet
    fleet.state.on_telemetry("robot", "rb-1", {"robot_id": "rb-1", "x_m": -22.8, "y_m": 0.9})
    fleet.state.on_presence("robot", "rb-1", True)
    return c


@pytest.fixture
def client(tmp_path):
    c = _start(offline_settings(tmp_path))
    yield c
    c.__exit__(None, None, None)


def _err(r, status):
    assert r.status_code == status, r.text
    return r.json()["error"]


def test_catalogue_and_media(client):
    cat = client.get("/api/v1/virgil/stops", headers=bearer(client.service_token)).json()
    assert cat["map_id"] == "collection_museum"
    assert "entrance_hall" in [s["stop_id"] for s in cat["stops"]]
    welcome = next(m for m in cat["media"] if m["media_id"] == "welcome")
    r = client.get(welcome["href"], headers=bearer(client.service_token))
    assert r.status_code == 200 and r.headers["content-type"].startswith("image/svg+xml")
    assert b"<svg" in r.content
    assert _err(client.get("/api/v1/virgil/media/..%2Fstops.json", headers=bearer()), 404)["code"] in (
        "unknown_media", "not_found")


def test_goal_to_a_stop_and_to_a_point(client, sent):
    r = client.post(f"{BASE}/goal", json={"stop_id": "hall_east"}, headers=bearer())
    assert r.status_code == 200, r.text
    s = r.json()
    assert s["mode"] == "autonomous" and s["goal"]["stop_id"] == "hall_east"
    assert s["goal"]["status"] == "active"
    assert sent.nav[-1].action == "goal" and sent.nav[-1].goal.x_m == -20.9
    r = client.post(f"{BASE}/goal", json={"x_m": -21.5, "y_m": 0.5, "theta_rad": 1.0}, headers=bearer())
    assert r.status_code == 200 and r.json()["goal"]["stop_id"] is None
    assert client.get("/api/v1/robots/rb-1", headers=bearer()).json()["hold"]["command"] == "virgil.goal"


def test_errors_name_the_field(client, sent):
    assert _err(client.post(f"{BASE}/goal", json={"stop_id": "kitchen"}, headers=bearer()), 404) == {
        **_err(client.post(f"{BASE}/goal", json={"stop_id": "kitchen"}, headers=bearer()), 404),
        "code": "unknown_stop", "field": "stop_id"}
    assert _err(client.post("/api/v1/virgil/sessions/nope/goal", json={"stop_id": "hall_east"},
                            headers=bearer()), 404)["code"] == "robot_not_found"
    e = _err(client.post(f"{BASE}/goal", json={"x_m": 1.0}, headers=bearer()), 422)
    assert "x_m" in e["reason"] or e["field"] in (None, "x_m", "y_m")
    e = _err(client.post(f"{BASE}/goal", json={"x_m": -47.0, "y_m": -22.0}, headers=bearer()), 422)
    assert (e["code"], e["field"]) == ("goal_not_free", "x_m")
    e = _err(client.post(f"{BASE}/teleop", json={"v_mps": 2.0}, headers=bearer()), 422)
    assert e["field"] == "v_mps"
    e = _err(client.post(f"{BASE}/teleop", json={"v_mps": 0.1, "duration_s": 10}, headers=bearer()), 422)
    assert e["field"] == "duration_s"
    e = _err(client.post(f"{BASE}/camera", json={"pan_rad": 4.0}, headers=bearer()), 422)
    assert e["field"] == "pan_rad"
    e = _err(client.post(f"{BASE}/screen", json={"media_id": "nope"}, headers=bearer()), 404)
    assert (e["code"], e["field"]) == ("unknown_media", "media_id")
    client.app.state.fleet.state.on_presence("robot", "rb-1", False)
    e = _err(client.post(f"{BASE}/goal", json={"stop_id": "hall_east"}, headers=bearer()), 409)
    assert e["code"] == "robot_offline"
    assert _err(client.post(f"{BASE}/stop", headers=bearer()), 409)["code"] == "robot_offline"
    assert sent.nav == []


def test_commands_reach_the_agent(client, sent):
    assert client.post(f"{BASE}/teleop", json={"v_mps": 0.2, "w_radps": 0.1, "duration_s": 1.0},
                       headers=bearer()).json()["mode"] == "teleop"
    assert sent.commands[-1] == ("velocity", {"v_mps": 0.2, "w_radps": 0.1, "duration_s": 1.0})
    assert client.post(f"{BASE}/stop", headers=bearer()).json()["mode"] == "stopped"
    assert sent.commands[-1] == ("stop", {}) and sent.nav[-1].action == "stop"
    s = client.post(f"{BASE}/initial-pose", json={"x_m": -22.8, "y_m": 0.9, "theta_rad": 0.5},
                    headers=bearer()).json()
    assert s["initial_pose"] == [-22.8, 0.9, 0.5] and sent.commands[-1][0] == "set_pose"
    s = client.post(f"{BASE}/camera", json={"pan_rad": 0.7, "tilt_rad": -0.2}, headers=bearer()).json()
    assert (s["pan_rad"], s["tilt_rad"]) == (0.7, -0.2) and sent.commands[-1] == (
        "camera", {"pan_rad": 0.7, "tilt_rad": -0.2})
    sent.result = CommandResult.REJECTED
    assert _err(client.post(f"{BASE}/camera", json={"pan_rad": 0.1}, headers=bearer()), 409)["code"] == \
        "robot_refused"


def test_the_screen_only_listens(client, sent):
    screen = bearer(client.service_token)
    assert client.post(f"{BASE}/screen", json={"media_id": "welcome"}, headers=screen).status_code == 403
    assert client.get(BASE, headers=screen).status_code == 200
    from starlette.websockets import WebSocketDisconnect

    with pytest.raises(WebSocketDisconnect) as exc, client.websocket_connect(
            f"/api/v1/virgil/channel?app=guide&robot_id=rb-1&token={client.service_token}") as ws:
        ws.receive_json()
    assert exc.value.code == 4403
    with pytest.raises(WebSocketDisconnect) as exc, client.websocket_connect(
            f"/api/v1/virgil/channel?app=screen&robot_id=nope&token={client.service_token}") as ws:
        ws.receive_json()
    assert exc.value.code == 4404


def test_multimedia_chosen_by_the_guide_reaches_the_screen_channel(client, sent):
    url = f"/api/v1/virgil/channel?app=screen&robot_id=rb-1&token={client.service_token}"
    with client.websocket_connect(url) as ws:
        snap = ws.receive_json()
        assert snap["type"] == "snapshot" and snap["session"]["screen"]["media_id"] is None
        assert snap["camera"]["jpeg"] == "/api/v1/robots/rb-1/camera.jpg"
        r = client.post(f"{BASE}/screen", json={"media_id": "floor_plan"}, headers=bearer())
        assert r.status_code == 200
        ev = ws.receive_json()
        assert ev["type"] == "event" and ev["name"] == "screen.changed"
        assert ev["session"]["screen"]["media"]["href"] == "/api/v1/virgil/media/floor_plan"
        ws.close()
        svc = client.app.state.virgil
        deadline = time.monotonic() + 5
        while svc._listeners and time.monotonic() < deadline:
            time.sleep(0.01)


def test_an_api_restart_keeps_the_screen_and_the_goal(tmp_path, sent):
    settings = offline_settings(tmp_path)
    c = _start(settings)
    try:
        c.post(f"{BASE}/goal", json={"stop_id": "long_gallery"}, headers=bearer())
        c.post(f"{BASE}/screen", json={"media_id": "long_gallery_notes"}, headers=bearer())
    finally:
        c.__exit__(None, None, None)
    c = _start(settings)
    try:
        s = c.get(BASE, headers=bearer(OPERATOR)).json()
        assert s["screen"]["media_id"] == "long_gallery_notes" and s["goal"]["stop_id"] == "long_gallery"
        assert s["goal"]["status"] == "active" and s["mode"] == "autonomous"
    finally:
        c.__exit__(None, None, None)


def test_goal_reached_from_the_navigator_s_path_and_not_from_another_goal(client, sent):
    from protocol import Pose, RobotPath

    client.post(f"{BASE}/goal", json={"stop_id": "hall_east"}, headers=bearer())
    view = client.app.state.robot_nav

    def path(x, y, status):
        return RobotPath(robot_id="rb-1", path_id="p", seq=1, t_unix_s=time.time(), status=status,
                         goal=Pose(x_m=x, y_m=y, theta_rad=0.0), waypoints_xy_m=[(x, y)])

    view.on_path("k", path(5.0, 5.0, "reached"))  # someone else's goal
    assert client.get(BASE, headers=bearer()).json()["goal"]["status"] == "active"
    view.on_path("k", path(-20.9, -0.2, "active"))
    assert client.get(BASE, headers=bearer()).json()["goal"]["status"] == "active"
    view.on_path("k", path(-20.9, -0.2, "reached"))
    s = client.get(BASE, headers=bearer()).json()
    assert s["goal"]["status"] == "reached" and s["mode"] == "idle" and s["goal"]["ended_unix_s"] > 0
    e = _err(client.post(f"{BASE}/initial-pose", json={"x_m": -47.0, "y_m": -22.0}, headers=bearer()), 422)
    assert (e["code"], e["field"]) == ("goal_not_free", "x_m")


# ------------------------------------------------------------------------------ two API replicas, one store
def _replica(tmp_path, name, store_url):
    from app.settings import StoreSettings

    settings = offline_settings(tmp_path / name)
    settings = settings.model_copy(update={"store": StoreSettings(database_url=store_url)})
    return _start(settings)


@pytest.fixture
def replicas(tmp_path, store_url, sent):
    a, b = _replica(tmp_path, "a", store_url), _replica(tmp_path, "b", store_url)
    yield a, b
    for c in (a, b):
        c.__exit__(None, None, None)


def _close(client, *sockets):
    """Close the channels and wait until the server let them go (the test client cancels what is left)."""
    for ws in sockets:
        ws.close()
    svc = client.app.state.virgil
    deadline = time.monotonic() + 5
    while svc._listeners and time.monotonic() < deadline:
        time.sleep(0.01)


def _events(ws, n):
    """The next ``n`` messages, each with how long after the call it arrived (s)."""
    out = []
    t0 = time.monotonic()
    for _ in range(n):
        m = ws.receive_json()
        out.append((m, time.monotonic() - t0))
    return out


def test_a_change_through_replica_a_reaches_the_channels_of_replica_b_once_in_order(replicas):
    a, b = replicas
    screen = f"/api/v1/virgil/channel?app=screen&robot_id=rb-1&token={a.service_token}"
    guide = f"/api/v1/virgil/channel?app=guide&robot_id=rb-1&token={OPERATOR}"
    with b.websocket_connect(screen) as ws_screen, b.websocket_connect(guide) as ws_guide:
        seq0 = ws_screen.receive_json()["session"]["seq"]
        assert ws_guide.receive_json()["session"]["seq"] == seq0
        latencies = []
        for path, body, name in ((f"{BASE}/screen", {"media_id": "floor_plan"}, "screen.changed"),
                                 (f"{BASE}/goal", {"stop_id": "hall_east"}, "goal.sent"),
                                 (f"{BASE}/stop", None, "stopped")):
            r = a.post(path, json=body, headers=bearer())
            assert r.status_code == 200, r.text
            seq, t_post = r.json()["seq"], time.monotonic()
            for ws in (ws_screen, ws_guide):
                ev = ws.receive_json()
                latencies.append(time.monotonic() - t_post)  # from the answer of A to the message on B
                assert (ev["type"], ev["name"], ev["seq"]) == ("event", name, seq)
                assert ev["session"]["seq"] == seq
        assert max(latencies) < 1.0, latencies
        print(f"replica A -> channel on B: {[round(x * 1000) for x in latencies]} ms")
        assert ev["session"]["screen"]["media"]["href"] == "/api/v1/virgil/media/floor_plan"
        assert ev["session"]["mode"] == "stopped" and ev["session"]["goal"]["status"] == "cancelled"
        # three changes made in a burst on A arrive in order, each once, and B's own next change follows them
        for media in ("welcome", "long_gallery_notes", None):
            a.post(f"{BASE}/screen", json={"media_id": media}, headers=bearer())
        time.sleep(1.2)  # two more polls: nothing is sent twice
        r = b.post(f"{BASE}/camera", json={"pan_rad": 0.3, "tilt_rad": 0.0}, headers=bearer())
        assert r.json()["screen"]["media_id"] is None  # B's change was made on A's session
        for ws in (ws_screen, ws_guide):
            got = [m for m, _ in _events(ws, 4)]
            assert [(m["name"], m["seq"]) for m in got] == [
                ("screen.changed", seq + 1), ("screen.changed", seq + 2), ("screen.changed", seq + 3),
                ("camera.pointed", seq + 4)]
            shown = [m["data"]["screen"]["media_id"] for m in got[:3]]
            assert shown == ["welcome", "long_gallery_notes", None]
        _close(b, ws_screen, ws_guide)
    assert a.get(BASE, headers=bearer()).json()["pan_rad"] == 0.3  # and A sees B's


def test_the_in_process_path_and_the_poll_do_not_send_an_event_twice(client, sent):
    url = f"/api/v1/virgil/channel?app=screen&robot_id=rb-1&token={client.service_token}"
    with client.websocket_connect(url) as ws:
        seq = ws.receive_json()["session"]["seq"]
        for i, media in enumerate(("welcome", "floor_plan", None)):
            client.post(f"{BASE}/screen", json={"media_id": media}, headers=bearer())
            [(ev, dt)] = _events(ws, 1)
            assert ev["seq"] == seq + i + 1 and dt < 0.2  # woken by the service, not by the poll
        time.sleep(1.2)  # the poll looked at the store twice since
        client.post(f"{BASE}/camera", json={"pan_rad": 0.1, "tilt_rad": 0.0}, headers=bearer())
        ev = ws.receive_json()
        assert (ev["name"], ev["seq"]) == ("camera.pointed", seq + 4)
        _close(client, ws)


def test_the_channel_fills_a_gap_from_the_store_in_order(client, sent):
    from app.api.routes.virgil import VirgilChannel

    svc = client.app.state.virgil
    ch = VirgilChannel(svc, "rb-1", "screen")
    ch._snapshot()
    told: list[dict] = []
    svc.add_listener(lambda rid, m: told.append(m))
    for media in ("welcome", "floor_plan", "long_gallery_notes"):
        svc.show("rb-1", media)
    seq = told[-1]["seq"]
    # the service told the last two out of order, and the first one not yet: the store gives all three
    ch.pending.extend([told[2], told[1]])
    assert [m["seq"] for m in ch._deltas()] == [seq - 2, seq - 1, seq]
    ch.pending.extend(told)  # late in-process copies of what was sent
    assert ch._deltas() == []
    # a client behind what the store keeps gets the session as it is now
    svc.sessions.keep_events = 1
    svc.show("rb-1", "welcome")
    svc.show("rb-1", None)
    ch._polled = 0.0
    [m] = ch._deltas()
    assert (m["name"], m["seq"], m["session"]["screen"]["media_id"]) == ("session.changed", seq + 2, None)


def test_two_replicas_writing_at_once_lose_no_change(replicas):
    a, b = replicas
    sa, sb = a.app.state.virgil, b.app.state.virgil
    sa.show("rb-1", "welcome")
    sb.session("rb-1")  # B's copy, about to be stale
    seqs = []
    for i in range(6):
        svc = (sa, sb)[i % 2]
        seqs.append(svc.point_camera("rb-1", 0.1 * i, 0.0).seq)
    s = sb.show("rb-1", "floor_plan")
    assert seqs == list(range(2, 8)) and s.seq == 8 and s.pan_rad == pytest.approx(0.5)
    assert [m["seq"] for m in sa.sessions.events("rb-1", 0)] == list(range(1, 9))
