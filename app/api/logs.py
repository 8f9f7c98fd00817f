"""No token in a log line (SECURITY.md): the filter on uvicorn's log handlers, and uvicorn's log config.

uvicorn's access log and its WebSocket lines print the request's path with its query, and WebSocket routes
take their token as ``?token=…`` (:mod:`app.api.deps`). :class:`RedactTokens` rewrites every ``token=<x>``
and ``Bearer <x>`` of a record (its message and its arguments) to ``token=[redacted]`` before any handler
formats it; :func:`uvicorn_log_config` is uvicorn's own default config with that filter on both handlers
(``cloudnav api`` passes it to ``uvicorn.run``).
"""

from __future__ import annotations

import copy
import logging
import re
from typing import Any

__all__ = ["REDACTED", "RedactTokens", "redact", "uvicorn_log_config"]

REDACTED = "[redacted]"

_SECRET = re.compile(r"(?i)(\btoken=|\bbearer\s+)[^\s&#\"']+")


def redact(text: str) -> str:
    """``text`` with the value of every ``token=`` (query parameter) and ``Bearer`` credential replaced."""
    return _SECRET.sub(lambda m: m.group(1) + REDACTED, text)


def _clean(value: object) -> object:
    return redact(value) if isinstance(value, str) else value


class RedactTokens(logging.Filter):
    """Redacts tokens in a record's message and arguments; never drops a record."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.msg, str):
            record.msg = redact(record.msg)
        if isinstance(record.args, tuple):
            record.args = tuple(_clean(a) for a in record.args)
        elif isinstance(record.args, dict):
            record.args = {k: _clean(v) for k, v in record.args.items()}
        return True


def uvicorn_log_config() -> dict[str, Any]:
    """uvicorn's default ``LOGGING_CONFIG`` with :class:`RedactTokens` on every handler."""
    from uvicorn.config import LOGGING_CONFIG

    config = copy.deepcopy(LOGGING_CONFIG)
    config.setdefault("filters", {})["redact_tokens"] = {"()": f"{__name__}.RedactTokens"}
    for handler in config["handlers"].values():
        handler["filters"] = [*handler.get("filters", []), "redact_tokens"]
    return config
