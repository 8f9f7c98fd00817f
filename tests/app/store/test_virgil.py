"""The Virgil session store: a change is written only over the session it was computed from (two API
replicas on one store), with its message; the messages come back in ``seq`` order and only the last
``keep_events`` are kept."""

from __future__ import annotations

import pytest

from app.store import Store
from app.store.virgil import SessionConflict, VirgilStore


@pytest.fixture
def stores(store_url):
    a, b = Store(store_url), Store(store_url)
    for s in (a, b):
        s.create_schema()
    yield VirgilStore(a, keep_events=3), VirgilStore(b, keep_events=3)
    for s in (a, b):
        s.close()


def test_a_change_over_a_stale_session_is_refused_and_messages_come_in_order(stores):
    a, b = stores
    assert a.seq("r1") == 0 and a.get("r1") is None and a.events("r1", 0) == []
    a.put("r1", 1, {"seq": 1}, {"seq": 1, "name": "screen.changed"}, after_seq=0)
    with pytest.raises(SessionConflict):
        b.put("r1", 1, {"seq": 1}, {"seq": 1, "name": "goal.sent"}, after_seq=0)  # B had not seen A's
    with pytest.raises(SessionConflict):
        b.put("r1", 5, {"seq": 5}, None, after_seq=4)
    assert b.seq("r1") == 1 and b.get("r1") == {"seq": 1}
    for seq in range(2, 6):
        writer = (a, b)[seq % 2]
        writer.put("r1", seq, {"seq": seq}, {"seq": seq, "name": "camera.pointed"}, after_seq=seq - 1)
    assert [m["seq"] for m in b.events("r1", 0)] == [3, 4, 5]  # the last keep_events
    assert [m["seq"] for m in a.events("r1", 3)] == [4, 5] and a.events("r2", 0) == []
    assert a.events("r1", 3, limit=1) == [{"seq": 4, "name": "camera.pointed"}]
    assert a.robot_ids() == ["r1"]
