"""QGroundControl .plan export/import against MAVSDK's own import expectations (missions/mavsdk/)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from app.navigator.uav.exceptions import QgcPlanError
from app.navigator.uav.qgc import export_plan, import_plan, import_wpl


@pytest.fixture(scope="module")
def mavsdk(datasets):
    d = datasets / "missions" / "mavsdk"
    return d, json.loads((d / "mavsdk_expected_import.json").read_text())["expectations"]


def _strip(item: dict) -> dict:
    return {k: v for k, v in item.items() if k != "frame_name" and k != "command_name"}


def _same(got: dict, exp: dict) -> None:
    assert set(got) == set(exp), (set(got) ^ set(exp))
    for k, v in exp.items():
        if v is None:
            assert got[k] is None, k
        elif isinstance(v, float):
            assert got[k] == pytest.approx(v, rel=1e-9, abs=1e-9), k
        else:
            assert got[k] == v, k


def test_sample_plan_imports_to_mavsdk_items_px4(mavsdk):
    d, exp = mavsdk
    items = import_plan((d / "qgroundcontrol_sample.plan").read_text())
    expected = [_strip(i) for i in exp["qgroundcontrol_sample.plan (Autopilot PX4)"]["mission_items"]]
    assert len(items) == len(expected)
    for got, e in zip(items, expected, strict=True):
        _same(got.to_dict(), e)


def test_sample_plan_imports_with_home_item_for_ardupilot(mavsdk):
    d, exp = mavsdk
    px4 = [_strip(i) for i in exp["qgroundcontrol_sample.plan (Autopilot PX4)"]["mission_items"]]
    home = _strip(exp["qgroundcontrol_sample.plan (Autopilot ArduPilot)"]["home_item"])
    items = import_plan((d / "qgroundcontrol_sample.plan").read_text(), autopilot="ardupilot")
    expected = [home] + [{**e, "seq": e["seq"] + 1} for e in px4]
    assert len(items) == len(expected)
    for got, e in zip(items, expected, strict=True):
        _same(got.to_dict(), e)


def test_digicam_and_survey_plans(mavsdk):
    d, exp = mavsdk
    items = import_plan((d / "qgroundcontrol_sample_with_digicam_control.plan").read_text())
    expected = [_strip(i) for i in exp["qgroundcontrol_sample_with_digicam_control.plan"]["mission_items"]]
    for got, e in zip(items, expected, strict=True):
        _same(got.to_dict(), {k: float(v) if k.startswith("param") or k == "z" else v for k, v in e.items()})
    survey = import_plan((d / "qgroundcontrol_sample_with_survey.plan").read_text())
    assert len(survey) == exp["qgroundcontrol_sample_with_survey.plan"]["mission_item_count"]
    assert [i.seq for i in survey] == list(range(len(survey))) and survey[0].current == 1
    assert sum(i.current for i in survey) == 1


@pytest.mark.parametrize(
    ("name", "reason"),
    [
        ("qgroundcontrol_sample_wrong_overall_version.plan", "plan version"),
        ("qgroundcontrol_sample_wrong_mission_version.plan", "mission version"),
        ("qgroundcontrol_sample_without_mission.plan", "no mission"),
        ("qgroundcontrol_sample_with_survey_wrong_version.plan", "survey version"),
        ("qgroundcontrol_sample_with_structured_scan.plan", "StructureScan"),
        ("qgroundcontrol_sample_with_survey_missing_items.plan", "Items"),
    ],
)
def test_broken_plans_are_rejected_like_mavsdk(mavsdk, name, reason):
    d, exp = mavsdk
    assert exp[name]["result"] == "FailedToParseQgcPlan"
    with pytest.raises(QgcPlanError, match=reason) as ei:
        import_plan((d / name).read_text())
    assert ei.value.result == exp[name]["result"]


def test_mission_planner_wpl(mavsdk):
    d, exp = mavsdk
    items = import_wpl((d / "mission_planner_sample.txt").read_text())
    key = "mission_planner_sample.txt (QGC WPL 110, Autopilot PX4)"
    expected = [_strip(i) for i in exp[key]["mission_items"]]
    for got, e in zip(items, expected, strict=True):
        _same(got.to_dict(), {k: float(v) if k.startswith("param") or k == "z" else v for k, v in e.items()})
    with pytest.raises(QgcPlanError, match="header"):
        import_wpl("QGC WPL 100\n")


def test_export_has_the_shape_of_a_qgc_plan_and_reimports_to_the_sample_items(mavsdk):
    """Rebuild the NAV part of MAVSDK's sample from its expected items: same items come back."""
    d, exp = mavsdk
    sample = json.loads((d / "qgroundcontrol_sample.plan").read_text())
    px4 = exp["qgroundcontrol_sample.plan (Autopilot PX4)"]["mission_items"]
    nav = [e for e in px4 if e["command"] in (16, 22)]
    latlon = [(e["x_lat_e7"] / 1e7, e["y_lon_e7"] / 1e7) for e in nav]
    doc = json.loads(json.dumps(export_plan(latlon, altitude_m=50.0, cruise_speed_mps=15.0)))
    # same document shape as QGroundControl's own file
    assert set(doc) == set(sample) and set(doc["mission"]) == set(sample["mission"])
    simple_keys = set(sample["mission"]["items"][0])
    assert all(set(it) == simple_keys for it in doc["mission"]["items"])
    items = [i.to_dict() for i in import_plan(doc)]
    assert [i["command"] for i in items] == [22, 16, 16, 16, 21]
    for got, e in zip(items[:-1], nav, strict=True):
        e = _strip(e)
        for k in ("frame", "command", "x_lat_e7", "y_lon_e7", "z", "autocontinue", "mission_type"):
            assert got[k] == e[k], k
        assert got["param4"] is None and e["param4"] is None  # yaw unchanged
    land = items[-1]
    assert (land["x_lat_e7"], land["y_lon_e7"], land["z"]) == (nav[-1]["x_lat_e7"], nav[-1]["y_lon_e7"], 0.0)
    assert [i["seq"] for i in items] == list(range(5)) and [i["current"] for i in items] == [1, 0, 0, 0, 0]


def test_exported_items_pack_as_mavlink_mission_item_int():
    """pymavlink (an independent encoder) accepts every item as MISSION_ITEM_INT with the same values."""
    from pymavlink.dialects.v20 import common as mav

    rng = np.random.default_rng(3)
    latlon = np.column_stack([45 + rng.random(6) * 0.01, 7 + rng.random(6) * 0.01])
    items = import_plan(json.dumps(export_plan(latlon, altitude_m=42.5)))
    link = mav.MAVLink(None, srcSystem=255, srcComponent=190)
    for it in items:
        p4 = 0.0 if math.isnan(it.param4) else it.param4
        msg = mav.MAVLink_mission_item_int_message(1, 1, it.seq, it.frame, it.command, it.current,
                                                   it.autocontinue, it.param1, it.param2, it.param3, p4,
                                                   it.x, it.y, it.z, it.mission_type)
        back = link.decode(bytearray(msg.pack(link)))
        assert (back.x, back.y, back.command, back.seq) == (it.x, it.y, it.command, it.seq)
        assert back.z == pytest.approx(it.z, abs=1e-4)
    for (lat, lon), it in zip(latlon, items[:-1], strict=True):
        assert abs(it.x - lat * 1e7) <= 0.5 + 1e-6 and abs(it.y - lon * 1e7) <= 0.5 + 1e-6


def test_export_rejects_bad_input():
    with pytest.raises(ValueError, match="at least one"):
        export_plan([], altitude_m=10)
    with pytest.raises(ValueError, match="altitude"):
        export_plan([(45.0, 7.0)], altitude_m=0.0)
    with pytest.raises(ValueError, match="finite"):
        export_plan([(float("nan"), 7.0)], altitude_m=10)
