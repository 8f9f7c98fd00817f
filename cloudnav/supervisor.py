"""Starts, watches and stops the processes of ``cloudnav up``; leaves nothing running.

Each child runs in its own process group with its output in ``<data_dir>/logs/<name>.log``. A child that
dies is restarted with a back-off (at most ``max_restarts`` times in a row; one that ran a minute gets its
budget back); SIGINT/SIGTERM stops every child in reverse start order (SIGTERM to the group, SIGKILL after a
grace period).

Giving up is loud. When the supervisor gives up on a part it logs a CRITICAL banner naming the part, its
exit codes and its log file, repeats a one-line alarm every ``alarm_every_s`` while the rest runs on, and
writes it into the status file (``<data_dir>/supervisor.json``, :func:`read_status`), which the API's
``/health`` (a ``supervisor`` check, 503 while a part is given up) and ``cloudnav status`` read
(:mod:`app.supervision`): the other
parts (worker, navigator, agents) cannot be asked, so the file is what they all share.

A *critical* part (the API: the only door to everything else, with the Zenoh router the agents hang on)
is different: without it the rest is of no use to anyone, and an alarm in a terminal nobody watches helps
no one, so the supervisor stops the rest and :meth:`Supervisor.watch` returns 1 — ``cloudnav up`` exits
non-zero, which a service manager (systemd ``Restart=on-failure``, a container restart policy) or the
operator's shell sees.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.supervision import STATUS_FILE, read_status, status_problems

__all__ = ["STATUS_FILE", "ProcessSpec", "Supervisor", "read_status", "status_problems"]

log = logging.getLogger(__name__)


@dataclass
class ProcessSpec:
    """One child: its name, command line and extra environment.

    ``critical``: giving up on it stops everything (see the module's docstring)."""

    name: str
    argv: list[str]
    env: dict[str, str] = field(default_factory=dict)
    restart: bool = True
    critical: bool = False


@dataclass
class _Child:
    spec: ProcessSpec
    proc: subprocess.Popen[bytes] | None = None
    restarts: int = 0
    next_start_mono_s: float = 0.0
    started_mono_s: float = 0.0
    exit_codes: list[int] = field(default_factory=list)  # of the current run of restarts
    gave_up_unix_s: float | None = None


class Supervisor:
    """Keeps a set of child processes running until told to stop.

    ``status_path``: where to keep the status file (none: no file); it is rewritten on every change and
    every ``heartbeat_s``, so a reader can tell a supervisor that is gone (the file grows old)."""

    def __init__(
        self,
        log_dir: Path,
        max_restarts: int = 5,
        grace_s: float = 5.0,
        *,
        status_path: Path | None = None,
        alarm_every_s: float = 60.0,
        heartbeat_s: float = 5.0,
        backoff_base_s: float = 0.5,
    ) -> None:
        self.log_dir = log_dir
        self.max_restarts = max_restarts
        self.grace_s = grace_s
        self.status_path = status_path
        self.alarm_every_s = alarm_every_s
        self.heartbeat_s = heartbeat_s
        self.backoff_base_s = backoff_base_s
        self._children: list[_Child] = []
        self._stop = threading.Event()
        self._state = "running"
        self._last_status_mono_s = 0.0
        self._last_alarm_mono_s = 0.0
        log_dir.mkdir(parents=True, exist_ok=True)

    def start(self, spec: ProcessSpec) -> subprocess.Popen[bytes]:
        """Start a child now (in order); returns its process."""
        child = _Child(spec)
        self._children.append(child)
        self._spawn(child)
        self._write_status()
        assert child.proc is not None
        return child.proc

    def _log_path(self, c: _Child) -> Path:
        return self.log_dir / f"{c.spec.name}.log"

    def _spawn(self, child: _Child) -> None:
        env = {**os.environ, **child.spec.env}
        out = open(self._log_path(child), "ab")  # noqa: SIM115 - owned by the child
        child.proc = subprocess.Popen(
            child.spec.argv, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True
        )
        out.close()
        child.started_mono_s = time.monotonic()
        log.info("started %s (pid %d)", child.spec.name, child.proc.pid)

    def processes(self) -> dict[str, subprocess.Popen[bytes] | None]:
        return {c.spec.name: c.proc for c in self._children}

    def given_up(self) -> list[str]:
        """The names of the parts the supervisor gave up on."""
        return [c.spec.name for c in self._children if c.gave_up_unix_s is not None]

    # ------------------------------------------------------------------------------ the watch loop
    def watch(self, poll_s: float = 0.5) -> int:
        """Restart dead children until :meth:`request_stop` (returns 0) or until it gives up on a critical
        one (returns 1); then stop everything."""
        rc = 0
        try:
            while not self._stop.wait(poll_s):
                if self._step(time.monotonic()):
                    rc = 1
                    break
        finally:
            self.stop_all()
        return rc

    def _step(self, now: float) -> bool:
        """One look at every child; True when a critical one was given up."""
        changed = False
        for c in self._children:
            if c.proc is None or c.proc.poll() is None or c.gave_up_unix_s is not None:
                continue
            if c.next_start_mono_s == 0.0:  # it has just exited
                changed = True
                c.exit_codes.append(int(c.proc.returncode))
                if now - c.started_mono_s > 60:  # a child that ran a good while gets its budget back
                    c.restarts = 0
                    c.exit_codes = c.exit_codes[-1:]
                if not c.spec.restart or c.restarts >= self.max_restarts:
                    if not c.spec.restart and c.proc.returncode == 0:
                        log.info("%s finished", c.spec.name)
                        c.gave_up_unix_s = None
                        c.next_start_mono_s = -1.0
                        continue
                    self._give_up(c)
                    if c.spec.critical:
                        self._write_status()
                        return True
                    continue
                delay = min(10.0, self.backoff_base_s * 2**c.restarts)
                log.warning("%s exited with %s; restarting in %.1f s", c.spec.name, c.proc.returncode, delay)
                c.next_start_mono_s = now + delay
            elif now >= c.next_start_mono_s > 0:
                c.restarts += 1
                c.next_start_mono_s = 0.0
                self._spawn(c)
                changed = True
        gone = [c for c in self._children if c.gave_up_unix_s is not None]
        if gone and now - self._last_alarm_mono_s >= self.alarm_every_s:
            self._last_alarm_mono_s = now
            for c in gone:
                log.critical("ALARM: %s is down since %s (given up; exit codes %s; log %s)", c.spec.name,
                             time.strftime("%H:%M:%S", time.localtime(c.gave_up_unix_s)),
                             c.exit_codes, self._log_path(c))
        if changed or now - self._last_status_mono_s >= self.heartbeat_s:
            self._write_status()
        return False

    def _give_up(self, c: _Child) -> None:
        c.gave_up_unix_s = time.time()
        c.next_start_mono_s = -1.0
        self._last_alarm_mono_s = time.monotonic()
        then = (
            "stopping every part: the system is of no use without it" if c.spec.critical
            else f"the other parts run on WITHOUT it; this alarm repeats every {self.alarm_every_s:.0f} s"
        )
        bar = "=" * 78
        log.critical(
            "\n%s\nCLOUDNAV SUPERVISOR GAVE UP ON %r after %d restarts\n  exit codes: %s\n  log file:   %s\n"
            "  %s\n%s",
            bar, c.spec.name, c.restarts, ", ".join(map(str, c.exit_codes)), self._log_path(c), then, bar,
        )

    # ------------------------------------------------------------------------------ the status file
    def status(self) -> dict[str, Any]:
        """What the status file holds: the supervisor's state and, per part, its state, pid, restarts,
        exit codes and log file."""
        parts: dict[str, Any] = {}
        for c in self._children:
            alive = c.proc is not None and c.proc.poll() is None
            if c.gave_up_unix_s is not None:
                state = "given_up"
            elif alive:
                state = "running"
            elif c.next_start_mono_s < 0:
                state = "finished"
            else:
                state = "restarting" if self._state == "running" else "stopped"
            parts[c.spec.name] = {
                "state": state,
                "pid": c.proc.pid if alive and c.proc is not None else None,
                "restarts": c.restarts,
                "exit_codes": list(c.exit_codes),
                "log": str(self._log_path(c)),
                "critical": c.spec.critical,
                "given_up_unix_s": c.gave_up_unix_s,
            }
        return {
            "supervisor_pid": os.getpid(),
            "state": self._state,
            "updated_unix_s": time.time(),
            "heartbeat_s": self.heartbeat_s,
            "given_up": self.given_up(),
            "parts": parts,
        }

    def _write_status(self) -> None:
        self._last_status_mono_s = time.monotonic()
        if self.status_path is None:
            return
        tmp = self.status_path.with_name(f".{self.status_path.name}.{os.getpid()}.tmp")
        try:
            tmp.write_text(json.dumps(self.status(), indent=1), encoding="utf-8")
            os.replace(tmp, self.status_path)  # readers never see half a file
        except OSError as exc:
            log.error("cannot write the supervisor status file %s: %s", self.status_path, exc)

    # ------------------------------------------------------------------------------ stopping
    def request_stop(self, *_: object) -> None:
        self._stop.set()

    def install_signal_handlers(self) -> None:
        signal.signal(signal.SIGINT, self.request_stop)
        signal.signal(signal.SIGTERM, self.request_stop)

    def stop_all(self) -> None:
        """SIGTERM every child's group (reverse order), wait, then SIGKILL what is left."""
        self._state = "stopping"
        self._write_status()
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
        self._state = "stopped"
        self._write_status()


def _signal_group(proc: subprocess.Popen[bytes], sig: signal.Signals) -> None:
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass
