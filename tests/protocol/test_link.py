"""The link rule both ends apply: states from round trips and silence."""

import pytest

from protocol import LinkMonitor, LinkState, LinkThresholds


def monitor(**kw):
    return LinkMonitor(LinkThresholds(**kw), now_s=0.0)


def test_never_answered_is_disconnected():
    m = monitor()
    m.ping_sent(0, 0.0)
    assert m.state(0.1) is LinkState.DISCONNECTED


def test_fast_pongs_connected_slow_pongs_degraded_silence_disconnected():
    m = monitor(degraded_rtt_ms=400, loss_timeout_s=1.5)
    t = 0.0
    for seq in range(5):
        m.ping_sent(seq, t)
        m.pong_received(seq, t, t + 0.02)
        t += 0.2
    assert m.state(t) is LinkState.CONNECTED
    assert m.rtt_ms == pytest.approx(20.0)
    m.ping_sent(5, t)
    assert m.pong_received(5, t, t + 0.5) == pytest.approx(500.0)
    assert m.state(t + 0.5) is LinkState.DEGRADED
    # then nothing comes back at all
    assert m.state(t + 0.5 + 1.49) is LinkState.DEGRADED
    assert m.state(t + 0.5 + 1.51) is LinkState.DISCONNECTED


def test_late_link_is_known_before_its_answer_arrives():
    m = monitor(degraded_rtt_ms=400)
    m.ping_sent(0, 0.0)
    m.pong_received(0, 0.0, 0.01)
    m.ping_sent(1, 0.2)
    assert m.state(0.55) is LinkState.CONNECTED  # outstanding 350 ms
    assert m.state(0.65) is LinkState.DEGRADED  # outstanding 450 ms, no answer yet


def test_recovery_after_recent_pongs_are_fast_again():
    m = monitor(degraded_rtt_ms=400, recent_pongs=3)
    m.ping_sent(0, 0.0)
    m.pong_received(0, 0.0, 0.6)
    assert m.state(0.6) is LinkState.DEGRADED
    t = 0.6
    for seq in (1, 2):
        m.ping_sent(seq, t)
        m.pong_received(seq, t, t + 0.01)
        t += 0.2
        assert m.state(t) is LinkState.DEGRADED  # the slow one is still among the last three
    m.ping_sent(3, t)
    m.pong_received(3, t, t + 0.01)
    assert m.state(t + 0.01) is LinkState.CONNECTED


def test_lost_pings_do_not_keep_the_link_degraded():
    m = monitor()
    m.ping_sent(0, 0.0)  # lost
    m.ping_sent(1, 0.2)
    m.pong_received(1, 0.2, 0.25)
    assert m.state(0.3) is LinkState.CONNECTED


def test_absent_peer_is_disconnected_even_with_recent_pongs():
    m = monitor()
    m.ping_sent(0, 0.0)
    m.pong_received(0, 0.0, 0.01)
    m.set_peer_present(False)
    assert m.state(0.02) is LinkState.DISCONNECTED


def test_unknown_pong_is_ignored():
    m = monitor()
    assert m.pong_received(42, 0.0, 0.1) is None
    assert m.state(0.1) is LinkState.DISCONNECTED


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"degraded_rtt_ms": 0}, "degraded_rtt_ms"),
        ({"ping_period_s": -1}, "ping_period_s"),
        ({"loss_timeout_s": 0.3}, "loss_timeout_s"),
    ],
)
def test_bad_thresholds_name_the_field(kw, field):
    with pytest.raises(ValueError, match=field):
        LinkThresholds(**kw)
