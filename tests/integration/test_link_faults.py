"""Connection diagnostic on both sides with real faults: a delayed link, a cut link, a killed agent."""

from __future__ import annotations

import signal
import time

import pytest

from tests.integration.conftest import wait_until

pytestmark = pytest.mark.integration


def robot_moving(system):
    t = system.agent("robot", "robot-1")["telemetry"]
    return t["cmd_v_mps"] > 0.0 or abs(t["cmd_w_radps"]) > 0.0


def test_500ms_delay_degrades_both_sides_within_1s_and_stops_the_robot(system):
    em = system.emulators["robot-1"]
    system.wait_connected("robot", "robot-1")
    wait_until(lambda: robot_moving(system), 10, what="patrolling robot commanded to move")
    t_inject = time.time()
    em.set(delay_s=0.25)  # each way: +500 ms round trip, above the 400 ms threshold
    try:
        cloud = wait_until(
            lambda: (lk := system.link("robot", "robot-1"))["state"] == "degraded" and lk,
            3,
            what="cloud side degraded",
        )
        assert cloud["since_unix_s"] - t_inject < 1.0, (
            f"cloud knew after {cloud['since_unix_s'] - t_inject:.2f} s"
        )
        # the agent's own view travels in its (delayed) telemetry; its timestamp says when it knew
        tel = wait_until(
            lambda: (t := system.agent("robot", "robot-1")["telemetry"])["link"]["state"] == "degraded" and t,
            5,
            what="agent side degraded",
        )
        assert tel["link"]["since_unix_s"] - t_inject < 1.0, (
            f"agent knew after {tel['link']['since_unix_s'] - t_inject:.2f} s"
        )
        stopped = wait_until(
            lambda: (
                (t := system.agent("robot", "robot-1")["telemetry"])["cmd_v_mps"] == 0.0
                and t["cmd_w_radps"] == 0.0
                and t
            ),
            5,
            what="commanded velocity zero",
        )
        assert stopped["stop_reason"] == "link_degraded"
        wait_until(
            lambda: system.agent("robot", "robot-1")["telemetry"]["v_mps"] == 0.0, 5, what="base at rest"
        )
        assert system.link("robot", "robot-1")["rtt_ms"] > 400
    finally:
        em.set(delay_s=0.0)
    wait_until(
        lambda: system.link("robot", "robot-1")["state"] == "connected", 5, what="cloud side recovered"
    )
    wait_until(
        lambda: system.agent("robot", "robot-1")["telemetry"]["link"]["state"] == "connected",
        5,
        what="agent side recovered",
    )
    wait_until(lambda: robot_moving(system), 5, what="robot resumes its patrol")
    names = [
        e["name"]
        for e in system.http.get("/api/v1/events", params={"limit": 200}).json()
        if e["source_id"] == "robot-1"
    ]
    assert "link.degraded" in names and "link.connected" in names


def test_cut_link_is_disconnected_on_both_sides_and_recovers(system):
    em = system.emulators["robot-1"]
    system.wait_connected("robot", "robot-1")
    t_cut = time.time()
    em.set(blackhole=True)
    try:
        lk = wait_until(
            lambda: (lk := system.link("robot", "robot-1"))["state"] == "disconnected" and lk,
            4,
            what="cloud side disconnected",
        )
        assert lk["since_unix_s"] - t_cut < 2.0
    finally:
        em.set(blackhole=False)
    # the agent's view during the cut arrives once the link is back (its buffered telemetry and events)
    system.wait_connected("robot", "robot-1", timeout_s=15)
    events = system.http.get("/api/v1/events", params={"limit": 200}).json()
    agent_side = [
        e
        for e in events
        if e["source_kind"] == "robot" and e["source_id"] == "robot-1" and e["t_unix_s"] > t_cut
    ]
    assert any(e["name"] in ("link.disconnected", "link.degraded") for e in agent_side), agent_side
    wait_until(lambda: robot_moving(system), 10, what="robot resumes")


def test_killed_agent_is_disconnected_within_2s(system):
    system.start_robot("robot-k", "--pose", "2,2,0")
    system.wait_connected("robot", "robot-k")
    t_kill = time.time()
    system.procs["agent-robot-k"].stop(signal.SIGKILL)
    lk = wait_until(
        lambda: (lk := system.link("robot", "robot-k"))["state"] == "disconnected" and lk,
        3,
        interval_s=0.05,
        what="killed agent disconnected",
    )
    assert lk["since_unix_s"] - t_kill < 2.0
    assert lk["present"] is False
    alerts = [
        e
        for e in system.http.get("/api/v1/events").json()
        if e["source_id"] == "robot-k" and e["name"] == "link.disconnected"
    ]
    assert alerts and alerts[0]["severity"] == "critical" and alerts[0]["source_kind"] == "cloud"
    # a command to it is refused at once rather than timing out
    r = system.http.post("/api/v1/robots/robot-k/commands", json={"name": "stop"})
    assert r.status_code == 409
