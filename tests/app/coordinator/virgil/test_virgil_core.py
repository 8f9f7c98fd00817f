"""The pure parts of the Virgil service manager: the museum catalogue (the carried stops.json, its poses on
free cells of the museum map), the guide session's transitions and the obstacle panel."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.ndimage import distance_transform_edt

from app.coordinator.virgil import (
    CatalogueInvalid,
    GuideSession,
    Mode,
    UnknownMedia,
    UnknownStop,
    parse_catalogue,
)
from app.coordinator.virgil import session as sm
from app.coordinator.virgil.catalogue import MediaItem, Stop
from app.coordinator.virgil.obstacles import obstacle_panel
from app.navigator.robots.maps import load_map
from app.resources import default_datasets_dir

VIRGIL = default_datasets_dir() / "virgil"


def _catalogue():
    return parse_catalogue(json.loads((VIRGIL / "stops.json").read_text()))


def test_the_carried_stops_are_on_free_cells_of_the_museum_with_room_around():
    c = _catalogue()
    assert c.map_id == "collection_museum" and len(c.stops) >= 4
    m = load_map(default_datasets_dir() / "maps", c.map_id)
    for s in c.stops:
        assert m.classify(s.x_m, s.y_m) == "free", s.stop_id
        for mid in s.media_ids:
            item = c.item(mid)
            assert item.file is not None and (VIRGIL / "media" / item.file).is_file()
    # clearance: every stop at least 0.8 m from anything that is not free
    from sim.robot.maps import load_map as load_grid  # test-only: the simulator's grid gives the cells

    g = load_grid(next((default_datasets_dir() / "maps" / c.map_id).glob("*.yaml")))
    dist = distance_transform_edt(~(g.occupied | ~g.free)) * g.resolution_m
    for s in c.stops:
        row, col = g.world_to_cell(np.array([s.x_m]), np.array([s.y_m]))
        assert dist[row[0], col[0]] >= 0.8, s.stop_id


def test_catalogue_errors_name_where():
    c = _catalogue()
    with pytest.raises(UnknownStop) as e:
        c.stop("kitchen")
    assert e.value.field == "stop_id" and "entrance_hall" in str(e.value)
    with pytest.raises(UnknownMedia):
        c.item("nope")
    bad = {"map_id": "m", "media": [{"id": "a", "title": "A", "kind": "text", "file": "../etc/passwd"}],
           "stops": []}
    with pytest.raises(CatalogueInvalid, match=r"media\[0\].file"):
        parse_catalogue(bad)
    with pytest.raises(CatalogueInvalid, match="not in media"):
        parse_catalogue({"map_id": "m", "media": [], "stops": [{"id": "s", "name": "S", "x_m": 0, "y_m": 0,
                                                                  "media": ["x"]}]})
    with pytest.raises(CatalogueInvalid, match=r"stops\[0\].x_m"):
        parse_catalogue({"map_id": "m", "media": [],
                         "stops": [{"id": "s", "name": "S", "x_m": "1", "y_m": 0}]})


def test_a_tour_through_the_session_transitions():
    s = GuideSession("r1")
    stop = Stop("hall", "Hall", 1.0, 2.0, 7.0)
    s, ev = sm.go_to(s, 0.0, 0.0, 0.0, now=1.0, stop=stop)
    assert (s.mode, s.goal.stop_id, s.goal.x_m, ev[0].name) == (Mode.AUTONOMOUS, "hall", 1.0, "goal.sent")
    assert s.goal.theta_rad == pytest.approx(7.0 - 2 * math.pi)
    s, ev = sm.goal_reached(s, now=5.0)
    assert (s.mode, s.goal.status.value, s.goal.ended_unix_s, ev[0].name) == (Mode.IDLE, "reached", 5.0,
                                                                               "goal.reached")
    assert sm.goal_reached(s, now=6.0) == (s, [])  # reached once
    s, _ = sm.go_to(s, 3.0, 4.0, 0.0, now=7.0)
    s, ev = sm.teleoperate(s, 0.2, 0.0, 0.5, now=8.0)
    assert (s.mode, s.goal.status.value) == (Mode.TELEOP, "cancelled")
    s, _ = sm.stop(s, now=9.0)
    assert s.mode is Mode.STOPPED and s.goal.ended_unix_s == 8.0  # cancelled by the teleoperation, not again
    s, ev = sm.show(s, MediaItem("a", "A", "text", file="a.txt"), now=10.0)
    assert (s.screen.media_id, s.screen.since_unix_s, ev[0].name) == ("a", 10.0, "screen.changed")
    s, _ = sm.point_camera(s, 0.5, -0.1, now=11.0)
    s, ev = sm.set_initial_pose(s, 1.0, 1.0, 4.0, now=12.0)
    assert s.mode is Mode.IDLE and s.initial_pose == (1.0, 1.0, pytest.approx(4.0 - 2 * math.pi))
    assert s.seq == 8 and s.updated_unix_s == 12.0
    assert GuideSession.from_public(json.loads(json.dumps(s.public()))) == s  # what the store keeps
    s, ev = sm.show(s, None, now=13.0)
    assert s.screen.media_id is None and ev[0].data["screen"]["media_id"] is None


def test_obstacle_panel_per_sector():
    n = 360
    angles = np.linspace(-math.pi, math.pi, n, endpoint=False)
    ranges = np.full(n, np.inf)
    ranges[np.argmin(abs(angles - 0.0))] = 1.0  # ahead
    ranges[np.argmin(abs(angles - math.pi / 2))] = 0.6  # left, too close
    panel = {r.sector: r for r in obstacle_panel([None if not np.isfinite(x) else float(x) for x in ranges],
                                                 float(angles[0]), float(angles[1] - angles[0]), 0.25)}
    assert panel["front"].clearance_m == 0.75 and not panel["front"].too_close
    assert panel["left"].clearance_m == 0.35 and panel["left"].too_close
    assert panel["left"].bearing_rad == pytest.approx(math.pi / 2, abs=0.02)
    assert panel["right"].clearance_m is None and panel["back"].clearance_m is None
