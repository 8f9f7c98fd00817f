"""The navigator process: a Zenoh client session to the cloud's router and the planning loop.

Thin adapter around :class:`~app.navigator.robots.core.NavigatorCore`: bus samples are validated into
:mod:`protocol` models once, here; a loop thread calls ``tick`` every ``1 / rate`` seconds and publishes
the :class:`~protocol.RobotPath` messages on ``cloudnav/v1/robot/{id}/path`` and the events on
:data:`NAV_EVENT_KEY` (the fleet's own event key rejects ``source_kind`` "cloud"; the API's robot-nav view
records these into the fleet event log).

OMPL's ``solve()`` holds the GIL, which is why this runs as its own process (``cloudnav navigator``) and
never inside the API. The session is opened in :meth:`NavigatorService.start` (after any fork).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import zenoh
from pydantic import ValidationError

from app.navigator.robots.core import NavigatorCore, NavigatorParams, TickOutput
from app.navigator.robots.maps import MapError, RobotMap, load_map
from protocol import NavGoal, RobotControl, RobotScan, decode, encode, robot_key, robot_pattern
from protocol.keys import PREFIX, check_agent_id

log = logging.getLogger(__name__)

__all__ = ["NAV_EVENT_KEY", "NavigatorService", "nav_event_key", "zenoh_client_config"]

NAV_EVENT_KEY = f"{PREFIX}/robot/*/nav_event"


def nav_event_key(robot_id: str) -> str:
    """Key of the navigator's events about a robot (``cloudnav/v1/robot/{id}/nav_event``)."""
    return f"{PREFIX}/robot/{check_agent_id(robot_id)}/nav_event"


def zenoh_client_config(endpoint: str) -> zenoh.Config:
    """Client-mode config connecting to ``endpoint`` only (no multicast scouting); the cloud's twin of
    ``agents.common.link.zenoh_client_config`` (the cloud does not import ``agents``)."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", f'["{endpoint}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


class NavigatorService:
    """Subscriptions, the loop thread and publications of the navigation manager."""

    def __init__(self, endpoint: str, maps_dir: Path | None, params: NavigatorParams,
                 rng: np.random.Generator, config: Callable[[], zenoh.Config] | None = None) -> None:
        """``config`` makes the session's config (default: a plain client of ``endpoint``; on a TLS bus,
        :func:`app.fleet.acl.cloud_client_config`, the cloud's own certificate)."""
        self.endpoint = endpoint
        self._config = config or (lambda: zenoh_client_config(endpoint))
        self.maps_dir = maps_dir
        self.params = params
        self.core = NavigatorCore(self._map, params, rng)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._session: zenoh.Session | None = None
        self._declared: list[Any] = []
        self.rejected = 0
        self.loops = 0
        self.loop_time_s: list[float] = []
        self.overruns = 0

    # ---------------------------------------------------------------------------------------- lifecycle
    def start(self) -> None:
        zenoh.init_log_from_env_or("error")
        s = zenoh.open(self._config())
        self._session = s
        self._declared = [
            s.declare_subscriber(robot_pattern("scan"), self._sample(RobotScan, self._on_scan)),
            s.declare_subscriber(robot_pattern("control"), self._sample(RobotControl, self._on_control)),
            s.declare_subscriber(robot_pattern("nav"), self._sample(NavGoal, self._on_goal)),
            s.liveliness().declare_token(f"{PREFIX}/alive/navigator/{s.zid()}"),
        ]
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="navigator-loop", daemon=True)
        self._thread.start()
        log.info("navigator connected to %s, loop %.1f Hz, maps %s", self.endpoint, self.params.loop_rate_hz,
                 self.maps_dir)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        for d in self._declared:
            try:
                d.undeclare()
            except Exception:
                pass
        self._declared = []
        if self._session is not None:
            self._session.close()  # type: ignore[no-untyped-call]
            self._session = None

    # ------------------------------------------------------------------------------------------ inputs
    def _map(self, map_id: str) -> RobotMap | None:
        if self.maps_dir is None:
            return None
        try:
            return load_map(self.maps_dir, map_id)
        except (MapError, OSError) as exc:
            log.warning("map %r: %s", map_id, exc)
            return None

    def _sample(self, model: Any, handler: Any) -> Any:
        def on_sample(sample: zenoh.Sample) -> None:
            key = str(sample.key_expr)
            try:
                msg = decode(sample.payload.to_bytes(), model)
                if key != robot_key(msg.robot_id, key.rsplit("/", 1)[1]):  # type: ignore[arg-type]
                    raise ValueError(f"{model.__name__} on {key} names robot {msg.robot_id!r}")
            except (ValidationError, ValueError) as exc:
                self.rejected += 1
                log.warning("%s on %s rejected: %s", model.__name__, key, exc)
                return
            handler(msg)

        return on_sample

    def _on_scan(self, scan: RobotScan) -> None:
        with self._lock:
            out = self.core.on_scan(scan, time.time())
        self._publish(out)

    def _on_control(self, control: RobotControl) -> None:
        with self._lock:
            self.core.on_control(control)

    def _on_goal(self, goal: NavGoal) -> None:
        with self._lock:
            out = self.core.on_goal(goal, time.time())
        self._publish(out)
        log.info("robot %s: %s", goal.robot_id, goal.action)

    # -------------------------------------------------------------------------------------------- loop
    def _loop(self) -> None:
        period = 1.0 / self.params.loop_rate_hz
        next_t = time.monotonic()
        while not self._stop.is_set():
            t0 = time.perf_counter()
            try:
                with self._lock:
                    out = self.core.tick(time.time())
                self._publish(out)
            except Exception:  # one robot's failure must not end the loop of the others
                log.exception("navigator loop failed")
            dt = time.perf_counter() - t0
            self.loops += 1
            self.loop_time_s.append(dt)
            if len(self.loop_time_s) > 1000:
                del self.loop_time_s[:500]
            next_t += period
            wait = next_t - time.monotonic()
            if wait < 0:  # overran: start the next loop now, do not try to catch up
                self.overruns += 1
                next_t = time.monotonic()
                wait = 0.0
            self._stop.wait(wait)

    def _publish(self, out: TickOutput) -> None:
        s = self._session
        if s is None:
            return
        for p in out.paths:
            self._put(robot_key(p.robot_id, "path"), encode(p))
        for e in out.events:
            self._put(nav_event_key(e.source_id), encode(e))
            log.info("event %s: %s", e.name, e.message)

    def _put(self, key: str, data: bytes) -> None:
        s = self._session
        if s is None:
            return
        try:
            # a path (a cancellation above all) is sent once per change: a congested queue on the way
            # (a busy robot or API) must make the router wait, not drop it as Zenoh's default put does
            s.put(key, data, congestion_control=zenoh.CongestionControl.BLOCK)
        except Exception as exc:
            log.debug("put %s failed: %s", key, exc)

    def status(self) -> dict[str, Any]:
        """Loop statistics and per-robot state."""
        with self._lock:
            robots = [r.public() for r in self.core.robots.values()]
        lt = np.array(self.loop_time_s[-200:]) if self.loop_time_s else np.zeros(0)
        return {"loops": self.loops, "overruns": self.overruns, "rejected": self.rejected,
                "loop_time_ms_mean": float(lt.mean() * 1e3) if lt.size else None,
                "loop_time_ms_max": float(lt.max() * 1e3) if lt.size else None, "robots": robots}
