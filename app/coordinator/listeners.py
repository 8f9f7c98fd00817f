"""What the managers share besides their domain: the listeners they tell of every change, and the fixed-rate
loop thread that ticks leased work on a pool.

:class:`Listeners` is the add / remove / notify of a set of callbacks, thread-safe: a notification calls a
snapshot of the callbacks taken under the lock, outside it (a callback may add or remove one), and a callback
that raises is logged and skipped, never stopping the others or the caller.

:class:`LoopThread` is the lifecycle of a manager's loop: ``start`` runs ``cycle`` every ``period_s`` on a
daemon thread (a cycle that raises is logged; a loop that fell behind starts again from now rather than
catching up in a burst), ``stop`` ends it and shuts the pool of its tick workers. ``submit`` runs one tick
of a key on the pool, unless that key's last tick is still running: the leased work of
:class:`~app.coordinator.service.CoordinationManager` (missions) and
:class:`~app.coordinator.courier.service.CourierManager` (robots and the dispatcher).

>>> seen = []
>>> ls = Listeners[str]("example")
>>> ls.add(seen.append); ls.add(lambda s: 1 / 0)   # a failing listener is logged, not raised
>>> ls.notify("hello"); seen, len(ls)
(['hello'], 2)
>>> Listeners[str]("none").notify("nobody listens")  # degenerate: no listener
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Generic, ParamSpec

__all__ = ["Listeners", "LoopThread"]

log = logging.getLogger(__name__)

P = ParamSpec("P")


class Listeners(Generic[P]):
    """Callbacks taking ``P`` (``Listeners[str, dict]`` calls ``f(str, dict)``), told in the order added.
    ``what`` names them in the log when one fails. Thread-safe."""

    def __init__(self, what: str) -> None:
        self.what = what
        self._lock = threading.Lock()
        self._fns: list[Callable[P, Any]] = []

    def add(self, fn: Callable[P, Any]) -> None:
        with self._lock:
            self._fns.append(fn)

    def remove(self, fn: Callable[P, Any]) -> None:
        """Remove ``fn`` (once; nothing if it is not there)."""
        with self._lock:
            if fn in self._fns:
                self._fns.remove(fn)

    def notify(self, *args: P.args, **kwargs: P.kwargs) -> None:
        """Call every listener with the arguments; one that raises is logged and the others still run."""
        with self._lock:
            fns = list(self._fns)
        for fn in fns:
            try:
                fn(*args, **kwargs)
            except Exception:
                log.exception("%s listener failed", self.what)

    def __len__(self) -> int:
        with self._lock:
            return len(self._fns)


class LoopThread:
    """A fixed-rate loop on its own daemon thread and the pool its ticks run on.

    ``cycle`` runs every ``period_s`` (s) from :meth:`start` until :meth:`stop`; ``on_late(late_s)``, if
    given, is told before each cycle how late it starts. :meth:`submit` runs ``fn`` on the pool for ``key``
    unless the last tick of ``key`` is still running (then False)."""

    def __init__(self, name: str, period_s: float, cycle: Callable[[], Any], *, workers: int,
                 thread_name_prefix: str, on_late: Callable[[float], None] | None = None) -> None:
        self.name = name
        self.period_s = period_s
        self._cycle = cycle
        self._on_late = on_late
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix=thread_name_prefix)
        self._running: set[str] = set()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Start the loop (once: a second call does nothing)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._loop, name=self.name, daemon=True)
            self._thread.start()

    def stop(self) -> None:
        """End the loop (waits up to 5 s for its cycle) and the pool (its running ticks finish)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self._pool.shutdown(wait=True, cancel_futures=True)

    def _loop(self) -> None:
        period = self.period_s
        next_t = time.monotonic()
        while not self._stop.is_set():
            if self._on_late is not None:
                self._on_late(max(0.0, time.monotonic() - next_t))
            try:
                self._cycle()
            except Exception:
                log.exception("%s cycle failed", self.name)
            next_t += period
            if time.monotonic() > next_t + period:  # fell behind: do not try to catch up in a burst
                next_t = time.monotonic()
            self._stop.wait(max(0.0, next_t - time.monotonic()))

    # ------------------------------------------------------------------ ticks
    def busy(self, key: str) -> bool:
        """Is the last tick of ``key`` still running?"""
        with self._lock:
            return key in self._running

    def submit(self, key: str, fn: Callable[[], Any]) -> bool:
        """Run ``fn`` on the pool as the tick of ``key``, unless one is still running (False). ``fn`` should
        catch its own errors (one that escapes is logged)."""
        with self._lock:
            if key in self._running:
                return False
            self._running.add(key)

        def run() -> None:
            try:
                fn()
            except Exception:
                log.exception("%s tick %s failed", self.name, key)
            finally:
                with self._lock:
                    self._running.discard(key)

        try:
            self._pool.submit(run)
        except RuntimeError:  # the pool is shut down: stopping
            with self._lock:
                self._running.discard(key)
            return False
        return True

    @property
    def running(self) -> set[str]:
        """The keys whose tick is running now (a copy)."""
        with self._lock:
            return set(self._running)
