"""No token in a log line: the filter on uvicorn's handlers redacts ``?token=`` and ``Bearer`` values."""

from __future__ import annotations

import io
import logging
import logging.config

from app.api.logs import REDACTED, RedactTokens, redact, uvicorn_log_config

TOKEN = "cn_s3cret-Token_value-0123456789"


def test_redact():
    assert redact(f"/api/v1/fleet?token={TOKEN}") == f"/api/v1/fleet?token={REDACTED}"
    assert redact(f"/x?since=3&token={TOKEN}&limit=5") == f"/x?since=3&token={REDACTED}&limit=5"
    assert redact(f"Authorization: Bearer {TOKEN}") == f"Authorization: Bearer {REDACTED}"
    assert redact("/api/v1/vehicles?limit=5") == "/api/v1/vehicles?limit=5"


def test_an_access_log_record_through_the_filter_comes_out_redacted():
    # the record uvicorn's access log makes: message format and (client, method, path, http version, status)
    record = logging.LogRecord("uvicorn.access", logging.INFO, __file__, 1, '%s - "%s %s HTTP/%s" %d',
                               ("127.0.0.1:5000", "GET", f"/api/v1/fleet?token={TOKEN}", "1.1", 101), None)
    assert RedactTokens().filter(record) is True
    line = record.getMessage()
    assert TOKEN not in line and f"token={REDACTED}" in line and "GET /api/v1/fleet?" in line


def test_uvicorn_log_config_puts_the_filter_on_every_handler():
    config = uvicorn_log_config()
    assert all("redact_tokens" in h["filters"] for h in config["handlers"].values())
    out = io.StringIO()
    config["handlers"]["access"]["stream"] = out
    config["formatters"]["access"]["use_colors"] = False
    logging.config.dictConfig(config)
    try:
        logging.getLogger("uvicorn.access").info('%s - "%s %s HTTP/%s" %d', "127.0.0.1:5000", "GET",
                                                 f"/api/v1/robots/r1/nav?token={TOKEN}", "1.1", 101)
    finally:
        for name in ("uvicorn", "uvicorn.error", "uvicorn.access"):
            logger = logging.getLogger(name)
            for handler in logger.handlers[:]:
                logger.removeHandler(handler)
            logger.propagate = True
    text = out.getvalue()
    assert "/api/v1/robots/r1/nav?token=[redacted]" in text and TOKEN not in text
