"""The managers' shared listeners and loop (app/coordinator/listeners.py): told in order, a failing listener
logged and the others still told, add/remove from inside a notification; the loop ticks, survives a failing
cycle, runs one tick per key at a time and stops with its pool."""

from __future__ import annotations

import logging
import threading
import time

from app.coordinator.listeners import Listeners, LoopThread


def test_listeners_are_told_in_order_and_a_failing_one_is_logged_not_raised(caplog):
    seen: list[tuple[str, int]] = []
    ls: Listeners[[str, int]] = Listeners("test")

    def boom(_a: str, _b: int) -> None:
        raise RuntimeError("listener bug")

    ls.add(lambda a, b: seen.append(("first", b)))
    ls.add(boom)
    ls.add(lambda a, b: seen.append((a, b)))
    with caplog.at_level(logging.ERROR, logger="app.coordinator.listeners"):
        ls.notify("third", 7)
    assert seen == [("first", 7), ("third", 7)]
    assert "test listener failed" in caplog.text and "listener bug" in caplog.text
    assert len(ls) == 3 and ls
    ls.remove(boom)
    ls.remove(boom)  # not there any more: nothing
    assert len(ls) == 2


def test_a_listener_may_remove_itself_while_being_told():
    ls: Listeners[[int]] = Listeners("test")
    calls: list[int] = []

    def once(n: int) -> None:
        calls.append(n)
        ls.remove(once)

    ls.add(once)
    ls.notify(1)
    ls.notify(2)
    assert calls == [1] and not ls


def test_the_loop_ticks_survives_a_failing_cycle_and_stops(caplog):
    cycles: list[float] = []
    late: list[float] = []

    def cycle() -> None:
        cycles.append(time.monotonic())
        if len(cycles) == 1:
            raise RuntimeError("first cycle fails")

    loop = LoopThread("test-loop", 0.01, cycle, workers=1, thread_name_prefix="test-tick",
                      on_late=late.append)
    with caplog.at_level(logging.ERROR, logger="app.coordinator.listeners"):
        loop.start()
        loop.start()  # once
        deadline = time.monotonic() + 5
        while len(cycles) < 3 and time.monotonic() < deadline:
            time.sleep(0.01)
        loop.stop()
    assert len(cycles) >= 3 and "test-loop cycle failed" in caplog.text
    assert late and all(t >= 0.0 for t in late)
    n = len(cycles)
    time.sleep(0.05)
    assert len(cycles) == n  # stopped
    assert loop.submit("k", lambda: None) is False  # the pool is shut down


def test_one_tick_per_key_at_a_time():
    loop = LoopThread("test-loop", 1.0, lambda: None, workers=2, thread_name_prefix="test-tick")
    gate = threading.Event()
    done: list[str] = []
    try:
        assert loop.submit("a", lambda: (gate.wait(5), done.append("a")))
        assert loop.busy("a") and loop.running == {"a"}
        assert loop.submit("a", lambda: done.append("again")) is False  # its last tick still runs
        assert loop.submit("b", lambda: done.append("b"))
        gate.set()
        deadline = time.monotonic() + 5
        while loop.running and time.monotonic() < deadline:
            time.sleep(0.01)
        assert sorted(done) == ["a", "b"] and not loop.busy("a")
    finally:
        gate.set()
        loop.stop()
