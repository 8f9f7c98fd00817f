"""The carried Courier directory is valid on the office map; bad files are refused naming the entry."""

from __future__ import annotations

import json
from pathlib import Path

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
