"""The MAVLink mission layout, its in-flight update, and Dubins paths reduced to waypoints (Douglas-Peucker
checked with shapely's Hausdorff distance)."""

import itertools
import math

import numpy as np
import pytest
from shapely.geometry import LineString

from app.navigation.dubins import dubins_shortest
from app.navigation.frame import GridFrame
from app.navigator.uav import qgc
from app.navigator.uav.mission_items import (
    FIRST_WAYPOINT_SEQ,
    ITEM_KEYS,
    MAV_CMD_DO_CHANGE_SPEED,
    mission_items,
    updated_mission,
    waypoints_of_dubins,
)

PATH = [(45.07, 7.68), (45.08, 7.68), (45.08, 7.69), (45.085, 7.70)]
KEYS = {"command", "frame", "lat_deg", "lon_deg", "alt_m", "param1", "param2", "param3", "param4",
        "autocontinue"}


def test_layout():
    items = mission_items(PATH, altitude_m=35.0, cruise_speed_mps=9.0, acceptance_radius_m=4.0)
    assert [it["command"] for it in items] == [22, 178, 16, 16, 16, 21]
    for it in items:
        assert set(it) == KEYS == set(ITEM_KEYS)
        assert it["autocontinue"] is True
    take, speed, *wps, land = items
    assert (take["lat_deg"], take["lon_deg"], take["alt_m"], take["frame"]) == (*PATH[0], 35.0, 3)
    assert take["param4"] is None                      # keep the yaw
    assert speed["frame"] == 2 and (speed["param1"], speed["param2"], speed["param3"]) == (1.0, 9.0, -1.0)
    assert (speed["lat_deg"], speed["lon_deg"]) == (0.0, 0.0)
    assert [(w["lat_deg"], w["lon_deg"]) for w in wps] == PATH[1:]
    for w in wps:
        assert w["frame"] == 3 and w["alt_m"] == 35.0 and w["param2"] == 4.0 and w["param1"] == 0.0
        assert w["param4"] is None
    assert (land["lat_deg"], land["lon_deg"], land["alt_m"], land["frame"]) == (*PATH[-1], 0.0, 3)


def test_shares_the_constants_of_qgc():
    assert (qgc.MAV_CMD_NAV_TAKEOFF, qgc.MAV_CMD_NAV_WAYPOINT, qgc.MAV_CMD_NAV_LAND) == (22, 16, 21)
    assert MAV_CMD_DO_CHANGE_SPEED == 178
    assert qgc.MAV_FRAME_GLOBAL_RELATIVE_ALT == 3


def test_items_are_valid_mission_item_specs():
    """The agent's wire model takes every item as is (skipped while protocol has no MissionItemSpec)."""
    import protocol

    spec = getattr(protocol, "MissionItemSpec", None)
    if spec is None:
        pytest.skip("protocol.MissionItemSpec not there yet")
    for it in mission_items(PATH, altitude_m=35.0, cruise_speed_mps=9.0):
        assert spec(**it).model_dump() == it


def test_same_waypoints_and_landing_as_the_qgc_export():
    items = mission_items(PATH, altitude_m=35.0, cruise_speed_mps=9.0)
    doc = qgc.export_plan(PATH, altitude_m=35.0)
    exported = [(i.command, round(i.x / 1e7, 7), round(i.y / 1e7, 7)) for i in qgc.import_plan(doc)]
    ours = [(it["command"], it["lat_deg"], it["lon_deg"]) for it in items if it["command"] != 178]
    assert ours == exported


def test_degenerate_paths():
    one = mission_items([(45.0, 7.0)], altitude_m=20.0, cruise_speed_mps=5.0)
    assert [it["command"] for it in one] == [22, 178, 21]
    two = mission_items([(45.0, 7.0), (45.001, 7.0)], altitude_m=20.0, cruise_speed_mps=5.0)
    assert [it["command"] for it in two] == [22, 178, 16, 21]


@pytest.mark.parametrize(("path", "kw"), [
    ([], {}),
    ([(math.nan, 7.0)], {}),
    ([(91.0, 7.0)], {}),
    ([(45.0, 7.0)], {"altitude_m": 0.0}),
    ([(45.0, 7.0)], {"cruise_speed_mps": -2.0}),
    ([(45.0, 7.0)], {"acceptance_radius_m": 0.0}),
])
def test_refusals(path, kw):
    args = {"altitude_m": 20.0, "cruise_speed_mps": 5.0, **kw}
    with pytest.raises(ValueError):
        mission_items(path, **args)


def test_updated_mission_keeps_the_numbering():
    here = (45.0755, 7.68)
    remaining = [here, *PATH[1:]]
    items, first = updated_mission(remaining, altitude_m=35.0, cruise_speed_mps=9.0)
    full = mission_items(PATH, altitude_m=35.0, cruise_speed_mps=9.0)
    assert first == FIRST_WAYPOINT_SEQ == 2
    assert [it["command"] for it in items] == [it["command"] for it in full]
    assert items[0]["command"] == 22 and (items[0]["lat_deg"], items[0]["lon_deg"]) == here
    assert items[first]["command"] == 16 and (items[first]["lat_deg"], items[first]["lon_deg"]) == PATH[1]
    assert items[first:] == full[first:]
    # at the goal: the landing is the first item to fly
    items, first = updated_mission([PATH[-1]], altitude_m=35.0, cruise_speed_mps=9.0)
    assert items[first]["command"] == 21


# ------------------------------------------------------------------------------------------ Dubins
def _dense_dubins():
    poses = []
    q = [(0.0, 0.0, 0.0), (300.0, 150.0, math.pi / 2), (100.0, 400.0, math.pi), (-200.0, 250.0, -math.pi / 2)]
    for a, b in itertools.pairwise(q):
        p = dubins_shortest(a, b, 60.0).sample(0.5)
        poses.append(p if not poses else p[1:])
    return np.concatenate(poses)


@pytest.mark.parametrize("max_error", [0.2, 2.0, 10.0])
def test_waypoints_of_dubins_within_error_and_fewer(max_error):
    f = GridFrame.centred(100, 100, 10.0, 45.07, 7.68)
    dense = _dense_dubins()
    wps = waypoints_of_dubins(dense, f.local_xy_to_wgs84, max_error_m=max_error)
    assert 2 <= len(wps) < len(dense) / 10
    # back to the planning frame, compare with the dense path
    x, y = f.wgs84_to_local(np.array([w[0] for w in wps]), np.array([w[1] for w in wps]))
    simple = LineString(np.column_stack([x, y]))
    full = LineString(dense[:, :2])
    assert simple.hausdorff_distance(full) <= max_error + 1e-6
    assert np.allclose(simple.coords[0], dense[0, :2], atol=1e-6)
    assert np.allclose(simple.coords[-1], dense[-1, :2], atol=1e-6)
    # fewer points for a looser tolerance: Douglas-Peucker is monotone here
    if max_error < 10.0:
        assert len(waypoints_of_dubins(dense, f.local_xy_to_wgs84, max_error_m=10.0)) < len(wps)


def test_waypoints_of_dubins_degenerate():
    f = GridFrame.centred(10, 10, 10.0, 45.0, 7.0)
    assert waypoints_of_dubins(np.zeros((0, 3)), f.local_xy_to_wgs84) == []
    one = waypoints_of_dubins(np.zeros((1, 3)), f.local_xy_to_wgs84)
    assert one == [(45.0, 7.0)] or np.allclose(one, [(45.0, 7.0)])
    same = waypoints_of_dubins(np.zeros((5, 3)), f.local_xy_to_wgs84)
    assert len(same) == 1
    straight = np.column_stack([np.linspace(0, 40, 41), np.linspace(0, 40, 41), np.zeros(41)])
    assert len(waypoints_of_dubins(straight, f.local_xy_to_wgs84)) == 2
    with pytest.raises(ValueError):
        waypoints_of_dubins(straight, f.local_xy_to_wgs84, max_error_m=0.0)
