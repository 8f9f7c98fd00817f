"""``cloudnav status``: the parts of a ``cloudnav up`` as its supervisor last wrote them.

Reads ``<data_dir>/supervisor.json`` (:mod:`app.supervision`) and prints, per part, its state, pid,
restarts, last exit codes and log file. Exit status 0 when nothing is wrong, 1 when the supervisor gave
up on a part (in this run, or in the last one when it has stopped: ``cloudnav up`` exits 1 after giving up
on the API, and this says why) or went silent, 3 when no supervisor ever ran on that data dir.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from app.supervision import read_status, status_problems

__all__ = ["cmd_status", "format_status", "register"]


def format_status(doc: dict[str, Any], now_unix_s: float) -> str:
    """The status file as a table, then one ``ALARM`` line per problem.

    Examples
    --------
    >>> api = {"state": "running", "pid": 8, "restarts": 0, "exit_codes": [], "log": "a.log"}
    >>> worker = {"state": "given_up", "pid": None, "restarts": 5, "exit_codes": [1, 1], "log": "w.log"}
    >>> doc = {"state": "running", "updated_unix_s": 10.0, "heartbeat_s": 5.0, "supervisor_pid": 7,
    ...        "parts": {"api": api, "worker": worker}}
    >>> print(format_status(doc, 12.0))
    supervisor pid 7: running (updated 2 s ago)
      api     running   pid 8  restarts 0  exit codes -     a.log
      worker  given_up  pid -  restarts 5  exit codes 1, 1  w.log
    ALARM: gave up on worker (exit codes 1, 1; log w.log)
    >>> print(format_status({"state": "stopped", "updated_unix_s": 0.0, "parts": {}}, 60.0))
    supervisor pid ?: stopped (updated 60 s ago)
    """
    age = now_unix_s - float(doc.get("updated_unix_s") or 0.0)
    lines = [f"supervisor pid {doc.get('supervisor_pid', '?')}: {doc.get('state')} (updated {age:.0f} s ago)"]
    parts = doc.get("parts") or {}
    rows = []
    for name, p in parts.items():
        codes = ", ".join(str(c) for c in p.get("exit_codes") or []) or "-"
        pid = p.get("pid") if p.get("pid") is not None else "-"
        rows.append((name, str(p.get("state")), f"pid {pid}", f"restarts {p.get('restarts', 0)}",
                     f"exit codes {codes}", str(p.get("log", ""))))
    widths = [max(len(r[i]) for r in rows) for i in range(5)] if rows else []
    for r in rows:
        lines.append("  " + "  ".join(c.ljust(w) for c, w in zip(r[:5], widths, strict=True)) + "  " + r[5])
    lines += [f"ALARM: {p}" for p in status_problems(doc, now_unix_s)]
    return "\n".join(lines)


def cmd_status(args: argparse.Namespace) -> int:
    from app.settings import Settings

    data_dir = Path(args.data_dir or Settings().data_dir)
    doc = read_status(data_dir)
    if doc is None:
        print(f"no supervisor status in {data_dir} (cloudnav up has not run there)")
        return 3
    print(format_status(doc, time.time()))
    return 1 if status_problems(doc, time.time()) else 0


def register(sub: Any) -> None:
    """Add ``status`` to the ``cloudnav`` subcommands (``cloudnav.cli.CLI_EXTENSIONS``)."""
    p = sub.add_parser("status", help="the parts of cloudnav up and what its supervisor gave up on",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data-dir", default=None, help="default $CLOUDNAV_DATA_DIR or .cloudnav")
    p.set_defaults(func=cmd_status)
