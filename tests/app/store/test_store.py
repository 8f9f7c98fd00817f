"""The store on SQLite and, when CLOUDNAV_TEST_POSTGRES_URL is set, on PostgreSQL."""

import pytest

from app.store import AgentRecord, EventRecord, Store, TokenRecord


def test_registry_persists_across_store_instances(store_url):
    s = Store(store_url)
    s.create_schema()
    s.upsert_agents([AgentRecord("uav", "u1", 10.0, 11.0, {"alt_rel_m": 30.0}, "connected", 4.0)])
    s.upsert_agents(
        [
            AgentRecord("uav", "u1", 99.0, 12.0, {"alt_rel_m": 31.5}, "degraded", 450.0),
            AgentRecord("robot", "r1", 5.0, 6.0, None, "disconnected", None),
        ]
    )
    s.close()
    s2 = Store(store_url)
    s2.create_schema()  # idempotent
    rows = {r.agent_id: r for r in s2.list_agents()}
    assert set(rows) == {"u1", "r1"}
    assert rows["u1"].first_seen_unix_s == 10.0  # first contact is kept
    assert rows["u1"].last_state == {"alt_rel_m": 31.5}
    assert (rows["u1"].link_state, rows["u1"].link_rtt_ms) == ("degraded", 450.0)
    assert [r.agent_id for r in s2.list_agents("robot")] == ["r1"]
    s2.close()


def test_tokens_and_events(store_url):
    s = Store(store_url)
    s.create_schema()
    s.add_token(TokenRecord("t1", "ops", "operator", "ab" * 32, 1.0, False))
    assert s.find_token("ab" * 32).role == "operator"
    assert s.find_token("cd" * 32) is None
    assert s.revoke_token("t1") and s.find_token("ab" * 32).revoked
    assert not s.revoke_token("nope")
    ev = EventRecord("e1", "uav", "u1", 5.0, "link.degraded", "warning", "late", {"rtt_ms": 500})
    s.add_events([ev, EventRecord("e2", "cloud", "u1", 6.0, "link.connected", "info", "", {})])
    s.add_events([ev])  # delivered twice: stored once
    got = s.recent_events(10)
    assert [e.event_id for e in got] == ["e2", "e1"]
    assert got[1].data == {"rtt_ms": 500}
    s.close()


def test_failed_transaction_changes_nothing(store_url):
    s = Store(store_url)
    s.create_schema()
    s.add_token(TokenRecord("t1", "ops", "operator", "ab" * 32, 1.0, False))
    with pytest.raises(Exception):  # noqa: B017 - the driver's integrity error type differs per backend
        s.add_token(TokenRecord("t2", "dup", "viewer", "ab" * 32, 2.0, False))
    assert [t.token_id for t in s.list_tokens()] == ["t1"]
    s.close()
