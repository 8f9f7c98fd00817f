"""Pure ASGI middleware of the API (no ``BaseHTTPMiddleware``: nothing buffers a body or a stream).

* :class:`BodyLimit` — a request body over ``settings.api.max_body_bytes`` answers 413 with the one error
  body (:func:`app.api.errors.http_error_response`): at once when ``Content-Length`` says so (the body is not
  read, no handler runs), and while it streams in otherwise (the bytes are counted as they arrive; the
  handler's body read fails before any dependency or handler runs).
* :class:`SecurityHeaders` — on every HTTP response: :data:`CONTENT_SECURITY_POLICY` (no inline script, no
  inline style, nothing from another host, no framing), ``X-Content-Type-Options: nosniff``,
  ``Referrer-Policy: no-referrer``, ``X-Frame-Options: DENY``. The pages and ``/docs`` (Swagger UI, started
  by ``web/static/swagger-init.js``) run under it.
"""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.api.errors import ApiError, http_error_response

__all__ = ["CONTENT_SECURITY_POLICY", "SECURITY_HEADERS", "BodyLimit", "SecurityHeaders"]

#: The policy of every response (CONVENTIONS §13): every script, style, image and connection from this server.
CONTENT_SECURITY_POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
    "connect-src 'self' ws: wss:; frame-ancestors 'none'; base-uri 'none'; form-action 'self'; "
    "object-src 'none'"
)

#: The headers :class:`SecurityHeaders` adds to every HTTP response.
SECURITY_HEADERS: tuple[tuple[bytes, bytes], ...] = (
    (b"content-security-policy", CONTENT_SECURITY_POLICY.encode()),
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
    (b"x-frame-options", b"DENY"),
)

TOO_LARGE = "payload_too_large"


#: the routes that take layer documents (risk-map requests, population updates): the upload limit
UPLOAD_PREFIXES = ("/api/v1/riskmaps",)


def _too_large(max_bytes: int, setting: str) -> ApiError:
    return ApiError(
        413,
        TOO_LARGE,
        f"the request body is larger than {max_bytes} bytes ({setting})",
        reason=f"larger than {max_bytes} bytes",
        headers={"Connection": "close"},
    )


class BodyLimit:
    """413 for a request body over the limit, declared (``Content-Length``) or streamed: ``max_bytes``,
    or ``max_upload_bytes`` on the routes of :data:`UPLOAD_PREFIXES`."""

    def __init__(self, app: ASGIApp, max_bytes: int, max_upload_bytes: int | None = None) -> None:
        self.app = app
        self.default_max = max_bytes
        self.upload_max = max_bytes if max_upload_bytes is None else max_upload_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        upload = str(scope.get("path", "")).startswith(UPLOAD_PREFIXES)
        max_bytes = self.upload_max if upload else self.default_max
        setting = "CLOUDNAV_API_MAX_UPLOAD_BYTES" if upload else "CLOUDNAV_API_MAX_BODY_BYTES"
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    break  # the server refuses a malformed length itself
                if declared > max_bytes:
                    await http_error_response(_too_large(max_bytes, setting))(scope, receive, send)
                    return
                break

        received = 0
        started = False

        async def counted() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > max_bytes:
                    raise _too_large(max_bytes, setting)  # answered by the app's HTTPException handler
            return message

        async def watched(message: Message) -> None:
            nonlocal started
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, counted, watched)
        except ApiError as exc:  # read outside a route (no handler between): answer here if still possible
            if exc.code != TOO_LARGE or started:
                raise
            await http_error_response(exc)(scope, receive, send)


class SecurityHeaders:
    """Adds :data:`SECURITY_HEADERS` to every HTTP response (WebSockets pass through)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", ()))
                present = {name.lower() for name, _ in headers}
                headers += [(name, value) for name, value in SECURITY_HEADERS if name not in present]
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, with_headers)
