"""Connection diagnostic rules, applied identically by the cloud and by each agent (thesis §2.2.2, §9.2.2).

Each end sends a :class:`~protocol.messages.Ping` every ``ping_period_s`` and measures the round trip
from the peer's :class:`~protocol.messages.Pong`. The link is

* ``disconnected`` when no pong has arrived for ``loss_timeout_s`` (or the peer's presence is gone);
* ``degraded`` when the round-trip time exceeds ``degraded_rtt_ms`` — measured on the recent pongs,
  or inferred early from a ping still unanswered after that long (a late link is known before its
  answer arrives, so both ends know within about one threshold);
* ``connected`` otherwise.

Pure: the caller passes its monotonic clock readings in.
"""

from __future__ import annotations

import enum
from collections import OrderedDict, deque
from dataclasses import dataclass


class LinkState(enum.StrEnum):
    """Quality of the cloud <-> agent link as one end sees it."""

    CONNECTED = "connected"
    DEGRADED = "degraded"
    DISCONNECTED = "disconnected"


@dataclass(frozen=True)
class LinkThresholds:
    """Thresholds of the diagnostic (defaults: degraded above 400 ms as in the Courier service, §9.2.2).

    >>> LinkThresholds().degraded_rtt_ms
    400.0
    """

    degraded_rtt_ms: float = 400.0
    loss_timeout_s: float = 1.5
    ping_period_s: float = 0.2
    recent_pongs: int = 3  # the RTT judged is the largest of the last ``recent_pongs``

    def __post_init__(self) -> None:
        for name in ("degraded_rtt_ms", "loss_timeout_s", "ping_period_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if self.loss_timeout_s * 1000.0 <= self.degraded_rtt_ms:
            raise ValueError("loss_timeout_s must exceed degraded_rtt_ms, or a late link reads as lost")
        if self.recent_pongs < 1:
            raise ValueError("recent_pongs must be at least 1")


class LinkMonitor:
    """Round-trip bookkeeping and the state rule for one link end.

    >>> m = LinkMonitor(LinkThresholds(), now_s=0.0)
    >>> m.state(0.0).value
    'disconnected'
    >>> m.ping_sent(0, 0.0); m.pong_received(0, 0.0, now_s=0.05)
    50.0
    >>> m.state(0.1).value
    'connected'
    """

    _MAX_OUTSTANDING = 256

    def __init__(self, thresholds: LinkThresholds, now_s: float) -> None:
        self.thresholds = thresholds
        self._last_pong_s: float | None = None
        self._outstanding: OrderedDict[int, float] = OrderedDict()
        self._rtts_ms: deque[float] = deque(maxlen=thresholds.recent_pongs)
        self._peer_present = True
        self._started_s = now_s

    def ping_sent(self, seq: int, now_s: float) -> None:
        """Record that ping ``seq`` left at ``now_s``."""
        self._outstanding[seq] = now_s
        while len(self._outstanding) > self._MAX_OUTSTANDING:
            self._outstanding.popitem(last=False)

    def pong_received(self, seq: int, sent_s: float, now_s: float) -> float | None:
        """Record the pong of ping ``seq`` (sent at ``sent_s``); returns the RTT in ms, or None if unknown."""
        sent = self._outstanding.pop(seq, None)
        if sent is None:
            return None
        # pings older than this one will never be answered out of order on a FIFO link
        for old in [s for s in self._outstanding if s < seq]:
            del self._outstanding[old]
        rtt_ms = max(0.0, (now_s - sent) * 1000.0)
        self._rtts_ms.append(rtt_ms)
        self._last_pong_s = now_s
        return rtt_ms

    def set_peer_present(self, present: bool) -> None:
        """Presence from liveliness: an absent peer is disconnected whatever the pings say."""
        self._peer_present = present
        if not present:
            self._rtts_ms.clear()
            self._outstanding.clear()
            self._last_pong_s = None

    @property
    def last_pong_s(self) -> float | None:
        """Monotonic time of the last pong, or None before the first."""
        return self._last_pong_s

    @property
    def rtt_ms(self) -> float | None:
        """The most recent round-trip time, in ms."""
        return self._rtts_ms[-1] if self._rtts_ms else None

    def state(self, now_s: float) -> LinkState:
        """The link state at ``now_s`` by the rule in the module docstring."""
        th = self.thresholds
        if not self._peer_present or self._last_pong_s is None:
            return LinkState.DISCONNECTED
        if now_s - self._last_pong_s > th.loss_timeout_s:
            return LinkState.DISCONNECTED
        if self._rtts_ms and max(self._rtts_ms) > th.degraded_rtt_ms:
            return LinkState.DEGRADED
        oldest = next(iter(self._outstanding.values()), None)
        if oldest is not None and (now_s - oldest) * 1000.0 > th.degraded_rtt_ms:
            return LinkState.DEGRADED
        return LinkState.CONNECTED
