"""Thin Celery tasks: take ids, call a core, store the result, return its key."""

from __future__ import annotations

import os
import socket
import time
from typing import Any

from celery import shared_task


@shared_task(name="cloudnav.health")  # type: ignore[untyped-decorator]
def health() -> dict[str, Any]:
    """Answer through the broker and the result backend: proves a worker process is consuming."""
    return {"hostname": socket.gethostname(), "pid": os.getpid(), "t_unix_s": time.time()}
