"""The API's view of robot navigation: latest scan, control state, path, goal and nav events per robot.

Fed by the fleet's :class:`~app.fleet.bus.CloudBus` (``subscribe``), so it holds no Zenoh session of its
own; it plans nothing (the navigator process does). Thread-safe: bus callbacks write, routes read.
Listeners are told ``(robot_id, topic)`` on every change (the WebSocket throttles per topic).
"""

from __future__ import annotations

import collections
import threading
from collections.abc import Callable
from typing import Any

from app.coordinator.listeners import Listeners
from protocol import Event, NavGoal, RobotControl, RobotPath, RobotScan

__all__ = ["TOPICS", "RobotNavView"]

TOPICS = ("scan", "control", "path", "goal", "event")
Listener = Callable[[str, str], None]


class RobotNavView:
    """Latest navigation state per robot (what ``GET /api/v1/robots/{id}/nav`` shows)."""

    def __init__(self, on_event: Callable[[Event], None] | None = None) -> None:
        self._lock = threading.Lock()
        self._state: dict[str, dict[str, Any]] = {}
        self._versions: dict[tuple[str, str], int] = {}
        self._events: dict[str, collections.deque[dict[str, Any]]] = {}
        self._listeners: Listeners[[str, str]] = Listeners("robot navigation")
        self._on_event = on_event

    # ---- bus inputs --------------------------------------------------------------------------------------
    def on_scan(self, _key: str, msg: RobotScan) -> None:
        self._set(msg.robot_id, "scan", msg.model_dump(mode="json"))

    def on_control(self, _key: str, msg: RobotControl) -> None:
        self._set(msg.robot_id, "control", msg.model_dump(mode="json"))

    def on_path(self, _key: str, msg: RobotPath) -> None:
        self._set(msg.robot_id, "path", msg.model_dump(mode="json"))

    def on_goal(self, _key: str, msg: NavGoal) -> None:
        self._set(msg.robot_id, "goal", msg.model_dump(mode="json"))

    def on_nav_event(self, key: str, msg: Event) -> None:
        robot_id = key.split("/")[-2]
        if msg.source_kind != "cloud" or msg.source_id != robot_id:
            return
        ev = msg.model_dump(mode="json")
        with self._lock:
            self._events.setdefault(robot_id, collections.deque(maxlen=50)).append(ev)
        self._set(robot_id, "event", ev)
        if self._on_event is not None:
            self._on_event(msg)

    # ---- reads ---------------------------------------------------------------------------------------------
    def _set(self, robot_id: str, topic: str, data: dict[str, Any]) -> None:
        with self._lock:
            self._state.setdefault(robot_id, {})[topic] = data
            k = (robot_id, topic)
            self._versions[k] = self._versions.get(k, 0) + 1
        self._listeners.notify(robot_id, topic)

    def snapshot(self, robot_id: str) -> dict[str, Any]:
        """Everything known of a robot's navigation (``None`` for what has not arrived)."""
        with self._lock:
            st = dict(self._state.get(robot_id, {}))
            events = list(self._events.get(robot_id, ()))[::-1]
        return {"robot_id": robot_id, **{t: st.get(t) for t in TOPICS if t != "event"}, "events": events}

    def latest(self, robot_id: str, topic: str) -> tuple[int, dict[str, Any] | None]:
        """``(version, data)`` of one topic."""
        with self._lock:
            return self._versions.get((robot_id, topic), 0), self._state.get(robot_id, {}).get(topic)

    def map_id(self, robot_id: str) -> str | None:
        """The map the robot's latest scan names (None if no scan or no map id)."""
        with self._lock:
            scan = self._state.get(robot_id, {}).get("scan")
        return (scan or {}).get("map_id") or None

    def add_listener(self, f: Listener) -> None:
        self._listeners.add(f)

    def remove_listener(self, f: Listener) -> None:
        self._listeners.remove(f)
