"""The carried Courier directory is valid on the office map; bad files are refused naming the entry."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.coordinator.courier.directory import DirectoryError, dock_for, load_directory, parse_directory

ROOT = Path(__file__).resolve().parents[4]
DIRECTORY = ROOT / "data/courier/directory.json"
MAPS = ROOT / "data/maps"


def test_the_carried_directory_loads_and_every_pose_is_free_on_the_office_map():
    from app.navigator.robots.maps import load_map

    d = load_directory(DIRECTORY, MAPS)
    m = load_map(MAPS, d.map_id)
    assert d.map_id == "g4s_office" and len(d.people) >= 5 and len(d.docks) >= 1
    poses = [d.ready, *(k.pose for k in d.docks), *(k.pre_dock for k in d.docks), *(p.pose for p in d.people)]
    assert all(m.classify(x, y) == "free" for x, y, _ in poses)
    assert len({p.person_id for p in d.people}) == len(d.people)
    assert d.person("bruno-ferri") is not None and d.person("nobody") is None
    assert d.public()["people"][0].keys() == {"id", "name", "office", "pose"}


def test_every_dock_reaches_the_reception_through_passages_the_robot_can_drive():
    """The robot (0.25 m) leaves its dock for the ready pose through no gap narrower than 0.9 m (clearance
    0.45 m from the occupied and unknown cells). The first dock-2, (1.9, 0.8), sat behind a row of furniture
    whose gaps are 0.71 m (clearance 0.354 m): the navigator's 0.30 m inflation left a one-cell ridge its
    RRT* did not find ("no path"), and a path planned at 0.25 m stalled the local planner in the gap."""
    from scipy.ndimage import distance_transform_edt, label

    from app.navigator.robots.maps import load_map

    d = load_directory(DIRECTORY, MAPS)
    m = load_map(MAPS, d.map_id)
    clearance = distance_transform_edt(~(m.occupied | ~m.free)) * m.resolution_m
    lab, _ = label(clearance > 0.45)

    def region(x: float, y: float) -> int:
        row, col = m.frame.local_to_cell(np.array([x]), np.array([y]))
        return int(lab[row[0], col[0]])

    reception = region(d.ready[0], d.ready[1])
    assert reception > 0
    for k in d.docks:
        assert region(k.pose[0], k.pose[1]) == reception, k.dock_id
        assert region(k.pre_dock[0], k.pre_dock[1]) == reception, k.dock_id
    assert region(1.9, 0.8) not in (0, reception)  # the first dock-2: cut off at this clearance


def _doc() -> dict:
    return json.loads(DIRECTORY.read_text())


@pytest.mark.parametrize(("edit", "where"), [
    (lambda d: d["people"][2]["pose"].update(x_m=-6.0, y_m=29.0), "people[2].pose"),   # unknown/occupied
    (lambda d: d["people"][1]["pose"].update(x_m=500.0), "people[1].pose"),            # outside the map
    (lambda d: d["people"][0].update(name=""), "people[0].name"),
    (lambda d: d["people"][3].update(id=d["people"][0]["id"]), "people[3].id"),
    (lambda d: d["people"][0]["pose"].update(y_m="north"), "people[0].pose.y_m"),
    (lambda d: d.update(docks=[]), "docks"),
    (lambda d: d["reception"].pop("ready"), "reception.ready"),
])
def test_a_bad_directory_is_refused_naming_the_entry(tmp_path, edit, where):
    doc = _doc()
    edit(doc)
    path = tmp_path / "dir.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(DirectoryError) as err:
        load_directory(path, MAPS)
    assert err.value.where == where and str(path) in str(err.value)


def test_unreadable_files_and_unknown_maps_are_clear_errors(tmp_path):
    with pytest.raises(DirectoryError, match="cannot be read"):
        load_directory(tmp_path / "missing.json", MAPS)
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(DirectoryError, match="not valid JSON"):
        load_directory(tmp_path / "bad.json", MAPS)
    (tmp_path / "nomap.json").write_text(json.dumps({**_doc(), "map_id": "atlantis"}))
    with pytest.raises(DirectoryError, match="atlantis"):
        load_directory(tmp_path / "nomap.json", MAPS)


def test_each_robot_gets_the_nearest_free_dock():
    d = parse_directory(_doc(), lambda x, y: "free")
    assert dock_for(d, "r1", (-1.0, 7.0, 0.0), {}).dock_id == "dock-1"
    assert dock_for(d, "r2", (-1.0, 7.0, 0.0), {"dock-1": "r1"}).dock_id == "dock-2"
    assert dock_for(d, "r1", (-1.0, 7.0, 0.0), {"dock-1": "r1"}).dock_id == "dock-1"
