"""Payloads: versioned, strict, round-trip; keys parse back."""

import pytest
from pydantic import ValidationError

from protocol import (
    CommandRequest,
    Ping,
    UavTelemetry,
    command_key,
    decode,
    encode,
    parse_agent_key,
    telemetry_key,
)


def test_roundtrip_and_version():
    p = Ping(seq=3, sent_mono_s=1.5, sender="cloud")
    assert decode(encode(p), Ping) == p
    with pytest.raises(ValidationError, match="v"):
        decode(b'{"v":2,"type":"ping","seq":1,"sent_mono_s":1,"sender":"x"}', Ping)


def test_unknown_field_and_bad_latitude_are_rejected_naming_the_field():
    with pytest.raises(ValidationError, match="extra"):
        decode(b'{"type":"ping","seq":1,"sent_mono_s":1,"sender":"x","oops":1}', Ping)
    base = dict(
        vehicle_id="u",
        t_unix_s=0,
        lon_deg=0,
        alt_rel_m=0,
        alt_amsl_m=0,
        vn_mps=0,
        ve_mps=0,
        vd_mps=0,
        heading_deg=0,
        armed=False,
        mode="HOLD",
        landed=True,
        battery_pct=100,
        battery_v=16,
        link={"state": "connected"},
    )
    with pytest.raises(ValidationError, match="lat_deg"):
        UavTelemetry(lat_deg=91.0, **base)


def test_command_timeout_bounds():
    with pytest.raises(ValidationError, match="timeout_s"):
        CommandRequest(name="arm", issued_unix_s=0, timeout_s=0)


def test_keys_roundtrip_and_reject_bad_ids():
    assert parse_agent_key(telemetry_key("uav", "uav-1")) == ("uav", "uav-1", "telemetry")
    assert parse_agent_key(command_key("robot", "r_2")) == ("robot", "r_2", "cmd")
    with pytest.raises(ValueError, match="agent id"):
        telemetry_key("uav", "a/b")
    with pytest.raises(ValueError, match="kind"):
        telemetry_key("boat", "b1")
    with pytest.raises(ValueError, match="not under"):
        parse_agent_key("other/v1/uav/u/telemetry")
