"""The status file of the supervisor of ``cloudnav up`` (``<data_dir>/supervisor.json``), as read by others.

:mod:`cloudnav.supervisor` writes it (atomically, on every change and every heartbeat); the API's
``/health`` and ``cloudnav status`` read it here, since the cloud never imports ``cloudnav``. It holds the
supervisor's ``state`` (``running``, ``stopping``, ``stopped``), ``updated_unix_s``, ``heartbeat_s``,
``given_up`` (names) and per part its ``state`` (``running``, ``restarting``, ``given_up``, ``finished``,
``stopped``), ``pid``, ``restarts``, ``exit_codes``, ``log`` and ``critical``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

__all__ = ["STATUS_FILE", "read_status", "status_problems"]

#: the status file's name in the data dir
STATUS_FILE = "supervisor.json"


def read_status(data_dir: Path) -> dict[str, Any] | None:
    """The status file of the supervisor of ``data_dir`` (None: there is none, or it cannot be read)."""
    try:
        doc = json.loads((Path(data_dir) / STATUS_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def status_problems(doc: dict[str, Any], now_unix_s: float) -> list[str]:
    """What is wrong in a running supervisor's status: each given-up part (exit codes, log file), or
    the supervisor itself silent for more than three heartbeats. Empty: nothing.

    Examples
    --------
    >>> ok = {"state": "running", "updated_unix_s": 100.0, "heartbeat_s": 5.0, "parts": {}}
    >>> status_problems(ok, 101.0)
    []
    >>> status_problems(ok, 200.0)
    ['the supervisor has not updated its status for 100 s (it may be dead)']
    >>> gone = {**ok, "parts": {"worker": {"state": "given_up", "exit_codes": [1, 1], "log": "w.log"}}}
    >>> status_problems(gone, 101.0)
    ['gave up on worker (exit codes 1, 1; log w.log)']
    """
    out = []
    for name, p in (doc.get("parts") or {}).items():
        if p.get("state") == "given_up":
            codes = ", ".join(str(c) for c in p.get("exit_codes") or [])
            out.append(f"gave up on {name} (exit codes {codes}; log {p.get('log')})")
    age = now_unix_s - float(doc.get("updated_unix_s") or 0.0)
    if doc.get("state") == "running" and age > 3 * float(doc.get("heartbeat_s") or 5.0):
        out.append(f"the supervisor has not updated its status for {age:.0f} s (it may be dead)")
    return out
