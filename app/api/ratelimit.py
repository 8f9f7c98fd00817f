"""Per-token rate limit of the mutating routes: a token bucket per bearer token, kept in Redis.

Every POST/PUT/PATCH/DELETE under ``/api/v1`` but the stops (:data:`NEVER_LIMITED`) takes one token from the
bucket of its bearer token (keyed by the token's SHA-256, :func:`app.api.auth.hash_token`; the token itself is
never sent to Redis): the bucket holds at most ``settings.api.rate_burst`` and refills at
``settings.api.rate_per_min``. An empty bucket is a 429 ``rate_limited`` with ``Retry-After``: the whole
seconds (at least 1) until one token is back. Reads and WebSockets are not limited. The check runs after
authentication (:func:`app.api.deps.current_principal`), so a missing or bad token is still a 401 and never
fills a bucket.

**Redis, one Lua script.** The state is one hash per token (``tokens``, ``ts``) with an expiry of the time
to refill it completely; several API replicas share it. The script reads, refills, takes and writes in one
atomic step and one round trip, with Redis's own clock (``TIME``), so replicas with skewed clocks agree and
there is no lost update; a MULTI would need WATCH and a retry loop under contention, and the replicas'
clocks.

**Fail open.** If Redis does not answer (time-outs of 0.5 s), the request is *not* refused: a Redis
outage must not lock operators out of ``stop`` or ``land``. The limit is off until Redis answers again (it is
retried at most once per :data:`RETRY_S`, so an outage adds no wait to every request); one warning is logged
per outage, and one line when it is back.
"""

from __future__ import annotations

import logging
import math
import re
import threading
import time
from dataclasses import dataclass
from typing import Any

from redis import Redis
from redis.backoff import NoBackoff
from redis.exceptions import RedisError
from redis.retry import Retry

from app.api.errors import ApiError

__all__ = ["KEY_PREFIX", "MUTATING", "NEVER_LIMITED", "RETRY_S", "RateLimited", "RateLimiter", "Verdict",
           "counts", "quick_redis"]

log = logging.getLogger(__name__)

#: the methods that count
MUTATING = frozenset({"POST", "PUT", "PATCH", "DELETE"})

#: the routes that stop something are never refused for the rate: a guide holding a drive button or an
#: operator sending many goals must still be able to stop the robot or abort the flight at once
NEVER_LIMITED = re.compile(r"^/api/v1/(robots/[^/]+/stop|virgil/sessions/[^/]+/stop|missions/[^/]+/abort)$")


def counts(method: str, path: str) -> bool:
    """Whether a request (or a route, by its path template) counts against its token's rate limit."""
    return method in MUTATING and path.startswith("/api/v1/") and NEVER_LIMITED.match(path) is None


#: Redis key of a token's bucket: this prefix and the token's SHA-256
KEY_PREFIX = "cloudnav:ratelimit:"

#: after a Redis failure, the limit is off (fail open) for this long before Redis is asked again
RETRY_S = 1.0

#: KEYS[1] the bucket; ARGV[1] refill per second, ARGV[2] capacity. Returns {allowed 0/1, wait in ms}.
_TAKE = """
local rate = tonumber(ARGV[1])
local burst = tonumber(ARGV[2])
local t = redis.call('TIME')
local now = tonumber(t[1]) + tonumber(t[2]) / 1000000
local s = redis.call('HMGET', KEYS[1], 'tokens', 'ts')
local tokens = tonumber(s[1]) or burst
local ts = tonumber(s[2]) or now
tokens = math.min(burst, tokens + math.max(0, now - ts) * rate)
local allowed = 0
local wait_ms = 0
if tokens >= 1 then
  tokens = tokens - 1
  allowed = 1
else
  wait_ms = math.ceil((1 - tokens) / rate * 1000)
end
redis.call('HSET', KEYS[1], 'tokens', tostring(tokens), 'ts', tostring(now))
redis.call('PEXPIRE', KEYS[1], math.ceil(burst / rate * 1000) + 1000)
return {allowed, wait_ms}
"""


def quick_redis(url: str, timeout_s: float = 0.5) -> Redis:
    """A Redis client for the request path: short connect and read time-outs, no retries (a request that
    needs Redis learns of an outage at once instead of waiting on redis-py's back-off)."""
    return Redis.from_url(url, socket_timeout=timeout_s, socket_connect_timeout=timeout_s,
                          retry=Retry(NoBackoff(), 0), health_check_interval=0)


@dataclass(frozen=True)
class Verdict:
    """The answer of :meth:`RateLimiter.take`: ``allowed``, else the whole seconds until a token is back."""

    allowed: bool
    retry_after_s: int = 0


class RateLimited(ApiError):
    """429 ``rate_limited`` with ``Retry-After`` (the one error body, :mod:`app.api.errors`)."""

    def __init__(self, retry_after_s: int, per_min: int, burst: int) -> None:
        super().__init__(
            429,
            "rate_limited",
            f"too many requests that change something with this token (at most {burst} at once and "
            f"{per_min} a minute): try again in {retry_after_s} s",
            reason=f"over {per_min} a minute (burst {burst})",
            headers={"Retry-After": str(retry_after_s)},
        )


class RateLimiter:
    """Token buckets per token hash in Redis (:data:`_TAKE`); fails open when Redis does not answer."""

    def __init__(self, redis: Any, per_min: int, burst: int) -> None:
        self.redis = redis
        self.per_min, self.burst = int(per_min), int(burst)
        self._script = redis.register_script(_TAKE)
        self._lock = threading.Lock()
        self._down_until = 0.0  # monotonic; > now: Redis failed lately, the limit is off
        self._down = False

    def take(self, token_sha256: str) -> Verdict:
        """Take one token from the bucket of ``token_sha256``."""
        if time.monotonic() < self._down_until:
            return Verdict(True)
        try:
            allowed, wait_ms = self._script(keys=[KEY_PREFIX + token_sha256],
                                            args=[self.per_min / 60.0, self.burst])
        except RedisError as exc:
            with self._lock:
                self._down_until = time.monotonic() + RETRY_S
                first, self._down = not self._down, True
            if first:
                log.warning("rate limit OFF: Redis does not answer (%s); mutating requests are let through "
                            "(fail open) until it does", type(exc).__name__)
            return Verdict(True)
        if self._down:
            with self._lock:
                back, self._down = self._down, False
            if back:
                log.info("rate limit on again: Redis answers")
        if int(allowed):
            return Verdict(True)
        return Verdict(False, max(1, math.ceil(int(wait_ms) / 1000)))

    def check(self, token_sha256: str) -> None:
        """:meth:`take`, raising :class:`RateLimited` (429) when the bucket is empty."""
        verdict = self.take(token_sha256)
        if not verdict.allowed:
            raise RateLimited(verdict.retry_after_s, self.per_min, self.burst)
