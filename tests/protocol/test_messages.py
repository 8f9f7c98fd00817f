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


def test_mission_item_spec_defaults_bounds_and_strictness():
    from protocol import MAX_MISSION_ITEMS, MissionItemSpec

    item = MissionItemSpec(command=16, lat_deg=45.0, lon_deg=7.6, alt_m=20.0)
    assert item.frame == 6 and item.param4 is None and item.autocontinue is True
    assert (item.param1, item.param2, item.param3) == (0.0, 0.0, 0.0)
    assert MissionItemSpec.model_validate(item.model_dump()) == item
    for bad, field in (({"lat_deg": 90.5}, "lat_deg"), ({"lon_deg": -181.0}, "lon_deg"),
                       ({"command": 65536}, "command"), ({"command": -1}, "command"),
                       ({"alt_m": float("nan")}, "alt_m"), ({"yaw": 1.0}, "yaw")):
        with pytest.raises(ValidationError, match=field):
            MissionItemSpec.model_validate({**item.model_dump(), **bad})
    assert MAX_MISSION_ITEMS == 2000


def test_mission_commands_ack_data_and_telemetry_fields():
    from protocol import CommandAck, CommandResult, UavCommand

    assert {c.value for c in UavCommand} >= {
        "mission_upload", "mission_download", "mission_clear", "mission_set_current", "mission_start"}
    ack = CommandAck(command_id="c", result=CommandResult.REJECTED, t_unix_s=0,
                     data={"mavlink_result": "MAV_MISSION_NO_SPACE"})
    assert decode(encode(ack), CommandAck) == ack
    assert CommandAck(command_id="c", result=CommandResult.ACCEPTED, t_unix_s=0).data == {}
    # an ack from an older agent (no data) still validates
    legacy = b'{"type":"command.ack","command_id":"c","result":"accepted","t_unix_s":0}'
    assert decode(legacy, CommandAck).data == {}
    tel = dict(vehicle_id="u", t_unix_s=0, lat_deg=0, lon_deg=0, alt_rel_m=0, alt_amsl_m=0, vn_mps=0,
               ve_mps=0, vd_mps=0, heading_deg=0, armed=False, mode="HOLD", landed=True, battery_pct=100,
               battery_v=16, link={"state": "connected"})
    old = UavTelemetry(**tel)
    assert (old.mission_seq, old.mission_count, old.mission_state) == (None, None, None)
    new = UavTelemetry(**tel, mission_seq=2, mission_count=4, mission_state="ACTIVE")
    assert decode(encode(new), UavTelemetry) == new
    with pytest.raises(ValidationError, match="mission_seq"):
        UavTelemetry(**tel, mission_seq=-1)
