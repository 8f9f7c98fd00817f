"""Starts, watches and stops the processes of ``cloudnav up``; leaves nothing running.

Each child runs in its own process group with its output in ``<data_dir>/logs/<name>.log``. A child that
dies is restarted with a back-off (at most ``max_restarts`` times); SIGINT/SIGTERM stops every child in
reverse start order (SIGTERM to the group, SIGKILL after a grace period).
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

log = logging.getLogger(__name__)


@dataclass
class ProcessSpec:
    """One child: its name, command line and extra environment."""

    name: str
    argv: list[str]
    env: dict[str, str] = field(default_factory=dict)
    restart: bool = True


@dataclass
class _Child:
    spec: ProcessSpec
    proc: subprocess.Popen[bytes] | None = None
    restarts: int = 0
    next_start_mono_s: float = 0.0
    started_mono_s: float = 0.0


class Supervisor:
    """Keeps a set of child processes running until told to stop."""

    def __init__(self, log_dir: Path, max_restarts: int = 5, grace_s: float = 5.0) -> None:
        self.log_dir = log_dir
        self.max_restarts = max_restarts
        self.grace_s = grace_s
        self._children: list[_Child] = []
        self._stop = threading.Event()
        log_dir.mkdir(parents=True, exist_ok=True)

    def start(self, spec: ProcessSpec) -> subprocess.Popen[bytes]:
        """Start a child now (in order); returns its process."""
        child = _Child(spec)
        self._children.append(child)
        self._spawn(child)
        assert child.proc is not None
        return child.proc

    def _spawn(self, child: _Child) -> None:
        env = {**os.environ, **child.spec.env}
        out = open(self.log_dir / f"{child.spec.name}.log", "ab")  # noqa: SIM115 - owned by the child
        child.proc = subprocess.Popen(
            child.spec.argv, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True
        )
        out.close()
        child.started_mono_s = time.monotonic()
        log.info("started %s (pid %d)", child.spec.name, child.proc.pid)

    def processes(self) -> dict[str, subprocess.Popen[bytes] | None]:
        return {c.spec.name: c.proc for c in self._children}

    def watch(self, poll_s: float = 0.5) -> None:
        """Restart dead children until :meth:`request_stop`; then stop everything."""
        try:
            while not self._stop.wait(poll_s):
                now = time.monotonic()
                for c in self._children:
                    if c.proc is None or c.proc.poll() is None:
                        continue
                    if not c.spec.restart or c.restarts >= self.max_restarts:
                        if c.proc.returncode is not None and c.next_start_mono_s >= 0:
                            log.error(
                                "%s exited with %s; not restarting (see %s)",
                                c.spec.name,
                                c.proc.returncode,
                                self.log_dir / f"{c.spec.name}.log",
                            )
                            c.next_start_mono_s = -1
                        continue
                    if c.next_start_mono_s == 0.0:
                        # a child that ran a good while gets its restart budget back
                        if now - c.started_mono_s > 60:
                            c.restarts = 0
                        delay = min(10.0, 0.5 * 2**c.restarts)
                        log.warning(
                            "%s exited with %s; restarting in %.1f s", c.spec.name, c.proc.returncode, delay
                        )
                        c.next_start_mono_s = now + delay
                    elif now >= c.next_start_mono_s > 0:
                        c.restarts += 1
                        c.next_start_mono_s = 0.0
                        self._spawn(c)
        finally:
            self.stop_all()

    def request_stop(self, *_: object) -> None:
        self._stop.set()

    def install_signal_handlers(self) -> None:
        signal.signal(signal.SIGINT, self.request_stop)
        signal.signal(signal.SIGTERM, self.request_stop)

    def stop_all(self) -> None:
        """SIGTERM every child's group (reverse order), wait, then SIGKILL what is left."""
        for c in reversed(self._children):
            if c.proc is not None and c.proc.poll() is None:
                _signal_group(c.proc, signal.SIGTERM)
        deadline = time.monotonic() + self.grace_s
        for c in reversed(self._children):
            if c.proc is None:
                continue
            try:
                c.proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("%s did not stop in %.0f s: killing", c.spec.name, self.grace_s)
            # the group may hold grandchildren (Celery's pool): make sure none survive
            _signal_group(c.proc, signal.SIGKILL)
            try:
                c.proc.wait(timeout=2)
            except subprocess.TimeoutExpired:
                pass


def _signal_group(proc: subprocess.Popen[bytes], sig: signal.Signals) -> None:
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass
